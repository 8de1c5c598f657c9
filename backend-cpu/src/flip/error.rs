//! The errors of the FLIP solver.

use super::MAX_SUBSTEPS;

/// Errors of the FLIP solver.
#[derive(Clone, Debug, PartialEq)]
pub enum FlipError {
    /// A parameter out of its documented range.
    InvalidParameter {
        /// What it is.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The simulation produced a non-finite velocity (it blew up).
    NonFinite {
        /// Where it was found.
        what: &'static str,
    },
    /// The CFL step collapsed: at the current step the frame would need more than
    /// [`MAX_SUBSTEPS`] substeps.
    TooManySubsteps {
        /// Substeps the frame would need at the current step.
        needed: f64,
        /// The current step (s).
        dt: f64,
        /// The fastest particle (m/s).
        speed: f64,
    },
}

impl core::fmt::Display for FlipError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FlipError::InvalidParameter { name, value } => {
                write!(f, "FLIP parameter `{name}` = {value} is out of range")
            }
            FlipError::NonFinite { what } => write!(f, "FLIP: non-finite {what}"),
            FlipError::TooManySubsteps { needed, dt, speed } => write!(
                f,
                "FLIP: the CFL step fell to {dt:.3e} s (particles at {speed:.3e} m/s): the frame would need {needed:.3e} substeps, more than {MAX_SUBSTEPS}"
            ),
        }
    }
}
impl std::error::Error for FlipError {}
