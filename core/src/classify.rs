//! Classify: the kernel of the fluid velocity at a diffuse particle, the bulk count and
//! the per-particle sample a classification writes (`backend-cpu/src/classify.rs`,
//! `backend-wgpu/src/classify.rs` + `shaders/classify.wgsl`; the class thresholds are
//! `crate::diffuse`'s).

use crate::diffuse::ClassThresholds;
use glam::Vec3;

/// The smoothing kernel of the fluid velocity at a diffuse particle (paper §6.5): the
/// poly6 shape `(1 − d²/h²)³` inside the radius, 0 outside (and for NaN), evaluated as
/// `t = (h² − d²)·(1/h²)`, `t³` — the form every backend uses (the CPU's SIMD loop and a
/// WGSL twin alike); `t > 0` wherever `d² < h²`. Only ratios of weights are used, so it
/// needs no normalisation constant.
#[inline]
pub fn kernel_weight(d2: f32, h2: f32) -> f32 {
    if d2 < h2 {
        let t = (h2 - d2) * (1.0 / h2);
        t * t * t
    } else {
        0.0
    }
}

/// Number of fluid particles a bulk fluid of `number_density` (particles per unit volume)
/// has within `radius`: `(4/3)·π·r³·n` — the `bulk_count` of [`ClassThresholds`] for a
/// FLIP simulation with `ppc` particles per cell of side `dx` (`n = ppc / dx³`).
pub fn bulk_count(radius: f32, number_density: f32) -> f32 {
    (4.0 / 3.0) * core::f32::consts::PI * radius * radius * radius * number_density
}

/// Classification parameters in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassifyParams {
    /// Neighbour radius, world units: fluid particles with `|x_f − x| < radius` count, and
    /// the velocity kernel has this support.
    pub radius: f32,
    /// Thresholds as fractions of the bulk count.
    pub thresholds: ClassThresholds,
}

/// The result of the neighbour search of one diffuse particle.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FluidSample {
    /// Fluid particles strictly within the radius.
    pub neighbours: u32,
    /// Kernel-weighted mean velocity of those particles, or `None` where every weight is 0.
    pub velocity: Option<Vec3>,
}

impl FluidSample {
    /// From the sums of the search: count, `Σ w·v`, `Σ w`.
    #[inline]
    pub fn from_sums(neighbours: u32, wv: Vec3, w: f32) -> Self {
        Self {
            neighbours,
            velocity: if w > 0.0 { Some(wv / w) } else { None },
        }
    }
    /// The fluid velocity at the particle, or `fallback` (the particle's own velocity:
    /// nothing pulls it) where no fluid is near.
    #[inline]
    pub fn velocity_or(&self, fallback: Vec3) -> Vec3 {
        self.velocity.unwrap_or(fallback)
    }
    /// The 4-float encoding of a samples buffer: `[v_f.x, v_f.y, v_f.z, neighbours]`, with
    /// `neighbours` negated (−n − 1) where there is no fluid velocity. Counts below 2²⁴
    /// are exact in `f32`.
    #[inline]
    pub fn encode(&self) -> [f32; 4] {
        match self.velocity {
            Some(v) => [v.x, v.y, v.z, self.neighbours as f32],
            None => [0.0, 0.0, 0.0, -(self.neighbours as f32) - 1.0],
        }
    }
    /// Inverse of [`Self::encode`].
    #[inline]
    pub fn decode(s: [f32; 4]) -> Self {
        if s[3] >= 0.0 {
            Self {
                neighbours: s[3] as u32,
                velocity: Some(Vec3::new(s[0], s[1], s[2])),
            }
        } else {
            Self {
                neighbours: (-s[3] - 1.0) as u32,
                velocity: None,
            }
        }
    }
}
