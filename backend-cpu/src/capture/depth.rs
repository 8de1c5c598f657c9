//! The depth pass of the CPU capture (see the parent module's docs, "Depth"): the pixels of
//! a row by blocks of four (vector lanes, `wide::f32x4`), each block testing the particles
//! of the cells in reach of any of its pixels, top-down, until none can be nearer at any
//! pixel it reaches. (Eight AVX2 lanes, as the velocity splat's, were no faster: a block
//! of eight scans 30 cells, and a cell's scan ends only when every lane it reaches is done.)

use super::lanes::Lanes;
use super::{reach_cells, CaptureScratch};
use rayon::prelude::*;
use spindrift_core::capture::CaptureParams;

/// Depth pass: `depth` gets the minimum sphere depth of the active particles, `empty` where
/// no sphere covers the pixel centre.
///
/// A pixel's depth is the least [`sphere_depth`](spindrift_core::capture::sphere_depth) of
/// the particles whose spheres cover its centre, all within `k` cells of it: a minimum, so
/// the same in any order. A block of pixels tests each particle of a cell in reach of any
/// of them in all its lanes at once — a particle of a cell out of a lane's reach misses that
/// lane's centre, so it changes nothing there — and a cell's scan stops at the first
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
fn depth_row<V: Lanes>(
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
        // The block's own row of cells first: they usually hold the answers, which end the
        // others' scans early.
        let order = core::iter::once(z).chain((z0..=z1).filter(|&cz| cz != z));
        for cz in order {
            for cx in c0..=c1 {
                // The block's lanes this cell reaches.
                let (l0, l1) = (cx.saturating_sub(k).max(x0) - x0, (cx + k).min(xn) - x0);
                for s in bins.active(cz * w + cx) {
                    let cut = s.g(cam) - rs;
                    if (l0..=l1).all(|l| cut >= best.lane(l)) {
                        break;
                    }
                    // As `sphere_depth`, lane by lane: ρ² = dx² + dz², a hit where ρ² ≤ r².
                    let dx = px - V::splat(s.pos[0]);
                    let dz = pz - s.pos[2];
                    let rho2 = dx * dx + V::splat(dz * dz);
                    let d = V::splat(cam - s.pos[1]) - (r2v - rho2).sqrt();
                    best = V::nearer(best, d, rho2, r2v);
                }
            }
        }
        for (l, o) in out.iter_mut().enumerate() {
            *o = best.lane(l);
        }
    }
}
