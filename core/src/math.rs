//! The one place that picks the float implementation: `libm` everywhere, so the `no_std`
//! build, the CPU backend and the float64 reference evaluate the same functions.

use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point scalar the core's per-pixel functions are generic over: `f32` for the
/// backends, `f64` for the reference.
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + core::fmt::Debug
    + Default
    + Send
    + Sync
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Converts from `f64` (rounding to nearest).
    fn from_f64(v: f64) -> Self;
    /// Converts to `f64` (exact).
    fn to_f64(self) -> f64;
    /// e^x.
    fn exp(self) -> Self;
    /// ln(1 + x), accurate for small x.
    fn ln_1p(self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// True unless NaN or ±∞.
    fn is_finite(self) -> bool;
    /// The larger of two values; NaN-free inputs assumed.
    #[inline]
    fn max(self, o: Self) -> Self {
        if self > o {
            self
        } else {
            o
        }
    }
    /// The smaller of two values; NaN-free inputs assumed.
    #[inline]
    fn min(self, o: Self) -> Self {
        if self < o {
            self
        } else {
            o
        }
    }
    /// Clamp to `[lo, hi]`; NaN maps to `lo`.
    #[inline]
    fn clamp01_to(self, lo: Self, hi: Self) -> Self {
        if self > lo {
            if self < hi {
                self
            } else {
                hi
            }
        } else {
            lo
        }
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    #[inline]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn exp(self) -> Self {
        libm::expf(self)
    }
    #[inline]
    fn ln_1p(self) -> Self {
        libm::log1pf(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        libm::sqrtf(self)
    }
    #[inline]
    fn abs(self) -> Self {
        libm::fabsf(self)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    #[inline]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn exp(self) -> Self {
        libm::exp(self)
    }
    #[inline]
    fn ln_1p(self) -> Self {
        libm::log1p(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        libm::sqrt(self)
    }
    #[inline]
    fn abs(self) -> Self {
        libm::fabs(self)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

/// Clamp to the unit interval; NaN maps to 0 so that a probability is always a number.
#[inline]
pub fn clamp01<T: Real>(v: T) -> T {
    v.clamp01_to(T::ZERO, T::ONE)
}

/// `⌊x⌋`, exactly `libm::floorf` (floor is exact, so any correct version gives the same
/// bits) without its bit manipulation: a truncation and one compare. The cell and pixel
/// lookups of FLIP and the capture call it for every particle.
#[inline]
pub fn floorf(x: f32) -> f32 {
    // NaN, ±∞, ±0 and |x| ≥ 2²³ (already an integer) are their own floor.
    if !(libm::fabsf(x) < 8_388_608.0) || x == 0.0 {
        return x;
    }
    let t = x as i32 as f32;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

#[cfg(test)]
mod floor_tests {
    #[test]
    fn floorf_is_libm_floorf_bit_for_bit() {
        let check = |x: f32| {
            let (a, b) = (super::floorf(x), libm::floorf(x));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "floorf({x:e}) = {a:e}, libm {b:e}"
            );
        };
        // Every 61st bit pattern (both signs, all exponents), then the neighbourhood of
        // every integer and half-integer up to 4096, and the specials.
        for bits in (0..=u32::MAX).step_by(61) {
            check(f32::from_bits(bits));
        }
        for k in -4096i32..=4096 {
            for v in [k as f32, k as f32 + 0.5] {
                check(v);
                check(f32::from_bits(v.to_bits().wrapping_add(1)));
                check(f32::from_bits(v.to_bits().wrapping_sub(1)));
            }
        }
        for v in [
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            -8_388_609.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
        ] {
            check(v);
        }
    }
}
