// smooth.rs as full-screen passes: `fs_narrow_range` is one 1-D pass of the narrow-range
// depth filter (`pass`; horizontal or vertical by `params.horizontal`, ping-ponged
// between two R32Float targets for `iterations` × (horizontal, vertical)), `fs_blur` one
// 1-D pass of `blur_thickness` (the vertical one masked by the raw depth). The Gaussian
// weights are the CPU's, computed in Rust and read from a storage buffer. Needs
// common.wgsl.

// Rust twin: smooth::Params (112 bytes).
struct Params {
    view: View,
    // NarrowRange::radius (world units).
    radius: f32,
    // NarrowRange::range μ (world units).
    range: f32,
    // NarrowRange::max_px.
    max_px: u32,
    // 1: along rows; 0: along columns.
    horizontal: u32,
    // The thickness blur's half-width r = ⌈2σ⌉ (pixels).
    blur_r: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// The pass's input (depth or thickness).
@group(0) @binding(1) var src: texture_2d<f32>;
// Narrow range: `weights_by_r` flattened (row r from r(r+1)/2, r + 1 entries); blur: the
// normalised `wts` (r + 1 entries).
@group(0) @binding(2) var<storage, read> weights: array<f32>;
// The raw splatted depth (`blur_thickness`'s `depth`: the mask of the vertical pass).
@group(0) @binding(3) var mask: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen(i);
}

// `src` at pixel c + s along the pass (inside the image).
fn load_at(c: vec2<i32>, s: i32) -> f32 {
    var p = c;
    if params.horizontal != 0u {
        p.x += s;
    } else {
        p.y += s;
    }
    return textureLoad(src, p, 0).r;
}

// smooth.rs `at_edge`: whether offset `s` from c leaves the image.
fn at_edge(c: vec2<i32>, s: i32) -> bool {
    var i = c.y;
    var n = i32(params.view.height);
    if params.horizontal != 0u {
        i = c.x;
        n = i32(params.view.width);
    }
    return i + s < 0 || i + s >= n;
}

// The `at` closure of `pass`: the depth at offset s, EMPTY for None (outside the image or
// no liquid).
fn at(c: vec2<i32>, s: i32) -> f32 {
    if at_edge(c, s) {
        return EMPTY;
    }
    let z = load_at(c, s);
    if z >= EMPTY {
        return EMPTY;
    }
    return z;
}

// f32::round for x ≥ 0 (half away from zero; WGSL's round is half to even).
fn round_half_up(x: f32) -> f32 {
    let t = floor(x);
    if x - t >= 0.5 {
        return t + 1.0;
    }
    return t;
}

// The `near` closure of `pass`: a sample within 2μ of z_p.
fn near(z: f32, zp: f32) -> bool {
    return z < EMPTY && abs(z - zp) < 2.0 * params.range;
}

// smooth.rs `pass` at one pixel.
@fragment
fn fs_narrow_range(@builtin(position) pos: vec4<f32>) -> @location(0) f32 {
    let c = vec2<i32>(pos.xy);
    let zp = textureLoad(src, c, 0).r;
    if zp >= EMPTY {
        return EMPTY;
    }
    let rf = min(round_half_up(params.radius * pixels_per_unit(params.view, zp)), f32(params.max_px));
    let r = u32(rf);
    if r == 0u {
        return zp;
    }
    let base = r * (r + 1u) / 2u; // weights_by_r[r]
    // The local slope along the pass (a central difference over ±2 pixels, one-sided next
    // to a discontinuity).
    let a = at(c, 2);
    let b = at(c, -2);
    var g = 0.0;
    if near(a, zp) && near(b, zp) {
        g = (a - b) / 4.0;
    } else if near(a, zp) {
        g = (a - zp) / 2.0;
    } else if near(b, zp) {
        g = (zp - b) / 2.0;
    }
    var sw = weights[base];
    var sr = 0.0;
    for (var i = 1u; i <= r; i++) {
        let wt = weights[base + i];
        for (var k = 0; k < 2; k++) {
            var s = i32(i);
            if k == 0 {
                s = -s;
            }
            let zq = at(c, s);
            var res: f32;
            if zq < EMPTY {
                res = zq - (zp + g * f32(s));
            } else if at_edge(c, s) {
                continue;
            } else {
                res = params.range; // no liquid: as a surface behind
            }
            if res < -params.range {
                continue; // a surface in front
            }
            sw += wt;
            sr += wt * min(res, params.range);
        }
    }
    return zp + sr / sw;
}

// One pass of smooth.rs `blur_thickness` at one pixel (the vertical pass keeps the result
// only where the raw depth has liquid).
@fragment
fn fs_blur(@builtin(position) pos: vec4<f32>) -> @location(0) f32 {
    let c = vec2<i32>(pos.xy);
    if params.horizontal == 0u && textureLoad(mask, c, 0).r >= EMPTY {
        return 0.0;
    }
    var i0 = c.y;
    var n = i32(params.view.height);
    if params.horizontal != 0u {
        i0 = c.x;
        n = i32(params.view.width);
    }
    var s = weights[0] * textureLoad(src, c, 0).r;
    for (var i = 1u; i <= params.blur_r; i++) {
        let wt = weights[i];
        let d = i32(i);
        if i0 >= d {
            s += wt * load_at(c, -d);
        }
        if i0 + d < n {
            s += wt * load_at(c, d);
        }
    }
    return s;
}
