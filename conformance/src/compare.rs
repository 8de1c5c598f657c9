//! Error statistics of a candidate against an oracle: max and mean absolute error, max ULP
//! distance, and the worst element, judged against one [`Tolerance`].

use crate::Tolerance;
use spindrift_core::image::EMPTY_THRESHOLD;

/// Distance in units in the last place between two f32 (0 for equal values, 1 for
/// neighbours; +0 and −0 are equal). `u64::MAX` when either is NaN.
pub fn ulps(a: f32, b: f32) -> u64 {
    if a.is_nan() || b.is_nan() {
        return u64::MAX;
    }
    // Map the floats onto a line of integers that preserves their order.
    let key = |v: f32| -> i64 {
        let b = v.to_bits() as i32 as i64;
        if b < 0 {
            i32::MIN as i64 - b
        } else {
            b
        }
    };
    key(a).abs_diff(key(b))
}

/// The statistics of one comparison.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    /// Elements compared numerically.
    pub n: usize,
    /// Largest |candidate − oracle| (divided by the element's scale for reductions).
    pub max_abs: f64,
    /// Mean of the same.
    pub mean_abs: f64,
    /// Largest ULP distance between the candidate and the oracle rounded to f32.
    pub max_ulp: u64,
    /// Elements outside both the ULP and the absolute bound.
    pub failures: usize,
    /// Elements where one side holds the no-fluid sentinel and the other does not.
    pub sentinel_mismatches: usize,
    /// The element with the largest error outside the bounds (or overall): (index,
    /// candidate, oracle).
    pub worst: Option<(usize, f64, f64)>,
}

impl Stats {
    /// True when every element is within the tolerance and the mean is too.
    pub fn passes(&self, tol: &Tolerance) -> bool {
        self.failures == 0 && self.sentinel_mismatches == 0 && self.mean_abs <= tol.mean_abs
    }

    /// Combines the statistics of two comparisons under the same tolerance.
    pub fn merge(&mut self, o: &Stats) {
        let n = self.n + o.n;
        if n > 0 {
            self.mean_abs = (self.mean_abs * self.n as f64 + o.mean_abs * o.n as f64) / n as f64;
        }
        self.n = n;
        self.failures += o.failures;
        self.sentinel_mismatches += o.sentinel_mismatches;
        if (o.max_abs > self.max_abs || self.worst.is_none()) && o.worst.is_some() {
            self.worst = o.worst;
        }
        self.max_abs = self.max_abs.max(o.max_abs);
        self.max_ulp = self.max_ulp.max(o.max_ulp);
    }
}

/// What an oracle element says.
#[derive(Clone, Copy, Debug)]
pub enum Want {
    /// A value; `scale` divides the absolute error (1 for per-element stages; Σ|terms| for
    /// a reduction, so that its error reads in units of the fixed-order bound).
    Value {
        /// The oracle's value.
        v: f64,
        /// The error's scale.
        scale: f64,
    },
    /// No fluid here: the candidate must hold the sentinel (≥ 1e38).
    Empty,
}

/// Compares `got` element-wise with `want` under `tol`.
pub fn compare(got: &[f32], want: impl IntoIterator<Item = Want>, tol: &Tolerance) -> Stats {
    let mut s = Stats::default();
    let mut sum = 0.0f64;
    let mut worst_err = -1.0f64;
    let mut worst_failing = false;
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let g_empty = g.is_nan() || *g >= EMPTY_THRESHOLD;
        match w {
            Want::Empty => {
                if !g_empty || g.is_nan() {
                    s.sentinel_mismatches += 1;
                    s.worst = Some((i, *g as f64, f64::NAN));
                    worst_failing = true;
                    worst_err = f64::INFINITY;
                }
            }
            Want::Value { v, scale } => {
                if g_empty || !v.is_finite() {
                    s.sentinel_mismatches += 1;
                    s.worst = Some((i, *g as f64, v));
                    worst_failing = true;
                    worst_err = f64::INFINITY;
                    continue;
                }
                let err = (*g as f64 - v).abs() / scale.max(f64::MIN_POSITIVE);
                let u = ulps(*g, v as f32);
                let fails = !(err <= tol.max_abs || u <= tol.max_ulp);
                s.n += 1;
                sum += err;
                s.max_abs = s.max_abs.max(err);
                s.max_ulp = s.max_ulp.max(u);
                if fails {
                    s.failures += 1;
                }
                // Report the worst failing element, or the worst overall if none fails.
                let worse = err > worst_err;
                if (fails && (!worst_failing || worse)) || (!worst_failing && worse) {
                    worst_err = err;
                    worst_failing = fails;
                    s.worst = Some((i, *g as f64, v));
                }
            }
        }
    }
    if s.n > 0 {
        s.mean_abs = sum / s.n as f64;
    }
    s
}

/// Per-element oracle values with unit scale; NaN means no fluid.
pub fn values(v: &[f64]) -> impl Iterator<Item = Want> + '_ {
    v.iter().map(|&v| {
        if v.is_nan() {
            Want::Empty
        } else {
            Want::Value { v, scale: 1.0 }
        }
    })
}

/// Per-element oracle values from f32 (another backend), with the sentinel as no fluid.
pub fn values32(v: &[f32]) -> impl Iterator<Item = Want> + '_ {
    v.iter().map(|&v| {
        if v < EMPTY_THRESHOLD {
            Want::Value {
                v: v as f64,
                scale: 1.0,
            }
        } else {
            Want::Empty
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: Tolerance = Tolerance {
        stage: "test",
        max_ulp: 2,
        max_abs: 1e-9,
        mean_abs: 2e-7,
    };

    #[test]
    fn ulps_count_representable_steps() {
        assert_eq!(ulps(1.0, 1.0), 0);
        assert_eq!(ulps(0.0, -0.0), 0);
        assert_eq!(ulps(1.0, f32::from_bits(1.0f32.to_bits() + 3)), 3);
        assert_eq!(ulps(f32::from_bits(1), -f32::from_bits(1)), 2);
        assert_eq!(ulps(f32::NAN, 1.0), u64::MAX);
    }

    #[test]
    fn compare_flags_errors_outside_both_bounds_and_sentinel_mismatches() {
        let up = |v: f32, k: u32| f32::from_bits(v.to_bits() + k);
        let got = [1.0f32, up(1.0, 2), up(1.0, 5), 3.0e38, 0.5];
        let want = [1.0f64, 1.0, 1.0, f64::NAN, f64::NAN];
        let s = compare(&got, values(&want), &TOL);
        assert_eq!(s.n, 3);
        assert_eq!(s.max_ulp, 5);
        assert_eq!(s.failures, 1); // 5 ULP > 2 and 6e-7 > 1e-9
        assert_eq!(s.sentinel_mismatches, 1); // 0.5 where no fluid
        assert!(!s.passes(&TOL));
        let ok = compare(&got[..2], values(&want[..2]), &TOL);
        assert!(ok.passes(&TOL), "{ok:?}");
        // Within the ULP bound everywhere, but a mean above its budget still fails.
        let tight = Tolerance {
            mean_abs: 1e-8,
            ..TOL
        };
        assert!(!ok.passes(&tight));
    }
}
