//! Guided filter (twin of `core::guided` and `shaders/guided.wgsl`): masked first-stage
//! box sums of (1, p, p²) in float64 fused with the per-pixel coefficients of eq. 6–7,
//! then box sums of (a, b) fused with eq. 8. Generic over the pixel type: `f32` for the pipeline, `f64` for
//! float64 images given to `spindrift filter`; the sums are float64 either way.

use crate::boxsum::{box_filter, with_scratch, Scratch};
use crate::{CpuBackend, CpuError};
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::guided::{clipped_count, coefficients, output};
use spindrift_core::image::EMPTY_THRESHOLD;
use spindrift_core::{CoreError, Dims, Real, EMPTY};

/// Fluid test for any precision: below the EMPTY threshold, and not NaN.
#[inline]
fn fluid<T: Real>(v: T) -> bool {
    v.to_f64() < EMPTY_THRESHOLD as f64
}

/// The filter on a host slice (what `ImageStages::guided_filter` runs).
pub fn guided_filter<T: Real>(
    dims: Dims,
    input: &[T],
    radius: u32,
    eps: f64,
    out: &mut [T],
) -> Result<(), CpuError> {
    let n = dims.len();
    check_len("guided_filter input", n, input.len())?;
    check_len("guided_filter output", n, out.len())?;
    if !(eps.is_finite() && eps >= 0.0) {
        return Err(CoreError::InvalidParameter {
            name: "eps",
            value: eps,
        }
        .into());
    }
    if n == 0 {
        return Ok(());
    }
    let (w, h, r) = (dims.width as usize, dims.height as usize, radius as usize);
    // Shift by the mean fluid value: a is shift-invariant, b and q shift with it, and the
    // box sums of p² then cancel far less (σ² ≪ p̄² for depth images).
    let (cnt, tot) = input
        .par_iter()
        .filter(|p| fluid(**p))
        .map(|p| (1usize, p.to_f64()))
        .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let shift = if cnt > 0 { tot / cnt as f64 } else { 0.0 };
    with_scratch::<2, ()>(Scratch::Image, n, |ab| {
        // Stage 1 (eq. 6–7): masked sums of (1, p, p²) → (a_k, b_k).
        box_filter(
            w,
            h,
            r,
            |i| {
                let p = input[i];
                if fluid(p) {
                    let p = p.to_f64() - shift;
                    [1.0, p, p * p]
                } else {
                    [0.0; 3]
                }
            },
            // The count is a sum of ones and zeros: exact in float64.
            |_, _, s| {
                let (a, b) = coefficients(s[0], s[1], s[2], eps);
                [a, b]
            },
            ab,
        );
        // Stage 2 (eq. 8): window means of (a, b) over all pixels of the clipped window.
        let ab = &*ab;
        // 1/count of the clipped window = (1/count_x)·(1/count_z), tabulated per axis.
        let inv_x: Vec<f64> = (0..w)
            .map(|x| 1.0 / clipped_count(x, r, w) as f64)
            .collect();
        let inv_z: Vec<f64> = (0..h)
            .map(|z| 1.0 / clipped_count(z, r, h) as f64)
            .collect();
        box_filter(
            w,
            h,
            r,
            |i| ab[i],
            |x, z, s| {
                let p = input[z * w + x];
                if fluid(p) {
                    let inv = inv_x[x] * inv_z[z];
                    T::from_f64(output(inv, s[0], s[1], p.to_f64() - shift) + shift)
                } else {
                    T::from_f64(EMPTY as f64)
                }
            },
            out,
        );
    });
    Ok(())
}

impl CpuBackend {
    /// The guided filter on host slices (also reachable through `ImageStages`).
    pub fn guided_filter_slice(
        &self,
        dims: Dims,
        input: &[f32],
        radius: u32,
        eps: f32,
        out: &mut [f32],
    ) -> Result<(), CpuError> {
        guided_filter(dims, input, radius, eps as f64, out)
    }
}
