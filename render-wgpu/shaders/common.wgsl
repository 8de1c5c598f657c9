// Shared by every pass (prepended to each module): the camera (mirrors
// spindrift_render::camera::View, camera.rs), the empty-depth sentinel, the full-screen
// triangle, and the few vector helpers written out so that they round like glam's
// (`dot`, `normalize`, `lerp`, `cross`) rather than like a driver's builtins.

// camera.rs `View` (80 bytes; the Rust twin is `common::GpuView`).
struct View {
    eye: vec3<f32>,
    focal: f32,
    right: vec3<f32>,
    width: f32,
    up: vec3<f32>,
    height: f32,
    forward: vec3<f32>,
    _pad0: f32,
    centre: vec2<f32>,
    _pad1: vec2<f32>,
}

// splat::EMPTY (+∞ on the CPU): the depth of a pixel without liquid, and the opaque depth
// of the sky. A large finite sentinel, since WGSL has no infinity literal; every test is
// `z >= EMPTY` (empty) or `z < EMPTY` (set). Read-backs turn it into +∞ again.
const EMPTY: f32 = 1.0e30;
// ±∞ where the CPU starts a min/max search (background.rs `slab`, `trace`).
const BIG: f32 = 3.0e38;

// f32::is_finite: the exponent bits not all set (robust where a driver assumes no NaN).
fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// glam Vec3::dot.
fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return (a.x * b.x) + (a.y * b.y) + (a.z * b.z);
}

// glam Vec3::length.
fn length3(a: vec3<f32>) -> f32 {
    return sqrt(dot3(a, a));
}

// glam Vec3::normalize (times the reciprocal length).
fn normalize3(a: vec3<f32>) -> vec3<f32> {
    return a * (1.0 / length3(a));
}

// glam Vec3::normalize_or_zero.
fn normalize_or_zero(a: vec3<f32>) -> vec3<f32> {
    let rcp = 1.0 / length3(a);
    if is_finite(rcp) && rcp > 0.0 {
        return a * rcp;
    }
    return vec3<f32>(0.0);
}

// glam Vec3::lerp: `a·(1 − s) + b·s`.
fn lerp3(a: vec3<f32>, b: vec3<f32>, s: f32) -> vec3<f32> {
    return a * (1.0 - s) + b * s;
}

// glam Vec3::cross.
fn cross3(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
}

// camera.rs `Projected`.
struct Projected {
    x: f32,
    y: f32,
    z: f32,
}

// camera.rs `View::project`.
fn project(v: View, p: vec3<f32>) -> Projected {
    let d = p - v.eye;
    let z = dot3(d, v.forward);
    var inv = 0.0;
    if z > 1e-9 {
        inv = v.focal / z;
    }
    return Projected(v.centre.x + dot3(d, v.right) * inv, v.centre.y - dot3(d, v.up) * inv, z);
}

// camera.rs `View::ray`: the unit ray through pixel coordinates (x, y).
fn ray(v: View, x: f32, y: f32) -> vec3<f32> {
    return normalize3(v.forward * v.focal + v.right * (x - v.centre.x) - v.up * (y - v.centre.y));
}

// camera.rs `View::unproject`.
fn unproject(v: View, x: f32, y: f32, z: f32) -> vec3<f32> {
    let d = ray(v, x, y);
    return v.eye + d * (z / dot3(d, v.forward));
}

// camera.rs `View::pixels_per_unit`.
fn pixels_per_unit(v: View, z: f32) -> f32 {
    return v.focal / max(z, 1e-9);
}

// The full-screen triangle of every per-pixel pass: (−1, −1), (3, −1), (−1, 3) in clip
// space, so each pixel centre is shaded once (at `@builtin(position)` = (x + ½, y + ½),
// the CPU's `x as f32 + 0.5`).
fn fullscreen(i: u32) -> vec4<f32> {
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}
