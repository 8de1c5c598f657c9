//! The guided filter of He et al. with guidance = input (paper eq. 4–8, docs/DESIGN.md §3.2).
//!
//! Windows are the `(2r+1)²` squares clipped at the image border; every mean is a box sum
//! divided by the number of pixels it covers. Pixels without fluid ([`crate::EMPTY`]) are
//! left out of the first-stage means (a masked box sum), so a fluid edge next to empty
//! space is not mistaken for detail; their output is [`crate::EMPTY`]. Backends compute
//! the box sums with sliding sums (cost independent of r) and call the per-pixel
//! functions below.

use crate::math::Real;

/// The clipped window `[lo, hi]` (inclusive) of radius `r` around `i` in `0..n`.
#[inline]
pub fn clipped_window(i: usize, r: usize, n: usize) -> (usize, usize) {
    (i.saturating_sub(r), (i + r).min(n.saturating_sub(1)))
}

/// Eq. 6–7 with I = p: from the window's fluid-pixel count and the sums of p and p², the
/// linear coefficients `(a_k, b_k)`. `a = σ²/(σ²+ε) ∈ [0, 1]`, so a constant window gives
/// `a = 0, b = p̄` (output = input) and ε → 0 gives `a → 1` — never NaN. A window without
/// fluid gives `(0, 0)`; it never contributes to a fluid pixel's output.
#[inline]
pub fn coefficients<T: Real>(count: T, sum: T, sum_sq: T, eps: T) -> (T, T) {
    // Branch-free apart from two selects, so a backend's loop over pixels vectorises.
    // count is 0 or ≥ 1; for 0 the sums are 0 and so are a and b.
    let inv = T::ONE / count.max(T::ONE);
    let mean = sum * inv;
    // max(·, 0): the rounding of E[p²] − E[p]² may go slightly negative.
    let var = (sum_sq * inv - mean * mean).max(T::ZERO);
    let den = var + eps;
    let a = if den > T::ZERO { var / den } else { T::ZERO };
    (a, mean - a * mean)
}

/// Eq. 8: `q_i = ā_i·I_i + b̄_i` from the window sums of a and b and the reciprocal of the
/// number of windows (`1/count`, a product of per-axis reciprocals a backend tabulates).
#[inline]
pub fn output<T: Real>(inv_count: T, sum_a: T, sum_b: T, guide: T) -> T {
    (sum_a * guide + sum_b) * inv_count
}

/// The multi-scale detail feature before scaling: the mean over the three radii of the
/// high-frequency part `|d − q_r|` (paper §4.2, fig. 6: windows 5², 11², 15² synthesised
/// into one feature; the mean keeps it on the scale of a single difference).
#[inline]
pub fn multiscale_detail<T: Real>(d: T, q: [T; 3]) -> T {
    ((d - q[0]).abs() + (d - q[1]).abs() + (d - q[2]).abs()) / T::from_f64(3.0)
}

/// Sliding clipped-window sums along one line of `n` values taken with `stride` from
/// `src` (row: stride 1; column: stride = width), written to `dst` with the same layout.
/// `get` reads a value, `put` writes one; both by flat index. Cost O(n), independent of r.
#[inline]
pub fn sliding_sum<T: Real>(
    n: usize,
    r: usize,
    mut get: impl FnMut(usize) -> T,
    mut put: impl FnMut(usize, T),
) {
    if n == 0 {
        return;
    }
    let mut acc = T::ZERO;
    for j in 0..=r.min(n - 1) {
        acc += get(j);
    }
    for i in 0..n {
        put(i, acc);
        let add = i + r + 1;
        if add < n {
            acc += get(add);
        }
        if i >= r {
            acc -= get(i - r);
        }
    }
}

/// Number of pixels in the clipped window of radius r at i (along one axis).
#[inline]
pub fn clipped_count(i: usize, r: usize, n: usize) -> usize {
    let (lo, hi) = clipped_window(i, r, n);
    hi + 1 - lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_window_returns_input_without_nan() {
        for eps in [0.0f64, 1e-30, 0.01, 1e6] {
            let (a, b) = coefficients(9.0, 9.0 * 0.25, 9.0 * 0.0625, eps);
            let q = output(1.0, a, b, 0.25);
            assert!((q - 0.25).abs() < 1e-15, "eps {eps}: {q}");
        }
    }

    #[test]
    fn tiny_eps_gives_identity_on_varying_window() {
        // p = {0, 1}: var = 0.25; a = 0.25/(0.25+1e-30) = 1.
        let (a, b) = coefficients(2.0f64, 1.0, 1.0, 1e-30);
        assert_eq!(a, 1.0);
        assert_eq!(b, 0.0);
    }

    #[test]
    fn empty_window_is_zero() {
        assert_eq!(coefficients(0.0f32, 0.0, 0.0, 0.01), (0.0, 0.0));
    }

    #[test]
    fn sliding_sum_matches_direct_sum() {
        let v: [f64; 7] = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0];
        for r in 0..9 {
            let mut out = [0.0; 7];
            sliding_sum(7, r, |i| v[i], |i, s| out[i] = s);
            for i in 0..7 {
                let (lo, hi) = clipped_window(i, r, 7);
                let direct: f64 = v[lo..=hi].iter().sum();
                assert_eq!(out[i], direct, "r {r} i {i}");
                assert_eq!(clipped_count(i, r, 7), hi + 1 - lo);
            }
        }
    }
}
