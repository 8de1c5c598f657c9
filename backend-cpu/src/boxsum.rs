//! Clipped-window box sums in float64 over "row-planar" images: K planes stored row by
//! row, `buf[(z·K + k)·w + x]`, so that one row of every plane is one contiguous slice.
//!
//! Bands of rows run in parallel. A band slides per-column sums down its rows
//! (`acc += V[z+r+1]`, then `acc −= V[z−r]`), and takes the horizontal window sums of each
//! row of `acc` from a float64 prefix sum (`P[x+r+1] − P[x−r]`, clipped at the border) —
//! loops over contiguous slices, which the compiler vectorises. Cost O(n·K) per call,
//! independent of r once bands are much taller than r. The inputs are shifted by their mean (see `guided.rs`), so the prefix sums of a
//! row (≤ a few thousand terms of |v| ≲ 1) lose nothing measurable in float64.

use rayon::prelude::*;
use spindrift_core::guided::clipped_window;
use std::cell::RefCell;

/// Minimum rows per band (a band is one rayon task).
const BAND_ROWS: usize = 16;
/// Most bands per image.
const BANDS: usize = 8;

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

/// Horizontal clipped-window sums of the K planes of one row at once:
/// `out[k·w + x] = Σ_{|j−x| ≤ r} v[k·w + j]`, from float64 prefix sums (`pre`, K·(w + 1)
/// long). The K prefix chains run in one loop so that their additions overlap; the
/// differences `P[x+r+1] − P[x−r]` (clipped at the border) are contiguous and vectorise.
#[inline]
fn row_window_sums<const K: usize>(
    v: &[f64],
    w: usize,
    r: usize,
    pre: &mut [f64],
    out: &mut [f64],
) {
    let vk: [&[f64]; K] = core::array::from_fn(|k| &v[k * w..(k + 1) * w]);
    {
        let pk: [&mut [f64]; K] = {
            let mut rest = &mut pre[..K * (w + 1)];
            core::array::from_fn(|_| {
                let (a, b) = core::mem::take(&mut rest).split_at_mut(w + 1);
                rest = b;
                a
            })
        };
        let mut s = [0.0f64; K];
        for k in 0..K {
            pk[k][0] = 0.0;
        }
        for x in 0..w {
            for k in 0..K {
                s[k] += vk[k][x];
                pk[k][x + 1] = s[k];
            }
        }
    }
    let left = r.min(w);
    let right = w.saturating_sub(r + 1).max(left);
    for k in 0..K {
        let pre = &pre[k * (w + 1)..(k + 1) * (w + 1)];
        let out = &mut out[k * w..(k + 1) * w];
        // Left border: windows clipped at 0; interior: pre[x+r+1] − pre[x−r]; right border:
        // windows clipped at w.
        for x in 0..left {
            out[x] = pre[(x + r + 1).min(w)];
        }
        if right > left {
            // Here left = r, so left − r = 0.
            for ((o, a), b) in out[left..right]
                .iter_mut()
                .zip(&pre[left + r + 1..right + r + 1])
                .zip(&pre[..right - r])
            {
                *o = a - b;
            }
        }
        for x in right..w {
            out[x] = pre[w] - pre[x.saturating_sub(r)];
        }
    }
}

/// One step of the sliding column sums: `acc[k·w + x] = (acc[k·w + x] + v(a, x)[k]) −
/// v(s, x)[k]` for the row a entering the window and the row s leaving it (either may be
/// absent), in one pass over `acc`. `v(z, x)` gives the K plane values of pixel (x, z).
#[inline(always)]
pub(crate) fn slide<const K: usize>(
    acc: &mut [f64],
    w: usize,
    add: Option<usize>,
    sub: Option<usize>,
    v: impl Fn(usize, usize) -> [f64; K],
) {
    let ak: [&mut [f64]; K] = {
        let mut rest = &mut acc[..K * w];
        core::array::from_fn(|_| {
            let (a, b) = core::mem::take(&mut rest).split_at_mut(w);
            rest = b;
            a
        })
    };
    match (add, sub) {
        (Some(a), Some(s)) => {
            for x in 0..w {
                let (va, vs) = (v(a, x), v(s, x));
                for k in 0..K {
                    ak[k][x] = (ak[k][x] + va[k]) - vs[k];
                }
            }
        }
        (Some(a), None) => {
            for x in 0..w {
                let va = v(a, x);
                for k in 0..K {
                    ak[k][x] += va[k];
                }
            }
        }
        (None, Some(s)) => {
            for x in 0..w {
                let vs = v(s, x);
                for k in 0..K {
                    ak[k][x] -= vs[k];
                }
            }
        }
        (None, None) => {}
    }
}

/// Clipped-window box sums of K planes of `w × h` values, fused with their producer and
/// consumer: `accumulate(add, sub, acc)` adds the K·w plane values of row `add` to `acc`
/// (plane k at `acc[k·w..]`), then subtracts those of row `sub` ([`slide`] does it in one
/// pass), and `finish_row(z, sums, out)` turns the K·w window sums of row z into that row
/// of `out` (`out_w` elements per row).
///
/// Vertical first: a band of rows keeps the column sums of its current window in `acc`
/// (adding the row entering the window, then subtracting the one leaving it), and takes the
/// horizontal window sums of `acc` row by row. A band only re-reads the ≤ 2r + 1 rows of its
/// first window; nothing is stored per row. One parallel pass over bands of rows; every
/// intermediate lives in per-thread scratch.
pub(crate) fn box_rows<const K: usize, O: Send>(
    w: usize,
    h: usize,
    r: usize,
    accumulate: impl Fn(Option<usize>, Option<usize>, &mut [f64]) + Sync,
    finish_row: impl Fn(usize, &[f64], &mut [O]) + Sync,
    out: &mut [O],
    out_w: usize,
) {
    if w == 0 || h == 0 {
        return;
    }
    // Up to BANDS bands, tall enough that the first window of a band (2r + 1 rows) costs
    // little against its own rows. The split does not depend on the number of threads, so
    // neither do the sums (each band slides its window from its own first row).
    let band = h.div_ceil(BANDS).max(BAND_ROWS).max(4 * r).min(h);
    let row = K * w;
    out.par_chunks_mut(out_w * band)
        .enumerate()
        .for_each(|(b, out)| {
            let z0 = b * band;
            let rows = out.len() / out_w;
            with_scratch(Scratch::Band, 2 * row + K * (w + 1), |buf| {
                let (acc, rest) = buf.split_at_mut(row);
                let (sums, pre) = rest.split_at_mut(row);
                let (wlo, whi) = clipped_window(z0, r, h);
                acc.fill(0.0);
                for z in wlo..=whi {
                    accumulate(Some(z), None, acc);
                }
                for dz in 0..rows {
                    let z = z0 + dz;
                    row_window_sums::<K>(acc, w, r, pre, sums);
                    finish_row(z, sums, &mut out[dz * out_w..(dz + 1) * out_w]);
                    if dz + 1 == rows {
                        break; // the next row belongs to another band
                    }
                    accumulate((z + r + 1 < h).then_some(z + r + 1), z.checked_sub(r), acc);
                }
            });
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The horizontal sums are the clipped window sums (to float64 rounding) for every
    /// radius, including rows narrower than the window.
    #[test]
    fn row_window_sums_are_the_clipped_sums() {
        for w in [1usize, 2, 5, 13, 40] {
            let v: Vec<f64> = (0..2 * w)
                .map(|i| ((i * 7919) % 101) as f64 / 37.0 - 1.0)
                .collect();
            for r in 0..=9 {
                let mut want = vec![0.0; 2 * w];
                for k in 0..2 {
                    for x in 0..w {
                        let (lo, hi) = clipped_window(x, r, w);
                        want[k * w + x] = v[k * w + lo..=k * w + hi].iter().sum();
                    }
                }
                let mut buf = vec![f64::NAN; 2 * (w + 1)];
                let mut a = vec![f64::NAN; 2 * w];
                row_window_sums::<2>(&v, w, r, &mut buf, &mut a);
                for i in 0..2 * w {
                    assert!((a[i] - want[i]).abs() < 1e-12, "prefix w {w} r {r} i {i}");
                }
            }
        }
    }
}
