//! The velocity pass of the CPU capture (see the parent module's docs, "Velocity"): the
//! cells' heads, each row of them in particle order, splatted by bands of pixel rows, a
//! head's terms into blocks of four pixels at once (vector lanes, the scalar bits).

use super::{column_of, reach_cells, CaptureScratch};
use rayon::prelude::*;
use spindrift_core::capture::{surface_point, CaptureParams, FOOTPRINT_SLACK};
use spindrift_core::is_fluid;
use std::sync::atomic::Ordering::Relaxed;
use wide::{f32x4 as fvec, CmpGt, CmpLt};

/// Pixel rows per band of the velocity splat (a band writes its rows only).
const SPLAT_BAND: usize = 4;

/// Pixels of a row a head's terms are computed for at once: the lanes of one vector
/// (`wide::f32x4`, SSE2 on every x86-64, as the neighbour loops of [`crate::bin`]).
const LANES: usize = 4;

/// Four pixels of a band row: their surface points' y (NaN: no fluid) and sums
/// (`Σ W·v` per component, `Σ W`), together so that one head's terms touch one block.
#[derive(Clone, Copy)]
struct Block {
    y: fvec,
    v: [fvec; 3],
    w: fvec,
}

impl Block {
    const EMPTY: Self = Self {
        y: fvec::new([f32::NAN; LANES]),
        v: [fvec::ZERO; 3],
        w: fvec::ZERO,
    };

    /// Adds a head's terms into the four pixels: surface points `(px, y, ·)`, the row's
    /// `dz²` given. Lane by lane the same operations as `velocity_weight(distance2(..))`
    /// and the sums' `+=` (no fused multiply-add), so the vector form has the scalar
    /// one's bits. `FINITE`: every component of the velocity is finite.
    #[inline(always)]
    fn splat<const FINITE: bool>(&mut self, px: fvec, hd: &Lanes, dz2: fvec, hh: fvec) {
        let dx = hd.x - px;
        let dy = hd.y - self.y;
        let d2 = (dx * dx + dy * dy) + dz2;
        let q = fvec::ONE - d2 / hh;
        let t = q * q * q;
        if FINITE {
            // The weight itself masked (0 where `q ≤ 0`, i.e. no weight, and NaN, i.e. no
            // fluid): `a + 0·v` is `a`, as `0·v` is ±0 for a finite `v` and a sum that
            // starts at +0 is never −0 (x + y = −0 only when both are −0); a weight that
            // underflows to 0 adds nothing either.
            let wm = t & q.cmp_gt(fvec::ZERO);
            self.v[0] += wm * hd.v[0];
            self.v[1] += wm * hd.v[1];
            self.v[2] += wm * hd.v[2];
            self.w += wm;
        } else {
            // As `d2 < h²`, then `velocity_weight > 0` (NaN fails both). 0·∞ is NaN: the
            // lanes without weight keep their sums by selection.
            let hit = d2.cmp_lt(hh) & t.cmp_gt(fvec::ZERO);
            for (a, c) in self.v.iter_mut().zip(hd.v) {
                *a = hit.blend(*a + t * c, *a);
            }
            self.w = hit.blend(self.w + t, self.w);
        }
    }
}

/// A head's centre x and y and velocity in every lane.
struct Lanes {
    x: fvec,
    y: fvec,
    v: [fvec; 3],
}

/// Adds a head's terms into a row's blocks `line` (pixel centres `spx`).
#[inline(always)]
fn splat_line<const FINITE: bool>(line: &mut [Block], spx: &[fvec], hd: &Lanes, dz2: f32, hh: f32) {
    let (dz2, hh) = (fvec::splat(dz2), fvec::splat(hh));
    for (blk, &px) in line.iter_mut().zip(spx) {
        blk.splat::<FINITE>(px, hd, dz2, hh);
    }
}

/// The velocity pass's per-pixel arrays, kept in [`CaptureScratch`] across layers and
/// frames (fresh pages fault one by one).
#[derive(Clone, Debug, Default)]
pub(super) struct VelocityScratch {
    dmax_rows: Vec<f32>,
    dmax: Vec<f32>,
}

/// Velocity pass: the kernel-weighted mean velocity at each fluid pixel's surface point
/// (3 floats per pixel, 0 where no fluid).
///
/// A splat of the cells' heads: a particle carries weight only within `h` of a surface
/// point, so in a cell sorted by `g` the particles from the first one with `g − D ≥ M`
/// on carry none — `D` the deepest surface within reach of the cell, `M` the rounding
/// margin at the deepest surface of the layer (the depth pass's bound, with the surface
/// for the sphere). Each row's heads are tagged with `epoch`, then picked from the row's
/// particles in index order; then each band of pixel rows takes the rows of heads that
/// reach it in order, top to bottom, and adds their terms into its pixels: every pixel
/// sums the terms of the splat of all active particles, in its (row, index) order.
#[allow(clippy::too_many_arguments)]
pub(super) fn capture_velocity(
    p: &CaptureParams,
    bins: &CaptureScratch,
    epoch: u8,
    pos: impl Fn(usize) -> [f32; 3] + Sync,
    vel: impl Fn(usize) -> [f32; 3] + Sync,
    depth: &[f32],
    velocity: &mut [f32],
    scratch: &mut VelocityScratch,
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
    // max over rows (of each row padded with k cells of −∞ each side), then columns. (Of
    // equal values, either zero may win: the cut below gives the same for both.)
    let VelocityScratch { dmax_rows, dmax } = scratch;
    dmax_rows.clear();
    dmax_rows.resize(w * hgt, f32::NEG_INFINITY);
    dmax_rows
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(z, row)| {
            let mut pad = vec![f32::NEG_INFINITY; w + 2 * k];
            for (o, &d) in pad[k..].iter_mut().zip(&depth[z * w..(z + 1) * w]) {
                if is_fluid(d) {
                    *o = d;
                }
            }
            for (x, o) in row.iter_mut().enumerate() {
                *o = pad[x..=x + 2 * k]
                    .iter()
                    .fold(f32::NEG_INFINITY, |a, &d| a.max(d));
            }
        });
    dmax.clear();
    dmax.resize(w * hgt, f32::NEG_INFINITY);
    dmax.par_chunks_mut(w).enumerate().for_each(|(z, row)| {
        let (z0, z1) = (z.saturating_sub(k), (z + k).min(hgt - 1));
        for cz in z0..=z1 {
            for (o, &d) in row.iter_mut().zip(&dmax_rows[cz * w..(cz + 1) * w]) {
                *o = o.max(d);
            }
        }
    });
    // The margin of the gather's test `g − d ≥ m` (no weight), at the largest |d|.
    let dabs = depth
        .iter()
        .filter(|d| is_fluid(**d))
        .fold(0.0f32, |a, d| a.max(d.abs()));
    let margin = h * (1.0 + 1e-3) + 8.0 * f32::EPSILON * (cam.abs() + 2.0 * dabs + 2.0 * h);
    // Each row's heads in particle order: the heads of its cells (the active particles
    // from the top down to the cut) tagged with the pass's epoch, then the tagged ones
    // picked from the row's list in index order, each with the column of its cell (8 bytes
    // a head: the splat reads its centre and velocity, in index order).
    let heads: Vec<Vec<(u32, u32)>> = (0..hgt)
        .into_par_iter()
        .map(|z| {
            for c in z * w..(z + 1) * w {
                let top = dmax[c];
                if top == f32::NEG_INFINITY {
                    continue;
                }
                for sl in bins.active(c) {
                    if sl.g(cam) - top >= margin {
                        break;
                    }
                    bins.head[sl.index as usize].store(epoch, Relaxed);
                }
            }
            let mut out = Vec::new();
            for i in bins.row(z) {
                if bins.head[i].load(Relaxed) == epoch {
                    out.push((i as u32, column_of(p, pos(i)[0])));
                }
            }
            out
        })
        .collect();
    // Rows of blocks of LANES pixels, one more than the image's (no fluid there).
    let bw = w / LANES + 1;
    let spx: Vec<fvec> = (0..bw)
        .map(|b| {
            fvec::new(core::array::from_fn(|i| {
                p.pixel_centre((b * LANES + i) as u32, 0).0
            }))
        })
        .collect();
    velocity
        .par_chunks_mut(3 * w * SPLAT_BAND)
        .enumerate()
        .for_each(|(band, out)| {
            let z_lo = band * SPLAT_BAND;
            let z_hi = (z_lo + SPLAT_BAND).min(hgt);
            let rows = z_hi - z_lo;
            // The band's blocks with their surface points' y; z per row, x per column
            // (`spx`).
            let mut blocks = vec![Block::EMPTY; rows * bw];
            let mut spz = vec![0.0f32; rows];
            for z in z_lo..z_hi {
                spz[z - z_lo] = p.pixel_centre(0, z as u32).1;
                for x in 0..w {
                    let d = depth[z * w + x];
                    if is_fluid(d) {
                        let (px, pz) = p.pixel_centre(x as u32, z as u32);
                        let b = &mut blocks[(z - z_lo) * bw + x / LANES];
                        b.y.as_array_mut()[x % LANES] = surface_point(cam, px, pz, d)[1];
                    }
                }
            }
            // Rows of heads top to bottom; in a row, particle order.
            for (cz, row) in heads
                .iter()
                .enumerate()
                .take((z_hi - 1 + k).min(hgt - 1) + 1)
                .skip(z_lo.saturating_sub(k))
            {
                let (r0, r1) = (cz.saturating_sub(k).max(z_lo), (cz + k).min(z_hi - 1));
                for &(i, cx) in row {
                    let (c3, v) = (pos(i as usize), vel(i as usize));
                    let cx = cx as usize;
                    let finite = v.iter().all(|c| c.is_finite());
                    let lanes = Lanes {
                        x: fvec::splat(c3[0]),
                        y: fvec::splat(c3[1]),
                        v: v.map(fvec::splat),
                    };
                    for z in r0..=r1 {
                        let e = reach[z.abs_diff(cz)];
                        if e == 0 {
                            continue;
                        }
                        // The squared distance is (dx² + dy²) + dz², rounded at each step:
                        // at least dz² rounded (rounding is monotone), so a row with
                        // dz² ≥ h² has no weight, exactly.
                        let dz = c3[2] - spz[z - z_lo];
                        let dz2 = dz * dz;
                        // (NaN is not near.)
                        let near = dz2 < hh;
                        if !near {
                            continue;
                        }
                        // The blocks of columns cx ± (e − 1). Their other lanes may take
                        // terms too: a lane's test is exact, and a pixel in reach of no
                        // head's cell has no weight from any particle.
                        let (b0, b1) = ((cx.saturating_sub(e - 1)) / LANES, (cx + e - 1) / LANES);
                        let b1 = b1.min(bw - 1);
                        let line = &mut blocks[(z - z_lo) * bw..][b0..=b1];
                        if finite {
                            splat_line::<true>(line, &spx[b0..=b1], &lanes, dz2, hh);
                        } else {
                            splat_line::<false>(line, &spx[b0..=b1], &lanes, dz2, hh);
                        }
                    }
                }
            }
            for z in 0..rows {
                for x in 0..w {
                    let (b, i) = (&blocks[z * bw + x / LANES], x % LANES);
                    let o = z * w + x;
                    let (s, a) = (b.w.as_array_ref()[i], &mut out[3 * o..3 * o + 3]);
                    let v = b.v.map(|c| c.as_array_ref()[i]);
                    if s > 0.0 {
                        let inv = 1.0 / s;
                        a.copy_from_slice(&v.map(|c| c * inv));
                    } else {
                        a.copy_from_slice(&v);
                    }
                }
            }
        });
}
