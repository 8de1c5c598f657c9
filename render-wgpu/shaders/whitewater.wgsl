// whitewater.rs: spray, foam and bubble sprites as instanced screen-aligned quads
// (6 vertices per instance, pulled from a storage buffer), depth-tested in the fragment
// shader against the opaque depth and the smoothed liquid depth exactly as
// `splat_diffuse`, each class's density added (additive blending) into its channel of an
// Rgba32Float target (r spray, g foam, b bubble). Needs common.wgsl, raster.wgsl and
// optics.wgsl.

// Rust twin: whitewater::Params (128 bytes).
struct Params {
    view: View,
    // Look::diffuse_size (in d_p) per class.
    sizes: vec3<f32>,
    d_p: f32,
    // Look::diffuse_strength per class.
    strength: vec3<f32>,
    _pad0: f32,
    // Look::absorption.
    absorption: vec3<f32>,
    _pad1: f32,
}

// scene::DiffusePoint (Rust twin: whitewater::GpuDiffuse).
struct Diffuse {
    position: vec3<f32>,
    kind: u32, // the class code (`class` is a WGSL keyword)
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> diffuse: array<Diffuse>;
// The background: a = opaque depth (DepthTest::opaque).
@group(0) @binding(2) var background: texture_2d<f32>;
// The smoothed liquid depth (DepthTest::liquid).
@group(0) @binding(3) var liquid: texture_2d<f32>;
// The blurred thickness (DepthTest::thickness).
@group(0) @binding(4) var thickness: texture_2d<f32>;

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    // Splat x, y, r_px, z.
    @location(0) @interpolate(flat) disc: vec4<f32>,
    // The class code (Splat::tag).
    @location(1) @interpolate(flat) kind: u32,
    // `s.weight * look.diffuse_strength[c]`.
    @location(2) @interpolate(flat) area: f32,
}

// renderer.rs `project_all(view, &pos, 0.75, |i| (0.5 * sizes[c] * d_p, c))`, one
// particle per instance, and the sprite's `area`.
@vertex
fn vs_main(@builtin(vertex_index) vi: u32, @builtin(instance_index) ii: u32) -> VsOut {
    let d = diffuse[ii];
    let c = min(d.kind, 2u);
    let r = 0.5 * params.sizes[c] * params.d_p;
    let s = project_sphere(params.view, d.position, r, 0.75);
    var out: VsOut;
    out.pos = quad_corner(params.view, s, vi);
    out.disc = vec4<f32>(s.x, s.y, s.r_px, s.z);
    out.kind = c;
    // Sub-pixel sprites are drawn at the minimum size with their weight scaled by the area
    // ratio, so small particles keep their share of light.
    out.area = s.weight * params.strength[c];
    return out;
}

// whitewater.rs `profile`: the radial profile of a class's sprite.
fn profile(kind: u32, q: f32) -> f32 {
    if kind == 0u {
        return sqrt(1.0 - q); // spray: a lit droplet
    }
    if kind == 1u {
        return exp(-3.0 * q) - exp(-3.0); // foam: a soft Gaussian blob
    }
    return 0.4 + 0.6 * q; // bubble: a brighter rim
}

// The body of `splat_diffuse`'s closure at one pixel.
@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let q = disc_q(in.pos.xy, in.disc.x, in.disc.y, in.disc.z);
    if !(q < 1.0) {
        discard;
    }
    let k = vec2<i32>(in.pos.xy);
    let z = in.disc.w;
    if z > textureLoad(background, k, 0).a {
        discard;
    }
    let zl = textureLoad(liquid, k, 0).r;
    var tol = 0.5 * params.d_p;
    if in.kind == 2u {
        tol = 0.0;
    }
    var vis = 1.0;
    if zl < EMPTY && z > zl + tol {
        let through = max(min(z - zl, textureLoad(thickness, k, 0).r), 0.0);
        let t = beer_lambert(params.absorption, through);
        vis = dot3(t, vec3<f32>(1.0 / 3.0));
    }
    let v = in.area * profile(in.kind, q) * vis;
    var out = vec4<f32>(0.0);
    out[in.kind] = v;
    return out;
}
