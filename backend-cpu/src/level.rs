//! Level features and the final blend (twin of `core::level` and `shaders/level.wgsl`).

use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::level::{check_level_args, level_features_at, LevelScales, MAX_LAYERS};
use spindrift_core::Dims;

pub(crate) fn level_features(
    dims: Dims,
    layer: usize,
    depths: &[&[f32]],
    velocities: Option<&[&[f32]]>,
    scales: &LevelScales,
    out: &mut [f32],
) -> Result<(), CpuError> {
    let nl = depths.len();
    check_level_args(dims.len(), layer, depths, velocities, out.len(), |b| {
        b.len()
    })?;
    let w = (dims.width as usize).max(1);
    let nv = if velocities.is_some() { nl } else { 0 };
    out.par_chunks_mut(4 * w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(t, o)| {
            // level_features_at(layer, …) reads the depths of layers layer−2..=layer+1 and
            // the velocities of layers layer−1..=layer+1 only: the other entries keep
            // their (unread) zeros, and only those four are loaded per pixel.
            let mut d = [0.0f32; MAX_LAYERS];
            let mut v = [[0.0f32; 4]; MAX_LAYERS];
            let lo = layer.saturating_sub(2);
            let hi = (layer + 1).min(nl - 1);
            let i0 = t * w * ROWS_PER_TASK;
            let px = o.len() / 4;
            let mut k = 0;
            // Four pixels at a time, then one by one.
            while k + 4 <= px {
                level4(
                    layer,
                    nl,
                    depths,
                    velocities,
                    scales,
                    i0 + k,
                    &mut o[4 * k..4 * k + 16],
                );
                k += 4;
            }
            for (k, o) in o.chunks_exact_mut(4).enumerate().skip(k) {
                let i = i0 + k;
                for j in lo..=hi {
                    d[j] = depths[j][i];
                }
                if let Some(vs) = velocities {
                    for j in lo.max(layer - 1)..=hi {
                        v[j].copy_from_slice(&vs[j][4 * i..4 * i + 4]);
                    }
                }
                o.copy_from_slice(&level_features_at(layer, &d[..nl], &v[..nv], scales));
            }
        });
    Ok(())
}

/// `core::level::level_features_at` for the four pixels `i..i + 4`, the same operations in
/// the same order lane by lane (so the same bits); branches on a pixel's data become
/// selects, branches on the layer indices stay branches.
#[inline(always)]
fn level4(
    l: usize,
    nl: usize,
    depths: &[&[f32]],
    velocities: Option<&[&[f32]]>,
    s: &LevelScales,
    i: usize,
    out: &mut [f32],
) {
    use crate::simd::clamp_to;
    use spindrift_core::image::EMPTY_THRESHOLD;
    use spindrift_core::surface::FEATURE_MAX;
    use wide::{f32x4, CmpGt, CmpLt};
    let ld = |b: &[f32], j: usize| -> f32x4 {
        let a: [f32; 4] = b[j..j + 4].try_into().expect("four pixels");
        f32x4::from(a)
    };
    let thr = f32x4::splat(EMPTY_THRESHOLD);
    let zero = f32x4::ZERO;
    let fmax = f32x4::splat(FEATURE_MAX);
    let ds = f32x4::splat(s.depth_scale);
    let inv_dp = f32x4::splat(1.0 / s.particle_diameter);
    let d_l = ld(depths[l], i);
    let d_m = ld(depths[l - 1], i);
    let valid = d_l.cmp_lt(thr) & d_m.cmp_lt(thr);
    let (w_l, w_m) = (d_l * ds, d_m * ds);
    let x1 = clamp_to(
        ((w_l - w_m) - f32x4::splat(s.lambda)).abs() * inv_dp,
        zero,
        fmax,
    );
    let (has_next, fwd) = if l + 1 < nl {
        let d_p = ld(depths[l + 1], i);
        let w_p = d_p * ds;
        (d_p.cmp_lt(thr), (w_p - w_l) - (w_l - w_m))
    } else {
        (zero, zero)
    };
    let back = if l >= 2 {
        let d_mm = ld(depths[l - 2], i);
        let w_mm = d_mm * ds;
        d_mm.cmp_lt(thr).blend((w_l - w_m) - (w_m - w_mm), zero)
    } else {
        zero
    };
    let g2d = has_next.blend(fwd, back);
    let x2 = clamp_to(g2d.abs() * inv_dp, zero, fmax);
    let x3 = match velocities {
        Some(vs) => {
            let rows = |b: &[f32]| crate::simd::load_transposed(b, 4 * i);
            let diff = |a: [f32x4; 4], b: [f32x4; 4], half: bool| {
                let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
                let m = (dx * dx + dy * dy + dz * dz).sqrt();
                let m = if half { f32x4::splat(0.5) * m } else { m };
                (a[3].cmp_gt(zero) & b[3].cmp_gt(zero)).blend(m, zero)
            };
            let v_m = rows(vs[l - 1]);
            let v_l = rows(vs[l]);
            let backward = diff(v_l, v_m, false);
            let gv = if l + 1 < nl {
                has_next.blend(diff(rows(vs[l + 1]), v_m, true), backward)
            } else {
                backward
            };
            clamp_to(gv * f32x4::splat(s.inv_v_ref), zero, fmax)
        }
        None => zero,
    };
    let one = f32x4::ONE;
    let px = f32x4::transpose([x1 & valid, x2 & valid, x3 & valid, one & valid]);
    for (k, v) in px.iter().enumerate() {
        out[4 * k..4 * k + 4].copy_from_slice(&v.to_array());
    }
}

/// Rows per rayon task of the per-pixel kernels.
const ROWS_PER_TASK: usize = 8;

pub(crate) fn blend(
    dims: Dims,
    layer: usize,
    y1: &[f32],
    level: Option<(&[f32], &[f32])>,
    omega: [f32; 2],
    out: &mut [f32],
) -> Result<(), CpuError> {
    let n = dims.len();
    check_len("y1", n, y1.len())?;
    check_len("y", n, out.len())?;
    if let Some((y2, f)) = level {
        check_len("y2", n, y2.len())?;
        check_len("level features", 4 * n, f.len())?;
    }
    let w = (dims.width as usize).max(1);
    out.par_chunks_mut(w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(t, o)| {
            let i0 = t * w * ROWS_PER_TASK;
            for (k, o) in o.iter_mut().enumerate() {
                let i = i0 + k;
                *o = match level {
                    Some((y2, f)) => spindrift_core::level::blend(
                        layer,
                        y1[i],
                        y2[i],
                        f[4 * i + 3] > 0.0,
                        omega[0],
                        omega[1],
                    ),
                    None => spindrift_core::level::blend(0, y1[i], 0.0, false, omega[0], omega[1]),
                };
            }
        });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::EMPTY;

    /// Against `level_features_at` given every layer's values, for every layer count,
    /// layer, with and without velocities, with holes in every layer.
    #[test]
    fn level_features_read_every_layer_they_need() {
        let dims = Dims::new(19, 7);
        let n = dims.len();
        let mut s = 0x2545_f491u32;
        let mut u = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        };
        let scales = LevelScales {
            depth_scale: 1.7,
            particle_diameter: 0.01,
            lambda: 0.02,
            inv_v_ref: 3.0,
        };
        for nl in 2..=5 {
            let depths: Vec<Vec<f32>> = (0..nl)
                .map(|k| {
                    (0..n)
                        .map(|_| {
                            if u() < 0.15 {
                                EMPTY
                            } else {
                                0.1 * k as f32 + 0.05 * u()
                            }
                        })
                        .collect()
                })
                .collect();
            let vels: Vec<Vec<f32>> = (0..nl)
                .map(|_| {
                    (0..4 * n)
                        .map(|c| {
                            if c % 4 == 3 {
                                (u() < 0.8) as u32 as f32
                            } else {
                                u()
                            }
                        })
                        .collect()
                })
                .collect();
            let d: Vec<&[f32]> = depths.iter().map(|v| v.as_slice()).collect();
            let v: Vec<&[f32]> = vels.iter().map(|v| v.as_slice()).collect();
            for layer in 1..nl {
                for with_vel in [false, true] {
                    let vs = with_vel.then_some(v.as_slice());
                    let mut got = vec![-1.0f32; 4 * n];
                    level_features(dims, layer, &d, vs, &scales, &mut got).unwrap();
                    let mut nonzero = 0;
                    for i in 0..n {
                        let dd: Vec<f32> = (0..nl).map(|k| depths[k][i]).collect();
                        let vv: Vec<[f32; 4]> = if with_vel {
                            (0..nl)
                                .map(|k| vels[k][4 * i..4 * i + 4].try_into().unwrap())
                                .collect()
                        } else {
                            Vec::new()
                        };
                        let want = level_features_at(layer, &dd, &vv, &scales);
                        nonzero += (want[2] > 0.0) as usize;
                        let g = &got[4 * i..4 * i + 4];
                        assert_eq!(
                            g.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                            want.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                            "nl {nl} layer {layer} vel {with_vel} pixel {i}"
                        );
                    }
                    assert_eq!(
                        nonzero > 0,
                        with_vel,
                        "x3 is exercised exactly with velocities"
                    );
                }
            }
        }
    }
}
