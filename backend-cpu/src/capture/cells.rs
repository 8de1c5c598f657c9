//! The cells of the CPU capture (see the parent module's docs, "The cells"): the particles
//! binned by the pixel of their centre — the shared stable counting sort of
//! [`crate::bin`], so each cell lists its particles in index order — then each cell sorted
//! by depth.

use crate::bin::{counting_sort_by, SortScratch};
use rayon::prelude::*;
use spindrift_core::capture::CaptureParams;
use std::sync::atomic::Ordering::Relaxed;

/// A particle in its cell: centre and index (16 bytes; its depth `g = camera_y − y` is
/// recomputed where needed, the same rounding every time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Slot {
    pub(super) pos: [f32; 3],
    pub(super) index: u32,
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
#[derive(Clone, Debug, Default)]
pub struct CaptureScratch {
    pub(super) slots: Vec<Slot>,
    /// `start[c]..start[c + 1]`: the slots of cell `c`.
    pub(super) start: Vec<u32>,
    /// `live[c]..start[c + 1]`: the active slots of cell `c`.
    pub(super) live: Vec<u32>,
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

impl CaptureScratch {
    /// Bins the particles `i < n` with `keep(i)` into the cells of `p`, each cell sorted by
    /// depth; all of them active. The counting sort by cell runs in parallel over chunks of
    /// the index range (the others go to one bucket past the last cell); then each row in
    /// parallel gathers its slots and sorts its cells.
    pub(super) fn bin(
        &mut self,
        p: &CaptureParams,
        n: usize,
        pos: impl Fn(usize) -> [f32; 3] + Sync,
        keep: impl Fn(usize) -> bool + Sync,
    ) {
        let (w, cells) = (p.width as usize, p.dims().len());
        let cell_of = |i: usize| {
            if keep(i) {
                let c = pos(i);
                let (x, z) = p.pixel_of(c[0], c[2]);
                z * p.width + x
            } else {
                cells as u32
            }
        };
        let mut order = Vec::new();
        {
            let (mut keys, mut sort) = (Vec::new(), SortScratch::default());
            counting_sort_by(
                n,
                cell_of,
                cells + 1,
                &mut keys,
                &mut self.start,
                &mut order,
                None,
                &mut sort,
            );
        }
        // The bucket of the others starts where the last cell ends.
        self.start.truncate(cells + 1);
        let kept = self.start[cells] as usize;
        self.slots.clear();
        self.slots.resize(kept, Slot::default());
        let cam = p.camera_y;
        let (start, order) = (&self.start, &order);
        let mut rows = Vec::with_capacity(cells / w.max(1));
        let mut rest = &mut self.slots[..];
        for z in 0..cells / w.max(1) {
            let (a, b) = (start[z * w] as usize, start[(z + 1) * w] as usize);
            let (row, tail) = rest.split_at_mut(b - a);
            rows.push((z, row));
            rest = tail;
        }
        rows.into_par_iter().for_each(|(z, row)| {
            let base = start[z * w] as usize;
            let mut keys = Vec::with_capacity(row.len());
            for (k, s) in (base..).zip(row.iter_mut()) {
                let i = order[k].load(Relaxed);
                *s = Slot {
                    pos: pos(i as usize),
                    index: i,
                };
                keys.push(depth_key(s.g(cam)));
            }
            for c in z * w..(z + 1) * w {
                let (a, e) = (start[c] as usize - base, start[c + 1] as usize - base);
                sort_cell(&mut row[a..e], &mut keys[a..e]);
            }
        });
        self.live.clear();
        self.live.extend_from_slice(&self.start[..cells]);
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
                f(s.index as usize);
            }
        }
    }

    /// The active slots of cell `c`.
    #[inline]
    pub(super) fn active(&self, c: usize) -> &[Slot] {
        &self.slots[self.live[c] as usize..self.start[c + 1] as usize]
    }
}
