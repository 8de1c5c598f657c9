//! The fixed summation order of every reduction, so that backends agree with each other
//! to within the rounding bound of this order (and bit for bit where they evaluate the
//! per-pixel terms identically).
//!
//! 1. Pixels (in flat row-major order) are split into consecutive chunks of [`CHUNK`].
//! 2. Each chunk is summed left to right in working precision.
//! 3. Chunk sums are combined by a pairwise tree: at each level element `2k` and `2k+1`
//!    become element `k` (`p[2k] + p[2k+1]`, in that order); an odd last element moves up
//!    unchanged. A GPU does step 2 with one invocation per chunk and step 3 in workgroup
//!    memory with the same pairing.
//!
//! The error of a sum of n terms is then bounded by `(CHUNK + log2(n/CHUNK)) · u · Σ|x|`
//! with `u` the unit round-off.

/// Pixels per chunk of the fixed summation order.
pub const CHUNK: usize = 64;

/// Number of chunks for `n` terms.
#[inline]
pub const fn chunk_count(n: usize) -> usize {
    n.div_ceil(CHUNK)
}

/// Combines chunk partial sums in place by the pairwise tree of step 3 and returns the total
/// (`zero` for no chunks).
pub fn tree_combine<T: Copy>(partials: &mut [T], zero: T, add: impl Fn(T, T) -> T) -> T {
    let mut len = partials.len();
    if len == 0 {
        return zero;
    }
    while len > 1 {
        let half = len / 2;
        for k in 0..half {
            partials[k] = add(partials[2 * k], partials[2 * k + 1]);
        }
        if len % 2 == 1 {
            partials[half] = partials[len - 1];
            len = half + 1;
        } else {
            len = half;
        }
    }
    partials[0]
}

/// Sums `n` terms `term(i)` in the fixed order, using `scratch` (at least
/// `chunk_count(n)` long) for the chunk sums. Sequential; backends parallelise step 2.
pub fn fixed_order_sum<T: Copy>(
    n: usize,
    scratch: &mut [T],
    zero: T,
    add: impl Fn(T, T) -> T,
    term: impl Fn(usize) -> T,
) -> T {
    let chunks = chunk_count(n);
    for (c, slot) in scratch[..chunks].iter_mut().enumerate() {
        let mut acc = zero;
        for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
            acc = add(acc, term(i));
        }
        *slot = acc;
    }
    tree_combine(&mut scratch[..chunks], zero, add)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_pairs_in_documented_order() {
        // Strings make the order visible: ((ab)(cd))e.
        let mut p = [1u64, 2, 3, 4, 5];
        let total = tree_combine(&mut p, 0, |a, b| a * 10 + b);
        // level 1: 12, 34, 5 ; level 2: 1234, 5 ; level 3: 12345
        assert_eq!(total, ((12 * 10 + 34) as u64) * 10 + 5);
    }

    #[test]
    fn sums_exactly_representable_terms_exactly() {
        let n = 1000;
        let mut scratch = [0.0f32; 16];
        let s = fixed_order_sum(n, &mut scratch, 0.0, |a, b| a + b, |i| i as f32);
        assert_eq!(s, (n * (n - 1) / 2) as f32);
        assert_eq!(
            fixed_order_sum(0, &mut scratch, 0.0f32, |a, b| a + b, |_| 1.0),
            0.0
        );
    }
}
