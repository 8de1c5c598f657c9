// Shared prelude of every spindrift shader (twin of `core/src/math.rs` and
// `core/src/image.rs`): the no-fluid convention, the clamps, ports of the libm functions the
// core calls (so the GPU evaluates the same polynomials as the CPU), and two-float
// arithmetic, the float64 stand-in of the guided filter's box sums.
//
// Every kernel sets `ONE` from its uniform parameters (always 1.0) before anything else.
// `opaque(x)` returns x through an integer XOR with a zero the compiler cannot know (it is
// derived from ONE at run time): the value is unchanged and rounded, but no float rewrite
// crosses it. Without it the error-free transformations below silently become plain f32
// arithmetic: Mesa's NIR rewrites `(a + b) - a` to `b` on ops not marked exact (WGSL cannot
// mark them), and fuses a product into a following add (`a*b + c` → fma), so a sum would be
// formed from the exact product while its error term uses the rounded one. A multiply by a
// run-time 1.0 is not enough: lavapipe fuses through it (measured: 10% of two-float
// subtractions inexact).

const EMPTY: f32 = 3.0e38;
const EMPTY_THRESHOLD: f32 = 1.0e38;
const FEATURE_MAX: f32 = 1.0e3;
const WORKGROUP: u32 = 64u;

var<private> ONE: f32;

fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ (bitcast<u32>(ONE) ^ 0x3f800000u));
}

// core::image::is_fluid
fn is_fluid(d: f32) -> bool {
    return d < EMPTY_THRESHOLD;
}

// Real::clamp01_to: NaN maps to lo.
fn clamp_to(v: f32, lo: f32, hi: f32) -> f32 {
    if v > lo {
        if v < hi {
            return v;
        }
        return hi;
    }
    return lo;
}

// core::math::clamp01
fn clamp01(v: f32) -> f32 {
    return clamp_to(v, 0.0, 1.0);
}

// core::surface::clamp_feature
fn clamp_feature(v: f32) -> f32 {
    return clamp_to(v, 0.0, FEATURE_MAX);
}

// The flat invocation index of a 1-D dispatch folded into x and y (at most 65535 workgroups
// per dimension).
fn invocation(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.y * nwg.x * WORKGROUP + gid.x;
}

// ---- libm ports (f32 arithmetic only, constants bit for bit) ---------------------------

// libm::expf (FreeBSD e_expf.c) for x <= 0, the only arguments the core passes (e^{-|z|}).
fn exp_neg(x_in: f32) -> f32 {
    var x = x_in;
    let hx = bitcast<u32>(x) & 0x7fffffffu;
    if hx > 0x7f800000u {
        return x; // NaN
    }
    if hx >= 0x42cff1b5u {
        return 0.0; // x <= -103.972084: underflow
    }
    var k = 0i;
    var hi = 0.0;
    var lo = 0.0;
    if hx > 0x3eb17218u {
        // |x| > 0.5 ln2
        if hx > 0x3f851592u {
            // |x| > 1.5 ln2
            k = i32(1.4426950216e+00 * x - 0.5);
        } else {
            k = -1i;
        }
        let kf = f32(k);
        hi = x - kf * 6.9314575195e-01; // k*ln2hi is exact here
        lo = kf * 1.4286067653e-06;
        x = hi - lo;
    } else if hx > 0x39000000u {
        // |x| > 2**-14
        hi = x;
    } else {
        return 1.0 + x;
    }
    let xx = x * x;
    let c = x - xx * (1.6666625440e-1 + xx * -2.7667332906e-3);
    let y = 1.0 + (x * c / (2.0 - c) - lo + hi);
    if k == 0i {
        return y;
    }
    return ldexp(y, k);
}

// libm::log1pf (FreeBSD s_log1pf.c) for x >= 0 (the core passes e^{-|z|} in (0, 1]).
fn ln_1p(x_in: f32) -> f32 {
    let x = opaque(x_in);
    let ix = bitcast<u32>(x);
    var k = 1i;
    var c = 0.0;
    var f = 0.0;
    if ix < 0x3ed413d0u {
        // 1+x < sqrt(2)+
        if (ix << 1u) < (0x33800000u << 1u) {
            return x; // |x| < 2**-24
        }
        k = 0i;
        f = x;
    } else if ix >= 0x7f800000u {
        return x;
    }
    if k > 0i {
        let u = opaque(1.0 + x);
        var iu = bitcast<u32>(u) + (0x3f800000u - 0x3f3504f3u);
        k = i32(iu >> 23u) - 0x7fi;
        // correction term ~ log(1+x)-log(u), avoid underflow in c/u
        if k < 25i {
            if k >= 2i {
                c = 1.0 - (u - x);
            } else {
                c = x - (u - 1.0);
            }
            c = c / u;
        }
        // reduce u into [sqrt(2)/2, sqrt(2)]
        iu = (iu & 0x007fffffu) + 0x3f3504f3u;
        f = bitcast<f32>(iu) - 1.0;
    }
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (0.40000972152 + w * 0.24279078841);
    let t2 = z * (0.66666662693 + w * 0.28498786688);
    let r = t2 + t1;
    let hfsq = 0.5 * f * f;
    let dk = f32(k);
    return s * (hfsq + r) + (dk * 9.0580006145e-06 + c) - hfsq + f + dk * 6.9313812256e-01;
}

// ---- two-float arithmetic ---------------------------------------------------------------
// A value hi + lo with |lo| <= ulp(hi)/2: about 48 significant bits (Dekker 1971, Knuth's
// TwoSum; the algorithms of the QD library). Every product of the splits below is exact in
// f32, so a fused multiply-add (which WGSL may or may not contract to) gives the same result.

struct Df {
    hi: f32,
    lo: f32,
}

fn df(x: f32) -> Df {
    return Df(x, 0.0);
}

// Knuth's TwoSum: s + e == a + b exactly. The inputs are made opaque too, so that a product
// feeding them is rounded once, not fused differently into each use.
fn two_sum(a_in: f32, b_in: f32) -> Df {
    let a = opaque(a_in);
    let b = opaque(b_in);
    let s = opaque(a + b);
    let bb = opaque(s - a);
    let e = (a - (s - bb)) + (b - bb);
    return Df(s, e);
}

// TwoSum for |a| >= |b|.
fn quick_two_sum(a_in: f32, b_in: f32) -> Df {
    let a = opaque(a_in);
    let b = opaque(b_in);
    let s = opaque(a + b);
    let e = b - (s - a);
    return Df(s, e);
}

// Splits a into 12 + 12 significant bits by masking the mantissa (exact, no rounding).
fn split(a_in: f32) -> vec2<f32> {
    let a = opaque(a_in);
    let hi = bitcast<f32>(bitcast<u32>(a) & 0xfffff000u);
    return vec2<f32>(hi, a - hi);
}

// Dekker's TwoProduct: p + e == a * b exactly.
fn two_prod(a_in: f32, b_in: f32) -> Df {
    let a = opaque(a_in);
    let b = opaque(b_in);
    let p = opaque(a * b);
    let sa = split(a);
    let sb = split(b);
    let t = opaque(sa.x * sb.x - p);
    let e = opaque(t + sa.x * sb.y + sa.y * sb.x) + sa.y * sb.y;
    return Df(p, e);
}

fn df_add(a: Df, b: Df) -> Df {
    var s = two_sum(a.hi, b.hi);
    let t = two_sum(a.lo, b.lo);
    s.lo += t.hi;
    s = quick_two_sum(s.hi, s.lo);
    s.lo += t.lo;
    return quick_two_sum(s.hi, s.lo);
}

// The "sloppy" sum of the QD library: error within a few u² of |a| + |b| (not of the result,
// which the full df_add above guarantees under cancellation). Enough for sliding box sums,
// whose error only has to be small against the window's magnitude; half the cost.
fn df_add_sloppy(a: Df, b: Df) -> Df {
    let s = two_sum(a.hi, b.hi);
    return quick_two_sum(s.hi, s.lo + a.lo + b.lo);
}

fn df_neg(a: Df) -> Df {
    return Df(-a.hi, -a.lo);
}

fn df_sub(a: Df, b: Df) -> Df {
    return df_add(a, df_neg(b));
}

fn df_mul(a: Df, b: Df) -> Df {
    var p = two_prod(a.hi, b.hi);
    p.lo += a.hi * b.lo + a.lo * b.hi;
    return quick_two_sum(p.hi, p.lo);
}

fn df_mul_f(a: Df, b: f32) -> Df {
    var p = two_prod(a.hi, b);
    p.lo += a.lo * b;
    return quick_two_sum(p.hi, p.lo);
}

// a / b by long division with two correction steps (robust to an inexact f32 divide).
fn df_div(a: Df, b: Df) -> Df {
    let q1 = a.hi / b.hi;
    var r = df_sub(a, df_mul_f(b, q1));
    let q2 = r.hi / b.hi;
    r = df_sub(r, df_mul_f(b, q2));
    let q3 = r.hi / b.hi;
    return df_add(quick_two_sum(q1, q2), df(q3));
}

fn df_div_f(a: Df, b: f32) -> Df {
    return df_div(a, df(b));
}
