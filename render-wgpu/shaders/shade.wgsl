// shade.rs as a full-screen pass: normals from the smoothed depth (central differences,
// one-sided at discontinuities), Schlick–Fresnel mix of the reflected sky and the
// refracted background (offset lookup), Beer–Lambert absorption, deep colour, the sun's
// highlight. Writes the linear colour (Rgba32Float). Needs common.wgsl and optics.wgsl.

// Rust twin: shade::Params (112 bytes).
struct Params {
    view: View,
    // Look::absorption.
    absorption: vec3<f32>,
    d_p: f32,
    // Look::deep_color.
    deep_color: vec3<f32>,
    // `look.refraction * h`.
    k_refr: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// The smoothed liquid depth.
@group(0) @binding(1) var depth: texture_2d<f32>;
// The blurred thickness.
@group(0) @binding(2) var thickness: texture_2d<f32>;
// The background: rgb colour, a = opaque depth.
@group(0) @binding(3) var background: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen(i);
}

// The world point of pixel (x, y) at depth z (`p` in `normal_at`).
fn point_at(x: i32, y: i32, z: f32) -> vec3<f32> {
    return unproject(params.view, f32(x) + 0.5, f32(y) + 0.5, z);
}

// A one-sided difference of `normal_at` (`side`): `ok` false for None.
struct Side {
    d: vec3<f32>,
    ok: bool,
}

// The `side` closure of shade.rs `normal_at`.
fn side(x: i32, y: i32, z: f32, c: vec3<f32>, dx: i32, dy: i32, max_step: f32) -> Side {
    let xx = x + dx;
    let yy = y + dy;
    if xx < 0 || yy < 0 || xx >= i32(params.view.width) || yy >= i32(params.view.height) {
        return Side(vec3<f32>(0.0), false);
    }
    let zq = textureLoad(depth, vec2<i32>(xx, yy), 0).r;
    let step = abs(zq - z);
    if zq < EMPTY && step <= max_step {
        return Side((point_at(xx, yy, zq) - c) * f32(dx + dy), true);
    }
    return Side(vec3<f32>(0.0), false);
}

// The `pick` closure of `normal_at`.
fn pick(a: Side, b: Side) -> Side {
    if a.ok && b.ok {
        return Side(0.5 * (a.d + b.d), true);
    }
    if a.ok {
        return a;
    }
    return b;
}

// shade.rs `normal_at` (the pixel has liquid); `ok` false for None.
fn normal_at(x: i32, y: i32, max_step: f32) -> Side {
    let z = textureLoad(depth, vec2<i32>(x, y), 0).r;
    let c = point_at(x, y, z);
    let ddx = pick(side(x, y, z, c, 1, 0, max_step), side(x, y, z, c, -1, 0, max_step));
    if !ddx.ok {
        return ddx;
    }
    let ddy = pick(side(x, y, z, c, 0, 1, max_step), side(x, y, z, c, 0, -1, max_step));
    if !ddy.ok {
        return ddy;
    }
    let n = normalize_or_zero(cross3(ddy.d, ddx.d));
    let v = ray(params.view, f32(x) + 0.5, f32(y) + 0.5);
    if all(n == vec3<f32>(0.0)) {
        return Side(n, false);
    }
    if dot3(n, v) > 0.0 {
        return Side(-n, true);
    }
    return Side(n, true);
}

// shade.rs `sample`: bilinear lookup of the background colour at pixel coordinates.
fn sample_bg(x: f32, y: f32) -> vec3<f32> {
    let w = u32(params.view.width);
    let h = u32(params.view.height);
    let fx = clamp(x - 0.5, 0.0, f32(w - 1u));
    let fy = clamp(y - 0.5, 0.0, f32(h - 1u));
    let x0 = u32(fx);
    let y0 = u32(fy);
    let x1 = min(x0 + 1u, w - 1u);
    let y1 = min(y0 + 1u, h - 1u);
    let u = fx - f32(x0);
    let v = fy - f32(y0);
    let a = lerp3(textureLoad(background, vec2<u32>(x0, y0), 0).rgb, textureLoad(background, vec2<u32>(x1, y0), 0).rgb, u);
    let b = lerp3(textureLoad(background, vec2<u32>(x0, y1), 0).rgb, textureLoad(background, vec2<u32>(x1, y1), 0).rgb, u);
    return lerp3(a, b, v);
}

// shade.rs `shade_liquid`.
fn shade_liquid(view_dir: vec3<f32>, normal: vec3<f32>, t_liquid: f32, bg: vec3<f32>) -> vec3<f32> {
    let cos_t = clamp(-dot3(view_dir, normal), 0.0, 1.0);
    let f = fresnel_schlick(WATER_F0, cos_t);
    let t = beer_lambert(params.absorption, t_liquid);
    let refracted = bg * t + params.deep_color * (vec3<f32>(1.0) - t);
    let reflected = sky(reflect_dir(view_dir, normal));
    let spec = 4.0 * sun_specular(view_dir, normal, 600.0);
    return (1.0 - f) * refracted + f * reflected + vec3<f32>(spec);
}

// shade.rs `shade` at one pixel.
@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let x = i32(pos.x);
    let y = i32(pos.y);
    let bg = textureLoad(background, vec2<i32>(x, y), 0);
    let z = textureLoad(depth, vec2<i32>(x, y), 0).r;
    if z >= EMPTY || z >= bg.a + params.d_p {
        return vec4<f32>(bg.rgb, 1.0);
    }
    let v = ray(params.view, pos.x, pos.y);
    let nn = normal_at(x, y, 2.0 * params.d_p);
    var n = -v;
    if nn.ok {
        n = nn.d;
    }
    let t = textureLoad(thickness, vec2<i32>(x, y), 0).r;
    // Screen-space refraction: the background seen through, displaced along the normal's
    // screen projection in proportion to the thickness.
    let off = params.k_refr * min(t, 0.5);
    let seen = sample_bg(pos.x - off * dot3(n, params.view.right), pos.y + off * dot3(n, params.view.up));
    return vec4<f32>(shade_liquid(v, n, t, seen), 1.0);
}
