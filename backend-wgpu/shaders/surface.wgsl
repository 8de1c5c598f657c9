// Surface features of one depth layer (twin of `core/src/surface.rs` and
// `backend-cpu/src/surface.rs`), one invocation per pixel. Appended to math.wgsl.

struct Params {
    width: u32,
    height: u32,
    // 1 when velocity and previous velocity are bound (x3), else 0.
    has_velocity: u32,
    invocations: u32,
    depth_scale: f32,
    pixel_size: f32,
    particle_diameter: f32,
    inv_v_ref: f32,
    one: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> depth: array<f32>;
@group(0) @binding(2) var<storage, read> q0: array<f32>;
@group(0) @binding(3) var<storage, read> q1: array<f32>;
@group(0) @binding(4) var<storage, read> q2: array<f32>;
@group(0) @binding(5) var<storage, read> vel: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> prev_vel: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> features: array<vec4<f32>>;

// core::guided::multiscale_detail
fn multiscale_detail(d: f32, q: vec3<f32>) -> f32 {
    return (abs(d - q.x) + abs(d - q.y) + abs(d - q.z)) / 3.0;
}

// core::surface::x1_detail
fn x1_detail(detail_normalised: f32, depth_scale: f32, particle_diameter: f32) -> f32 {
    return clamp_feature(detail_normalised * (depth_scale / particle_diameter));
}

// core::surface::mean_curvature; n[z][x] with the centre at n[1][1].
fn mean_curvature(n: array<array<f32, 3>, 3>, s: f32) -> f32 {
    let two = 2.0;
    let c = n[1][1];
    let hx = (n[1][2] - n[1][0]) / (two * s);
    let hz = (n[2][1] - n[0][1]) / (two * s);
    let hxx = (n[1][2] - two * c + n[1][0]) / (s * s);
    let hzz = (n[2][1] - two * c + n[0][1]) / (s * s);
    let hxz = (n[2][2] - n[2][0] - n[0][2] + n[0][0]) / (4.0 * s * s);
    let g2 = 1.0 + hx * hx + hz * hz;
    let num = (1.0 + hz * hz) * hxx - two * hx * hz * hxz + (1.0 + hx * hx) * hzz;
    return num / (two * g2 * sqrt(g2));
}

// core::surface::height_neighbourhood of q_2 (the finest guided output, q0 here): heights
// relative to the centre, a neighbour outside the image or without fluid taking the centre's
// value.
fn height_neighbourhood(x: u32, z: u32, depth_scale: f32) -> array<array<f32, 3>, 3> {
    let w = params.width;
    let h = params.height;
    let c = q0[z * w + x];
    var n: array<array<f32, 3>, 3>;
    for (var dz = 0u; dz < 3u; dz++) {
        for (var dx = 0u; dx < 3u; dx++) {
            let xx = i32(x) + i32(dx) - 1i;
            let zz = i32(z) + i32(dz) - 1i;
            var d = c;
            if xx >= 0i && zz >= 0i && u32(xx) < w && u32(zz) < h {
                let nd = q0[u32(zz) * w + u32(xx)];
                if is_fluid(nd) {
                    d = nd;
                }
            }
            n[dz][dx] = -(d - c) * depth_scale;
        }
    }
    return n;
}

// core::surface::x2_curvature
fn x2_curvature(n: array<array<f32, 3>, 3>, pixel_size: f32, particle_diameter: f32) -> f32 {
    return clamp_feature(abs(mean_curvature(n, pixel_size)) * particle_diameter);
}

// core::surface::x3_velocity_change
fn x3_velocity_change(v: vec4<f32>, prev: vec4<f32>, inv_v_ref: f32) -> f32 {
    if !(v.w > 0.0 && prev.w > 0.0) {
        return 0.0;
    }
    let dx = v.x - prev.x;
    let dy = v.y - prev.y;
    let dz = v.z - prev.z;
    return clamp_feature(sqrt(dx * dx + dy * dy + dz * dz) * inv_v_ref);
}

// core::surface::surface_features_at
fn surface_features_at(x: u32, z: u32) -> vec4<f32> {
    let i = z * params.width + x;
    let d = depth[i];
    if !is_fluid(d) {
        return vec4<f32>(0.0);
    }
    let detail = multiscale_detail(d, vec3<f32>(q0[i], q1[i], q2[i]));
    let x1 = x1_detail(detail, params.depth_scale, params.particle_diameter);
    // The curvature of q_2 rather than of the raw depth (see core::surface).
    let n = height_neighbourhood(x, z, params.depth_scale);
    let x2 = x2_curvature(n, params.pixel_size, params.particle_diameter);
    var x3 = 0.0;
    if params.has_velocity != 0u {
        x3 = x3_velocity_change(vel[i], prev_vel[i], params.inv_v_ref);
    }
    return vec4<f32>(x1, x2, x3, 1.0);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.invocations {
        return;
    }
    features[i] = surface_features_at(i % params.width, i / params.width);
}
