//! The depth pass of the CPU capture (see the parent module's docs, "Depth"): the pixels of
//! a row by blocks of four (vector lanes, `wide::f32x4`), each block testing the top
//! particle of every cell in reach of any of its pixels, then the particles below, top-down,
//! until none can be nearer at any pixel it reaches. (Eight AVX2 lanes, as the velocity
//! splat's, were slower in both shapes measured: a row of eight scans 30 cells, and two rows
//! of four, written as plain arrays, were not turned into vector instructions.)

use super::lanes::DepthLanes;
use super::{reach_cells, CaptureScratch, Slot};
use rayon::prelude::*;
use spindrift_core::capture::CaptureParams;

/// Depth pass: `depth` gets the minimum sphere depth of the active particles, `empty` where
/// no sphere covers the pixel centre.
///
/// A pixel's depth is the least [`sphere_depth`](spindrift_core::capture::sphere_depth) of
/// the particles whose spheres cover its centre, all within `k` cells of it: a minimum, so
/// the same in any order. A block of pixels tests each particle of a cell in reach of any
/// of them in all its lanes at once — a particle of a cell out of a lane's reach misses that
/// lane's centre, so it changes nothing there. It tests the top particle of every cell
/// first, then each cell's others from the top, and a cell's scan stops at the first
/// particle with `g − √(r·r) ≥` the best depth so far of every lane the cell reaches (a
/// sphere's depth is at least `g − √(r·r)`, so no particle below is nearer there).
pub(super) fn capture_depth(
    p: &CaptureParams,
    bins: &CaptureScratch,
    empty: f32,
    depth: &mut [f32],
) {
    let w = p.width as usize;
    depth
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(z, row)| depth_row::<wide::f32x4>(p, bins, empty, z, row));
}

/// The depths of row `z`, a block of `V::LANES` pixels at a time.
#[inline(always)]
fn depth_row<V: DepthLanes>(
    p: &CaptureParams,
    bins: &CaptureScratch,
    empty: f32,
    z: usize,
    row: &mut [f32],
) {
    let (w, hgt) = (p.width as usize, p.height as usize);
    let k = reach_cells(p, p.radius);
    let (cam, r) = (p.camera_y, p.radius);
    let (r2, rs) = (r * r, (r * r).sqrt());
    let r2v = V::splat(r2);
    let pz = p.pixel_centre(0, z as u32).1;
    let (z0, z1) = (z.saturating_sub(k), (z + k).min(hgt - 1));
    for (b, out) in row.chunks_mut(V::LANES).enumerate() {
        let x0 = b * V::LANES;
        let xn = x0 + out.len() - 1;
        let px = V::from_fn(|l| p.pixel_centre((x0 + l) as u32, z as u32).0);
        let mut best = V::splat(empty);
        let (c0, c1) = (x0.saturating_sub(k), (xn + k).min(w - 1));
        // As `sphere_depth`, lane by lane: ρ² = dx² + dz², a hit where ρ² ≤ r².
        let test = |best: V, s: &Slot| {
            let dx = px - V::splat(s.pos[0]);
            let dz = pz - s.pos[2];
            let rho2 = dx * dx + V::splat(dz * dz);
            let d = V::splat(cam - s.pos[1]) - (r2v - rho2).sqrt();
            V::nearer(best, d, rho2, r2v)
        };
        // The top particle of every cell first, without a test of whether it can be nearer:
        // these tests do not wait on each other (a test that waits on the one before for
        // its cut runs at the latency of the square root), and they usually hold the
        // answers, which then end the cells' scans at once.
        for cz in z0..=z1 {
            for c in cz * w + c0..=cz * w + c1 {
                if let Some(s) = bins.active(c).first() {
                    best = test(best, s);
                }
            }
        }
        for cz in z0..=z1 {
            for cx in c0..=c1 {
                // The block's lanes this cell reaches, as bits.
                let (l0, l1) = (cx.saturating_sub(k).max(x0) - x0, (cx + k).min(xn) - x0);
                let reached = (2u32 << l1) - (1u32 << l0);
                for s in bins.active(cz * w + cx).iter().skip(1) {
                    let cut = s.g(cam) - rs;
                    if V::splat(cut).ge_bits(best) & reached == reached {
                        break;
                    }
                    best = test(best, s);
                }
            }
        }
        for (l, o) in out.iter_mut().enumerate() {
            *o = best.lane(l);
        }
    }
}
