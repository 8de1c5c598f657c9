//! The small pure functions of the shading, shared by every pass (and what a GPU port
//! mirrors line for line): Fresnel, Beer–Lambert, the procedural sky, tone mapping.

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
        (-sigma.x * d).exp(),
        (-sigma.y * d).exp(),
        (-sigma.z * d).exp(),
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
        let t = up.powf(0.5);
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
    n.dot(h).max(0.0).powf(shininess)
}

/// [`to_srgb8`] by table: 4096 steps over the shoulder's output [0, 1] (within one 8-bit
/// level of the exact curve).
pub struct SrgbTable([u8; 4097]);

impl Default for SrgbTable {
    fn default() -> Self {
        let mut t = [0u8; 4097];
        for (i, v) in t.iter_mut().enumerate() {
            *v = encode(i as f32 / 4096.0);
        }
        SrgbTable(t)
    }
}

impl SrgbTable {
    /// The 8-bit sRGB value of linear `x`.
    #[inline]
    pub fn get(&self, x: f32) -> u8 {
        self.0[((shoulder(x) * 4096.0 + 0.5) as usize).min(4096)]
    }
}

fn shoulder(x: f32) -> f32 {
    let x = if x.is_finite() { x.max(0.0) } else { 0.0 };
    if x > 0.8 {
        (0.8 + 0.2 * (1.0 - (-(x - 0.8) / 0.2).exp())).min(1.0)
    } else {
        x
    }
}

fn encode(x: f32) -> u8 {
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

/// Linear radiance to an 8-bit sRGB channel after a soft (Reinhard-like) shoulder above
/// 0.8, so highlights saturate smoothly.
pub fn to_srgb8(x: f32) -> u8 {
    let x = if x.is_finite() { x.max(0.0) } else { 0.0 };
    let x = if x > 0.8 {
        0.8 + 0.2 * (1.0 - (-(x - 0.8) / 0.2).exp())
    } else {
        x
    };
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5).clamp(0.0, 255.0) as u8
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
    fn srgb_is_monotone_and_total() {
        let mut prev = 0;
        for i in 0..2000 {
            let v = to_srgb8(i as f32 / 500.0);
            assert!(v >= prev);
            prev = v;
        }
        assert_eq!(to_srgb8(f32::NAN), 0);
        let t = SrgbTable::default();
        for i in 0..3000 {
            let x = i as f32 / 1000.0;
            assert!((t.get(x) as i32 - to_srgb8(x) as i32).abs() <= 1, "{x}");
        }
        assert_eq!(to_srgb8(-1.0), 0);
    }
}
