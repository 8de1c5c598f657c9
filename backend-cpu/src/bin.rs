//! Bin: the spatial hash of the fluid particles (twin of `core/src/bin.rs` and
//! `backend-wgpu/shaders/bin.wgsl`): a uniform grid ([`HashGridSpec`]) filled by a counting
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
//! (Over 600 lines: the hash itself is ~450 lines; the rest is its unit tests (line 698
//! on).)

use crate::CpuError;
use glam::Vec3;
use rayon::prelude::*;
use spindrift_core::particles::{HashGridSpec, MAX_HASH_CELLS};
use spindrift_core::CoreError;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
use wide::{f32x4 as fvec, i32x4 as ivec, CmpLt};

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

/// Lanes of the neighbour loops: each contiguous run of candidates is taken in blocks of
/// `LANES` (the last one running into the +∞ padding, its extra lanes masked), candidate
/// k of a block accumulated into lane k, and the lanes combined in order at the end — a
/// fixed order (explicit SIMD, `wide::f32x4`: SSE2 on every x86-64) that does not depend
/// on the thread count. Four lanes beat eight on SSE2: fewer register spills.
pub const LANES: usize = 4;

/// Fluid particles sorted by the cells of a uniform grid fitted to their bounding box.
#[derive(Debug)]
pub struct FluidGrid {
    spec: HashGridSpec,
    /// The search radius, the smallest cell side; the grid doubles it while the box would
    /// need more than [`MAX_HASH_CELLS`] cells.
    base_cell: f32,
    /// Bounding box of the finite fluid positions: every neighbour of a query lies in it.
    bounds: (Vec3, Vec3),
    /// `spec.cell.recip()`, the form every cell lookup uses.
    inv_cell: Vec3,
    /// `start[c]..start[c + 1]`: the sorted particles of cell `c`.
    start: Vec<u32>,
    /// Sorted positions, one array per axis.
    pos: [Vec<f32>; 3],
    /// Sorted velocities, one array per axis.
    vel: [Vec<f32>; 3],
    keys: Vec<u32>,
    order: Vec<AtomicU32>,
    scratch: SortScratch,
}

impl Clone for FluidGrid {
    fn clone(&self) -> Self {
        Self {
            spec: self.spec,
            base_cell: self.base_cell,
            bounds: self.bounds,
            inv_cell: self.inv_cell,
            start: self.start.clone(),
            pos: self.pos.clone(),
            vel: self.vel.clone(),
            keys: self.keys.clone(),
            order: clone_atomics(&self.order),
            scratch: self.scratch.clone(),
        }
    }
}

/// Cells per radius along x. Rows of cells run along x and are contiguous in the sorted
/// arrays, so finer cells in x cost no extra ranges but let each row's run be trimmed to
/// the ball's chord (about a third fewer candidates than 3×3×3 cubes of side r).
pub const X_SPLIT: f32 = 2.0;

/// The grid of cells `(h/X_SPLIT, h, h)`, `h` = `cell` doubled while needed, over the
/// box `[lo, hi]`.
fn fitted_spec(lo: Vec3, hi: Vec3, cell: f32) -> HashGridSpec {
    let mut h = cell;
    loop {
        let side = Vec3::new(h / X_SPLIT, h, h);
        let ext = (hi - lo) / side;
        // floor + 1 cells: the upper corner itself falls inside (saturating: `as u64`
        // saturates at u64::MAX for a huge extent, and + 1 must not wrap it to 0 cells).
        let d = |e: f32| (e.max(0.0).floor() as u64).saturating_add(1).min(1 << 40);
        let (nx, ny, nz) = (d(ext.x), d(ext.y), d(ext.z));
        let total = nx.saturating_mul(ny).saturating_mul(nz);
        if total <= MAX_HASH_CELLS as u64 {
            return HashGridSpec {
                origin: lo,
                cell: side,
                dims: [nx as u32, ny as u32, nz as u32],
            };
        }
        h *= 2.0;
    }
}

impl FluidGrid {
    /// An empty grid for searches of radius `radius` (world units, finite and positive).
    pub fn new(radius: f32) -> Result<Self, CpuError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "classify_radius",
                value: radius as f64,
            }
            .into());
        }
        // A hair above r: rounding of the cell coordinates can then never put two points
        // closer than r more than one cell apart (the hash is a conservative filter; the
        // distance test decides).
        let base_cell = radius * (1.0 + SLACK);
        let spec = fitted_spec(Vec3::ZERO, Vec3::ZERO, base_cell);
        Ok(Self {
            spec,
            base_cell,
            bounds: (Vec3::ZERO, Vec3::ZERO),
            inv_cell: spec.cell.recip(),
            start: vec![0; 2],
            pos: Default::default(),
            vel: Default::default(),
            keys: Vec::new(),
            order: Vec::new(),
            scratch: SortScratch::default(),
        })
    }

    /// The current grid (fitted to the last [`Self::build`]'s particles).
    pub fn spec(&self) -> &HashGridSpec {
        &self.spec
    }

    /// The cell of `p` in the current grid, as the binning computes it.
    #[inline]
    pub fn cell_of(&self, p: Vec3) -> usize {
        self.spec.index(self.spec.coords_inv(p, self.inv_cell))
    }

    /// Number of binned fluid particles.
    pub fn len(&self) -> usize {
        self.pos[0].len().saturating_sub(LANES)
    }

    /// True when no fluid particle is binned.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bins `n` fluid particles given by their position and velocity. Non-finite
    /// velocities read as 0 (a NaN must not poison the neighbours' kernel sums);
    /// non-finite positions stay out of the bounding box, land in a border cell and are
    /// never within any radius.
    pub fn build<P, V>(&mut self, n: usize, pos: P, vel: V) -> Result<(), CpuError>
    where
        P: Fn(usize) -> Vec3 + Sync,
        V: Fn(usize) -> Vec3 + Sync,
    {
        if n >= u32::MAX as usize {
            return Err(CoreError::Capacity {
                what: "fluid particles",
                capacity: u32::MAX as usize - 1,
            }
            .into());
        }
        let inf = Vec3::splat(f32::INFINITY);
        let (lo, hi) = (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .map(&pos)
            .filter(|p| p.is_finite())
            .fold(|| (inf, -inf), |(a, b), p| (a.min(p), b.max(p)))
            .reduce(|| (inf, -inf), |(a, b), (c, d)| (a.min(c), b.max(d)));
        let (lo, hi) = if lo.cmple(hi).all() {
            (lo, hi)
        } else {
            (Vec3::ZERO, Vec3::ZERO)
        };
        // Beyond MAX_EXTENT search radii float32 positions no longer resolve the radius,
        // and the cells the bounded table allows would each hold most of the fluid.
        let ext = (hi - lo) / self.base_cell;
        if ext.max_element().is_nan() || ext.max_element() > MAX_EXTENT {
            return Err(CoreError::InvalidParameter {
                name: "fluid bounding box extent (in search radii; at most 2^24)",
                value: ext.max_element() as f64,
            }
            .into());
        }
        self.bounds = (lo, hi);
        self.spec = fitted_spec(lo, hi, self.base_cell);
        self.inv_cell = self.spec.cell.recip();
        let (spec, inv) = (self.spec, self.inv_cell);
        counting_sort_by(
            n,
            |i| spec.index(spec.coords_inv(pos(i), inv)) as u32,
            spec.len(),
            &mut self.keys,
            &mut self.start,
            &mut self.order,
            None,
            &mut self.scratch,
        );
        let order: &[AtomicU32] = &self.order;
        let [px, py, pz] = &mut self.pos;
        let [vx, vy, vz] = &mut self.vel;
        for a in [&mut *px, &mut *py, &mut *pz, &mut *vx, &mut *vy, &mut *vz] {
            a.resize(n, 0.0);
        }
        // LANES entries of padding, at +∞ (never within a radius), so a block may run past
        // a range's end and past the last particle.
        (
            &mut *px, &mut *py, &mut *pz, &mut *vx, &mut *vy, &mut *vz, order,
        )
            .into_par_iter()
            .with_min_len(4096)
            .for_each(|(x, y, z, u, v, w, i)| {
                let i = i.load(Relaxed) as usize;
                let p = pos(i);
                let q = vel(i);
                let q = if q.is_finite() { q } else { Vec3::ZERO };
                (*x, *y, *z, *u, *v, *w) = (p.x, p.y, p.z, q.x, q.y, q.z);
            });
        for a in [px, py, pz] {
            a.resize(n + LANES, f32::INFINITY);
        }
        for a in [vx, vy, vz] {
            a.resize(n + LANES, 0.0);
        }
        Ok(())
    }

    /// The sorted-index ranges of the cells a ball of radius `r` around `p` can touch
    /// (cells are at least `r` in y and z, `r/X_SPLIT` in x): per (y, z) row of the 3×3
    /// around `p`, the contiguous run of cells its chord spans in x; rows the ball misses
    /// are left out. None for a ball that misses the fluid's bounding box (also for NaN). A
    /// point outside the grid gets whole rows (its clamped cells may hold particles beyond
    /// the cells' own boxes).
    ///
    /// The nine rows' spans are computed together in lanes (the same IEEE operations per
    /// row as one scalar row, so the same cells), a row outside the grid or missed by the
    /// ball becoming the empty span `1..=0`; then the table lookups, without branches.
    #[inline]
    fn ranges(&self, p: Vec3, r: f32) -> Ranges {
        let mut out = Ranges {
            a: [0; ROWS],
            b: [0; ROWS],
            len: 0,
        };
        let (lo, hi) = self.bounds;
        let near = p.cmpge(lo - r).all() && p.cmple(hi + r).all();
        if self.is_empty() || !near {
            return out;
        }
        let s = &self.spec;
        let h = s.cell;
        let [nx, ny, nz] = s.dims;
        let [cx, cy, cz] = s.coords_inv(p, self.inv_cell);
        let q = p - s.origin;
        let size = Vec3::new(nx as f32, ny as f32, nz as f32) * h;
        let inside = q.cmpge(Vec3::ZERO).all() && q.cmplt(size).all();
        let r2 = r * r;
        // Squared distance from v to the slab of cell c (of side hc) along an axis: at most
        // one of the two gaps is positive, the other clamps to +0 (the inputs are finite
        // here); +∞ for a cell outside the grid, which culls its rows.
        let gap2 = |v: f32, c: u32, d: u32, n: u32, hc: f32| {
            let Some(c) = (c + d).checked_sub(1).filter(|&c| c < n) else {
                return f32::INFINITY;
            };
            let lo = c as f32 * hc;
            let g = (lo - v).max(0.0) + (v - (lo + hc)).max(0.0);
            g * g
        };
        // (Written out: `array::map` is not always inlined.)
        let gy = [
            gap2(q.y, cy, 0, ny, h.y),
            gap2(q.y, cy, 1, ny, h.y),
            gap2(q.y, cy, 2, ny, h.y),
        ];
        let gz = [
            gap2(q.z, cz, 0, nz, h.z),
            gap2(q.z, cz, 1, nz, h.z),
            gap2(q.z, cz, 2, nz, h.z),
        ];
        let inv_hx = 1.0 / h.x;
        let top = nx as i32 - 1;
        // Rows z-major: row k is (y = cy + k % 3 − 1, z = cz + k / 3 − 1); lanes 9..12 pad.
        let inf = f32::INFINITY;
        let d2 = [
            fvec::from([gy[0] + gz[0], gy[1] + gz[0], gy[2] + gz[0], gy[0] + gz[1]]),
            fvec::from([gy[1] + gz[1], gy[2] + gz[1], gy[0] + gz[2], gy[1] + gz[2]]),
            fvec::from([gy[2] + gz[2], inf, inf, inf]),
        ];
        let (x0, x1): ([i32; 12], [i32; 12]) = if inside {
            let (r2v, cull) = (fvec::splat(r2), fvec::splat(r2 * (1.0 + SLACK)));
            let (qx, inv, topf) = (
                fvec::splat(q.x),
                fvec::splat(inv_hx),
                fvec::splat(top as f32),
            );
            let (x0, x1) = (&mut [0i32; 12], &mut [0i32; 12]);
            for (k, &d2) in d2.iter().enumerate() {
                let hx = (r2v - d2).fast_max(fvec::ZERO).sqrt() * fvec::splat(1.0 + SLACK)
                    + fvec::splat(r * SLACK);
                // Clamping before the truncation gives the truncate-then-clamp of a scalar
                // row: the floor for everything the clamp keeps.
                let cell = |v: fvec| {
                    (v * inv)
                        .fast_max(fvec::ZERO)
                        .fast_min(topf)
                        .fast_trunc_int()
                };
                let keep: ivec = bytemuck::cast(d2.cmp_lt(cull));
                let lo = keep.blend(cell(qx - hx), ivec::splat(1));
                let hi = keep.blend(cell(qx + hx), ivec::ZERO);
                x0[4 * k..4 * k + 4].copy_from_slice(&lo.to_array());
                x1[4 * k..4 * k + 4].copy_from_slice(&hi.to_array());
            }
            (*x0, *x1)
        } else {
            let mx = ((r * inv_hx) as u32 + 1).max(1);
            let (w0, w1) = (cx.saturating_sub(mx) as i32, (cx + mx).min(nx - 1) as i32);
            let mut x0 = [w0; 12];
            let mut x1 = [w1; 12];
            for (k, d2) in d2.iter().flat_map(|v| v.to_array()).enumerate() {
                if d2 == inf {
                    (x0[k], x1[k]) = (1, 0);
                }
            }
            (x0, x1)
        };
        let (nxu, nyu) = (nx as usize, ny as usize);
        // A row outside the grid has the empty span, read anywhere in the table.
        let last = self.start.len() - 2;
        let (cy, cz) = (cy as usize, cz as usize);
        let ys = [cy.saturating_sub(1), cy, cy + 1];
        let zs = [nyu * cz.saturating_sub(1), nyu * cz, nyu * (cz + 1)];
        for (k, (z, y)) in zs
            .iter()
            .flat_map(|&z| ys.iter().map(move |&y| (z, y)))
            .enumerate()
        {
            let row = (nxu * (y + z)).min(last);
            let (Some(&a), Some(&b)) = (
                self.start.get(row + x0[k] as usize),
                self.start.get(row + x1[k] as usize + 1),
            ) else {
                continue;
            };
            out.a[out.len] = a;
            out.b[out.len] = b;
            out.len += (a < b) as usize;
        }
        out
    }

    /// Number of fluid particles with `|x_f − p| < r`.
    #[inline]
    pub fn count(&self, p: Vec3, r: f32) -> u32 {
        let r2 = r * r;
        let [xs, ys, zs] = &self.pos;
        let mut n = 0u32;
        let rg = self.ranges(p, r);
        for (&a, &b) in rg.a[..rg.len].iter().zip(&rg.b[..rg.len]) {
            let (a, b) = (a as usize, b as usize);
            // An integer sum: any order gives the same count, so let it vectorise.
            n += xs[a..b]
                .iter()
                .zip(&ys[a..b])
                .zip(&zs[a..b])
                .map(|((x, y), z)| {
                    let (dx, dy, dz) = (x - p.x, y - p.y, z - p.z);
                    (dx * dx + dy * dy + dz * dz < r2) as u32
                })
                .sum::<u32>();
        }
        n
    }

    /// The neighbour count within `r` and the kernel sums `(Σ w·v, Σ w)` with
    /// `spindrift_core::particles::kernel_weight` of support `r`, accumulated in the fixed
    /// lane order of [`LANES`].
    #[inline]
    pub fn sample(&self, p: Vec3, r: f32) -> (u32, Vec3, f32) {
        let [xs, ys, zs] = &self.pos;
        let [us, vs, ws] = &self.vel;
        let mut acc = Lanes::new(p, r * r);
        let rg = self.ranges(p, r);
        for (&a, &b) in rg.a[..rg.len].iter().zip(&rg.b[..rg.len]) {
            acc.add_range([xs, ys, zs], [us, vs, ws], a as usize, b as usize);
        }
        acc.total()
    }

    #[cfg(test)]
    fn cell_members(&self, c: usize) -> Vec<u32> {
        self.order[self.start[c] as usize..self.start[c + 1] as usize]
            .iter()
            .map(|a| a.load(Relaxed))
            .collect()
    }
}

/// Rows of a query's stencil: the 3×3 (y, z) rows around its cell.
const ROWS: usize = 9;

/// The candidate ranges of one query, `a[k]..b[k]` for `k < len`, in row order (z, then y).
struct Ranges {
    a: [u32; ROWS],
    b: [u32; ROWS],
    len: usize,
}

/// Relative slack of the conservative parts of the search (cell side, row pruning, chord
/// width), far above the rounding of the coordinates that feed them.
const SLACK: f32 = 1e-4;

/// `[0, 1, …, LANES − 1]` as floats.
#[inline(always)]
fn lane_index() -> fvec {
    fvec::from([0.0, 1.0, 2.0, 3.0])
}

/// The lane accumulators of [`FluidGrid::sample`] ([`LANES`] lanes of `f32`, the count
/// in `i32` lanes).
struct Lanes {
    n: ivec,
    w: fvec,
    wv: [fvec; 3],
    p: [fvec; 3],
    r2: fvec,
    inv_r2: fvec,
}

impl Lanes {
    fn new(p: Vec3, r2: f32) -> Self {
        Self {
            n: ivec::ZERO,
            w: fvec::ZERO,
            wv: [fvec::ZERO; 3],
            p: [fvec::splat(p.x), fvec::splat(p.y), fvec::splat(p.z)],
            r2: fvec::splat(r2),
            inv_r2: fvec::splat(1.0 / r2),
        }
    }

    /// One block of candidates, candidate k into lane k, lanes at and after `valid`
    /// masked out when `MASK`: `kernel_weight` branch-free — `t = (r² − d²)·(1/r²)`, which
    /// is ≥ 0 wherever `d² < r²` (the difference of two floats in that order is positive),
    /// cubed, and the weight exactly 0 outside the radius, for NaN and for the padding.
    #[inline(always)]
    fn block<const MASK: bool>(
        &mut self,
        x: [&[f32; LANES]; 3],
        v: [&[f32; LANES]; 3],
        valid: f32,
    ) {
        let d = [
            fvec::from(*x[0]) - self.p[0],
            fvec::from(*x[1]) - self.p[1],
            fvec::from(*x[2]) - self.p[2],
        ];
        let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let mut within = d2.cmp_lt(self.r2);
        if MASK {
            within &= lane_index().cmp_lt(fvec::splat(valid));
        }
        let t = (self.r2 - d2) * self.inv_r2;
        // Masks are all-ones or all-zeros bit patterns: `&` selects without a blend, and
        // as integers they are −1 where a lane counts.
        let w = (t * t * t) & within;
        self.n -= bytemuck::cast::<fvec, ivec>(within);
        self.w += w;
        for a in 0..3 {
            self.wv[a] += w * fvec::from(*v[a]);
        }
    }

    /// Candidates `a..b` of the padded arrays (at least `b + LANES − 1` long), in blocks of
    /// `LANES` from `a`: the whole blocks, then the last one, masked, running into the
    /// next cells or the padding.
    #[inline]
    fn add_range(&mut self, x: [&[f32]; 3], v: [&[f32]; 3], a: usize, b: usize) {
        let end = a + (b - a).div_ceil(LANES) * LANES;
        let (Some(x0), Some(x1), Some(x2), Some(v0), Some(v1), Some(v2)) = (
            x[0].get(a..end),
            x[1].get(a..end),
            x[2].get(a..end),
            v[0].get(a..end),
            v[1].get(a..end),
            v[2].get(a..end),
        ) else {
            return; // unreachable: the arrays carry LANES of padding
        };
        let full = (b - a) / LANES;
        let rest = (b - a) % LANES;
        #[inline(always)]
        fn blocks(s: &[f32]) -> impl Iterator<Item = [f32; LANES]> + '_ {
            s.chunks_exact(LANES)
                .map(|c| c.try_into().unwrap_or([0.0; LANES]))
        }
        let mut it = blocks(x0)
            .zip(blocks(x1))
            .zip(blocks(x2))
            .zip(blocks(v0))
            .zip(blocks(v1))
            .zip(blocks(v2));
        for (((((c0, c1), c2), d0), d1), d2) in it.by_ref().take(full) {
            self.block::<false>([&c0, &c1, &c2], [&d0, &d1, &d2], 0.0);
        }
        if rest > 0 {
            if let Some((((((c0, c1), c2), d0), d1), d2)) = it.next() {
                self.block::<true>([&c0, &c1, &c2], [&d0, &d1, &d2], rest as f32);
            }
        }
    }

    /// Lanes combined in order 0, 1, ….
    #[inline]
    fn total(&self) -> (u32, Vec3, f32) {
        let (n, w) = (self.n.to_array(), self.w.to_array());
        let wv = [
            self.wv[0].to_array(),
            self.wv[1].to_array(),
            self.wv[2].to_array(),
        ];
        let (mut tn, mut tw, mut twv) = (0u32, 0.0f32, Vec3::ZERO);
        for k in 0..LANES {
            tn += n[k] as u32;
            tw += w[k];
            twv += Vec3::new(wv[0][k], wv[1][k], wv[2][k]);
        }
        (tn, twv, tw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::particles::Aabb;
    use spindrift_core::rng::{uniform, Counter};

    fn rnd(i: u32, k: u32) -> f32 {
        uniform(Counter {
            seed: 11,
            frame: 0,
            node: i,
            index: k,
        })
    }

    fn points(n: u32) -> Vec<Vec3> {
        // Some points outside the domain too: they clamp into border cells.
        (0..n)
            .map(|i| {
                Vec3::new(
                    rnd(i, 0) * 1.2 - 0.1,
                    rnd(i, 1) * 0.6 - 0.05,
                    rnd(i, 2) * 0.8 - 0.05,
                )
            })
            .collect()
    }

    #[test]
    fn counts_match_brute_force_and_cells_keep_input_order() {
        let dom = Aabb::new(Vec3::ZERO, Vec3::new(1.0, 0.5, 0.7));
        let _ = dom;
        // Grids built for the query radius and larger ones.
        for radius in [0.1, 0.13, 0.3] {
            let mut g = FluidGrid::new(radius).unwrap();
            let pts = points(40_000);
            g.build(pts.len(), |i| pts[i], |i| pts[i]).unwrap();
            let spec = *g.spec();
            for q in 0..300 {
                let p = Vec3::new(
                    rnd(q, 5) * 1.4 - 0.2,
                    rnd(q, 6) * 0.7 - 0.1,
                    rnd(q, 7) * 1.0 - 0.15,
                );
                let brute = pts
                    .iter()
                    .filter(|x| (**x - p).length_squared() < 0.01)
                    .count();
                assert_eq!(
                    g.count(p, 0.1) as usize,
                    brute,
                    "grid radius {radius} at {p}"
                );
                assert_eq!(g.sample(p, 0.1).0 as usize, brute);
            }
            for c in 0..spec.len() {
                let cell = g.cell_members(c);
                assert!(cell.windows(2).all(|w| w[0] < w[1]));
                assert!(cell.iter().all(|&i| g.cell_of(pts[i as usize]) == c));
            }
            assert_eq!(g.start[spec.len()] as usize, pts.len());
        }
    }

    #[test]
    fn kernel_sums_match_brute_force() {
        use spindrift_core::particles::kernel_weight;
        let pts = points(20_000);
        let vel: Vec<Vec3> = (0..pts.len() as u32)
            .map(|i| Vec3::new(rnd(i, 3), rnd(i, 4), rnd(i, 5)) - 0.5)
            .collect();
        let mut g = FluidGrid::new(0.1).unwrap();
        g.build(pts.len(), |i| pts[i], |i| vel[i]).unwrap();
        for q in 0..200 {
            let p = Vec3::new(rnd(q, 5), rnd(q, 6) * 0.5, rnd(q, 7) * 0.7);
            let (mut w, mut wv) = (0.0f64, [0.0f64; 3]);
            for (x, v) in pts.iter().zip(&vel) {
                let d = *x - p;
                let k = kernel_weight(d.x * d.x + d.y * d.y + d.z * d.z, 0.01) as f64;
                w += k;
                for a in 0..3 {
                    wv[a] += k * v[a] as f64;
                }
            }
            let (_, gwv, gw) = g.sample(p, 0.1);
            assert!((gw as f64 - w).abs() <= 1e-5 * w.max(1.0), "{gw} vs {w}");
            for a in 0..3 {
                assert!((gwv[a] as f64 - wv[a]).abs() <= 1e-5 * w.max(1.0));
            }
        }
    }

    #[test]
    fn sort_does_not_depend_on_the_split() {
        let keys: Vec<u32> = (0..100_000).map(|i| (rnd(i, 9) * 777.0) as u32).collect();
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (mut s, mut o) = (Vec::new(), Vec::new());
                counting_sort(&keys, 777, &mut s, &mut o, &mut SortScratch::default());
                (s, o.iter().map(|a| a.load(Relaxed)).collect::<Vec<_>>())
            })
        };
        let (a, b) = (run(1), run(3));
        assert_eq!(a, b);
        let mut expect: Vec<u32> = (0..keys.len() as u32).collect();
        expect.sort_by_key(|&i| keys[i as usize]);
        assert_eq!(a.1, expect);
    }

    #[test]
    fn keyed_sort_matches_the_sort_of_the_keys() {
        let keys: Vec<u32> = (0..70_000).map(|i| (rnd(i, 8) * 501.0) as u32).collect();
        let (mut s0, mut o0) = (Vec::new(), Vec::new());
        counting_sort(&keys, 501, &mut s0, &mut o0, &mut SortScratch::default());
        let o0: Vec<u32> = o0.iter().map(|a| a.load(Relaxed)).collect();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (k, s, o) = pool.install(|| {
                let (mut k, mut s, mut o) = (Vec::new(), Vec::new(), Vec::new());
                let (mut scratch, mut rank) = (SortScratch::default(), Vec::new());
                counting_sort_by(
                    keys.len(),
                    |i| keys[i],
                    501,
                    &mut k,
                    &mut s,
                    &mut o,
                    Some(&mut rank),
                    &mut scratch,
                );
                let o: Vec<u32> = o.iter().map(|a| a.load(Relaxed)).collect();
                assert!((0..o.len()).all(|i| o[rank[i] as usize] == i as u32));
                (k, s, o)
            });
            assert_eq!((&k, &s, &o), (&keys, &s0, &o0), "{threads} threads");
        }
    }

    #[test]
    fn empty_grid_and_nan_particles() {
        let mut g = FluidGrid::new(0.5).unwrap();
        g.build(0, |_| Vec3::ZERO, |_| Vec3::ZERO).unwrap();
        assert_eq!(g.count(Vec3::splat(0.5), 0.1), 0);
        let pts = [Vec3::splat(f32::NAN), Vec3::splat(0.5)];
        g.build(2, |i| pts[i], |_| Vec3::splat(f32::INFINITY))
            .unwrap();
        let (n, wv, w) = g.sample(Vec3::splat(0.5), 0.1);
        assert_eq!((n, wv, w), (1, Vec3::ZERO, 1.0));
    }

    #[test]
    fn an_extent_beyond_the_limit_is_a_typed_error_not_a_panic() {
        // Two particles 1e19 apart with a search radius of 0.06: the cell count along y
        // once wrapped to 0 (and the sort panicked on a zero chunk size).
        for far in [1e19f32, 3e38, f32::MAX] {
            let pts = [
                Vec3::ZERO,
                Vec3::new(0.0, far, 0.0),
                Vec3::new(0.0, -far, 0.0),
            ];
            let mut g = FluidGrid::new(0.06).unwrap();
            let e = g.build(pts.len(), |i| pts[i], |_| Vec3::ZERO).unwrap_err();
            assert!(e.to_string().contains("extent"), "{far}: {e}");
        }
        // Just inside the limit the grid is built and still finds neighbours.
        let pts = [
            Vec3::ZERO,
            Vec3::new(0.0, 1e5, 0.0),
            Vec3::new(0.01, 0.0, 0.0),
        ];
        let mut g = FluidGrid::new(0.06).unwrap();
        g.build(pts.len(), |i| pts[i], |_| Vec3::ZERO).unwrap();
        assert_eq!(g.count(Vec3::ZERO, 0.06), 2);
        assert!(fitted_spec(Vec3::ZERO, Vec3::splat(1e30), 0.06)
            .dims
            .iter()
            .all(|&d| d > 0));
    }
}
