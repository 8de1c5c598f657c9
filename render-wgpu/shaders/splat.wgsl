// splat.rs: the fluid particles as instanced screen-aligned quads (6 vertices per
// instance, positions pulled from a storage buffer), each fragment inside the disc taking
// the sphere's front depth `z_c − r·√(1 − q)` and its chord `2r·√(1 − q)`. Two draws of
// the same quads: `fs_depth` writes the depth to an R32Float target and, scaled into
// [0, 1), to the hardware depth buffer (compare Less: the nearest wins, as the CPU's
// `if z < dband[k]`); `fs_thickness` adds the chord into another R32Float target
// (additive blending, no depth test: every sphere in front of the opaque background
// counts). Needs common.wgsl and raster.wgsl.

// Rust twin: splat::Params (96 bytes).
struct Params {
    view: View,
    // 2⁻ᵏ with 2ᵏ beyond every particle's distance: `z · inv_far` is exact and in [0, 1),
    // so the depth buffer orders fragments exactly as their f32 depths.
    inv_far: f32,
    // The particle radius ½ d_p.
    radius: f32,
    _pad0: f32,
    _pad1: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Positions, three f32 per particle (the `[[f32; 3]]` of the frame as is).
@group(0) @binding(1) var<storage, read> fluid: array<f32>;
// The background: rgb colour, a = opaque depth.
@group(0) @binding(2) var background: texture_2d<f32>;

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    // Splat x, y, r_px, z.
    @location(0) @interpolate(flat) disc: vec4<f32>,
    // Splat r (world radius).
    @location(1) @interpolate(flat) r: f32,
}

// renderer.rs `project_all(view, frame.fluid, 0.5, |_| (r, 0))`, one particle per
// instance.
@vertex
fn vs_main(@builtin(vertex_index) vi: u32, @builtin(instance_index) ii: u32) -> VsOut {
    let p = vec3<f32>(fluid[3u * ii], fluid[3u * ii + 1u], fluid[3u * ii + 2u]);
    let s = project_sphere(params.view, p, params.radius, 0.5);
    var out: VsOut;
    out.pos = quad_corner(params.view, s, vi);
    out.disc = vec4<f32>(s.x, s.y, s.r_px, s.z);
    out.r = s.r;
    return out;
}

// The body of splat.rs `splat_fluid`'s closure at one pixel: (h, z), or h < 0 where the
// pixel centre is outside the disc or the sphere's front lies behind the background.
fn front(in: VsOut) -> vec2<f32> {
    let q = disc_q(in.pos.xy, in.disc.x, in.disc.y, in.disc.z);
    if !(q < 1.0) {
        return vec2<f32>(-1.0, 0.0);
    }
    let h = in.r * sqrt(1.0 - q);
    let z = in.disc.w - h;
    let bg = textureLoad(background, vec2<i32>(in.pos.xy), 0).a;
    if !(z < bg) {
        return vec2<f32>(-1.0, 0.0);
    }
    return vec2<f32>(h, z);
}

struct DepthOut {
    @location(0) z: f32,
    @builtin(frag_depth) depth: f32,
}

// `if z < dband[k] { dband[k] = z }`: the depth test keeps the nearest.
@fragment
fn fs_depth(in: VsOut) -> DepthOut {
    let f = front(in);
    if f.x < 0.0 {
        discard;
    }
    var out: DepthOut;
    out.z = f.y;
    out.depth = f.y * params.inv_far;
    return out;
}

// `tband[k] += 2.0 * h` (additive blending).
@fragment
fn fs_thickness(in: VsOut) -> @location(0) f32 {
    let f = front(in);
    if f.x < 0.0 {
        discard;
    }
    return 2.0 * f.x;
}
