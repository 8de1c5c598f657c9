//! Particle ↔ grid transfers: the counting sort of particles by cell, particle-to-grid
//! (trilinear weighted averages per face) and grid-to-particle (the PIC/FLIP blend, eq. 3).
//!
//! Particle-to-grid runs over fixed slabs of z-slices in parallel. Each slab accumulates
//! into its own buffer covering its slices plus one on each side, in sorted particle order;
//! the slab buffers are then summed slice by slice in slab order. Neither order depends on
//! the thread count, so the grid is bit-identical for any number of threads.

use rayon::prelude::*;
use spindrift_core::flip::{blend, interpolate2, stencil, MacGrid};

/// z-slices of cells per particle-to-grid slab.
pub(crate) const SLAB: u32 = 6;

/// Counting sort of particles by cell (stable: equal cells keep their order). Fills
/// `cell_start` (cell c's particles are `cell_start[c]..cell_start[c+1]`) and reorders
/// `pos`, `vel` and `ids` alike.
// The three particle arrays it reorders and the four buffers it fills are the solver's own
// fields, passed apart so that each borrow is separate.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sort_by_cell(
    g: &MacGrid,
    pos: &mut Vec<[f32; 3]>,
    vel: &mut Vec<[f32; 3]>,
    ids: &mut Vec<u32>,
    keys: &mut Vec<u32>,
    cell_start: &mut Vec<u32>,
    perm: &mut Vec<u32>,
    tmp: &mut Vec<[f32; 3]>,
) {
    let n = pos.len();
    keys.resize(n, 0);
    keys.par_iter_mut().zip(pos.par_iter()).for_each(|(k, p)| {
        let c = g.cell_of(*p);
        *k = g.cell_index(c[0], c[1], c[2]) as u32;
    });
    let nc = g.cell_count();
    cell_start.clear();
    cell_start.resize(nc + 1, 0);
    for &k in keys.iter() {
        cell_start[k as usize + 1] += 1;
    }
    for c in 0..nc {
        cell_start[c + 1] += cell_start[c];
    }
    perm.resize(n, 0);
    let mut cursor: Vec<u32> = cell_start[..nc].to_vec();
    for (i, &k) in keys.iter().enumerate() {
        let slot = &mut cursor[k as usize];
        perm[*slot as usize] = i as u32;
        *slot += 1;
    }
    for arr in [pos, vel] {
        tmp.resize(n, [0.0; 3]);
        tmp.par_iter_mut()
            .zip(perm.par_iter())
            .for_each(|(t, &p)| *t = arr[p as usize]);
        core::mem::swap(arr, tmp);
    }
    // The keys are spent: they take the permuted ids and swap places with them.
    keys.par_iter_mut()
        .zip(perm.par_iter())
        .for_each(|(k, &p)| *k = ids[p as usize]);
    core::mem::swap(ids, keys);
}

/// Per-slab accumulators of (Σ w·v, Σ w) for the three components.
#[derive(Default)]
pub(crate) struct SlabBuffers {
    acc: Vec<[Vec<[f32; 2]>; 3]>,
}

/// The inclusive range of z-slices of component `axis` a slab of cells `[k0, k1)` writes.
#[inline]
fn slab_slices(g: &MacGrid, axis: usize, k0: u32, k1: u32) -> (u32, u32) {
    let nk = g.face_dims(axis)[2];
    (k0.saturating_sub(1), k1.min(nk - 1))
}

/// Particle-to-grid: `u[a]` = weighted mean of the particles' component a, `weight[a]`
/// the sum of weights (0 where no particle reaches: such faces are unknown).
pub(crate) fn p2g(
    g: &MacGrid,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    cell_start: &[u32],
    bufs: &mut SlabBuffers,
    u: &mut [Vec<f32>; 3],
    valid: &mut [Vec<u8>; 3],
) {
    let nz = g.nz;
    let nslabs = nz.div_ceil(SLAB) as usize;
    bufs.acc.resize_with(nslabs, Default::default);
    let slice_cells = (g.nx * g.ny) as usize;
    bufs.acc.par_iter_mut().enumerate().for_each(|(s, acc)| {
        let k0 = s as u32 * SLAB;
        let k1 = (k0 + SLAB).min(nz);
        let mut base = [0u32; 3];
        for a in 0..3 {
            let d = g.face_dims(a);
            let (lo, hi) = slab_slices(g, a, k0, k1);
            base[a] = lo;
            let len = (d[0] * d[1]) as usize * (hi - lo + 1) as usize;
            acc[a].clear();
            acc[a].resize(len, [0.0; 2]);
        }
        let p0 = cell_start[k0 as usize * slice_cells] as usize;
        let p1 = cell_start[k1 as usize * slice_cells] as usize;
        for p in p0..p1 {
            let x = pos[p];
            let v = vel[p];
            for a in 0..3 {
                let d = g.face_dims(a);
                let st = stencil(g, a, x);
                let buf = &mut acc[a];
                for c in 0..2 {
                    let kk = st.idx[2][c] - base[a];
                    for b in 0..2 {
                        for aa in 0..2 {
                            let w = st.weight(aa, b, c);
                            let l = st.idx[0][aa] as usize
                                + d[0] as usize
                                    * (st.idx[1][b] as usize + d[1] as usize * kk as usize);
                            let e = &mut buf[l];
                            e[0] += w * v[a];
                            e[1] += w;
                        }
                    }
                }
            }
        }
    });
    let acc = &bufs.acc;
    for a in 0..3 {
        let d = g.face_dims(a);
        let plane = (d[0] * d[1]) as usize;
        u[a].resize(g.face_count(a), 0.0);
        valid[a].resize(g.face_count(a), 0);
        u[a].par_chunks_mut(plane)
            .zip(valid[a].par_chunks_mut(plane))
            .enumerate()
            .for_each(|(k, (us, vs))| {
                let k = k as u32;
                us.fill(0.0);
                let mut wsum = vec![0.0f32; plane];
                for (s, sacc) in acc.iter().enumerate() {
                    let k0 = s as u32 * SLAB;
                    let k1 = (k0 + SLAB).min(nz);
                    let (lo, hi) = slab_slices(g, a, k0, k1);
                    if k < lo || k > hi {
                        continue;
                    }
                    let off = (k - lo) as usize * plane;
                    for l in 0..plane {
                        let e = sacc[a][off + l];
                        us[l] += e[0];
                        wsum[l] += e[1];
                    }
                }
                for l in 0..plane {
                    if wsum[l] > 0.0 {
                        us[l] /= wsum[l];
                        vs[l] = 1;
                    } else {
                        us[l] = 0.0;
                        vs[l] = 0;
                    }
                }
            });
    }
}

/// Grid-to-particle (eq. 3): `v ← a·(v + Δu(x)) + (1 − a)·u(x)` with `Δu` the grid change
/// over the step. `pic` receives `u(x)`, the first stage of the RK2 advection.
#[allow(clippy::too_many_arguments)] // the stage's buffers and its two scalars, as its callers hold them
pub(crate) fn g2p(
    g: &MacGrid,
    pos: &[[f32; 3]],
    vel: &mut [[f32; 3]],
    pic: &mut Vec<[f32; 3]>,
    u: [&[f32]; 3],
    du: [&[f32]; 3],
    a: f32,
    mean: bool,
) {
    pic.resize(pos.len(), [0.0; 3]);
    vel.par_iter_mut()
        .zip(pic.par_iter_mut())
        .zip(pos.par_iter())
        .for_each(|((v, k1), &x)| {
            let mut w = *v;
            for c in 0..3 {
                let [ui, di] = interpolate2(g, c, u[c], du[c], x);
                // The advection's first stage: the velocity after the step, or the mean of
                // the velocities before and after it.
                k1[c] = if mean { ui - 0.5 * di } else { ui };
                w[c] = blend(v[c] + di, ui, a); // eq. 3
            }
            *v = w;
        });
}

/// Extrapolates component values from valid faces into unknown ones, `layers` rings deep:
/// each ring takes the mean of its neighbours (6-neighbourhood) that were valid before the
/// ring (Jacobi-style, so the order of faces does not matter). Only the band around the
/// valid region is touched: one scan finds the valid faces with an unknown neighbour, then
/// each ring grows from the last. Faces beyond the band keep their (stale) values.
pub(crate) fn extrapolate(
    d: [u32; 3],
    u: &mut [f32],
    valid: &mut [u8],
    layers: u32,
    frontier: &mut Vec<u32>,
    next: &mut Vec<u32>,
) {
    let plane = (d[0] * d[1]) as usize;
    let (nx, ny, nz) = (d[0] as usize, d[1] as usize, d[2] as usize);
    let neighbours = move |f: usize| {
        let i = f % nx;
        let j = (f / nx) % ny;
        let k = f / plane;
        let mut out = [usize::MAX; 6];
        if i > 0 {
            out[0] = f - 1;
        }
        if i + 1 < nx {
            out[1] = f + 1;
        }
        if j > 0 {
            out[2] = f - nx;
        }
        if j + 1 < ny {
            out[3] = f + nx;
        }
        if k > 0 {
            out[4] = f - plane;
        }
        if k + 1 < nz {
            out[5] = f + plane;
        }
        out
    };
    // The rings are numbered in `valid`: 1 = valid on entry, r + 1 = set by ring r.
    {
        let vs = &*valid;
        let parts: Vec<Vec<u32>> = (0..nz)
            .into_par_iter()
            .map(|k| {
                let mut out = Vec::new();
                for f in k * plane..(k + 1) * plane {
                    if vs[f] != 0 && neighbours(f).iter().any(|&n| n != usize::MAX && vs[n] == 0) {
                        out.push(f as u32);
                    }
                }
                out
            })
            .collect();
        frontier.clear();
        for p in parts {
            frontier.extend_from_slice(&p);
        }
    }
    for ring in 1..=layers.min(250) {
        next.clear();
        for &f in frontier.iter() {
            for n in neighbours(f as usize) {
                if n != usize::MAX && valid[n] == 0 {
                    next.push(n as u32);
                }
            }
        }
        if next.is_empty() {
            break;
        }
        next.sort_unstable();
        next.dedup();
        let (us, vs) = (&*u, &*valid);
        let vals: Vec<f32> = next
            .par_iter()
            .map(|&f| {
                let mut sum = 0.0f32;
                let mut cnt = 0u32;
                for n in neighbours(f as usize) {
                    if n != usize::MAX && vs[n] != 0 && (vs[n] as u32) <= ring {
                        sum += us[n];
                        cnt += 1;
                    }
                }
                // cnt ≥ 1: f was reached from a face valid before this ring.
                sum / cnt.max(1) as f32
            })
            .collect();
        for (&f, v) in next.iter().zip(vals) {
            u[f as usize] = v;
            valid[f as usize] = (ring + 1) as u8;
        }
        core::mem::swap(frontier, next);
    }
}
