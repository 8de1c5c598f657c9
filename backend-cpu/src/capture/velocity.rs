//! The velocity pass of the CPU capture (see the parent module's docs, "Velocity"): the
//! cells' heads, each row of them in particle order, splatted by bands of pixel rows.

use super::{reach_cells, CaptureScratch};
use rayon::prelude::*;
use spindrift_core::capture::{
    distance2, surface_point, velocity_weight, CaptureParams, FOOTPRINT_SLACK,
};
use spindrift_core::is_fluid;

/// A particle that can carry weight at some pixel (a "head" of its cell): its particle
/// index and its slot in the cells (8 bytes; the splat reads the rest once per head).
#[derive(Clone, Copy, Debug)]
struct Head {
    index: u32,
    slot: u32,
}

/// Pixel rows per band of the velocity splat (a band writes its rows only).
const SPLAT_BAND: usize = 4;

/// Velocity pass: the kernel-weighted mean velocity at each fluid pixel's surface point
/// (3 floats per pixel, 0 where no fluid).
///
/// A splat of the cells' heads: a particle carries weight only within `h` of a surface
/// point, so in a cell sorted by `g` the particles from the first one with `g − D ≥ M`
/// on carry none — `D` the deepest surface within reach of the cell, `M` the rounding
/// margin at the deepest surface of the layer (the depth pass's bound, with the surface
/// for the sphere). Each row's heads are put in particle order once; then each band of
/// pixel rows takes the rows of heads that reach it in order, top to bottom, and adds
/// their terms into its pixels: every pixel sums the terms of the splat of all active
/// particles, in its (row, index) order.
pub(super) fn capture_velocity(
    p: &CaptureParams,
    bins: &CaptureScratch,
    vel: impl Fn(usize) -> [f32; 3] + Sync,
    depth: &[f32],
    velocity: &mut [f32],
) {
    let (w, hgt) = (p.width as usize, p.height as usize);
    let (cam, h) = (p.camera_y, p.kernel_radius);
    let k = reach_cells(p, h);
    let hh = h * h;
    // Cell offsets whose nearest point lies at least h from the pixel centre hold no
    // particle within h (the slack covers the rounding of `x / s`): per row offset, the
    // column offsets in reach.
    let hs = h / p.pixel_size;
    let gap = |o: usize| (o as f32 - 0.5 - FOOTPRINT_SLACK).max(0.0);
    let reach: Vec<usize> = (0..=k)
        .map(|dz| {
            (0..=k)
                .take_while(|&dx| {
                    let (a, b) = (gap(dx), gap(dz));
                    a * a + b * b < hs * hs * (1.0 + 1e-3)
                })
                .count()
        })
        .collect();
    // The deepest fluid surface within k cells of each cell (−∞ where none): a separable
    // max over rows, then columns.
    let mut dmax_rows = vec![f32::NEG_INFINITY; w * hgt];
    dmax_rows
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(z, row)| {
            let src = &depth[z * w..(z + 1) * w];
            for (x, o) in row.iter_mut().enumerate() {
                let (x0, x1) = (x.saturating_sub(k), (x + k).min(w - 1));
                for &d in &src[x0..=x1] {
                    if is_fluid(d) && d > *o {
                        *o = d;
                    }
                }
            }
        });
    let mut dmax = vec![f32::NEG_INFINITY; w * hgt];
    dmax.par_chunks_mut(w).enumerate().for_each(|(z, row)| {
        let (z0, z1) = (z.saturating_sub(k), (z + k).min(hgt - 1));
        for cz in z0..=z1 {
            for (o, &d) in row.iter_mut().zip(&dmax_rows[cz * w..(cz + 1) * w]) {
                if d > *o {
                    *o = d;
                }
            }
        }
    });
    drop(dmax_rows);
    // The margin of the gather's test `g − d ≥ m` (no weight), at the largest |d|.
    let dabs = depth
        .iter()
        .filter(|d| is_fluid(**d))
        .fold(0.0f32, |a, d| a.max(d.abs()));
    let margin = h * (1.0 + 1e-3) + 8.0 * f32::EPSILON * (cam.abs() + 2.0 * dabs + 2.0 * h);
    // Each row's heads in particle order.
    let heads: Vec<Vec<Head>> = (0..hgt)
        .into_par_iter()
        .map(|z| {
            let mut out = Vec::new();
            for x in 0..w {
                let c = z * w + x;
                let top = dmax[c];
                if top == f32::NEG_INFINITY {
                    continue;
                }
                let first = bins.live[c] as usize;
                for (j, sl) in bins.active(c).iter().enumerate() {
                    if sl.g(cam) - top >= margin {
                        break;
                    }
                    out.push(Head {
                        index: sl.index,
                        slot: (first + j) as u32,
                    });
                }
            }
            out.sort_unstable_by_key(|hd| hd.index);
            out
        })
        .collect();
    drop(dmax);
    velocity
        .par_chunks_mut(3 * w * SPLAT_BAND)
        .enumerate()
        .for_each(|(band, out)| {
            let z_lo = band * SPLAT_BAND;
            let z_hi = (z_lo + SPLAT_BAND).min(hgt);
            // The band's surface points (y = NaN: no fluid) and sums.
            let mut sp = vec![[0.0f32; 3]; (z_hi - z_lo) * w];
            for z in z_lo..z_hi {
                for x in 0..w {
                    let d = depth[z * w + x];
                    let (px, pz) = p.pixel_centre(x as u32, z as u32);
                    sp[(z - z_lo) * w + x] = if is_fluid(d) {
                        surface_point(cam, px, pz, d)
                    } else {
                        [px, f32::NAN, pz]
                    };
                }
            }
            let mut ws = vec![0.0f32; (z_hi - z_lo) * w];
            out.fill(0.0);
            // Rows of heads top to bottom; in a row, particle order.
            for (cz, row) in heads
                .iter()
                .enumerate()
                .take((z_hi - 1 + k).min(hgt - 1) + 1)
                .skip(z_lo.saturating_sub(k))
            {
                let (r0, r1) = (cz.saturating_sub(k).max(z_lo), (cz + k).min(z_hi - 1));
                for hd in row {
                    let pos = bins.slots[hd.slot as usize].pos;
                    let v = vel(hd.index as usize);
                    // The column of its cell.
                    let cx = p.pixel_of(pos[0], pos[2]).0 as usize;
                    for z in r0..=r1 {
                        let e = reach[z.abs_diff(cz)];
                        if e == 0 {
                            continue;
                        }
                        // The squared distance is (dx² + dy²) + dz², rounded at each step:
                        // at least dx² + dz² rounded (rounding is monotone), so a pixel
                        // with dx² + dz² ≥ h² has no weight, exactly. dz is the row's.
                        let base = (z - z_lo) * w;
                        let dz = pos[2] - sp[base][2];
                        let dz2 = dz * dz;
                        // (NaN is not near.)
                        let near = dz2 < hh;
                        if !near {
                            continue;
                        }
                        let (x0, x1) = (cx.saturating_sub(e - 1), (cx + e - 1).min(w - 1));
                        for x in x0..=x1 {
                            let l = base + x;
                            let dx = pos[0] - sp[l][0];
                            let near = dx * dx + dz2 < hh;
                            if !near {
                                continue;
                            }
                            // NaN (no fluid) fails the test.
                            let d2 = distance2(pos, sp[l]);
                            if d2 < hh {
                                let wt = velocity_weight(d2, h);
                                if wt > 0.0 {
                                    let a = &mut out[3 * l..3 * l + 3];
                                    a[0] += wt * v[0];
                                    a[1] += wt * v[1];
                                    a[2] += wt * v[2];
                                    ws[l] += wt;
                                }
                            }
                        }
                    }
                }
            }
            for (l, &s) in ws.iter().enumerate() {
                if s > 0.0 {
                    let inv = 1.0 / s;
                    for c in 0..3 {
                        out[3 * l + c] *= inv;
                    }
                }
            }
        });
}
