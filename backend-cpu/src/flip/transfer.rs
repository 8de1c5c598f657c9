//! Particle ↔ grid transfers: the counting sort of particles by cell, particle-to-grid
//! (trilinear weighted averages per face) and grid-to-particle (the PIC/FLIP blend, eq. 3).
//!
//! Particle-to-grid runs over fixed slabs of z-slices in parallel. Each slab accumulates
//! into its own buffer covering its slices plus one on each side, in sorted particle order;
//! the slab buffers are then summed slice by slice in slab order. Neither order depends on
//! the thread count, so the grid is bit-identical for any number of threads.

use rayon::prelude::*;
use spindrift_core::flip::{blend, interpolate2_at, stencils, MacGrid};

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
    // The starts serve as the cursors (no per-step copy): each ends at the next cell's
    // start, so a shift by one restores them.
    for (i, &k) in keys.iter().enumerate() {
        let slot = &mut cell_start[k as usize];
        perm[*slot as usize] = i as u32;
        *slot += 1;
    }
    cell_start.copy_within(..nc, 1);
    cell_start[0] = 0;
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
            let sts = stencils(g, x);
            for (a, st) in sts.iter().enumerate() {
                // The slab's buffer starts at z-slice `base[a]`.
                let mut local = *st;
                local.idx[2] = local.idx[2].map(|k| k - base[a]);
                let l = local.corners(g.face_dims(a));
                let buf = &mut acc[a];
                for c in 0..2 {
                    for b in 0..2 {
                        for aa in 0..2 {
                            let w = st.weight(aa, b, c);
                            let e = &mut buf[l[4 * c + 2 * b + aa]];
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
            let st = stencils(g, x);
            for c in 0..3 {
                let [ui, di] = interpolate2_at(g, c, &st[c], u[c], du[c]);
                // The advection's first stage: the velocity after the step, or the mean of
                // the velocities before and after it.
                k1[c] = if mean { ui - 0.5 * di } else { ui };
                w[c] = blend(v[c] + di, ui, a); // eq. 3
            }
            *v = w;
        });
}

/// Scratch of one component's extrapolation: the faces of the last ring, of the next one,
/// and the next ring's values.
#[derive(Default)]
pub(crate) struct ExtrapolationScratch {
    frontier: Vec<u32>,
    next: Vec<u32>,
    values: Vec<f32>,
}

/// Rings (or slices of the first scan) smaller than this run on one thread: below it the
/// fork costs more than the work.
const SERIAL_FACES: usize = 16_384;

/// A face queued for the ring being built (above every ring number, `layers ≤ 250`).
const QUEUED: u8 = u8::MAX;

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
    scratch: &mut ExtrapolationScratch,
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
    let ExtrapolationScratch {
        frontier,
        next,
        values,
    } = scratch;
    // The rings are numbered in `valid`: 1 = valid on entry, r + 1 = set by ring r.
    {
        let vs = &*valid;
        let scan = |k: usize, out: &mut Vec<u32>| {
            for f in k * plane..(k + 1) * plane {
                if vs[f] != 0 && neighbours(f).iter().any(|&n| n != usize::MAX && vs[n] == 0) {
                    out.push(f as u32);
                }
            }
        };
        frontier.clear();
        if plane * nz < SERIAL_FACES * 4 {
            for k in 0..nz {
                scan(k, frontier);
            }
        } else {
            let parts: Vec<Vec<u32>> = (0..nz)
                .into_par_iter()
                .map(|k| {
                    let mut out = Vec::new();
                    scan(k, &mut out);
                    out
                })
                .collect();
            for p in parts {
                frontier.extend_from_slice(&p);
            }
        }
    }
    for ring in 1..=layers.min(250) {
        // The unknown neighbours of the last ring, each once (marked as queued).
        next.clear();
        for &f in frontier.iter() {
            for n in neighbours(f as usize) {
                if n != usize::MAX && valid[n] == 0 {
                    valid[n] = QUEUED;
                    next.push(n as u32);
                }
            }
        }
        if next.is_empty() {
            break;
        }
        let (us, vs) = (&*u, &*valid);
        // A queued face (QUEUED > ring) does not count: only faces valid before the ring.
        let mean = |f: u32| {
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
        };
        values.clear();
        if next.len() < SERIAL_FACES {
            values.extend(next.iter().map(|&f| mean(f)));
        } else {
            next.par_iter().map(|&f| mean(f)).collect_into_vec(values);
        }
        for (&f, &v) in next.iter().zip(values.iter()) {
            u[f as usize] = v;
            valid[f as usize] = (ring + 1) as u8;
        }
        core::mem::swap(frontier, next);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::rng::{uniform, Counter};

    /// Jacobi extrapolation over the whole array, ring by ring: every unknown face with a
    /// neighbour valid before the ring takes the mean of those neighbours (in neighbour
    /// order −x, +x, −y, +y, −z, +z).
    fn extrapolate_by_sweeps(d: [u32; 3], u: &mut [f32], valid: &mut [u8], layers: u32) {
        let (nx, ny, nz) = (d[0] as i64, d[1] as i64, d[2] as i64);
        for ring in 1..=layers.min(250) {
            let (us, vs) = (u.to_vec(), valid.to_vec());
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let f = (i + nx * (j + ny * k)) as usize;
                        if vs[f] != 0 {
                            continue;
                        }
                        let (mut sum, mut cnt) = (0.0f32, 0u32);
                        for (di, dj, dk) in [
                            (-1, 0, 0),
                            (1, 0, 0),
                            (0, -1, 0),
                            (0, 1, 0),
                            (0, 0, -1),
                            (0, 0, 1),
                        ] {
                            let (a, b, c) = (i + di, j + dj, k + dk);
                            if a < 0 || b < 0 || c < 0 || a >= nx || b >= ny || c >= nz {
                                continue;
                            }
                            let n = (a + nx * (b + ny * c)) as usize;
                            if vs[n] != 0 {
                                sum += us[n];
                                cnt += 1;
                            }
                        }
                        if cnt > 0 {
                            u[f] = sum / cnt as f32;
                            valid[f] = (ring + 1) as u8;
                        }
                    }
                }
            }
        }
    }

    /// The sort by cell is a stable sort of the particles by their cell's index, with
    /// `cell_start` the prefix counts, reused over calls of other sizes (its scratch kept):
    /// particles outside the grid (clamped) and an empty set included.
    #[test]
    fn sort_by_cell_is_the_stable_sort_by_cell_with_its_starts() {
        let g = MacGrid {
            nx: 5,
            ny: 4,
            nz: 3,
            dx: 0.1,
        };
        let r = |i: usize, k: u32| {
            uniform(Counter {
                seed: 11,
                frame: k,
                node: i as u32,
                index: 0,
            })
        };
        let (mut keys, mut start, mut perm, mut tmp) = (vec![], vec![], vec![], vec![]);
        for (round, n) in [300usize, 0, 41, 300].into_iter().enumerate() {
            let k = 10 * round as u32;
            let pos0: Vec<[f32; 3]> = (0..n)
                .map(|i| [0, 1, 2].map(|a| 0.7 * r(i, k + a) - 0.1))
                .collect();
            let vel0: Vec<[f32; 3]> = (0..n).map(|i| [i as f32, 0.5, -1.0]).collect();
            let ids0: Vec<u32> = (0..n as u32).map(|i| 1000 + i).collect();
            let (mut pos, mut vel, mut ids) = (pos0.clone(), vel0.clone(), ids0.clone());
            sort_by_cell(
                &g, &mut pos, &mut vel, &mut ids, &mut keys, &mut start, &mut perm, &mut tmp,
            );
            let cell = |p: &[f32; 3]| {
                let c = g.cell_of(*p);
                g.cell_index(c[0], c[1], c[2])
            };
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by_key(|&i| cell(&pos0[i]));
            assert_eq!(ids, order.iter().map(|&i| ids0[i]).collect::<Vec<_>>());
            assert_eq!(pos, order.iter().map(|&i| pos0[i]).collect::<Vec<_>>());
            assert_eq!(vel, order.iter().map(|&i| vel0[i]).collect::<Vec<_>>());
            assert_eq!(start.len(), g.cell_count() + 1);
            assert_eq!((start[0], start[g.cell_count()]), (0, n as u32));
            for c in 0..g.cell_count() {
                for p in &pos[start[c] as usize..start[c + 1] as usize] {
                    assert_eq!(cell(p), c, "round {round}");
                }
            }
        }
    }

    #[test]
    fn extrapolation_is_the_whole_array_sweep_bit_for_bit() {
        let r = |i: usize, k: u32| {
            uniform(Counter {
                seed: 7,
                frame: k,
                node: i as u32,
                index: 0,
            })
        };
        let mut scratch = ExtrapolationScratch::default();
        // Small arrays (one thread), one-wide axes, and 48³ with a sparse mask: its first
        // rings are over the serial limit, so the parallel paths run too.
        for (case, (d, density)) in [
            ([9u32, 7, 5], 0.2f32),
            ([1, 6, 4], 0.3),
            ([12, 1, 1], 0.1),
            ([5, 5, 5], 0.0),
            ([5, 5, 5], 1.0),
            ([48, 48, 48], 0.05),
        ]
        .into_iter()
        .enumerate()
        {
            let n = (d[0] * d[1] * d[2]) as usize;
            for layers in [0u32, 1, 3, 7, 300] {
                let valid0: Vec<u8> = (0..n)
                    .map(|i| (r(i, case as u32) < density) as u8)
                    .collect();
                // Unknown faces hold stale values, which extrapolation overwrites or keeps.
                let u0: Vec<f32> = (0..n).map(|i| r(i, 50 + case as u32) * 8.0 - 4.0).collect();
                let (mut u, mut valid) = (u0.clone(), valid0.clone());
                extrapolate(d, &mut u, &mut valid, layers, &mut scratch);
                let (mut ur, mut vr) = (u0, valid0);
                extrapolate_by_sweeps(d, &mut ur, &mut vr, layers);
                assert_eq!(valid, vr, "case {case}, {layers} rings: ring numbers");
                let (a, b): (Vec<u32>, Vec<u32>) = (
                    u.iter().map(|x| x.to_bits()).collect(),
                    ur.iter().map(|x| x.to_bits()).collect(),
                );
                assert!(a == b, "case {case}, {layers} rings: values differ");
            }
        }
    }
}
