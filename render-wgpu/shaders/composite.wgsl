// The composite pass of renderer.rs as a full-screen pass: whitewater.rs `composite`
// (bubbles, then foam, then spray over the liquid) and the 8-bit sRGB conversion of
// optics.rs `SrgbTable::get` (the shoulder, the table's 4096 steps, `encode`), computed
// here rather than looked up. Writes the bytes to an Rgba8Unorm target (not *Srgb: the
// bytes are the CPU table's). Needs common.wgsl.

// The shaded colour (linear).
@group(0) @binding(0) var color: texture_2d<f32>;
// The whitewater densities (r spray, g foam, b bubble).
@group(0) @binding(1) var density: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen(i);
}

// optics.rs `shoulder`.
fn shoulder(x_in: f32) -> f32 {
    var x = 0.0;
    if is_finite(x_in) {
        x = max(x_in, 0.0);
    }
    if x > 0.8 {
        return min(0.8 + 0.2 * (1.0 - exp(-(x - 0.8) / 0.2)), 1.0);
    }
    return x;
}

// optics.rs `encode`: the 8-bit value (as f32) of a shouldered linear value.
fn encode(x: f32) -> f32 {
    var s: f32;
    if x <= 0.0031308 {
        s = 12.92 * x;
    } else {
        s = 1.055 * pow(x, 1.0 / 2.4) - 0.055;
    }
    return floor(clamp(s * 255.0 + 0.5, 0.0, 255.0));
}

// optics.rs `SrgbTable::get`: the entry `(shoulder(x)·4096 + ½) as usize` (at most 4096)
// of the table `encode(i / 4096)`.
fn srgb8(x: f32) -> f32 {
    let i = min(floor(shoulder(x) * 4096.0 + 0.5), 4096.0);
    return encode(i / 4096.0);
}

// whitewater.rs `COLORS`.
const SPRAY: vec3<f32> = vec3<f32>(1.1, 1.1, 1.1);
const FOAM: vec3<f32> = vec3<f32>(0.9, 0.93, 0.95);
const BUBBLE: vec3<f32> = vec3<f32>(0.8, 0.9, 1.0);

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(pos.xy);
    var c = textureLoad(color, p, 0).rgb;
    let d = textureLoad(density, p, 0);
    // whitewater.rs `composite`: for k in [2, 1, 0].
    c = lerp3(c, BUBBLE, 1.0 - exp(-d.z));
    c = lerp3(c, FOAM, 1.0 - exp(-d.y));
    c = lerp3(c, SPRAY, 1.0 - exp(-d.x));
    return vec4<f32>(srgb8(c.x) / 255.0, srgb8(c.y) / 255.0, srgb8(c.z) / 255.0, 1.0);
}
