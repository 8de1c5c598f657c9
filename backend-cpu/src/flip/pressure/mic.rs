//! The modified incomplete-Cholesky preconditioners of the pressure solve (Bridson 2015,
//! §5.3): MIC(0) over all unknowns, and block-MIC(0) over blocks of z-slices factored in
//! parallel (couplings that leave a block dropped).

use super::{Preconditioner, PressureSolver, NONE};
use rayon::prelude::*;

/// Modified incomplete Cholesky parameters (Bridson 2015, Fig. 5.3): the modification
/// weight τ and the safety factor σ.
const MIC_TAU: f64 = 0.97;
const MIC_SIGMA: f64 = 0.25;
/// Runs `f` on each block (slice, range): in parallel when there are several.
fn for_each_block(
    slices: &mut [&mut [f64]],
    ranges: &[(usize, usize)],
    f: impl Fn(&mut [f64], (usize, usize)) + Sync,
) {
    if slices.len() <= 1 {
        for (s, &r) in slices.iter_mut().zip(ranges) {
            f(s, r);
        }
    } else {
        slices
            .par_iter_mut()
            .zip(ranges.par_iter())
            .for_each(|(s, &r)| f(s, r));
    }
}

impl PressureSolver {
    /// The block ranges the preconditioner is factored over.
    pub(super) fn ranges(&self, kind: Preconditioner) -> Vec<(usize, usize)> {
        let m = self.diag.len();
        match kind {
            Preconditioner::BlockMic0 => self.blocks.windows(2).map(|w| (w[0], w[1])).collect(),
            _ => vec![(0, m)],
        }
    }

    /// Factors MIC(0) on each block (Bridson 2015, Fig. 5.3), dropping couplings that
    /// leave the block.
    pub(super) fn factor_mic(&mut self, kind: Preconditioner) {
        let ranges = self.ranges(kind);
        let (diag, coef, nbr) = (&self.diag, &self.coef, &self.nbr);
        let mut slices = split_ranges(&mut self.precon, &ranges);
        for_each_block(&mut slices, &ranges, |pc, (lo, hi)| {
            for c in lo..hi {
                let mut e = diag[c];
                for a in 0..3 {
                    let m = nbr[c][2 * a];
                    if m == NONE || (m as usize) < lo {
                        continue;
                    }
                    let m = m as usize;
                    let am = coef[c][2 * a];
                    let pm = pc[m - lo];
                    e -= (am * pm) * (am * pm);
                    // The neighbour's couplings in the other two positive directions.
                    let other: f64 = (0..3)
                        .filter(|&b| b != a)
                        .map(|b| {
                            let nb = nbr[m][2 * b + 1];
                            if nb != NONE && (nb as usize) < hi {
                                coef[m][2 * b + 1]
                            } else {
                                0.0
                            }
                        })
                        .sum();
                    e -= MIC_TAU * am * other * pm * pm;
                }
                if e < MIC_SIGMA * diag[c] {
                    e = diag[c];
                }
                pc[c - lo] = 1.0 / e.sqrt();
            }
        });
        // The triangular factors' off-diagonal entries, scaled once here.
        let pc = &self.precon;
        let block_of = |c: usize| ranges.partition_point(|r| r.1 <= c);
        self.lower.resize(diag.len(), [0.0; 3]);
        self.upper.resize(diag.len(), [0.0; 3]);
        (&mut self.lower, &mut self.upper)
            .into_par_iter()
            .enumerate()
            .for_each(|(c, (ol, ou))| {
                let (lo, hi) = ranges[block_of(c)];
                let (mut l, mut u) = ([0.0f64; 3], [0.0f64; 3]);
                for a in 0..3 {
                    let m = nbr[c][2 * a];
                    if m != NONE && (m as usize) >= lo {
                        l[a] = coef[c][2 * a] * pc[m as usize];
                    }
                    let p = nbr[c][2 * a + 1];
                    if p != NONE && (p as usize) < hi {
                        u[a] = coef[c][2 * a + 1] * pc[c];
                    }
                }
                (*ol, *ou) = (l, u);
            });
    }

    /// `z = M⁻¹ r` for the MIC(0) variants: forward then backward triangular solve per
    /// block.
    pub(super) fn apply_mic(&self, kind: Preconditioner, r: &[f64], z: &mut [f64]) {
        let ranges = self.ranges(kind);
        let (lower, upper, nbr, pc) = (&self.lower, &self.upper, &self.nbr, &self.precon);
        let mut slices = split_ranges(z, &ranges);
        for_each_block(&mut slices, &ranges, |zb, (lo, hi)| {
            // Forward: L q = r.
            for c in lo..hi {
                let mut t = r[c];
                for a in 0..3 {
                    let l = lower[c][a];
                    if l != 0.0 {
                        t += l * zb[nbr[c][2 * a] as usize - lo];
                    }
                }
                zb[c - lo] = t * pc[c];
            }
            // Backward: Lᵀ z = q.
            for c in (lo..hi).rev() {
                let mut t = zb[c - lo];
                for a in 0..3 {
                    let u = upper[c][a];
                    if u != 0.0 {
                        t += u * zb[nbr[c][2 * a + 1] as usize - lo];
                    }
                }
                zb[c - lo] = t * pc[c];
            }
        });
    }
}

/// Splits `v` into the disjoint mutable sub-slices `ranges` (sorted, non-overlapping).
fn split_ranges<'a>(v: &'a mut [f64], ranges: &[(usize, usize)]) -> Vec<&'a mut [f64]> {
    let mut out = Vec::with_capacity(ranges.len());
    let mut rest = v;
    let mut at = 0usize;
    for &(lo, hi) in ranges {
        let (_, tail) = rest.split_at_mut(lo - at);
        let (mid, tail) = tail.split_at_mut(hi - lo);
        out.push(mid);
        rest = tail;
        at = hi;
    }
    out
}
