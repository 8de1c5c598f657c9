// Depth capture and peeling (twin of `core/src/capture.rs` and `backend-cpu/src/capture.rs`),
// one invocation per particle for the splats and the peel, one per pixel for the clear and
// the resolve. Appended to math.wgsl.
//
// Depth: atomicMin of the depth's order-preserving u32 key (`depth_key`), exact in any order,
// so the result is the CPU's bit for bit wherever `sphere_depth` rounds alike.
// Velocity: Σ W·v and Σ W as 64-bit fixed-point integers (two u32 words, carry by hand),
// exact in any order, hence deterministic; see `src/capture.rs` for the error bound.

struct Params {
    width: u32,
    height: u32,
    particles: u32,
    pixels: u32,
    pixel_size: f32,
    camera_y: f32,
    radius: f32,
    kernel_radius: f32,
    lambda: f32,
    one: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> velocities: array<f32>;
@group(0) @binding(3) var<storage, read> active_in: array<f32>;
// Per pixel: the depth key (atomicMin).
@group(0) @binding(4) var<storage, read_write> depth_keys: array<atomic<u32>>;
// Per pixel, 8 words: Σ W, Σ W·v_x, Σ W·v_y, Σ W·v_z as (lo, hi) pairs of a 64-bit integer.
@group(0) @binding(5) var<storage, read_write> sums: array<atomic<u32>>;
// [0]: bits of the largest |velocity component| of the active particles (atomicMax);
// [1]: particles peeled.
@group(0) @binding(6) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> depth_out: array<f32>;
@group(0) @binding(8) var<storage, read_write> velocity_out: array<f32>;
@group(0) @binding(9) var<storage, read_write> active_rw: array<f32>;

// core::capture::FOOTPRINT_SLACK
const FOOTPRINT_SLACK: f32 = 1.0e-3;
// Fixed-point scale of the sums: 2^40 units per 1.0.
const FIXED_ONE: f32 = 1099511627776.0;
const TWO_POW_24: f32 = 16777216.0;
const TWO_POW_32: f32 = 4294967296.0;

// The order-preserving key of a float (a < b ⇔ key(a) < key(b) for non-NaN floats; −0 is
// read as +0).
fn depth_key(d: f32) -> u32 {
    var b = bitcast<u32>(d);
    if (b & 0x7fffffffu) == 0u {
        b = 0u;
    }
    if (b & 0x80000000u) != 0u {
        return ~b;
    }
    return b | 0x80000000u;
}

fn key_depth(k: u32) -> f32 {
    if (k & 0x80000000u) != 0u {
        return bitcast<f32>(k & 0x7fffffffu);
    }
    return bitcast<f32>(~k);
}

fn particle_position(i: u32) -> vec3<f32> {
    return vec3<f32>(positions[3u * i], positions[3u * i + 1u], positions[3u * i + 2u]);
}

fn particle_velocity(i: u32) -> vec3<f32> {
    return vec3<f32>(velocities[3u * i], velocities[3u * i + 1u], velocities[3u * i + 2u]);
}

// CaptureParams::pixel_centre (opaque: the product must not fuse into a later subtraction).
fn pixel_centre(x: u32, z: u32) -> vec2<f32> {
    return vec2<f32>(
        opaque((f32(x) + 0.5) * params.pixel_size),
        opaque((f32(z) + 0.5) * params.pixel_size),
    );
}

// CaptureParams::pixel_of, one axis.
fn pixel_axis(v: f32, n: u32) -> u32 {
    let g = floor(v / params.pixel_size);
    if !(g > 0.0) {
        // g <= 0, or NaN (Rust's `as u32` gives 0).
        return 0u;
    }
    if g >= f32(n - 1u) {
        return n - 1u;
    }
    return u32(g);
}

// CaptureParams::footprint: [x0, x1, z0, z1], valid when `ok`.
struct Footprint {
    lo: vec2<u32>,
    hi: vec2<u32>,
    ok: bool,
}

fn footprint(x: f32, z: f32, reach: f32) -> Footprint {
    let s = params.pixel_size;
    let x0 = floor((x - reach) / s - 0.5 - FOOTPRINT_SLACK);
    let x1 = ceil((x + reach) / s - 0.5 + FOOTPRINT_SLACK);
    let z0 = floor((z - reach) / s - 0.5 - FOOTPRINT_SLACK);
    let z1 = ceil((z + reach) / s - 0.5 + FOOTPRINT_SLACK);
    let w = f32(params.width);
    let h = f32(params.height);
    var f: Footprint;
    f.ok = x1 >= 0.0 && z1 >= 0.0 && x0 < w && z0 < h;
    if f.ok {
        f.lo = vec2<u32>(u32(max(x0, 0.0)), u32(max(z0, 0.0)));
        f.hi = vec2<u32>(u32(min(x1, w - 1.0)), u32(min(z1, h - 1.0)));
    }
    return f;
}

// core::capture::sphere_depth; a negative `radius²` sentinel (-1) where the ray misses.
fn sphere_depth(px: f32, pz: f32, c: vec3<f32>, radius: f32) -> vec2<f32> {
    let dx = px - c.x;
    let dz = pz - c.z;
    let rho2 = opaque(dx * dx) + opaque(dz * dz);
    let r2 = opaque(radius * radius);
    if rho2 <= r2 {
        return vec2<f32>((params.camera_y - c.y) - sqrt(r2 - rho2), 1.0);
    }
    return vec2<f32>(0.0, -1.0);
}

// core::capture::velocity_weight
fn velocity_weight(d2: f32, h: f32) -> f32 {
    let q = 1.0 - d2 / (h * h);
    if q > 0.0 {
        return q * q * q;
    }
    return 0.0;
}

// core::capture::distance2
fn distance2(a: vec3<f32>, b: vec3<f32>) -> f32 {
    let d = a - b;
    return opaque(d.x * d.x) + opaque(d.y * d.y) + opaque(d.z * d.z);
}

fn is_active(i: u32) -> bool {
    return active_in[i] > 0.5;
}

// The scale exponent e of the layer's velocities: every |component| < 2^e. 0 when every
// velocity is 0 (the sums of W·v are then skipped).
fn velocity_exponent() -> i32 {
    let bits = atomicLoad(&counters[0]);
    if bits == 0u {
        return 0;
    }
    return i32((bits >> 23u) & 0xffu) - 126;
}

// Adds round(t·2^40) (|t| ≤ 2^23) to the 64-bit integer at words (k, k + 1).
fn add_fixed(k: u32, t: f32) {
    let a = round(t * FIXED_ONE);
    if a == 0.0 {
        return;
    }
    // a = high·2^24 + low exactly, 0 <= low < 2^24.
    let high = floor(a * (1.0 / TWO_POW_24));
    let low = a - high * TWO_POW_24;
    let hi_i = i32(high);
    let lo_word = (bitcast<u32>(hi_i) << 24u) | u32(low);
    let hi_word = bitcast<u32>(hi_i >> 8u);
    let old = atomicAdd(&sums[k], lo_word);
    var carry = 0u;
    if old + lo_word < old {
        carry = 1u;
    }
    atomicAdd(&sums[k + 1u], hi_word + carry);
}

// The 64-bit integer at words (k, k + 1) as f32 (two roundings at most).
fn fixed_value(k: u32) -> f32 {
    var lo = atomicLoad(&sums[k]);
    var hi = atomicLoad(&sums[k + 1u]);
    let negative = (hi & 0x80000000u) != 0u;
    if negative {
        // Two's complement negation of (hi, lo).
        lo = ~lo + 1u;
        hi = ~hi;
        if lo == 0u {
            hi = hi + 1u;
        }
    }
    let m = f32(hi) * TWO_POW_32 + f32(lo);
    if negative {
        return -m;
    }
    return m;
}

@compute @workgroup_size(64)
fn clear_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i == 0u {
        atomicStore(&counters[0], 0u);
        atomicStore(&counters[1], 0u);
    }
    if i >= params.pixels {
        return;
    }
    atomicStore(&depth_keys[i], depth_key(EMPTY));
    for (var k = 0u; k < 8u; k++) {
        atomicStore(&sums[8u * i + k], 0u);
    }
}

// Pass 1: the minimum sphere depth per pixel, and the largest |velocity component|.
@compute @workgroup_size(64)
fn depth_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.particles || !is_active(i) {
        return;
    }
    let v = abs(particle_velocity(i));
    let vm = max(v.x, max(v.y, v.z));
    // Finite speeds only (NaN and ∞ compare false).
    if vm < 3.4028235e38 {
        atomicMax(&counters[0], bitcast<u32>(vm));
    }
    let c = particle_position(i);
    let f = footprint(c.x, c.z, params.radius);
    if !f.ok {
        return;
    }
    for (var z = f.lo.y; z <= f.hi.y; z++) {
        for (var x = f.lo.x; x <= f.hi.x; x++) {
            let p = pixel_centre(x, z);
            let d = sphere_depth(p.x, p.y, c, params.radius);
            if d.y > 0.0 {
                atomicMin(&depth_keys[z * params.width + x], depth_key(d.x));
            }
        }
    }
}

// Pass 2: Σ W and Σ W·v at each fluid pixel's surface point, in fixed point.
@compute @workgroup_size(64)
fn velocity_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.particles || !is_active(i) {
        return;
    }
    let c = particle_position(i);
    let h = params.kernel_radius;
    let f = footprint(c.x, c.z, h);
    if !f.ok {
        return;
    }
    let e = velocity_exponent();
    let vs = ldexp(particle_velocity(i), vec3<i32>(-e));
    let with_v = atomicLoad(&counters[0]) != 0u;
    let h2 = opaque(h * h);
    for (var z = f.lo.y; z <= f.hi.y; z++) {
        for (var x = f.lo.x; x <= f.hi.x; x++) {
            let p = pixel_centre(x, z);
            let ex = p.x - c.x;
            let ez = p.y - c.z;
            if opaque(ex * ex) + opaque(ez * ez) >= h2 {
                continue;
            }
            let pix = z * params.width + x;
            let d = key_depth(atomicLoad(&depth_keys[pix]));
            if !is_fluid(d) {
                continue;
            }
            let s = vec3<f32>(p.x, params.camera_y - d, p.y);
            let wt = velocity_weight(distance2(c, s), h);
            if wt > 0.0 {
                add_fixed(8u * pix, wt);
                if with_v {
                    add_fixed(8u * pix + 2u, wt * vs.x);
                    add_fixed(8u * pix + 4u, wt * vs.y);
                    add_fixed(8u * pix + 6u, wt * vs.z);
                }
            }
        }
    }
}

// Pass 3: the float depth (EMPTY where no fluid) and the mean velocity per pixel.
@compute @workgroup_size(64)
fn resolve_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.pixels {
        return;
    }
    depth_out[i] = key_depth(atomicLoad(&depth_keys[i]));
    let wsum = fixed_value(8u * i);
    var v = vec3<f32>(0.0);
    if wsum > 0.0 {
        let e = velocity_exponent();
        let m = vec3<f32>(fixed_value(8u * i + 2u), fixed_value(8u * i + 4u), fixed_value(8u * i + 6u));
        v = ldexp(m / wsum, vec3<i32>(e));
    }
    velocity_out[3u * i] = v.x;
    velocity_out[3u * i + 1u] = v.y;
    velocity_out[3u * i + 2u] = v.z;
}

// core::capture::peel_test over the active particles; counters[1] counts the peeled.
@compute @workgroup_size(64)
fn peel_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.particles || !(active_rw[i] > 0.5) {
        return;
    }
    let c = particle_position(i);
    let x = pixel_axis(c.x, params.width);
    let z = pixel_axis(c.z, params.height);
    let layer_depth = depth_out[z * params.width + x];
    // core::capture::particle_depth
    let pd = (params.camera_y - c.y) - params.radius;
    if !is_fluid(layer_depth) || pd - layer_depth <= params.lambda {
        active_rw[i] = 0.0;
        atomicAdd(&counters[1], 1u);
    }
}
