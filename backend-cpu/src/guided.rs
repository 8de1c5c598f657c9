//! Guided filter (twin of `core::guided` and `shaders/guided.wgsl`), guidance = input.
//!
//! 1. Shift by the mean fluid value c (a is shift-invariant, b and q shift with it; the
//!    sums of p² then cancel far less, since σ² ≪ p̄² in a depth image).
//! 2. Masked box sums of the planes (1, p − c, (p − c)²) in float64 (`boxsum.rs`);
//!    when every pixel has fluid the mask's sums are the window sizes and are not summed.
//! 3. The per-pixel coefficients of eq. 6–7 ([`coefficients`]).
//! 4. Box sums of the planes (a, b) over all pixels of the clipped window.
//! 5. Eq. 8 ([`output`]), plus c.
//!
//! Generic over the pixel type: `f32` for the pipeline, `f64` for float64 images given to
//! `spindrift filter`; the sums are float64 either way.

use crate::boxsum::{box_rows, slide, with_scratch, Scratch};
use crate::{CpuBackend, CpuError};
use spindrift_core::error::check_len;
use spindrift_core::guided::{clipped_count, coefficients, output};
use spindrift_core::image::EMPTY_THRESHOLD;
use spindrift_core::{CoreError, Dims, Real, EMPTY};

/// Fluid test for any precision: below the EMPTY threshold, and not NaN.
#[inline]
fn fluid<T: Real>(v: T) -> bool {
    v.to_f64() < EMPTY_THRESHOLD as f64
}

/// The number of fluid pixels and the float64 sum of their values, in a fixed order (four
/// interleaved partial sums, combined pairwise): the same on any number of threads.
fn fluid_sum<T: Real>(input: &[T]) -> (usize, f64) {
    let mut cnt = 0usize;
    let mut acc = [0.0f64; 4];
    let mut quads = input.chunks_exact(4);
    for q in &mut quads {
        for k in 0..4 {
            let f = fluid(q[k]);
            cnt += f as usize;
            acc[k] += if f { q[k].to_f64() } else { 0.0 };
        }
    }
    for (k, &p) in quads.remainder().iter().enumerate() {
        if fluid(p) {
            cnt += 1;
            acc[k] += p.to_f64();
        }
    }
    (cnt, (acc[0] + acc[1]) + (acc[2] + acc[3]))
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
    let (cnt, tot) = fluid_sum(input);
    let shift = if cnt > 0 { tot / cnt as f64 } else { 0.0 };
    with_scratch(Scratch::Image, 2 * n + 2 * (w + h), |scratch| {
        let (ab, axes) = scratch.split_at_mut(2 * n);
        let (inv_x, rest) = axes.split_at_mut(w);
        let (inv_z, rest) = rest.split_at_mut(h);
        let (cnt_x, cnt_z) = rest.split_at_mut(w);
        for x in 0..w {
            cnt_x[x] = clipped_count(x, r, w) as f64;
            inv_x[x] = 1.0 / cnt_x[x];
        }
        for z in 0..h {
            cnt_z[z] = clipped_count(z, r, h) as f64;
            inv_z[z] = 1.0 / cnt_z[z];
        }
        let (inv_x, inv_z, cnt_x, cnt_z) = (&*inv_x, &*inv_z, &*cnt_x, &*cnt_z);
        let coef_row = |o: &mut [f64], count: &dyn Fn(usize) -> f64, s: &[f64], sq: &[f64]| {
            let (a, b) = o.split_at_mut(w);
            for x in 0..w {
                let (ak, bk) = coefficients(count(x), s[x], sq[x], eps);
                a[x] = ak;
                b[x] = bk;
            }
        };
        // Stage 1: masked sums of (1, p − c, (p − c)²) → (a, b) rows (eq. 6–7).
        if cnt == n {
            // Every pixel has fluid: the mask's window sums are the window sizes, products
            // of two small integers (exact), so only the planes (p − c, (p − c)²) are summed.
            box_rows::<2, f64>(
                w,
                h,
                r,
                |add, sub, acc| {
                    slide::<2>(acc, w, add, sub, |z, x| {
                        let v = input[z * w + x].to_f64() - shift;
                        [v, v * v]
                    })
                },
                |z, s, o| {
                    let cz = cnt_z[z];
                    coef_row(o, &|x| cnt_x[x] * cz, &s[..w], &s[w..]);
                },
                ab,
                2 * w,
            );
        } else {
            box_rows::<3, f64>(
                w,
                h,
                r,
                |add, sub, acc| {
                    slide::<3>(acc, w, add, sub, |z, x| {
                        let p = input[z * w + x];
                        let (m, v) = if fluid(p) {
                            (1.0, p.to_f64() - shift)
                        } else {
                            (0.0, 0.0)
                        };
                        [m, v, v * v]
                    })
                },
                |_, s, o| coef_row(o, &|x| s[x], &s[w..2 * w], &s[2 * w..]),
                ab,
                2 * w,
            );
        }
        // Stage 2: window means of (a, b), then eq. 8.
        let ab = &*ab;
        box_rows::<2, T>(
            w,
            h,
            r,
            |add, sub, acc| {
                slide::<2>(acc, w, add, sub, |z, x| {
                    [ab[2 * z * w + x], ab[(2 * z + 1) * w + x]]
                })
            },
            |z, s, o| {
                let row = &input[z * w..(z + 1) * w];
                let (sa, sb) = s.split_at(w);
                let iz = inv_z[z];
                let empty = T::from_f64(EMPTY as f64);
                // Branch-free (both sides computed, one kept), so the loop vectorises.
                for ((((o, &p), &ix), &a), &b) in o.iter_mut().zip(row).zip(inv_x).zip(sa).zip(sb) {
                    let q = T::from_f64(output(ix * iz, a, b, p.to_f64() - shift) + shift);
                    *o = if fluid(p) { q } else { empty };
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The same bits on 1, 2 and 3 threads, with and without pixels lacking fluid.
    #[test]
    fn output_does_not_depend_on_the_thread_count() {
        let dims = Dims::new(97, 61);
        let mut img: Vec<f32> = (0..dims.len())
            .map(|i| 0.5 + 0.3 * ((i * 7919) % 1009) as f32 / 1009.0)
            .collect();
        for holes in [false, true] {
            if holes {
                for i in (0..img.len()).step_by(13) {
                    img[i] = EMPTY;
                }
            }
            for r in [2u32, 7, 20] {
                let run = |threads: usize| {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let mut out = vec![0.0f32; dims.len()];
                    pool.install(|| guided_filter(dims, &img, r, 0.01, &mut out))
                        .unwrap();
                    out.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                };
                let one = run(1);
                assert_eq!(one, run(2), "r {r} holes {holes}");
                assert_eq!(one, run(3), "r {r} holes {holes}");
            }
        }
    }
}
