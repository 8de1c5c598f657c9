// spindrift_core::optics (re-exported by render/src/optics.rs), line for line: Fresnel, Beer–Lambert, the procedural sky, the sun.

// optics::WATER_F0.
const WATER_F0: f32 = 0.02;

// optics::fresnel_schlick.
fn fresnel_schlick(f0: f32, cos_theta: f32) -> f32 {
    let c = 1.0 - clamp(cos_theta, 0.0, 1.0);
    let c2 = c * c;
    return f0 + (1.0 - f0) * c2 * c2 * c;
}

// optics::beer_lambert.
fn beer_lambert(sigma: vec3<f32>, thickness: f32) -> vec3<f32> {
    let d = max(thickness, 0.0);
    return vec3<f32>(exp(-sigma.x * d), exp(-sigma.y * d), exp(-sigma.z * d));
}

// optics::reflect.
fn reflect_dir(d: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return d - 2.0 * dot3(d, n) * n;
}

// optics::sun_direction.
fn sun_direction() -> vec3<f32> {
    return normalize3(vec3<f32>(0.45, 0.8, 0.35));
}

// optics::sky. (`up.powf(0.5)` is `sqrt(up)`: glibc's powf is correctly rounded there,
// while a GPU `pow` is exp2(log2) and less exact.)
fn sky(d: vec3<f32>) -> vec3<f32> {
    let up = d.y;
    var base: vec3<f32>;
    if up >= 0.0 {
        let t = sqrt(up);
        base = lerp3(vec3<f32>(0.85, 0.9, 0.97), vec3<f32>(0.25, 0.45, 0.85), t);
    } else {
        base = lerp3(vec3<f32>(0.55, 0.55, 0.56), vec3<f32>(0.3, 0.3, 0.32), min(-up, 1.0));
    }
    let s = max(dot3(d, sun_direction()), 0.0);
    var s64 = s;
    for (var i = 0; i < 6; i++) {
        s64 *= s64; // s⁶⁴ by squaring
    }
    var s2048 = s64;
    for (var i = 0; i < 5; i++) {
        s2048 *= s2048;
    }
    return base + vec3<f32>(1.0, 0.95, 0.85) * (0.35 * s64 + 12.0 * s2048);
}

// optics::sun_specular.
fn sun_specular(v: vec3<f32>, n: vec3<f32>, shininess: f32) -> f32 {
    let h = normalize_or_zero(sun_direction() - v);
    let c = max(dot3(n, h), 0.0);
    if c <= 0.0 {
        return 0.0; // powf(0, s) = 0 (a GPU pow is undefined at 0)
    }
    return pow(c, shininess);
}
