// Logistic regression kernels (twin of `core/src/regression.rs` and
// `backend-cpu/src/regression.rs`; eq. 9–12). Appended to math.wgsl.
//
// Moments are reduced in the fixed order of `core/src/reduce.rs`: one invocation sums a
// chunk of CHUNK pixels left to right (`chunks_main`), then one workgroup combines the chunk
// sums by the pairwise tree (`tree_main`), level by level, ping-ponging between the two
// halves of `partials`. The y update reduces max |Δy| with an integer atomic max on the bits
// of the non-negative float (exact in any order).

const CHUNK: u32 = 64u;
// Floats of one Moments: count, mass[2], grad[2][4], hess[2][10], cost[2].
const M_LEN: u32 = 33u;
const M_COUNT: u32 = 0u;
const M_MASS: u32 = 1u;
const M_GRAD: u32 = 3u;
const M_HESS: u32 = 11u;
const M_COST: u32 = 31u;
const TREE_WORKGROUP: u32 = 256u;

struct Params {
    theta: vec4<f32>,
    pixels: u32,
    chunks: u32,
    intercept: u32,
    hessian: u32,
    // y update: 0 exact (`a` = 1/(2μ)), 1 explicit (`a` = α2, `b` = μ), 2 exact with μ = 0,
    // 3 Brier (`a` = κ)
    // (1/(2μ) = ∞: a hard threshold, passed as a mode since WGSL has no reliable ∞).
    explicit_step: u32,
    a: f32,
    b: f32,
    one: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> features: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> y_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> partials: array<f32>;
@group(0) @binding(4) var<storage, read> y_prev: array<f32>;
@group(0) @binding(5) var<storage, read_write> y: array<f32>;
@group(0) @binding(6) var<storage, read_write> dy_max: atomic<u32>;

// core::regression::model_vector
fn model_vector(f: vec4<f32>, intercept: bool) -> vec4<f32> {
    return vec4<f32>(f.x, f.y, f.z, select(0.0, -f.w, intercept));
}

// core::regression::logit, summed in index order.
fn logit(theta: vec4<f32>, xm: vec4<f32>) -> f32 {
    return theta.x * xm.x + theta.y * xm.y + theta.z * xm.z + theta.w * xm.w;
}

// core::regression::Moments, one class's part: the packed upper triangle of the Hessian
// (`core::regression::packed`) kept as its rows (0,0..3), (1,1..3), (2,2..3), (3,3), so that
// every index is static and the accumulators stay in registers.
struct ClassMoments {
    mass: f32,
    cost: f32,
    grad: vec4<f32>,
    h0: vec4<f32>,
    h1: vec3<f32>,
    h2: vec2<f32>,
    h3: f32,
}

struct Moments {
    count: f32,
    c0: ClassMoments,
    c1: ClassMoments,
}

fn class_add(a: ClassMoments, b: ClassMoments) -> ClassMoments {
    return ClassMoments(a.mass + b.mass, a.cost + b.cost, a.grad + b.grad, a.h0 + b.h0, a.h1 + b.h1, a.h2 + b.h2, a.h3 + b.h3);
}

// Moments::add (element-wise).
fn moments_add(a: Moments, b: Moments) -> Moments {
    return Moments(a.count + b.count, class_add(a.c0, b.c0), class_add(a.c1, b.c1));
}

fn class_zero() -> ClassMoments {
    return ClassMoments(0.0, 0.0, vec4<f32>(0.0), vec4<f32>(0.0), vec3<f32>(0.0), vec2<f32>(0.0), 0.0);
}

fn moments_zero() -> Moments {
    return Moments(0.0, class_zero(), class_zero());
}

// One class's part of moment_term: weight `cls` (y or 1 − y).
fn class_term(cls: f32, loss: f32, r: f32, curv: f32, xm: vec4<f32>, hessian: bool) -> ClassMoments {
    var m = class_zero();
    m.mass = cls;
    m.cost = cls * loss;
    m.grad = (cls * r) * xm;
    if hessian {
        // cls·curv·x̂_j·x̂_k, multiplied in that order as on the CPU.
        let w = cls * curv;
        m.h0 = (w * xm.x) * xm;
        m.h1 = (w * xm.y) * xm.yzw;
        m.h2 = (w * xm.z) * xm.zw;
        m.h3 = (w * xm.w) * xm.w;
    }
    return m;
}

// core::regression::moment_term (zero for a pixel without fluid).
fn moment_term(f: vec4<f32>, yv: f32, theta: vec4<f32>, intercept: bool, hessian: bool) -> Moments {
    if !(f.w > 0.0) {
        return moments_zero();
    }
    let xm = model_vector(f, intercept);
    let z = logit(theta, xm);
    let e = exp_neg(-abs(z));
    var h = e / (1.0 + e);
    if z >= 0.0 {
        h = 1.0 / (1.0 + e);
    }
    let sp = max(z, 0.0) + ln_1p(e); // softplus(z)
    let sp_neg = sp - z; // softplus(−z)
    let loss = yv * sp_neg + (1.0 - yv) * sp;
    let r = h - yv;
    let curv = h * (1.0 - h);
    return Moments(1.0, class_term(yv, loss, r, curv, xm, hessian), class_term(1.0 - yv, loss, r, curv, xm, hessian));
}

// One class's part in the flat layout of core::regression::Moments (M_MASS + c, …).
fn store_class(base: u32, c: u32, m: ClassMoments) {
    partials[base + M_MASS + c] = m.mass;
    partials[base + M_COST + c] = m.cost;
    let g = base + M_GRAD + 4u * c;
    partials[g] = m.grad.x;
    partials[g + 1u] = m.grad.y;
    partials[g + 2u] = m.grad.z;
    partials[g + 3u] = m.grad.w;
    let h = base + M_HESS + 10u * c;
    partials[h] = m.h0.x;
    partials[h + 1u] = m.h0.y;
    partials[h + 2u] = m.h0.z;
    partials[h + 3u] = m.h0.w;
    partials[h + 4u] = m.h1.x;
    partials[h + 5u] = m.h1.y;
    partials[h + 6u] = m.h1.z;
    partials[h + 7u] = m.h2.x;
    partials[h + 8u] = m.h2.y;
    partials[h + 9u] = m.h3;
}

// Step 2 of the fixed order: chunk c summed left to right into partials[c].
@compute @workgroup_size(64)
fn chunks_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let c = invocation(gid, nwg);
    if c >= params.chunks {
        return;
    }
    var acc = moments_zero();
    let end = min((c + 1u) * CHUNK, params.pixels);
    for (var i = c * CHUNK; i < end; i++) {
        acc = moments_add(acc, moment_term(features[i], y_in[i], params.theta, params.intercept != 0u, params.hessian != 0u));
    }
    let base = c * M_LEN;
    partials[base + M_COUNT] = acc.count;
    store_class(base, 0u, acc.c0);
    store_class(base, 1u, acc.c1);
}

// Step 3: the pairwise tree of core::reduce::tree_combine in one workgroup. Level by level,
// element 2k and 2k+1 of one half of `partials` become element k of the other half; an odd
// last element moves up unchanged. The total ends at element 0 of the half the last level
// wrote, and is copied to element 0 of the first half.
@compute @workgroup_size(256)
fn tree_main(@builtin(local_invocation_index) lid: u32) {
    ONE = params.one;
    var len = params.chunks;
    var src = 0u;
    var dst = params.chunks * M_LEN;
    while len > 1u {
        let half = len / 2u;
        for (var k = lid; k < half; k += TREE_WORKGROUP) {
            for (var m = 0u; m < M_LEN; m++) {
                partials[dst + k * M_LEN + m] = partials[src + 2u * k * M_LEN + m] + partials[src + (2u * k + 1u) * M_LEN + m];
            }
        }
        if len % 2u == 1u && lid == 0u {
            for (var m = 0u; m < M_LEN; m++) {
                partials[dst + half * M_LEN + m] = partials[src + (len - 1u) * M_LEN + m];
            }
        }
        len = half + len % 2u;
        let t = src;
        src = dst;
        dst = t;
        storageBarrier();
    }
    if src != 0u && lid == 0u {
        for (var m = 0u; m < M_LEN; m++) {
            partials[m] = partials[src + m];
        }
    }
}

// core::regression::update_y_pixel, writing y in place and folding |Δy| into dy_max.
fn update_y_pixel(f: vec4<f32>, yv: f32, yp: f32, theta: vec4<f32>, intercept: bool) -> f32 {
    if !(f.w > 0.0) {
        return 0.0;
    }
    let z = logit(theta, model_vector(f, intercept));
    if params.explicit_step == 0u {
        return clamp01(yp + z * params.a); // exact minimiser: a = 1/(2μ)
    }
    if params.explicit_step == 2u {
        return select(0.0, 1.0, z > 0.0); // clamp01(y' + z·∞), NaN (z = 0) → 0
    }
    if params.explicit_step == 3u {
        // Brier form (core::regression::YUpdate::Brier): a = κ, h = core::regression::sigmoid
        let e = exp_neg(-abs(z));
        var h = e / (1.0 + e);
        if z >= 0.0 {
            h = 1.0 / (1.0 + e);
        }
        return clamp01(yp + params.a * (h - yp));
    }
    // eq. 12 (core::regression::explicit_y_step_unclamped): a = α2, b = μ
    return clamp01(yv - params.a * (-z + 2.0 * params.b * (yv - yp)));
}

// One invocation per chunk of CHUNK pixels, strided by the invocation count so neighbouring
// invocations read neighbouring pixels; one atomic max per invocation (no barriers).
@compute @workgroup_size(64)
fn update_y_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let t = invocation(gid, nwg);
    if t >= params.chunks {
        return;
    }
    var d = 0.0;
    for (var i = t; i < params.pixels; i += params.chunks) {
        let old = y[i];
        let ny = update_y_pixel(features[i], old, y_prev[i], params.theta, params.intercept != 0u);
        d = max(d, abs(ny - old));
        y[i] = ny;
    }
    // Non-negative floats order like their bits; NaN-free by the clamp.
    atomicMax(&dy_max, bitcast<u32>(d));
}
