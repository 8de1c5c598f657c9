// Seeding decisions of diffuse particles (twin of `core/src/seeding.rs`' `seed_slot` and
// `core/src/rng.rs`), one invocation per (node, slot): the counter-based draws, the column
// interpolation of y_All and v_f, the acceptance test against the largest emission scale,
// and the candidate's position and velocity. Appended to math.wgsl.

struct Params {
    width: u32,
    nodes: u32,
    layers: u32,
    n_seed: u32,
    seed: u32,
    step: u32,
    origin_x: f32,
    origin_z: f32,
    pixel_size: f32,
    camera_y: f32,
    p_unit: f32,
    y_min: f32,
    max_emission_scale: f32,
    pad: f32,
    jitter: f32,
    one: f32,
    gate_lo2: f32,
    gate_inv_span: f32,
    max_gap: f32,
    pad1: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Layer k's pixel i at k·nodes + i (velocity: 3 floats per pixel, at 3·(k·nodes + i)).
@group(0) @binding(1) var<storage, read> depths: array<f32>;
@group(0) @binding(2) var<storage, read> ys: array<f32>;
@group(0) @binding(3) var<storage, read> velocities: array<f32>;
// Per slot, 4 vec4: (state, u, p, saturated), (position, 0), (velocity, 0),
// (fluid velocity, 0); state 0: not drawn (no fluid or still water), 1: rejected,
// 2: candidate (u < p·max e_c).
@group(0) @binding(4) var<storage, read_write> slots: array<vec4<f32>>;
// [0]: candidates, [1]: saturated slots.
@group(0) @binding(5) var<storage, read_write> counts: array<atomic<u32>>;

const MAX_LAYERS: u32 = 8u;

// ---- core::rng ----------------------------------------------------------------------

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn rng_hash(seed: u32, frame: u32, node: u32, index: u32) -> u32 {
    var h = pcg(seed ^ 0x9e3779b9u);
    h = pcg(h ^ frame);
    h = pcg(h ^ node);
    return pcg(h ^ index);
}

// core::rng::uniform of core::seeding::slot_counter(seed, step, node, slot, k).
fn draw(node: u32, slot: u32, k: u32) -> f32 {
    let h = rng_hash(params.seed, params.step, node, slot * 8u + k);
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

// ---- core::seeding ------------------------------------------------------------------

struct Column {
    depth: array<f32, MAX_LAYERS>,
    y: array<f32, MAX_LAYERS>,
    velocity: array<vec3<f32>, MAX_LAYERS>,
    layers: u32,
}

fn is_finite(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

// core::seeding::column_may_emit
fn column_may_emit(node: u32) -> bool {
    for (var k = 0u; k < params.layers; k++) {
        let i = k * params.nodes + node;
        if !is_fluid(depths[i]) {
            return false;
        }
        let y = ys[i];
        if is_finite(y) && clamp01(y) > params.y_min {
            return true;
        }
    }
    return false;
}

// The invocation's column (private, so that the helpers below do not copy it).
var<private> c: Column;

// core::seeding::Column::gather, into `c`.
fn gather(node: u32) {
    c.layers = 0u;
    for (var k = 0u; k < params.layers; k++) {
        let i = k * params.nodes + node;
        let d = depths[i];
        if !is_fluid(d) {
            break;
        }
        let l = c.layers;
        c.depth[l] = d;
        let y = ys[i];
        c.y[l] = select(0.0, clamp01(y), is_finite(y));
        let v = vec3<f32>(velocities[3u * i], velocities[3u * i + 1u], velocities[3u * i + 2u]);
        if is_finite(v.x) && is_finite(v.y) && is_finite(v.z) {
            c.velocity[l] = v;
        } else {
            c.velocity[l] = vec3<f32>(0.0);
        }
        c.layers += 1u;
    }
}

// core::level::interpolate_column over the column `c`.
fn y_at(d: f32) -> f32 {
    if d <= c.depth[0] {
        return c.y[0];
    }
    for (var l = 1u; l < c.layers; l++) {
        if d <= c.depth[l] {
            let dp = c.depth[l - 1u];
            let yp = c.y[l - 1u];
            let span = c.depth[l] - dp;
            var t = 1.0;
            if span > 0.0 {
                t = (d - dp) / span;
            }
            return yp + opaque((c.y[l] - yp) * clamp(t, 0.0, 1.0));
        }
    }
    return c.y[c.layers - 1u];
}

// core::seeding::Column::lerp_weights → (a, b, t) as a vec3 of (f32(a), f32(b), t).
fn lerp_weights(d: f32) -> vec3<f32> {
    if d <= c.depth[0] {
        return vec3<f32>(0.0, 0.0, 0.0);
    }
    for (var l = 1u; l < c.layers; l++) {
        if d <= c.depth[l] {
            let span = c.depth[l] - c.depth[l - 1u];
            var t = 1.0;
            if span > 0.0 {
                t = (d - c.depth[l - 1u]) / span;
            }
            return vec3<f32>(f32(l - 1u), f32(l), clamp(t, 0.0, 1.0));
        }
    }
    let n = f32(c.layers - 1u);
    return vec3<f32>(n, n, 0.0);
}

// core::seeding::Column::velocity_at
fn velocity_at(d: f32) -> vec3<f32> {
    let w = lerp_weights(d);
    let va = c.velocity[u32(w.x)];
    let vb = c.velocity[u32(w.y)];
    let dv = (vb - va) * w.z;
    return va + vec3<f32>(opaque(dv.x), opaque(dv.y), opaque(dv.z));
}

// core::seeding::emission_ramp
fn emission_ramp(y: f32, y_min: f32) -> f32 {
    return clamp01((y - y_min) / (1.0 - y_min));
}

// core::seeding::kinetic_gate
fn kinetic_gate(v: vec3<f32>) -> f32 {
    if !(params.gate_inv_span > 0.0) {
        return 1.0;
    }
    let v2 = opaque(opaque(v.x * v.x) + opaque(v.y * v.y)) + opaque(v.z * v.z);
    return clamp01(opaque(v2 - params.gate_lo2) * params.gate_inv_span);
}

@compute @workgroup_size(64)
fn seed_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.nodes * params.n_seed {
        return;
    }
    let node = i / params.n_seed;
    let slot = i % params.n_seed;
    var out: array<vec4<f32>, 4>;
    for (var k = 0u; k < 4u; k++) {
        out[k] = vec4<f32>(0.0);
    }
    if column_may_emit(node) {
        gather(node);
        // core::seeding::seed_slot
        let u = draw(node, slot, 0u);
        let top = c.depth[0];
        let bottom = c.depth[c.layers - 1u] + params.pad;
        let d = top + opaque((bottom - top) * draw(node, slot, 1u));
        let v_f = velocity_at(d);
        let above = u32(lerp_weights(d).x);
        var p = opaque(params.p_unit * emission_ramp(y_at(d), params.y_min)) * kinetic_gate(v_f);
        if opaque(d - c.depth[above]) > params.max_gap {
            p = 0.0; // in the air between two layers
        }
        let pm = p * params.max_emission_scale;
        let saturated = pm >= 1.0;
        // `pm` NaN compares false: rejected, as in the core.
        let accepted = u < pm;
        out[0] = vec4<f32>(select(1.0, 2.0, accepted), u, p, select(0.0, 1.0, saturated));
        if saturated {
            atomicAdd(&counts[1], 1u);
        }
        if accepted {
            atomicAdd(&counts[0], 1u);
            let w = params.width;
            let fi = f32(node % w);
            let fj = f32(node / w);
            let s = params.pixel_size;
            out[1] = vec4<f32>(
                params.origin_x + opaque((fi + draw(node, slot, 2u)) * s),
                params.camera_y - d,
                params.origin_z + opaque((fj + draw(node, slot, 3u)) * s),
                0.0,
            );
            let j = vec3<f32>(
                opaque(params.jitter * (2.0 * draw(node, slot, 4u) - 1.0)),
                opaque(params.jitter * (2.0 * draw(node, slot, 5u) - 1.0)),
                opaque(params.jitter * (2.0 * draw(node, slot, 6u) - 1.0)),
            );
            out[2] = vec4<f32>(v_f + j, 0.0);
            out[3] = vec4<f32>(v_f, 0.0);
        }
    }
    for (var k = 0u; k < 4u; k++) {
        slots[4u * i + k] = out[k];
    }
}
