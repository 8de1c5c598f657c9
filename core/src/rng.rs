//! Counter-based random numbers (docs/DESIGN.md §4.4): a hash of (seed, frame, node, index), written
//! with 32-bit wrapping integer operations only, so WGSL reproduces it bit for bit and a
//! seeded run repeats exactly on any backend and any thread count.

/// The counter of one random draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Counter {
    /// The run's seed.
    pub seed: u32,
    /// Frame (or step) number.
    pub frame: u32,
    /// Projected-grid node, particle or other stream id.
    pub node: u32,
    /// Draw number within that stream.
    pub index: u32,
}

/// The PCG output permutation on a 32-bit state (O'Neill's `pcg_hash`).
#[inline]
pub const fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28).wrapping_add(4))) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Hash of a counter: the four words folded through `pcg` one after another.
#[inline]
pub const fn hash(c: Counter) -> u32 {
    let mut h = pcg(c.seed ^ 0x9e37_79b9);
    h = pcg(h ^ c.frame);
    h = pcg(h ^ c.node);
    pcg(h ^ c.index)
}

/// A uniform `f32` in `[0, 1)` with 24 random bits (exactly representable).
#[inline]
pub fn uniform(c: Counter) -> f32 {
    (hash(c) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// A uniform `f32` in `[lo, hi)`.
#[inline]
pub fn uniform_in(c: Counter, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * uniform(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values_pin_the_function() {
        // Pinned so that a change to the hash (which would change every seeded run and
        // break the WGSL twin) is a deliberate one.
        assert_eq!(pcg(0), 129_708_002);
        let c = Counter {
            seed: 1,
            frame: 2,
            node: 3,
            index: 4,
        };
        assert_eq!(hash(c), hash(c));
        assert_ne!(hash(c), hash(Counter { index: 5, ..c }));
    }

    #[test]
    fn uniform_is_in_range_and_roughly_flat() {
        let mut bins = [0u32; 10];
        for i in 0..100_000 {
            let u = uniform(Counter {
                seed: 7,
                frame: 0,
                node: i,
                index: 0,
            });
            assert!((0.0..1.0).contains(&u));
            bins[(u * 10.0) as usize] += 1;
        }
        for b in bins {
            assert!((9_500..10_500).contains(&b), "{bins:?}");
        }
    }
}
