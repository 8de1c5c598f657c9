//! Bin: the spatial hash of the fluid particles (twin of `core/src/bin.rs` and
//! `backend-wgpu/shaders/bin.wgsl`): a uniform grid ([`HashGridSpec`](spindrift_core::particles::HashGridSpec)) filled by a counting
//! sort by cell, queried over the cells a sphere of the search radius touches.
//!
//! Why its own grid rather than the FLIP grid: the search wants cells sized to the
//! classification radius and the FLIP cell size is chosen for the pressure solve; the
//! diffuse stages need the particles themselves sorted by cell (the FLIP grid holds
//! velocities on a MAC layout, not particle lists); and it keeps the diffuse system
//! independent of the simulation's internals and the same on every backend (the GPU twin
//! is a counting sort with atomics and a prefix sum).
//!
//! Determinism: [`counting_sort`] gives the unique stable order — cells ascending,
//! particles of a cell in input order — however the work is split (per-chunk histograms,
//! chunk-minor offsets), so every later sum over a neighbourhood runs in one fixed order
//! whatever the thread count.
//!
//! This file holds the counting sort; `bin/grid.rs` the fluid grid and its neighbour loops
//! ([`FluidGrid`]); `bin/tests.rs` their unit tests.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Keys per chunk below which the sort does not split the work.
const MIN_CHUNK: usize = 16_384;
/// Upper bound on histogram entries (chunks × cells) of one sort.
const MAX_HIST: usize = 1 << 25;
/// The widest fluid bounding box [`FluidGrid::build`] bins, in search radii per axis.
pub const MAX_EXTENT: f32 = (1u32 << 24) as f32;

/// Scratch of [`counting_sort`], reused between calls.
#[derive(Debug, Default)]
pub struct SortScratch {
    hist: Vec<u32>,
}

impl Clone for SortScratch {
    fn clone(&self) -> Self {
        // Contents are dead between calls; keep the allocation.
        Self {
            hist: vec![0; self.hist.len()],
        }
    }
}

/// Clones a scratch vector of atomics (its values are dead between calls; the point is
/// to keep the allocation).
pub(crate) fn clone_atomics(v: &[AtomicU32]) -> Vec<AtomicU32> {
    v.iter().map(|a| AtomicU32::new(a.load(Relaxed))).collect()
}

/// Stable counting sort of `keys` (each `< cells`): `start[c]..start[c + 1]` (length
/// `cells + 1`) indexes `order`, which lists the keys' positions cell by cell, ascending
/// within a cell. Parallel over chunks of keys; the result does not depend on the split.
pub fn counting_sort(
    keys: &[u32],
    cells: usize,
    start: &mut Vec<u32>,
    order: &mut Vec<AtomicU32>,
    scratch: &mut SortScratch,
) {
    let (chunks, chunk_len) = split(keys.len(), cells);
    let hist = &mut scratch.hist;
    hist.clear();
    hist.resize(chunks * cells, 0);
    // 1. Per-chunk histograms.
    if chunk_len > 0 {
        hist.par_chunks_mut(cells)
            .zip(keys.par_chunks(chunk_len))
            .for_each(|(h, ks)| {
                for &k in ks {
                    h[k as usize] += 1;
                }
            });
    }
    scatter(keys, cells, chunk_len, start, order, None, hist);
}

/// [`counting_sort`] of the keys `key(0..n)` (each `< cells`), also written to `keys`:
/// the keys and the histograms in one pass. With `rank`, also the inverse permutation:
/// `order[rank[i]] == i` (written in index order, as the scatter finds the slots).
#[allow(clippy::too_many_arguments)]
pub fn counting_sort_by<K>(
    n: usize,
    key: K,
    cells: usize,
    keys: &mut Vec<u32>,
    start: &mut Vec<u32>,
    order: &mut Vec<AtomicU32>,
    rank: Option<&mut Vec<u32>>,
    scratch: &mut SortScratch,
) where
    K: Fn(usize) -> u32 + Sync,
{
    let (chunks, chunk_len) = split(n, cells);
    keys.resize(n, 0);
    let hist = &mut scratch.hist;
    hist.clear();
    hist.resize(chunks * cells, 0);
    if chunk_len > 0 {
        hist.par_chunks_mut(cells)
            .zip(keys.par_chunks_mut(chunk_len))
            .enumerate()
            .for_each(|(p, (h, ks))| {
                for (i, k) in ks.iter_mut().enumerate() {
                    *k = key(p * chunk_len + i);
                    h[*k as usize] += 1;
                }
            });
    }
    scatter(keys, cells, chunk_len, start, order, rank, hist);
}

/// Chunks (and keys per chunk, 0 without keys) of a sort of `n` keys into `cells` cells:
/// one per thread, none below [`MIN_CHUNK`] keys, at most [`MAX_HIST`] histogram entries.
fn split(n: usize, cells: usize) -> (usize, usize) {
    if n == 0 {
        return (0, 0);
    }
    let chunks = (n / MIN_CHUNK)
        .clamp(1, rayon::current_num_threads().max(1))
        .min((MAX_HIST / cells.max(1)).max(1));
    let chunk_len = n.div_ceil(chunks);
    (n.div_ceil(chunk_len), chunk_len)
}

/// Steps 2 and 3 of the counting sorts, from the per-chunk histograms `hist`.
fn scatter(
    keys: &[u32],
    cells: usize,
    chunk_len: usize,
    start: &mut Vec<u32>,
    order: &mut Vec<AtomicU32>,
    mut rank: Option<&mut Vec<u32>>,
    hist: &mut [u32],
) {
    let n = keys.len();
    start.clear();
    start.resize(cells + 1, 0);
    order.resize_with(n, || AtomicU32::new(0));
    if let Some(r) = rank.as_deref_mut() {
        r.resize(n, 0);
    }
    if n == 0 {
        return;
    }
    let chunks = hist.len() / cells.max(1);
    // 2. Offsets, cell-major and chunk-minor: chunk p's particles of cell c follow those
    //    of chunks < p, which hold the smaller indices.
    let mut run = 0u32;
    for c in 0..cells {
        start[c] = run;
        for p in 0..chunks {
            let h = &mut hist[p * cells + c];
            let t = *h;
            *h = run;
            run += t;
        }
    }
    start[cells] = run;
    // 3. Scatter, each chunk in index order into its own slots.
    let order_ref: &[AtomicU32] = order;
    let scatter_chunk = |p: usize, h: &mut [u32], ks: &[u32], mut rk: Option<&mut [u32]>| {
        let base = p * chunk_len;
        for (i, &k) in ks.iter().enumerate() {
            let o = &mut h[k as usize];
            order_ref[*o as usize].store((base + i) as u32, Relaxed);
            if let Some(rk) = rk.as_deref_mut() {
                rk[i] = *o;
            }
            *o += 1;
        }
    };
    if let Some(rank) = rank {
        hist.par_chunks_mut(cells)
            .zip(keys.par_chunks(chunk_len))
            .zip(rank.par_chunks_mut(chunk_len))
            .enumerate()
            .for_each(|(p, ((h, ks), rk))| scatter_chunk(p, h, ks, Some(rk)));
    } else {
        hist.par_chunks_mut(cells)
            .zip(keys.par_chunks(chunk_len))
            .enumerate()
            .for_each(|(p, (h, ks))| scatter_chunk(p, h, ks, None));
    }
}

mod grid;
#[cfg(test)]
mod tests;

pub use grid::{FluidGrid, LANES, X_SPLIT};
