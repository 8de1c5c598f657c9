//! The vector lanes of the capture's depth and velocity passes: four as
//! `wide::f32x4`, eight as a plain array whose lane-by-lane operations the compiler turns
//! into AVX instructions inside `pulp::x86::V3::vectorize` (x86-64 only). Every operation is the scalar
//! IEEE operation lane by lane, so every width has the scalar bits.

use std::ops::{Add, Div, Mul, Sub};

/// The lanes of a block: a vector of `LANES` floats whose every operation is the scalar
/// IEEE operation lane by lane (no fused multiply-add), so any width has the scalar bits.
pub(super) trait Lanes:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    const LANES: usize;
    fn splat(x: f32) -> Self;
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self;
    fn lane(&self, l: usize) -> f32;
    fn lane_mut(&mut self, l: usize) -> &mut f32;
    /// `t` where `q > 0`, +0 elsewhere (NaN: +0).
    fn where_positive(q: Self, t: Self) -> Self;
    /// `a + t·c` where `d2 < hh` and `t > 0`, `a` elsewhere (NaN fails both tests).
    fn add_hit(a: Self, tc: Self, d2: Self, hh: Self, t: Self) -> Self;
}

/// The depth pass's operations besides, on the four lanes only (the pass runs on four lanes
/// on every CPU).
pub(super) trait DepthLanes: Lanes {
    /// The correctly rounded square root (as `libm::sqrtf`).
    fn sqrt(self) -> Self;
    /// `d` where `rho2 ≤ r2` and `d < best`, `best` elsewhere (NaN fails both tests).
    fn nearer(best: Self, d: Self, rho2: Self, r2: Self) -> Self;
    /// Bit `l` set where lane `l` of `self` is at least that of `o` (NaN: clear).
    fn ge_bits(self, o: Self) -> u32;
}

/// Four lanes: `wide::f32x4`, SSE2 on every x86-64 (as the neighbour loops of
/// [`crate::bin`]), NEON on aarch64.
impl Lanes for wide::f32x4 {
    const LANES: usize = 4;
    #[inline(always)]
    fn splat(x: f32) -> Self {
        wide::f32x4::splat(x)
    }
    #[inline(always)]
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
        wide::f32x4::new(core::array::from_fn(f))
    }
    #[inline(always)]
    fn lane(&self, l: usize) -> f32 {
        self.as_array_ref()[l]
    }
    #[inline(always)]
    fn lane_mut(&mut self, l: usize) -> &mut f32 {
        &mut self.as_array_mut()[l]
    }
    #[inline(always)]
    fn where_positive(q: Self, t: Self) -> Self {
        use wide::CmpGt;
        t & q.cmp_gt(Self::ZERO)
    }
    #[inline(always)]
    fn add_hit(a: Self, tc: Self, d2: Self, hh: Self, t: Self) -> Self {
        use wide::{CmpGt, CmpLt};
        (d2.cmp_lt(hh) & t.cmp_gt(Self::ZERO)).blend(a + tc, a)
    }
}

impl DepthLanes for wide::f32x4 {
    #[inline(always)]
    fn sqrt(self) -> Self {
        wide::f32x4::sqrt(self)
    }
    #[inline(always)]
    fn nearer(best: Self, d: Self, rho2: Self, r2: Self) -> Self {
        use wide::{CmpLe, CmpLt};
        (rho2.cmp_le(r2) & d.cmp_lt(best)).blend(d, best)
    }
    #[inline(always)]
    fn ge_bits(self, o: Self) -> u32 {
        use wide::CmpGe;
        self.cmp_ge(o).move_mask() as u32
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use eight::F8;

/// The eight lanes, built where the velocity splat can run them (x86-64 with AVX2).
#[cfg(target_arch = "x86_64")]
mod eight {
    use super::Lanes;
    use std::ops::{Add, Div, Mul, Sub};

    /// Eight lanes as a plain array, operated on lane by lane: compiled inside
    /// [`pulp::x86::V3::vectorize`] each operation is one AVX instruction.
    #[derive(Clone, Copy)]
    #[repr(align(32))]
    pub struct F8([f32; 8]);

    macro_rules! f8_op {
        ($tr:ident, $f:ident, $op:tt) => {
            impl $tr for F8 {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    Self(core::array::from_fn(|l| self.0[l] $op o.0[l]))
                }
            }
        };
    }
    f8_op!(Add, add, +);
    f8_op!(Sub, sub, -);
    f8_op!(Mul, mul, *);
    f8_op!(Div, div, /);

    impl Lanes for F8 {
        const LANES: usize = 8;
        #[inline(always)]
        fn splat(x: f32) -> Self {
            Self([x; 8])
        }
        #[inline(always)]
        fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
            Self(core::array::from_fn(f))
        }
        #[inline(always)]
        fn lane(&self, l: usize) -> f32 {
            self.0[l]
        }
        #[inline(always)]
        fn lane_mut(&mut self, l: usize) -> &mut f32 {
            &mut self.0[l]
        }
        #[inline(always)]
        fn where_positive(q: Self, t: Self) -> Self {
            Self(core::array::from_fn(|l| {
                if q.0[l] > 0.0 {
                    t.0[l]
                } else {
                    0.0
                }
            }))
        }
        #[inline(always)]
        fn add_hit(a: Self, tc: Self, d2: Self, hh: Self, t: Self) -> Self {
            Self(core::array::from_fn(|l| {
                let hit = d2.0[l] < hh.0[l] && t.0[l] > 0.0;
                if hit {
                    a.0[l] + tc.0[l]
                } else {
                    a.0[l]
                }
            }))
        }
    }
}
