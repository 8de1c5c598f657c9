//! Clipped-window box sums in float64, in bands of rows processed in parallel.
//!
//! Each band computes the horizontal sliding sums of its rows plus an r-row halo (the
//! order of `core::guided::sliding_sum`: add the entering value, then subtract the leaving
//! one), then slides a per-column accumulator down its rows. Cost per band
//! O((rows + 2r)·w), independent of r once bands are much taller than r. The source is read
//! through `load` and each window sum mapped through `store`, so a caller fuses its
//! per-pixel work into the passes and no full-size intermediate of sums is stored.

use rayon::prelude::*;
use spindrift_core::guided::clipped_window;
use std::cell::RefCell;

thread_local! {
    /// Per-thread scratch, reused across calls: fresh multi-megabyte allocations are
    /// served by mmap and cost more in page faults than the filter itself.
    static SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    /// The caller's scratch for a whole-image intermediate (kept apart from the bands').
    static IMAGE_SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

/// Which thread-local cache a scratch comes from.
#[derive(Clone, Copy)]
pub(crate) enum Scratch {
    /// Per-band buffers inside a parallel pass.
    Band,
    /// A whole-image intermediate owned by the caller of the passes.
    Image,
}

/// Runs `f` with a zeroed scratch slice of `len` arrays of K floats from this thread's
/// cache.
pub(crate) fn with_scratch<const K: usize, R>(
    which: Scratch,
    len: usize,
    f: impl FnOnce(&mut [[f64; K]]) -> R,
) -> R
where
    [f64; K]: bytemuck::Pod,
{
    let key = match which {
        Scratch::Band => &SCRATCH,
        Scratch::Image => &IMAGE_SCRATCH,
    };
    key.with(|cell| {
        // A nested call on the same thread (rayon work stealing while we wait) gets its
        // own buffer instead of panicking on the borrow.
        match cell.try_borrow_mut() {
            Ok(mut v) => {
                if v.len() < len * K {
                    v.resize(len * K, 0.0);
                }
                let s = &mut v[..len * K];
                s.fill(0.0);
                f(bytemuck::cast_slice_mut(s))
            }
            Err(_) => f(&mut vec![[0.0f64; K]; len]),
        }
    })
}

/// Rows per band (a band is one rayon task).
const BAND_ROWS: usize = 24;

/// `out[i] = store(x, z, Σ_{j ∈ window(i)} load(j))` over the clipped (2r+1)² windows,
/// i = z·w + x.
pub(crate) fn box_filter<const K: usize, O: Send>(
    w: usize,
    h: usize,
    r: usize,
    load: impl Fn(usize) -> [f64; K] + Sync,
    store: impl Fn(usize, usize, [f64; K]) -> O + Sync,
    out: &mut [O],
) where
    [f64; K]: bytemuck::Pod,
{
    if w == 0 || h == 0 {
        return;
    }
    // Enough bands to keep every thread busy, tall enough that the 2r-row halo stays small.
    let threads = rayon::current_num_threads().max(1);
    let band = h.div_ceil(2 * threads).max(BAND_ROWS).max(4 * r).min(h);
    out.par_chunks_mut(w * band)
        .enumerate()
        .for_each(|(b, out_band)| {
            let z0 = b * band;
            let rows = out_band.len() / w;
            let lo = z0.saturating_sub(r);
            let hi = (z0 + rows + r).min(h); // exclusive
            with_scratch::<K, ()>(Scratch::Band, (hi - lo + 1) * w, |buf| {
                let (hs, acc) = buf.split_at_mut((hi - lo) * w);
                // Horizontal sums of rows lo..hi.
                for z in lo..hi {
                    let row = &mut hs[(z - lo) * w..(z - lo + 1) * w];
                    let base = z * w;
                    let mut acc = [0.0f64; K];
                    for j in 0..=r.min(w - 1) {
                        let v = load(base + j);
                        for k in 0..K {
                            acc[k] += v[k];
                        }
                    }
                    for (i, o) in row.iter_mut().enumerate() {
                        *o = acc;
                        if i + r + 1 < w {
                            let v = load(base + i + r + 1);
                            for k in 0..K {
                                acc[k] += v[k];
                            }
                        }
                        if i >= r {
                            let v = load(base + i - r);
                            for k in 0..K {
                                acc[k] -= v[k];
                            }
                        }
                    }
                }
                // Vertical sliding sums down the band.
                let (wlo, whi) = clipped_window(z0, r, h);
                for z in wlo..=whi {
                    let row = &hs[(z - lo) * w..(z - lo + 1) * w];
                    for (a, v) in acc.iter_mut().zip(row) {
                        for k in 0..K {
                            a[k] += v[k];
                        }
                    }
                }
                for dz in 0..rows {
                    let z = z0 + dz;
                    let orow = &mut out_band[dz * w..(dz + 1) * w];
                    for (x, o) in orow.iter_mut().enumerate() {
                        *o = store(x, z, acc[x]);
                    }
                    if dz + 1 == rows {
                        break; // the next row belongs to another band
                    }
                    if z + r + 1 < h {
                        let row = &hs[(z + r + 1 - lo) * w..(z + r + 2 - lo) * w];
                        for (a, v) in acc.iter_mut().zip(row) {
                            for k in 0..K {
                                a[k] += v[k];
                            }
                        }
                    }
                    if z >= r {
                        let row = &hs[(z - r - lo) * w..(z - r + 1 - lo) * w];
                        for (a, v) in acc.iter_mut().zip(row) {
                            for k in 0..K {
                                a[k] -= v[k];
                            }
                        }
                    }
                }
            });
        });
}
