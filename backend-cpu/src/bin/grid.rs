//! The fluid grid of the bin stage (see `bin.rs`): the particles sorted by the cells of a
//! uniform grid fitted to their bounding box, and the neighbour loops over the cells a
//! sphere of the search radius touches, four candidates at a time.

use super::{clone_atomics, counting_sort_by, SortScratch, MAX_EXTENT};
use crate::CpuError;
use glam::Vec3;
use rayon::prelude::*;
use spindrift_core::particles::{HashGridSpec, MAX_HASH_CELLS};
use spindrift_core::CoreError;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
use wide::{f32x4 as fvec, i32x4 as ivec, CmpLt};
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
    pub(super) start: Vec<u32>,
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
pub(super) fn fitted_spec(lo: Vec3, hi: Vec3, cell: f32) -> HashGridSpec {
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
    pub(super) fn cell_members(&self, c: usize) -> Vec<u32> {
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
