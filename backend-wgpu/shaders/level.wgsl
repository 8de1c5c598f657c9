// Level features across peeled layers and the final blend (twin of `core/src/level.rs` and
// `backend-cpu/src/level.rs`; eq. 13–14), one invocation per pixel. Appended to math.wgsl.
// The layers' buffers are packed one after another (layer k at k·pixels) by the host, so a
// kernel binds one depth and one velocity buffer whatever #D is.

struct Params {
    pixels: u32,
    layer: u32,
    layers: u32,
    // Number of velocity layers: `layers` when velocities are given, else 0.
    vel_layers: u32,
    depth_scale: f32,
    particle_diameter: f32,
    lambda: f32,
    inv_v_ref: f32,
    // Blend: 1 when (y2, level features) are bound, else 0.
    has_level: u32,
    omega1: f32,
    omega2: f32,
    one: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> depths: array<f32>;
@group(0) @binding(2) var<storage, read> vels: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> features: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> y1: array<f32>;
@group(0) @binding(5) var<storage, read> y2: array<f32>;
@group(0) @binding(6) var<storage, read> level: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> y: array<f32>;

// The speed difference |a − b| (halved for the central form) where both have a velocity.
fn diff(a: vec4<f32>, b: vec4<f32>, half: bool) -> f32 {
    if a.w > 0.0 && b.w > 0.0 {
        let dx = a.x - b.x;
        let dy = a.y - b.y;
        let dz = a.z - b.z;
        let m = sqrt(dx * dx + dy * dy + dz * dz);
        if half {
            return 0.5 * m;
        }
        return m;
    }
    return 0.0;
}

// World depth of layer k at pixel i, rounded as the CPU rounds it (`opaque`: a fused
// multiply-add into the differences below would round differently).
fn w(k: u32, i: u32) -> f32 {
    return opaque(depths[k * params.pixels + i] * params.depth_scale);
}

// core::level::level_features_at for pixel i: depth[k] = depths[k·pixels + i].
fn level_features_at(l: u32, i: u32) -> vec4<f32> {
    let n = params.layers;
    let np = params.pixels;
    if l == 0u || l >= n || !is_fluid(depths[l * np + i]) || !is_fluid(depths[(l - 1u) * np + i]) {
        return vec4<f32>(0.0);
    }
    let inv_dp = 1.0 / params.particle_diameter;
    let x1 = clamp_feature(abs((w(l, i) - w(l - 1u, i)) - params.lambda) * inv_dp);
    let has_next = l + 1u < n && is_fluid(depths[(l + 1u) * np + i]);
    var g2d = 0.0;
    if has_next {
        // eq. 13, differences first so large absolute depths cancel exactly.
        g2d = (w(l + 1u, i) - w(l, i)) - (w(l, i) - w(l - 1u, i));
    } else if l >= 2u && is_fluid(depths[(l - 2u) * np + i]) {
        g2d = (w(l, i) - w(l - 1u, i)) - (w(l - 1u, i) - w(l - 2u, i));
    }
    let x2 = clamp_feature(abs(g2d) * inv_dp);
    let nv = params.vel_layers;
    var gv = 0.0;
    if has_next && l + 1u < nv {
        gv = diff(vels[(l + 1u) * np + i], vels[(l - 1u) * np + i], true); // eq. 14
    } else if l < nv {
        gv = diff(vels[l * np + i], vels[(l - 1u) * np + i], false);
    }
    let x3 = clamp_feature(gv * params.inv_v_ref);
    return vec4<f32>(x1, x2, x3, 1.0);
}

// core::level::blend
fn blend(l: u32, y1v: f32, y2v: f32, level_valid: bool, omega1: f32, omega2: f32) -> f32 {
    var v = y1v;
    if !(l == 0u || !level_valid) {
        v = omega1 * y1v + omega2 * y2v;
    }
    return clamp01(v);
}

@compute @workgroup_size(64)
fn features_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.pixels {
        return;
    }
    features[i] = level_features_at(params.layer, i);
}

@compute @workgroup_size(64)
fn blend_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.pixels {
        return;
    }
    if params.has_level != 0u {
        y[i] = blend(params.layer, y1[i], y2[i], level[i].w > 0.0, params.omega1, params.omega2);
    } else {
        y[i] = blend(0u, y1[i], 0.0, false, params.omega1, params.omega2);
    }
}
