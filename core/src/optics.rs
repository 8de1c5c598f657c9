//! The renderer's shared math (`spindrift-render` on the CPU, `spindrift-render-wgpu`'s
//! WGSL line for line): Fresnel, Beer–Lambert, the procedural sky, the sun's highlight,
//! the whitewater sprite profiles and the tone curve to 8-bit sRGB. Pure per-pixel
//! functions, `no_std`, libm for the transcendental functions as everywhere in the core.

use glam::Vec3;

/// Reflectance of water at normal incidence, ((n₁ − n₂)/(n₁ + n₂))² with n = 1.333.
pub const WATER_F0: f32 = 0.02;

/// Schlick's approximation of the Fresnel reflectance: `F0 + (1 − F0)(1 − cos θ)⁵`,
/// `cos_theta` the cosine between the view direction and the normal (clamped to [0, 1]).
pub fn fresnel_schlick(f0: f32, cos_theta: f32) -> f32 {
    let c = 1.0 - cos_theta.clamp(0.0, 1.0);
    let c2 = c * c;
    f0 + (1.0 - f0) * c2 * c2 * c
}

/// Beer–Lambert transmittance `exp(−σ·d)` per channel: `sigma` the absorption coefficient
/// (1/m) per channel, `thickness` the path length through the liquid (m).
pub fn beer_lambert(sigma: Vec3, thickness: f32) -> Vec3 {
    let d = thickness.max(0.0);
    Vec3::new(
        libm::expf(-sigma.x * d),
        libm::expf(-sigma.y * d),
        libm::expf(-sigma.z * d),
    )
}

/// The mirror direction of `d` about the unit normal `n`.
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * d.dot(n) * n
}

/// The unit direction towards the sun.
pub fn sun_direction() -> Vec3 {
    Vec3::new(0.45, 0.8, 0.35).normalize()
}

/// Radiance of the procedural sky in direction `d` (unit, y up): a horizon-to-zenith
/// gradient, a sun disc with a soft glow, and a dim grey ground below the horizon.
pub fn sky(d: Vec3) -> Vec3 {
    let up = d.y;
    let base = if up >= 0.0 {
        let t = libm::sqrtf(up);
        Vec3::new(0.85, 0.9, 0.97).lerp(Vec3::new(0.25, 0.45, 0.85), t)
    } else {
        Vec3::new(0.55, 0.55, 0.56).lerp(Vec3::new(0.3, 0.3, 0.32), (-up).min(1.0))
    };
    let s = d.dot(sun_direction()).max(0.0);
    let mut s64 = s;
    for _ in 0..6 {
        s64 *= s64; // s⁶⁴ by squaring (powf per pixel costs more than the rest of the sky)
    }
    let mut s2048 = s64;
    for _ in 0..5 {
        s2048 *= s2048;
    }
    base + Vec3::new(1.0, 0.95, 0.85) * (0.35 * s64 + 12.0 * s2048)
}

/// Blinn–Phong specular term of the sun for view direction `v` (from the eye, unit) and
/// normal `n`.
pub fn sun_specular(v: Vec3, n: Vec3, shininess: f32) -> f32 {
    let h = (sun_direction() - v).normalize_or_zero();
    libm::powf(n.dot(h).max(0.0), shininess)
}

/// The radial profile of a whitewater class's sprite at `q = (distance / r)²` (`class`
/// 0 spray, 1 foam, 2 bubble).
pub fn sprite_profile(class: u8, q: f32) -> f32 {
    match class {
        0 => libm::sqrtf(1.0 - q),                       // spray: a lit droplet
        1 => libm::expf(-3.0 * q) - libm::expf(-3.0f32), // foam: a soft Gaussian blob
        _ => 0.4 + 0.6 * q,                              // bubble: a brighter rim
    }
}

/// The opacity `1 − exp(−D)` of an accumulated whitewater density `D`.
pub fn density_opacity(d: f32) -> f32 {
    1.0 - libm::expf(-d)
}

/// The soft (Reinhard-like) shoulder above 0.8 of the tone curve, so highlights saturate
/// smoothly: linear radiance (NaN and negatives as 0) to [0, 1].
pub fn shoulder(x: f32) -> f32 {
    let x = if x.is_finite() { x.max(0.0) } else { 0.0 };
    if x > 0.8 {
        (0.8 + 0.2 * (1.0 - libm::expf(-(x - 0.8) / 0.2))).min(1.0)
    } else {
        x
    }
}

/// The sRGB transfer function of `x` in [0, 1], rounded to 8 bits.
pub fn srgb_encode(x: f32) -> u8 {
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * libm::powf(x, 1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

/// Linear radiance to an 8-bit sRGB channel through [`shoulder`] and [`srgb_encode`].
pub fn to_srgb8(x: f32) -> u8 {
    srgb_encode(shoulder(x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_is_f0_head_on_and_one_at_grazing() {
        assert!((fresnel_schlick(WATER_F0, 1.0) - WATER_F0).abs() < 1e-7);
        assert!((fresnel_schlick(WATER_F0, 0.0) - 1.0).abs() < 1e-6);
        let mut prev = 1.0;
        for i in 0..=100 {
            let f = fresnel_schlick(WATER_F0, i as f32 / 100.0);
            assert!(f <= prev + 1e-7, "Fresnel must fall as cos θ rises");
            prev = f;
        }
    }

    #[test]
    fn beer_lambert_multiplies_over_consecutive_slabs() {
        let s = Vec3::new(4.0, 1.0, 0.5);
        let a = beer_lambert(s, 0.3) * beer_lambert(s, 0.2);
        let b = beer_lambert(s, 0.5);
        assert!((a - b).abs().max_element() < 1e-6);
        assert_eq!(beer_lambert(s, 0.0), Vec3::ONE);
        assert_eq!(beer_lambert(s, -1.0), Vec3::ONE);
    }

    #[test]
    fn srgb_is_monotone_total_and_hits_its_ends() {
        let mut prev = 0;
        for i in 0..2000 {
            let v = to_srgb8(i as f32 / 500.0);
            assert!(v >= prev);
            prev = v;
        }
        assert_eq!(to_srgb8(f32::NAN), 0);
        assert_eq!(to_srgb8(-1.0), 0);
        assert_eq!(to_srgb8(f32::INFINITY), 0);
        assert_eq!(to_srgb8(1e30), 255);
        assert_eq!(srgb_encode(0.5), 188); // 255·(1.055·0.5^(1/2.4) − 0.055) = 187.5
    }

    #[test]
    fn sky_is_finite_and_brightest_towards_the_sun() {
        let sun = sky(sun_direction());
        for d in [
            Vec3::Y,
            Vec3::X,
            -Vec3::Y,
            Vec3::new(1.0, 0.1, -1.0).normalize(),
        ] {
            let c = sky(d);
            assert!(c.is_finite() && c.min_element() > 0.0);
            assert!(sun.x > c.x);
        }
        // Looking down the sun's mirror direction onto a normal facing it: the full highlight.
        assert!(sun_specular(-sun_direction(), sun_direction(), 60.0) > 0.999);
        assert_eq!(sun_specular(sun_direction(), sun_direction(), 60.0), 0.0);
    }

    #[test]
    fn sprite_profiles_fall_to_their_rims() {
        assert_eq!(sprite_profile(0, 0.0), 1.0);
        assert_eq!(sprite_profile(0, 1.0), 0.0);
        assert!(sprite_profile(1, 1.0).abs() < 1e-7);
        assert!(sprite_profile(2, 1.0) > sprite_profile(2, 0.0));
        assert_eq!(density_opacity(0.0), 0.0);
        assert!((density_opacity(50.0) - 1.0).abs() < 1e-7);
    }
}
