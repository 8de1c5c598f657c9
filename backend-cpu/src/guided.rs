//! Guided filter (twin of `core::guided` and `shaders/guided.wgsl`), guidance = input.
//!
//! 1. Shift by the mean fluid value c (a is shift-invariant, b and q shift with it; the
//!    sums of p² then cancel far less, since σ² ≪ p̄² in a depth image).
//! 2. Masked box sums of the planes (1, p − c, (p − c)²) in float64 ([`crate::boxsum`]).
//! 3. The per-pixel coefficients of eq. 6–7 ([`coefficients`]).
//! 4. Box sums of the planes (a, b) over all pixels of the clipped window.
//! 5. Eq. 8 ([`output`]), plus c.
//!
//! Generic over the pixel type: `f32` for the pipeline, `f64` for float64 images given to
//! `spindrift filter`; the sums are float64 either way.

use crate::boxsum::{box_rows, with_scratch, Scratch};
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

/// The filter on host slices (what `ImageStages::guided_filter` runs).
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
    let (cnt, tot) = input
        .par_chunks(w.max(1) * 16)
        .map(|c| {
            c.iter().fold((0usize, 0.0f64), |(n, s), &p| {
                if fluid(p) {
                    (n + 1, s + p.to_f64())
                } else {
                    (n, s)
                }
            })
        })
        .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let shift = if cnt > 0 { tot / cnt as f64 } else { 0.0 };
    let inv_x: Vec<f64> = (0..w)
        .map(|x| 1.0 / clipped_count(x, r, w) as f64)
        .collect();
    let inv_z: Vec<f64> = (0..h)
        .map(|z| 1.0 / clipped_count(z, r, h) as f64)
        .collect();
    with_scratch(Scratch::Image, 2 * n, |ab| {
        // Stage 1: masked sums of (1, p − c, (p − c)²) → (a, b) rows (eq. 6–7).
        box_rows::<3, f64>(
            w,
            h,
            r,
            |z, planes| {
                let row = &input[z * w..(z + 1) * w];
                let (m, rest) = planes.split_at_mut(w);
                let (p, pp) = rest.split_at_mut(w);
                for x in 0..w {
                    let (mx, v) = if fluid(row[x]) {
                        (1.0, row[x].to_f64() - shift)
                    } else {
                        (0.0, 0.0)
                    };
                    m[x] = mx;
                    p[x] = v;
                    pp[x] = v * v;
                }
            },
            |_, s, o| {
                let (a, b) = o.split_at_mut(w);
                for x in 0..w {
                    let (ak, bk) = coefficients(s[x], s[w + x], s[2 * w + x], eps);
                    a[x] = ak;
                    b[x] = bk;
                }
            },
            ab,
            2 * w,
        );
        // Stage 2: window means of (a, b), then eq. 8.
        let ab = &*ab;
        box_rows::<2, T>(
            w,
            h,
            r,
            |z, planes| planes.copy_from_slice(&ab[2 * z * w..2 * (z + 1) * w]),
            |z, s, o| {
                let row = &input[z * w..(z + 1) * w];
                for x in 0..w {
                    let p = row[x];
                    o[x] = if fluid(p) {
                        let inv = inv_x[x] * inv_z[z];
                        T::from_f64(output(inv, s[x], s[w + x], p.to_f64() - shift) + shift)
                    } else {
                        T::from_f64(EMPTY as f64)
                    };
                }
            },
            out,
            w,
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
