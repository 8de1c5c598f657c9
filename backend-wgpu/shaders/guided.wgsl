// Guided filter with guidance = input (twin of `core/src/guided.rs` and
// `backend-cpu/src/guided.rs`; eq. 4–8). Appended to math.wgsl.
//
// The CPU sums in float64; WGSL has no f64, so every box sum here is a two-float (Df) sum,
// and the input is first moved into a frame where it is small and well scaled:
//   p' = (p − c)·s,  ε' = ε·s²,  q = c + q'/s
// (the filter commutes with the shift exactly and with the scale once ε is scaled). c is the
// smallest fluid value when the data sit far from zero (then p − c is exact by Sterbenz'
// lemma), else 0; s is the power of two that brings max|p'| into [0.5, 1), exact too. (The
// CPU shifts by the mean in float64: any shift gives the same filter.) Then
//   1. range:  min and max of the fluid pixels (order-preserving integer atomics),
//   2. terms:  per pixel (1, p', p'²) with p'² an exact two-float square,
//   3. rows:   sliding clipped-window sums along each row,
//   4. cols:   sliding sums along each column, and eq. 6–7 per window → (a, b) as Df,
//   5. rows:   sliding sums of (a, b) along each row,
//   6. output: sliding sums along each column, and eq. 8 → q.
// Each sliding pass gives one invocation a segment of `seg_len` pixels of one line: a direct
// sum of its first clipped window (2r + 1 terms), then the O(1) slide of core's
// `sliding_sum`. With seg_len = max(64, 4(2r + 1)) the direct sums add at most 25%, so the
// cost is O(pixels), independent of r.

struct Params {
    width: u32,
    height: u32,
    radius: u32,
    seg_len: u32,
    // Segments per line (passes 3–6) and invocations of this dispatch.
    segs: u32,
    invocations: u32,
    eps: f32,
    one: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Input p (normalised depth, EMPTY without fluid).
@group(0) @binding(1) var<storage, read> input: array<f32>;
// [0]: the largest order key of a fluid value, [1]: the largest inverted key (the smallest).
@group(0) @binding(2) var<storage, read_write> range: array<atomic<u32>, 2>;
// Two Df channels per pixel (hi, lo, hi, lo) in, and out.
@group(0) @binding(3) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> dst: array<vec4<f32>>;
// Fluid-pixel counts: in (passes 4), out (passes 2, 3).
@group(0) @binding(5) var<storage, read> src_count: array<f32>;
@group(0) @binding(6) var<storage, read_write> dst_count: array<f32>;
// q (pass 6).
@group(0) @binding(7) var<storage, read_write> output: array<f32>;

// An order-preserving map of f32 to u32 (for the integer atomics), and its inverse.
fn order_key(v: f32) -> u32 {
    let b = bitcast<u32>(v);
    if (b & 0x80000000u) != 0u {
        return ~b;
    }
    return b | 0x80000000u;
}

fn from_order_key(k: u32) -> f32 {
    if (k & 0x80000000u) != 0u {
        return bitcast<f32>(k & 0x7fffffffu);
    }
    return bitcast<f32>(~k);
}

struct Frame {
    c: f32,
    s: f32,
    inv_s: f32,
    eps: f32,
}

// The frame of the whole image from the range (the same in every invocation).
fn frame() -> Frame {
    let hi_key = atomicLoad(&range[0]);
    let lo_key = ~atomicLoad(&range[1]);
    var f = Frame(0.0, 1.0, 1.0, params.eps);
    if hi_key == 0u {
        return f; // no fluid pixel
    }
    let lo = from_order_key(lo_key);
    let hi = from_order_key(hi_key);
    // Shift only where it removes an offset larger than the spread.
    if lo > 0.0 && hi - lo < lo {
        f.c = lo;
    } else if hi < 0.0 && hi - lo < -hi {
        f.c = hi;
    }
    let m = max(abs(lo - f.c), abs(hi - f.c));
    if m > 0.0 {
        // m ∈ [2^(e−127), 2^(e−126)) for biased exponent e: s = 2^(126 − e), within f32.
        let e = i32((bitcast<u32>(m) >> 23u) & 0xffu);
        let k = clamp(126i - e, -126i, 126i);
        f.s = ldexp(1.0, k);
        f.inv_s = ldexp(1.0, -k);
        // ε' = ε·s², kept finite; beyond 1e30 a = σ²/(σ² + ε') is 0 to f32 precision anyway.
        f.eps = min(params.eps * f.s * f.s, 1.0e30);
    }
    return f;
}

// core::guided::clipped_window
fn clipped_window(i: u32, r: u32, n: u32) -> vec2<u32> {
    return vec2<u32>(select(0u, i - r, i >= r), min(i + r, n - 1u));
}

// core::guided::clipped_count
fn clipped_count(i: u32, r: u32, n: u32) -> u32 {
    let w = clipped_window(i, r, n);
    return w.y + 1u - w.x;
}

// core::guided::coefficients in two-float: (a.hi, a.lo, b.hi, b.lo). count is 0 or ≥ 1;
// for 0 the sums are 0 and so are a and b.
fn coefficients(count: f32, sum: Df, sum_sq: Df, eps: f32) -> vec4<f32> {
    let inv = df_div(df(1.0), df(max(count, 1.0)));
    let mean = df_mul(sum, inv);
    // max(·, 0): the rounding of E[p²] − E[p]² may go slightly negative.
    var var_ = df_sub(df_mul(sum_sq, inv), df_mul(mean, mean));
    if !(var_.hi > 0.0) {
        var_ = df(0.0);
    }
    let den = df_add(var_, df(eps));
    var a = df(0.0);
    if den.hi > 0.0 {
        a = df_div(var_, den);
    }
    let b = df_sub(mean, df_mul(a, mean));
    return vec4<f32>(a.hi, a.lo, b.hi, b.lo);
}

// 1 / (clipped window length) along one axis, in two-float (the CPU tabulates these).
fn inv_clipped_count(i: u32, r: u32, n: u32) -> Df {
    return df_div(df(1.0), df(f32(clipped_count(i, r, n))));
}

// core::guided::output in two-float: q' = (Σa·I' + Σb)·(1/count).
fn output_at(inv_count: Df, sum_a: Df, sum_b: Df, guide: Df) -> Df {
    return df_mul(df_add(df_mul(sum_a, guide), sum_b), inv_count);
}

// Two Df channels of a sliding sum: error within a few u² of the window's magnitude.
fn vadd(acc: vec4<f32>, v: vec4<f32>) -> vec4<f32> {
    let a = df_add_sloppy(Df(acc.x, acc.y), Df(v.x, v.y));
    let b = df_add_sloppy(Df(acc.z, acc.w), Df(v.z, v.w));
    return vec4<f32>(a.hi, a.lo, b.hi, b.lo);
}

fn vsub(acc: vec4<f32>, v: vec4<f32>) -> vec4<f32> {
    return vadd(acc, -v);
}

// Pass 1: the range of the fluid values. Invocation t folds pixels t, t + T, t + 2T, …
// (T = invocations) and issues one atomic per bound.
@compute @workgroup_size(64)
fn range_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let t = invocation(gid, nwg);
    if t >= params.invocations {
        return;
    }
    var hi = 0u;
    var lo = 0u;
    for (var i = t; i < params.width * params.height; i += params.invocations) {
        let p = input[i];
        if is_fluid(p) {
            hi = max(hi, order_key(p));
            lo = max(lo, ~order_key(p));
        }
    }
    if hi != 0u {
        atomicMax(&range[0], hi);
        atomicMax(&range[1], lo);
    }
}

// Pass 2: the first-stage terms (1, p', p'²) of the masked box sums.
@compute @workgroup_size(64)
fn terms_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.invocations {
        return;
    }
    let p = input[i];
    if !is_fluid(p) {
        dst[i] = vec4<f32>(0.0);
        dst_count[i] = 0.0;
        return;
    }
    let f = frame();
    let v = (p - f.c) * f.s; // exact: see the frame
    let sq = two_prod(v, v);
    dst[i] = vec4<f32>(v, 0.0, sq.hi, sq.lo);
    dst_count[i] = 1.0;
}

// Passes 3 and 5: sliding clipped-window sums of src (and src_count) along rows
// (core::guided::sliding_sum with stride 1).
@compute @workgroup_size(64)
fn rows_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let t = invocation(gid, nwg);
    if t >= params.invocations {
        return;
    }
    let n = params.width;
    let r = params.radius;
    let row = (t / params.segs) * n;
    let x0 = (t % params.segs) * params.seg_len;
    let x1 = min(x0 + params.seg_len, n);
    let w = clipped_window(x0, r, n);
    var acc = vec4<f32>(0.0);
    var cnt = 0.0;
    for (var j = w.x; j <= w.y; j++) {
        acc = vadd(acc, src[row + j]);
        cnt += src_count[row + j];
    }
    for (var x = x0; x < x1; x++) {
        dst[row + x] = acc;
        dst_count[row + x] = cnt;
        let add = x + r + 1u;
        if add < n {
            acc = vadd(acc, src[row + add]);
            cnt += src_count[row + add];
        }
        if x >= r {
            acc = vsub(acc, src[row + x - r]);
            cnt -= src_count[row + x - r];
        }
    }
}

// Pass 4: sliding sums along columns, then eq. 6–7 per window: dst = (a, b).
@compute @workgroup_size(64)
fn coefficients_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let t = invocation(gid, nwg);
    if t >= params.invocations {
        return;
    }
    let n = params.height;
    let w = params.width;
    let r = params.radius;
    let x = t / params.segs;
    let z0 = (t % params.segs) * params.seg_len;
    let z1 = min(z0 + params.seg_len, n);
    let f = frame();
    let win = clipped_window(z0, r, n);
    var acc = vec4<f32>(0.0);
    var cnt = 0.0;
    for (var j = win.x; j <= win.y; j++) {
        acc = vadd(acc, src[j * w + x]);
        cnt += src_count[j * w + x];
    }
    for (var z = z0; z < z1; z++) {
        // The count is a sum of ones: exact; round anyway against drift (as the CPU does).
        dst[z * w + x] = coefficients(round(cnt), Df(acc.x, acc.y), Df(acc.z, acc.w), f.eps);
        let add = z + r + 1u;
        if add < n {
            acc = vadd(acc, src[add * w + x]);
            cnt += src_count[add * w + x];
        }
        if z >= r {
            acc = vsub(acc, src[(z - r) * w + x]);
            cnt -= src_count[(z - r) * w + x];
        }
    }
}

// Pass 6: sliding sums of (a, b) along columns, then eq. 8 and back to the input's frame.
@compute @workgroup_size(64)
fn output_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let t = invocation(gid, nwg);
    if t >= params.invocations {
        return;
    }
    let n = params.height;
    let w = params.width;
    let r = params.radius;
    let x = t / params.segs;
    let z0 = (t % params.segs) * params.seg_len;
    let z1 = min(z0 + params.seg_len, n);
    let f = frame();
    let inv_x = inv_clipped_count(x, r, w);
    let win = clipped_window(z0, r, n);
    var acc = vec4<f32>(0.0);
    for (var j = win.x; j <= win.y; j++) {
        acc = vadd(acc, src[j * w + x]);
    }
    for (var z = z0; z < z1; z++) {
        let i = z * w + x;
        let p = input[i];
        if is_fluid(p) {
            let inv = df_mul(inv_x, inv_clipped_count(z, r, n));
            let guide = df((p - f.c) * f.s);
            let q = output_at(inv, Df(acc.x, acc.y), Df(acc.z, acc.w), guide);
            output[i] = df_add(df_mul_f(q, f.inv_s), df(f.c)).hi;
        } else {
            output[i] = EMPTY;
        }
        let add = z + r + 1u;
        if add < n {
            acc = vadd(acc, src[add * w + x]);
        }
        if z >= r {
            acc = vsub(acc, src[(z - r) * w + x]);
        }
    }
}
