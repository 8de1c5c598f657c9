//! Clipped-window box sums in float64 over "row-planar" images: K planes stored row by
//! row, `buf[(z·K + k)·w + x]`, so that one row of every plane is one contiguous slice.
//!
//! Bands of rows run in parallel. A band takes, for its rows plus an r-row halo, the
//! horizontal window sums of each plane from a float64 prefix sum of the row
//! (`P[x+r+1] − P[x−r]`, clipped at the border), then slides a per-column accumulator down
//! its rows (`acc += H[z+r+1] − H[z−r]`) — both loops over contiguous slices, which the
//! compiler vectorises. Cost O(n·K) per call, independent of r once bands are much taller
//! than r. The inputs are shifted by their mean (see `guided.rs`), so the prefix sums of a
//! row (≤ a few thousand terms of |v| ≲ 1) lose nothing measurable in float64.

use rayon::prelude::*;
use spindrift_core::guided::clipped_window;
use std::cell::RefCell;

/// Minimum rows per band (a band is one rayon task).
const BAND_ROWS: usize = 16;

thread_local! {
    /// Per-thread scratch, reused across calls: fresh multi-megabyte allocations are
    /// served by mmap and cost more in page faults than the filter itself.
    static BAND_SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    /// The caller's scratch for whole-image intermediates (kept apart from the bands').
    static IMAGE_SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

/// Which thread-local cache a scratch comes from.
#[derive(Clone, Copy)]
pub(crate) enum Scratch {
    /// Per-band buffers inside a parallel pass.
    Band,
    /// Whole-image intermediates owned by the caller of the passes.
    Image,
}

/// Runs `f` with a scratch slice of `len` floats from this thread's cache (a fresh
/// allocation if the cache is already in use on this thread). The contents are arbitrary:
/// callers write before they read.
pub(crate) fn with_scratch<R>(which: Scratch, len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    let key = match which {
        Scratch::Band => &BAND_SCRATCH,
        Scratch::Image => &IMAGE_SCRATCH,
    };
    key.with(|cell| match cell.try_borrow_mut() {
        Ok(mut v) => {
            if v.len() < len {
                v.resize(len, 0.0);
            }
            f(&mut v[..len])
        }
        Err(_) => f(&mut vec![0.0f64; len]),
    })
}

/// Horizontal clipped-window sums of one row: `out[x] = Σ_{|j−x| ≤ r} v[j]`, via the
/// prefix `pre` (w + 1 long). The interior is one subtraction of two shifted slices.
#[inline]
fn row_window_sums(v: &[f64], r: usize, pre: &mut [f64], out: &mut [f64]) {
    let w = v.len();
    pre[0] = 0.0;
    let mut s = 0.0;
    for (p, &x) in pre[1..=w].iter_mut().zip(v) {
        s += x;
        *p = s;
    }
    // Left border: windows clipped at 0; interior: pre[x+r+1] − pre[x−r]; right border:
    // windows clipped at w.
    let left = r.min(w);
    let right = w.saturating_sub(r + 1).max(left);
    for x in 0..left {
        out[x] = pre[(x + r + 1).min(w)];
    }
    if right > left {
        // Here left = r, so left − r = 0.
        for ((o, a), b) in out[left..right]
            .iter_mut()
            .zip(&pre[left + r + 1..right + r + 1])
            .zip(&pre[left - r..right - r])
        {
            *o = a - b;
        }
    }
    for x in right..w {
        out[x] = pre[w] - pre[x.saturating_sub(r)];
    }
}

/// Clipped-window box sums of K row-planar planes, fused with their producer and consumer:
/// `src_row(z, planes)` fills the K·w plane values of row z, and `finish_row(z, sums, out)`
/// turns the K·w window sums of row z into that row of `out` (`out_w` elements per row).
/// One parallel pass over bands of rows; every intermediate lives in per-thread scratch.
pub(crate) fn box_rows<const K: usize, O: Send>(
    w: usize,
    h: usize,
    r: usize,
    src_row: impl Fn(usize, &mut [f64]) + Sync,
    finish_row: impl Fn(usize, &[f64], &mut [O]) + Sync,
    out: &mut [O],
    out_w: usize,
) {
    if w == 0 || h == 0 {
        return;
    }
    let threads = rayon::current_num_threads().max(1);
    // Enough bands to keep every thread busy, tall enough that the 2r halo stays small.
    let band = h.div_ceil(2 * threads).max(BAND_ROWS).max(4 * r).min(h);
    let row = K * w;
    out.par_chunks_mut(out_w * band)
        .enumerate()
        .for_each(|(b, out)| {
            let z0 = b * band;
            let rows = out.len() / out_w;
            let lo = z0.saturating_sub(r);
            let hi = (z0 + rows + r).min(h);
            with_scratch(Scratch::Band, (hi - lo) * row + 2 * row + w + 1, |buf| {
                let (hs, rest) = buf.split_at_mut((hi - lo) * row);
                let (acc, rest) = rest.split_at_mut(row);
                let (planes, pre) = rest.split_at_mut(row);
                for z in lo..hi {
                    src_row(z, planes);
                    for k in 0..K {
                        let o = &mut hs[((z - lo) * K + k) * w..((z - lo) * K + k + 1) * w];
                        row_window_sums(&planes[k * w..(k + 1) * w], r, pre, o);
                    }
                }
                let (wlo, whi) = clipped_window(z0, r, h);
                acc.fill(0.0);
                for z in wlo..=whi {
                    for (a, v) in acc.iter_mut().zip(&hs[(z - lo) * row..(z - lo + 1) * row]) {
                        *a += v;
                    }
                }
                for dz in 0..rows {
                    let z = z0 + dz;
                    finish_row(z, acc, &mut out[dz * out_w..(dz + 1) * out_w]);
                    if dz + 1 == rows {
                        break; // the next row belongs to another band
                    }
                    if z + r + 1 < h {
                        let add = &hs[(z + r + 1 - lo) * row..(z + r + 2 - lo) * row];
                        for (a, v) in acc.iter_mut().zip(add) {
                            *a += v;
                        }
                    }
                    if z >= r {
                        let sub = &hs[(z - r - lo) * row..(z - r + 1 - lo) * row];
                        for (a, v) in acc.iter_mut().zip(sub) {
                            *a -= v;
                        }
                    }
                }
            });
        });
}
