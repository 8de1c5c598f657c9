//! The velocity pass of the CPU capture (see the parent module's docs, "Velocity"): the
//! cells' heads, each row of them in particle order, splatted by bands of pixel rows, a
//! head's terms into blocks of four pixels at once (vector lanes, the scalar bits).

use super::{reach_cells, CaptureScratch};
use rayon::prelude::*;
use spindrift_core::capture::{surface_point, CaptureParams, FOOTPRINT_SLACK};
use spindrift_core::is_fluid;
use wide::{f32x4 as fvec, i32x4 as ivec, CmpGt, CmpLt};

/// A particle that can carry weight at some pixel (a "head" of its cell): its particle
/// index and its slot in the cells (8 bytes; the splat reads the rest once per head).
#[derive(Clone, Copy, Debug)]
struct Head {
    index: u32,
    slot: u32,
}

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

    /// Adds a head's terms into the lanes where `lanes` is all ones: surface points
    /// `(px, y, ·)`, the row's `dz²` given. Lane by lane the same operations as
    /// `velocity_weight(distance2(..))` and the sums' `+=` (no fused multiply-add), so
    /// the vector form has the scalar one's bits.
    #[inline(always)]
    fn splat(&mut self, lanes: fvec, px: fvec, pos: [f32; 3], dz2: f32, v: [f32; 3], hh: f32) {
        let dx = fvec::splat(pos[0]) - px;
        let dy = fvec::splat(pos[1]) - self.y;
        let d2 = (dx * dx + dy * dy) + fvec::splat(dz2);
        let q = fvec::ONE - d2 / fvec::splat(hh);
        let t = q * q * q;
        // As `d2 < h²`, then `velocity_weight > 0` (NaN, i.e. no fluid, fails both).
        let hit = lanes & d2.cmp_lt(fvec::splat(hh)) & t.cmp_gt(fvec::ZERO);
        if v.iter().all(|c| c.is_finite()) {
            // The weight itself masked (0 where not added): `a + 0·v` is `a`, as `0·v` is
            // ±0 for a finite `v` and a sum that starts at +0 is never −0 (x + y = −0 only
            // when both are −0).
            let wm = t & hit;
            for (a, c) in self.v.iter_mut().zip(v) {
                *a += wm * fvec::splat(c);
            }
            self.w += wm;
        } else {
            // 0·∞ is NaN: the lanes without weight keep their sums by selection.
            for (a, c) in self.v.iter_mut().zip(v) {
                *a = hit.blend(*a + t * fvec::splat(c), *a);
            }
            self.w = hit.blend(self.w + t, self.w);
        }
    }
}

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
    // Rows of blocks of LANES pixels, one more than the image's (no fluid there).
    let bw = w / LANES + 1;
    let spx: Vec<fvec> = (0..bw)
        .map(|b| {
            fvec::new(core::array::from_fn(|i| {
                p.pixel_centre((b * LANES + i) as u32, 0).0
            }))
        })
        .collect();
    // The column of each lane of block 0.
    let lane_x = ivec::new([0, 1, 2, 3]);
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
                        // at least dz² rounded (rounding is monotone), so a row with
                        // dz² ≥ h² has no weight, exactly.
                        let dz = pos[2] - spz[z - z_lo];
                        let dz2 = dz * dz;
                        // (NaN is not near.)
                        let near = dz2 < hh;
                        if !near {
                            continue;
                        }
                        let (x0, x1) = (cx.saturating_sub(e - 1), (cx + e - 1).min(w - 1));
                        let (b0, b1) = (x0 / LANES, x1 / LANES);
                        let line = &mut blocks[(z - z_lo) * bw..][b0..=b1];
                        // The lanes of columns x0..=x1.
                        let (lo, hi) = (ivec::splat(x0 as i32 - 1), ivec::splat(x1 as i32 + 1));
                        for ((b, blk), &px) in (b0..).zip(line).zip(&spx[b0..=b1]) {
                            let x = lane_x + ivec::splat((b * LANES) as i32);
                            let lanes: fvec = bytemuck::cast(x.cmp_gt(lo) & x.cmp_lt(hi));
                            blk.splat(lanes, px, pos, dz2, v, hh);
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
