//! Typed errors. Every backend's error type implements [`Error`] and maps to a small,
//! stable [`ErrorKind`], in the manner of `embedded-hal`.

use core::fmt;

/// What went wrong, independent of the backend that reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// Buffers or images whose sizes do not match each other or the stated dimensions.
    Shape,
    /// A parameter outside its documented range (negative ε, zero radius scale, …).
    InvalidParameter,
    /// Non-finite values where they are not allowed.
    NonFinite,
    /// More layers, particles or pixels than a fixed-capacity structure holds.
    Capacity,
    /// The device or backend failed (lost device, shader error, out of memory).
    Backend,
    /// Anything else.
    Other,
}

/// Implemented by every backend's error type.
pub trait Error: fmt::Debug + fmt::Display {
    /// The backend-independent classification of this error.
    fn kind(&self) -> ErrorKind;
}

/// The errors the core itself produces.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum CoreError {
    /// A buffer has `actual` elements where `expected` were needed.
    Shape {
        /// What the buffer holds.
        what: &'static str,
        /// Elements expected.
        expected: usize,
        /// Elements found.
        actual: usize,
    },
    /// A parameter is out of range.
    InvalidParameter {
        /// The paper's name of the parameter.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A non-finite value where none is allowed.
    NonFinite {
        /// What held it.
        what: &'static str,
        /// Its flat index.
        index: usize,
    },
    /// A fixed capacity was exceeded.
    Capacity {
        /// What overflowed.
        what: &'static str,
        /// Its capacity.
        capacity: usize,
    },
}

impl fmt::Display for CoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            CoreError::Shape {
                what,
                expected,
                actual,
            } => write!(f, "{what}: expected {expected} elements, found {actual}"),
            CoreError::InvalidParameter { name, value } => {
                write!(f, "parameter `{name}` = {value} is out of range")
            }
            CoreError::NonFinite { what, index } => {
                write!(f, "{what}: non-finite value at index {index}")
            }
            CoreError::Capacity { what, capacity } => {
                write!(f, "{what}: capacity {capacity} exceeded")
            }
        }
    }
}

impl Error for CoreError {
    fn kind(&self) -> ErrorKind {
        match self {
            CoreError::Shape { .. } => ErrorKind::Shape,
            CoreError::InvalidParameter { .. } => ErrorKind::InvalidParameter,
            CoreError::NonFinite { .. } => ErrorKind::NonFinite,
            CoreError::Capacity { .. } => ErrorKind::Capacity,
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CoreError {}

/// Checks that a buffer has the expected number of elements.
pub fn check_len(what: &'static str, expected: usize, actual: usize) -> Result<(), CoreError> {
    if expected == actual {
        Ok(())
    } else {
        Err(CoreError::Shape {
            what,
            expected,
            actual,
        })
    }
}

/// `Ok` for a finite `v ≥ 0`, else [`CoreError::InvalidParameter`] naming `name`.
pub fn check_nonneg(name: &'static str, v: f32) -> Result<(), CoreError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(CoreError::InvalidParameter {
            name,
            value: v as f64,
        })
    }
}

/// `Ok` for a finite `v > 0`, else [`CoreError::InvalidParameter`] naming `name`.
pub fn check_positive(name: &'static str, v: f32) -> Result<(), CoreError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(CoreError::InvalidParameter {
            name,
            value: v as f64,
        })
    }
}
