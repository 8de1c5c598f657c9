//! Surface features (twin of `core::surface` and `shaders/surface.wgsl`).

use crate::{CpuBackend, CpuError};
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::surface::{surface_features_at, FeatureScales};
use spindrift_core::Dims;

pub(crate) fn surface_features(
    dims: Dims,
    depth: &[f32],
    q: [&[f32]; 3],
    velocity: Option<(&[f32], &[f32])>,
    scales: &FeatureScales,
    out: &mut [f32],
) -> Result<(), CpuError> {
    let n = dims.len();
    check_len("depth", n, depth.len())?;
    for qi in q {
        check_len("guided output", n, qi.len())?;
    }
    if let Some((v, p)) = velocity {
        check_len("velocity", 4 * n, v.len())?;
        check_len("previous velocity", 4 * n, p.len())?;
    }
    check_len("features", 4 * n, out.len())?;
    if n == 0 {
        return Ok(());
    }
    let (w, h) = (dims.width as usize, dims.height as usize);
    let (v, p) = match velocity {
        Some((v, p)) => (Some(v), Some(p)),
        None => (None, None),
    };
    let scalar = |x: usize, z: usize, row: &mut [f32]| {
        let f = surface_features_at(dims, x as u32, z as u32, depth, q, v, p, scales);
        row[4 * x..4 * x + 4].copy_from_slice(&f);
    };
    out.par_chunks_mut(4 * w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(t, rows)| {
            for (dz, row) in rows.chunks_mut(4 * w).enumerate() {
                let z = t * ROWS_PER_TASK + dz;
                if z == 0 || z + 1 == h || w < 2 + LANES {
                    (0..w).for_each(|x| scalar(x, z, row));
                    continue;
                }
                // Interior pixels x in 1..w−1 four at a time; the border columns and the
                // remainder one by one.
                scalar(0, z, row);
                let mut x = 1;
                while x + LANES < w {
                    interior4(
                        dims,
                        x,
                        z,
                        depth,
                        q,
                        velocity,
                        scales,
                        &mut row[4 * x..4 * x + 16],
                    );
                    x += LANES;
                }
                (x..w).for_each(|x| scalar(x, z, row));
            }
        });
    let _ = CpuBackend::new;
    Ok(())
}

/// Rows per rayon task.
const ROWS_PER_TASK: usize = 8;
/// Pixels per SIMD step.
const LANES: usize = 4;

/// `core::surface::surface_features_at` for the four interior pixels `x..x + 4` of row z
/// (1 ≤ x, x + 4 < w, 0 < z < h − 1), the same operations in the same order lane by lane
/// (so the same bits): the interior branch of `height_neighbourhood`, `mean_curvature`,
/// the clamps and selects as in [`crate::simd`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn interior4(
    dims: Dims,
    x: usize,
    z: usize,
    depth: &[f32],
    q: [&[f32]; 3],
    velocity: Option<(&[f32], &[f32])>,
    s: &FeatureScales,
    out: &mut [f32],
) {
    use crate::simd::clamp_to;
    use spindrift_core::image::EMPTY_THRESHOLD;
    use spindrift_core::surface::FEATURE_MAX;
    use wide::{f32x4, CmpGt, CmpLt};
    let w = dims.width as usize;
    let i = z * w + x;
    let ld = |buf: &[f32], j: usize| -> f32x4 {
        let a: [f32; 4] = buf[j..j + 4].try_into().expect("four pixels");
        f32x4::from(a)
    };
    let thr = f32x4::splat(EMPTY_THRESHOLD);
    let zero = f32x4::ZERO;
    let fmax = f32x4::splat(FEATURE_MAX);
    let d = ld(depth, i);
    let fluid = d.cmp_lt(thr);
    // x1: multiscale_detail, then x1_detail.
    let detail = ((d - ld(q[0], i)).abs() + (d - ld(q[1], i)).abs() + (d - ld(q[2], i)).abs())
        / f32x4::splat(3.0);
    let x1 = clamp_to(
        detail * f32x4::splat(s.depth_scale / s.particle_diameter),
        zero,
        fmax,
    );
    // x2: height_neighbourhood (interior) on q_2, mean_curvature, x2_curvature.
    let c = ld(q[0], i);
    let ds = f32x4::splat(s.depth_scale);
    let nb = |dz: usize, dx: usize| -> f32x4 {
        let nd = ld(q[0], i + dz * w + dx - w - 1);
        let dd = nd.cmp_lt(thr).blend(nd, c);
        -(dd - c) * ds
    };
    let n = [
        [nb(0, 0), nb(0, 1), nb(0, 2)],
        [nb(1, 0), nb(1, 1), nb(1, 2)],
        [nb(2, 0), nb(2, 1), nb(2, 2)],
    ];
    let ps = s.pixel_size;
    let two = f32x4::splat(2.0);
    let one = f32x4::ONE;
    let (two_s, s_s, four_s_s) = (
        f32x4::splat(2.0 * ps),
        f32x4::splat(ps * ps),
        f32x4::splat(4.0 * ps * ps),
    );
    let cc = n[1][1];
    let hx = (n[1][2] - n[1][0]) / two_s;
    let hz = (n[2][1] - n[0][1]) / two_s;
    let hxx = (n[1][2] - two * cc + n[1][0]) / s_s;
    let hzz = (n[2][1] - two * cc + n[0][1]) / s_s;
    let hxz = (n[2][2] - n[2][0] - n[0][2] + n[0][0]) / four_s_s;
    let g2 = one + hx * hx + hz * hz;
    let num = (one + hz * hz) * hxx - two * hx * hz * hxz + (one + hx * hx) * hzz;
    let curv = num / (two * g2 * g2.sqrt());
    let x2 = clamp_to(curv.abs() * f32x4::splat(s.particle_diameter), zero, fmax);
    // x3: x3_velocity_change.
    let x3 = match velocity {
        Some((v, p)) => {
            let rows = |b: &[f32]| crate::simd::load_transposed(b, 4 * i);
            let [vx, vy, vz, vw] = rows(v);
            let [px, py, pz, pw] = rows(p);
            let both = vw.cmp_gt(zero) & pw.cmp_gt(zero);
            let (dx, dy, dz) = (vx - px, vy - py, vz - pz);
            let m = clamp_to(
                (dx * dx + dy * dy + dz * dz).sqrt() * f32x4::splat(s.inv_v_ref),
                zero,
                fmax,
            );
            m & both
        }
        None => zero,
    };
    // A pixel without fluid: all four channels 0.
    let px = f32x4::transpose([x1 & fluid, x2 & fluid, x3 & fluid, one & fluid]);
    for (k, v) in px.iter().enumerate() {
        out[4 * k..4 * k + 4].copy_from_slice(&v.to_array());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::EMPTY;

    /// A rough surface with holes (EMPTY and NaN depths, EMPTY in q_2), velocities with and
    /// without weight: every pixel's features equal the core's, bit for bit.
    #[test]
    fn features_are_the_core_per_pixel_function_bit_for_bit() {
        let mut s = 0x1234_5678u32;
        let mut u = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        };
        for (w, h) in [(37u32, 23u32), (8, 3), (5, 5), (1, 1), (64, 2)] {
            let dims = Dims::new(w, h);
            let n = dims.len();
            let mut depth: Vec<f32> = (0..n).map(|_| 0.4 + 0.01 * u()).collect();
            let mut q: [Vec<f32>; 3] =
                core::array::from_fn(|_| depth.iter().map(|d| d + 0.002 * (u() - 0.5)).collect());
            for i in 0..n {
                let r = u();
                if r < 0.1 {
                    depth[i] = EMPTY;
                } else if r < 0.12 {
                    depth[i] = f32::NAN;
                } else if r < 0.2 {
                    q[0][i] = EMPTY;
                }
            }
            let vel = |u: &mut dyn FnMut() -> f32| -> Vec<f32> {
                (0..4 * n)
                    .map(|k| {
                        if k % 4 == 3 {
                            (u() < 0.8) as u32 as f32
                        } else {
                            u() - 0.5
                        }
                    })
                    .collect()
            };
            let (v, p) = (vel(&mut u), vel(&mut u));
            let scales = FeatureScales {
                depth_scale: 1.3,
                pixel_size: 1.0 / 288.0,
                particle_diameter: 1.0 / 250.0,
                inv_v_ref: 7.5,
            };
            let qs = [q[0].as_slice(), q[1].as_slice(), q[2].as_slice()];
            for velocity in [None, Some((v.as_slice(), p.as_slice()))] {
                let mut got = vec![-1.0f32; 4 * n];
                surface_features(dims, &depth, qs, velocity, &scales, &mut got).unwrap();
                let (vv, pp) = match velocity {
                    Some((a, b)) => (Some(a), Some(b)),
                    None => (None, None),
                };
                for z in 0..h {
                    for x in 0..w {
                        let want = surface_features_at(dims, x, z, &depth, qs, vv, pp, &scales);
                        let i = dims.index(x, z);
                        let g = &got[4 * i..4 * i + 4];
                        assert_eq!(
                            g.iter().map(|f| f.to_bits()).collect::<Vec<_>>(),
                            want.iter().map(|f| f.to_bits()).collect::<Vec<_>>(),
                            "{w}x{h} pixel ({x}, {z}): {g:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    }
}
