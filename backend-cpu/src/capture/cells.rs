//! The cells of the CPU capture (see the parent module's docs, "The cells"): the particles
//! binned by the pixel of their centre — the shared stable counting sort of
//! [`crate::bin`], by row, then each row's by column, so each cell lists its particles in
//! index order — then each cell sorted by depth.

use super::column_of;
use super::velocity::{SplatLanes, VelocityScratch};
use crate::bin::{clone_atomics, counting_sort, counting_sort_by, SortScratch};
use rayon::prelude::*;
use spindrift_core::capture::CaptureParams;
use std::sync::atomic::AtomicU32;
use std::sync::atomic::Ordering::Relaxed;

/// A particle in its cell: centre and place in its row's list (16 bytes; its index is
/// `row_list[at]`, its depth `g = camera_y − y` is recomputed where needed, the same
/// rounding every time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Slot {
    pub(super) pos: [f32; 3],
    pub(super) at: u32,
}

impl Slot {
    /// The depth of the centre below the camera, `camera_y − y`.
    #[inline]
    pub(super) fn g(&self, cam: f32) -> f32 {
        cam - self.pos[1]
    }
}

/// Scratch of the capture: the particles binned into cells (reused across the layers of a
/// frame).
#[derive(Debug, Default)]
pub struct CaptureScratch {
    pub(super) slots: Vec<Slot>,
    /// `start[c]..start[c + 1]`: the slots of cell `c`.
    pub(super) start: Vec<u32>,
    /// `live[c]..start[c + 1]`: the active slots of cell `c`.
    pub(super) live: Vec<u32>,
    /// The binned particles row by row, in index order within a row:
    /// `rows[z]..rows[z + 1]` of `row_list` (what the velocity pass walks for its heads).
    rows: Vec<u32>,
    row_list: Vec<AtomicU32>,
    /// The velocity pass's per-pixel arrays (kept with the cells: fresh pages fault).
    pub(super) velocity: VelocityScratch,
    /// The lanes the velocity splat runs on.
    pub(super) lanes: SplatLanes,
}

impl Clone for CaptureScratch {
    fn clone(&self) -> Self {
        Self {
            slots: self.slots.clone(),
            start: self.start.clone(),
            live: self.live.clone(),
            rows: self.rows.clone(),
            row_list: clone_atomics(&self.row_list),
            velocity: self.velocity.clone(),
            lanes: self.lanes,
        }
    }
}

/// Cell order: top first; NaN last (it never hits, never carries weight and is peeled only
/// where a pixel has no fluid, which peels the whole cell).
#[inline]
fn depth_key(g: f32) -> u32 {
    let b = g.to_bits();
    if g.is_nan() {
        u32::MAX
    } else if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Sorts a cell by its slots' keys (`keys[i]` the [`depth_key`] of `cell[i]`), stably: an
/// insertion sort as cells hold a handful of particles, a sort of (key, position) pairs
/// for the deep columns.
fn sort_cell(cell: &mut [Slot], keys: &mut [u32]) {
    if cell.len() > 32 {
        let mut order: Vec<u64> = keys
            .iter()
            .enumerate()
            .map(|(i, &k)| (k as u64) << 32 | i as u64)
            .collect();
        order.sort_unstable();
        let old = cell.to_vec();
        for (o, k) in cell.iter_mut().zip(&order) {
            *o = old[*k as u32 as usize];
        }
        return;
    }
    for i in 1..cell.len() {
        let (x, kx) = (cell[i], keys[i]);
        let mut j = i;
        while j > 0 && keys[j - 1] > kx {
            cell[j] = cell[j - 1];
            keys[j] = keys[j - 1];
            j -= 1;
        }
        cell[j] = x;
        keys[j] = kx;
    }
}

/// A binning thread's buffers for its rows (kept across the rows it takes).
#[derive(Default)]
struct RowScratch {
    cents: Vec<[f32; 3]>,
    cols: Vec<u32>,
    at: Vec<u32>,
    order: Vec<AtomicU32>,
    sort: SortScratch,
    keys: Vec<u32>,
}

impl CaptureScratch {
    /// Runs the velocity splat on these lanes from now on ([`SplatLanes::Best`] unless
    /// set). Every choice gives the same bits; [`SplatLanes::Portable`] is there to
    /// check that, and to time one against the other.
    pub fn set_splat_lanes(&mut self, lanes: SplatLanes) {
        self.lanes = lanes;
    }

    /// Bins the particles `i < n` with `keep(i)` into the cells of `p`, each cell sorted by
    /// depth; all of them active. The rows come from the shared stable counting sort (in
    /// parallel over chunks of the index range; the others go to one bucket past the last
    /// row); then each row in parallel reads its particles' centres once and sorts them by
    /// column with the same sort (each cell in index order; each thread keeps its buffers
    /// across its rows), and each cell by depth.
    pub(super) fn bin(
        &mut self,
        p: &CaptureParams,
        n: usize,
        pos: impl Fn(usize) -> [f32; 3] + Sync,
        keep: impl Fn(usize) -> bool + Sync,
    ) {
        let (w, cells) = (p.width as usize, p.dims().len());
        let hgt = cells / w.max(1);
        // The row of each particle (`hgt` where not binned), sorted; its column is
        // recomputed where the entries are written (the same rounding).
        let row_of = |i: usize| {
            if keep(i) {
                let c = pos(i);
                p.pixel_of(c[0], c[2]).1
            } else {
                hgt as u32
            }
        };
        {
            // The keys in the head tags' allocation (all 0 between passes, cleared below):
            // a fresh megabyte a frame faulted in page by page.
            let mut sort = SortScratch::default();
            counting_sort_by(
                n,
                row_of,
                hgt + 1,
                &mut self.velocity.mark,
                &mut self.rows,
                &mut self.row_list,
                None,
                &mut sort,
            );
        }
        // The bucket of the others starts where the last row ends.
        self.rows.truncate(hgt + 1);
        let kept = self.rows[hgt] as usize;
        self.row_list.truncate(kept);
        self.slots.clear();
        self.slots.resize(kept, Slot::default());
        self.start.clear();
        self.start.resize(cells + 1, kept as u32);
        let cam = p.camera_y;
        let (rows, list) = (&self.rows, &self.row_list);
        let mut parts = Vec::with_capacity(hgt);
        let (mut rest, mut starts) = (&mut self.slots[..], &mut self.start[..]);
        for z in 0..hgt {
            let (row, tail) = rest.split_at_mut((rows[z + 1] - rows[z]) as usize);
            let (st, stail) = starts.split_at_mut(w);
            parts.push((z, row, st));
            (rest, starts) = (tail, stail);
        }
        parts
            .into_par_iter()
            .for_each_init(RowScratch::default, |rs, (z, row, st)| {
                let base = rows[z];
                let members = &list[base as usize..rows[z + 1] as usize];
                // The row's centres read once, in index order, and their columns.
                rs.cents.clear();
                rs.cents
                    .extend(members.iter().map(|i| pos(i.load(Relaxed) as usize)));
                rs.cols.clear();
                rs.cols.extend(rs.cents.iter().map(|c| column_of(p, c[0])));
                // The shared stable counting sort by column (each cell in index order):
                // the cells' starts, then the slots in that order.
                counting_sort(&rs.cols, w, &mut rs.at, &mut rs.order, &mut rs.sort);
                for (s, &a) in st.iter_mut().zip(&rs.at) {
                    *s = base + a;
                }
                rs.keys.clear();
                for (slot, j) in row.iter_mut().zip(&rs.order) {
                    let j = j.load(Relaxed) as usize;
                    *slot = Slot {
                        pos: rs.cents[j],
                        at: base + j as u32,
                    };
                    rs.keys.push(depth_key(slot.g(cam)));
                }
                for c in rs.at.windows(2) {
                    let (a, e) = (c[0] as usize, c[1] as usize);
                    sort_cell(&mut row[a..e], &mut rs.keys[a..e]);
                }
            });
        self.live.clear();
        self.live.extend_from_slice(&self.start[..cells]);
        self.velocity.mark.clear();
        self.velocity.mark.resize(kept, 0);
    }

    /// The places in the rows' lists of row `z`'s particles, in index order (peeled ones too).
    pub(super) fn row_span(&self, z: usize) -> core::ops::Range<usize> {
        self.rows[z] as usize..self.rows[z + 1] as usize
    }

    /// The particle at place `j` of the rows' lists.
    #[inline]
    pub(super) fn member(&self, j: usize) -> usize {
        self.row_list[j].load(Relaxed) as usize
    }

    /// Active particles.
    pub(super) fn active_count(&self) -> usize {
        let cells = self.live.len();
        (0..cells)
            .map(|c| (self.start[c + 1] - self.live[c]) as usize)
            .sum()
    }

    /// Calls `f` with the index of every binned particle that has been peeled.
    pub(super) fn for_each_peeled(&self, mut f: impl FnMut(usize)) {
        for c in 0..self.live.len() {
            for s in &self.slots[self.start[c] as usize..self.live[c] as usize] {
                f(self.row_list[s.at as usize].load(Relaxed) as usize);
            }
        }
    }

    /// The active slots of cell `c`.
    #[inline]
    pub(super) fn active(&self, c: usize) -> &[Slot] {
        &self.slots[self.live[c] as usize..self.start[c + 1] as usize]
    }
}
