//! Four-lane ports of the scalar functions the core's per-pixel code calls, bit for bit:
//! every lane performs the same IEEE operations (add, multiply, divide, square root, integer
//! bit manipulation) in the same order as the scalar code, so a lane's result is identical to
//! the scalar call, and a kernel that vectorises across pixels (or across the chunks of
//! `core::reduce`) gives the same bits as the per-pixel loop it replaces. Branches become
//! selects: both sides are computed and one is kept.
// The constants are libm's, digit for digit.
#![allow(clippy::excessive_precision)]

use bytemuck::cast;
use wide::{f32x4, i32x4, CmpGt, CmpLt};

/// `Real::max` lane-wise: `a > b ? a : b` (NaN in `a` gives `b`).
#[inline(always)]
pub(crate) fn max(a: f32x4, b: f32x4) -> f32x4 {
    a.cmp_gt(b).blend(a, b)
}

/// `Real::clamp01_to` lane-wise: `v > lo ? (v < hi ? v : hi) : lo` (NaN gives `lo`).
#[inline(always)]
pub(crate) fn clamp_to(v: f32x4, lo: f32x4, hi: f32x4) -> f32x4 {
    v.cmp_gt(lo).blend(v.cmp_lt(hi).blend(v, hi), lo)
}

/// The four consecutive 4-channel pixels at `buf[j..j + 16]`, transposed: channel c of
/// the four pixels in element c.
#[inline(always)]
pub(crate) fn load_transposed(buf: &[f32], j: usize) -> [f32x4; 4] {
    let b: &[f32; 16] = buf[j..j + 16].try_into().expect("four pixels");
    f32x4::transpose([
        f32x4::from([b[0], b[1], b[2], b[3]]),
        f32x4::from([b[4], b[5], b[6], b[7]]),
        f32x4::from([b[8], b[9], b[10], b[11]]),
        f32x4::from([b[12], b[13], b[14], b[15]]),
    ])
}

/// `2^k` for `k` in −126..=127 (a normal float built from its exponent bits).
#[inline(always)]
fn pow2(k: i32x4) -> f32x4 {
    cast((k + i32x4::splat(0x7f)) << 23)
}

/// `libm::expf(x)` for `x ≤ 0` or NaN (the core only passes `−|z|`), bit for bit: FreeBSD's
/// `e_expf.c` with `scalbnf` as two exact power-of-two products, the second rounding once
/// where the result is subnormal (as `scalbnf` does).
#[inline(always)]
pub(crate) fn exp_neg(x: f32x4) -> f32x4 {
    const LN2_HI: f32 = 6.9314575195e-01; // 0x3f317200
    const LN2_LO: f32 = 1.4286067653e-06; // 0x35bfbe8e
    const INV_LN2: f32 = 1.4426950216e+00; // 0x3fb8aa3b
    const P1: f32 = 1.6666625440e-1;
    const P2: f32 = -2.7667332906e-3;
    let bits: i32x4 = cast(x);
    let hx = bits & i32x4::splat(0x7fff_ffff);
    // Argument reduction: k = trunc(x/ln2 − 1/2) beyond 1.5 ln2, −1 between 0.5 and 1.5 ln2,
    // 0 below (where hi = x, lo = 0 follow from k = 0 exactly).
    let k_big = (f32x4::splat(INV_LN2) * x + f32x4::splat(-0.5)).fast_trunc_int();
    let big: i32x4 = hx.cmp_gt(i32x4::splat(0x3f85_1592));
    let mid: i32x4 = hx.cmp_gt(i32x4::splat(0x3eb1_7218));
    let k = big.blend(k_big, mid & i32x4::splat(-1));
    let kf = f32x4::from_i32x4(k);
    let hi = x - kf * f32x4::splat(LN2_HI);
    let lo = kf * f32x4::splat(LN2_LO);
    let xr = hi - lo;
    let xx = xr * xr;
    let c = xr - xx * (f32x4::splat(P1) + xx * f32x4::splat(P2));
    let y = f32x4::ONE + (xr * c / (f32x4::splat(2.0) - c) - lo + hi);
    // scalbnf(y, k), k ≥ −150 on the lanes kept: 2^max(k, −100) is exact, then one rounding.
    let k1 = k.max(i32x4::splat(-100));
    let scaled = y * pow2(k1) * pow2(k - k1);
    let tiny: i32x4 = hx.cmp_lt(i32x4::splat(0x3900_0001)); // |x| ≤ 2^-14
    let under: i32x4 = hx.cmp_gt(i32x4::splat(0x42cf_f1b4)); // x ≤ −103.972084, or −∞
    let nan: i32x4 = hx.cmp_gt(i32x4::splat(0x7f80_0000));
    let r = cast::<i32x4, f32x4>(tiny).blend(f32x4::ONE + x, scaled);
    let r = cast::<i32x4, f32x4>(under).blend(f32x4::ZERO, r);
    cast::<i32x4, f32x4>(nan).blend(x, r)
}

/// `libm::log1pf(x)` for `x` in [0, 1] (the core passes `e^{−|z|}`), bit for bit: FreeBSD's
/// `s_log1pf.c` on that range.
#[inline(always)]
pub(crate) fn ln_1p_unit(x: f32x4) -> f32x4 {
    const LN2_HI: f32 = 6.9313812256e-01; // 0x3f317180
    const LN2_LO: f32 = 9.0580006145e-06; // 0x3717f7d1
    const LG1: f32 = 0.66666662693;
    const LG2: f32 = 0.40000972152;
    const LG3: f32 = 0.28498786688;
    const LG4: f32 = 0.24279078841;
    let ix: i32x4 = cast(x);
    // 1 + x ≥ √2 (ix ≥ 0x3ed413d0): reduce u = 1 + x into [√2/2, √2] with a correction c;
    // below, k = 0, c = 0, f = x.
    let wide_arg: i32x4 = ix.cmp_gt(i32x4::splat(0x3ed4_13cf));
    let u = f32x4::ONE + x;
    let iu = cast::<f32x4, i32x4>(u) + i32x4::splat(0x3f80_0000 - 0x3f35_04f3);
    let ku = (iu >> 23) - i32x4::splat(0x7f);
    // k < 2 here (u ≤ 2): c = (x − (u − 1)) / u.
    let cu = (x - (u - f32x4::ONE)) / u;
    let fu = cast::<i32x4, f32x4>((iu & i32x4::splat(0x007f_ffff)) + i32x4::splat(0x3f35_04f3))
        - f32x4::ONE;
    let wmask: f32x4 = cast(wide_arg);
    let k = wide_arg & ku;
    let c = wmask.blend(cu, f32x4::ZERO);
    let f = wmask.blend(fu, x);
    let s = f / (f32x4::splat(2.0) + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (f32x4::splat(LG2) + w * f32x4::splat(LG4));
    let t2 = z * (f32x4::splat(LG1) + w * f32x4::splat(LG3));
    let r = t2 + t1;
    let hfsq = f32x4::splat(0.5) * f * f;
    let dk = f32x4::from_i32x4(k);
    let v = s * (hfsq + r) + (dk * f32x4::splat(LN2_LO) + c) - hfsq + f + dk * f32x4::splat(LN2_HI);
    // |x| < 2^-24: x itself (0 included).
    let tiny: f32x4 = cast(ix.cmp_lt(i32x4::splat(0x3380_0000)));
    tiny.blend(x, v)
}

/// Scalar twin of [`exp_neg`] through the core's `Real` (what the per-pixel code calls).
#[cfg(test)]
fn scalar_exp(x: f32) -> f32 {
    spindrift_core::Real::exp(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::Real;

    /// A deterministic spread of bit patterns: every exponent, several mantissas each.
    fn patterns() -> Vec<u32> {
        let mut v = Vec::new();
        let mut s = 0x9e37_79b9u32;
        for e in 0..=255u32 {
            for _ in 0..64 {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                v.push((e << 23) | (s & 0x007f_ffff));
            }
            v.push(e << 23);
            v.push((e << 23) | 0x007f_ffff);
        }
        // The branch thresholds of both functions and their neighbours.
        for t in [
            0x3f85_1592u32,
            0x3eb1_7218,
            0x3900_0000,
            0x42cf_f1b5,
            0x42ae_ac50,
            0x3ed4_13d0,
            0x3380_0000,
            0x7f80_0000,
        ] {
            for d in 0..5 {
                v.push(t - 2 + d);
            }
        }
        v
    }

    fn check(xs: &[f32], simd: impl Fn(f32x4) -> f32x4, scalar: impl Fn(f32) -> f32) {
        for c in xs.chunks(4) {
            let mut a = [0.0f32; 4];
            a[..c.len()].copy_from_slice(c);
            let got = simd(f32x4::from(a)).to_array();
            for (g, &x) in got.iter().zip(a.iter()) {
                let want = scalar(x);
                assert!(
                    g.to_bits() == want.to_bits() || (g.is_nan() && want.is_nan()),
                    "x = {x:e} ({:#x}): {g:e} vs {want:e}",
                    x.to_bits()
                );
            }
        }
    }

    #[test]
    fn exp_neg_is_libm_expf_bit_for_bit() {
        let mut xs: Vec<f32> = patterns()
            .into_iter()
            .map(|b| -f32::from_bits(b & 0x7fff_ffff))
            .collect();
        // A dense sweep of the range where results are normal, subnormal and zero.
        xs.extend((0..200_000).map(|i| -(i as f32) * 5.3e-4));
        xs.extend([f32::NAN, f32::NEG_INFINITY, -0.0, 0.0]);
        check(&xs, exp_neg, scalar_exp);
    }

    #[test]
    fn ln_1p_unit_is_libm_log1pf_bit_for_bit() {
        let mut xs: Vec<f32> = patterns()
            .into_iter()
            .map(f32::from_bits)
            .filter(|x| (0.0..=1.0).contains(x))
            .collect();
        xs.extend((0..=200_000).map(|i| i as f32 / 200_000.0));
        // e^{−|z|} for a sweep of logits: the values the moments pass.
        xs.extend((0..50_000).map(|i| scalar_exp(-(i as f32) * 2.1e-3)));
        check(&xs, ln_1p_unit, Real::ln_1p);
    }

    #[test]
    fn selects_follow_the_scalar_comparisons() {
        let a = f32x4::from([1.0, f32::NAN, -0.0, 3.0]);
        let b = f32x4::from([2.0, 5.0, 0.0, 3.0]);
        let m = max(a, b).to_array();
        for (k, v) in m.iter().enumerate() {
            let want = Real::max(a.to_array()[k], b.to_array()[k]);
            assert_eq!(v.to_bits(), want.to_bits(), "lane {k}");
        }
        let c = clamp_to(a, f32x4::splat(0.0), f32x4::splat(2.5)).to_array();
        for (k, v) in c.iter().enumerate() {
            let want = a.to_array()[k].clamp01_to(0.0, 2.5);
            assert_eq!(v.to_bits(), want.to_bits(), "lane {k}");
        }
    }
}
