//! Clipped-window box sums in float64 by sliding sums: a horizontal pass (rows in
//! parallel), then a vertical pass over blocks of rows (each block starts with a direct
//! sum of its first window, then slides). Cost O(n) per pass plus O(blocks · r · w),
//! independent of r once a block is much taller than r.

use rayon::prelude::*;
use spindrift_core::guided::{clipped_window, sliding_sum};

/// Rows per block of the vertical pass.
const ROW_BLOCK: usize = 32;

/// A small fixed-size accumulator of K float64 sums.
pub(crate) type Acc<const K: usize> = [f64; K];

#[inline]
fn add<const K: usize>(a: &mut Acc<K>, b: &Acc<K>) {
    for k in 0..K {
        a[k] += b[k];
    }
}
#[inline]
fn sub<const K: usize>(a: &mut Acc<K>, b: &Acc<K>) {
    for k in 0..K {
        a[k] -= b[k];
    }
}

/// `dst[i]` = sum of `src` over the clipped (2r+1)² window of pixel i.
pub(crate) fn box_sum<const K: usize>(
    w: usize,
    h: usize,
    r: usize,
    src: &[Acc<K>],
    tmp: &mut [Acc<K>],
    dst: &mut [Acc<K>],
) {
    if w == 0 || h == 0 {
        return;
    }
    // Horizontal: each row independently, one component at a time through the core's
    // sliding sum so the order is the documented one.
    tmp.par_chunks_mut(w)
        .zip(src.par_chunks(w))
        .for_each(|(out, row)| {
            for k in 0..K {
                sliding_sum(w, r, |i| row[i][k], |i, s| out[i][k] = s);
            }
        });
    // Vertical: blocks of rows; each block writes its own rows.
    let tmp = &*tmp;
    dst.par_chunks_mut(w * ROW_BLOCK)
        .enumerate()
        .for_each(|(b, out)| {
            let z0 = b * ROW_BLOCK;
            let rows = out.len() / w;
            let mut acc = vec![[0.0f64; K]; w];
            let (lo, hi) = clipped_window(z0, r, h);
            for z in lo..=hi {
                for x in 0..w {
                    add(&mut acc[x], &tmp[z * w + x]);
                }
            }
            for dz in 0..rows {
                let z = z0 + dz;
                out[dz * w..(dz + 1) * w].copy_from_slice(&acc);
                let add_row = z + r + 1;
                if add_row < h {
                    for x in 0..w {
                        add(&mut acc[x], &tmp[add_row * w + x]);
                    }
                }
                if z >= r {
                    let sub_row = z - r;
                    for x in 0..w {
                        sub(&mut acc[x], &tmp[sub_row * w + x]);
                    }
                }
            }
        });
}
