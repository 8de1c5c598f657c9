//! What a frame is made of: the domain (tank), the particle diameter, solids, fluid
//! particles and diffuse (whitewater) particles, and the settings of the look.

use crate::RenderError;
use glam::Vec3;
use serde::Deserialize;

/// The tank: an axis-aligned box (y up; the floor is `min.y`) and the particle diameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
    /// Fluid particle diameter d_p (the splat sphere's diameter).
    pub particle_diameter: f32,
}

impl Domain {
    /// Checks that the box is finite and non-empty and d_p positive.
    pub fn validate(&self) -> Result<(), RenderError> {
        let ok = self.min.is_finite()
            && self.max.is_finite()
            && self.min.cmplt(self.max).all()
            && self.particle_diameter.is_finite()
            && self.particle_diameter > 0.0;
        if ok {
            Ok(())
        } else {
            Err(RenderError::Domain(format!(
                "min {} max {} d_p {}: need min < max and d_p > 0, all finite",
                self.min, self.max, self.particle_diameter
            )))
        }
    }
}

/// A solid obstacle drawn as an opaque surface.
#[derive(Clone, Debug, PartialEq)]
pub enum Solid {
    /// A sphere.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius.
        radius: f32,
    },
    /// An axis-aligned box.
    Box {
        /// Lower corner.
        min: Vec3,
        /// Upper corner.
        max: Vec3,
    },
    /// A height field over the floor: `heights[k][i]` at `x = min.x + i·(Lx/(nx−1))`,
    /// `z = min.z + k·(Lz/(nz−1))` (rows along z of samples along x, corner to corner).
    Terrain {
        /// Heights above the floor's `y` (world units, absolute y).
        heights: Vec<Vec<f32>>,
    },
}

/// Whitewater class, as in `diffuse_NNNN.ply` (`class` 0, 1, 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Ballistic droplets above the surface.
    Spray = 0,
    /// Foam on the surface.
    Foam = 1,
    /// Air bubbles inside the liquid.
    Bubble = 2,
}

impl Class {
    /// The class of a PLY code (`None` for codes other than 0, 1, 2).
    pub fn from_code(c: u8) -> Option<Class> {
        match c {
            0 => Some(Class::Spray),
            1 => Some(Class::Foam),
            2 => Some(Class::Bubble),
            _ => None,
        }
    }
}

/// One diffuse particle to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffusePoint {
    /// Position.
    pub position: [f32; 3],
    /// Class.
    pub class: Class,
}

/// The particles of one frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct Frame<'a> {
    /// Fluid particle positions.
    pub fluid: &'a [[f32; 3]],
    /// Diffuse particles.
    pub diffuse: &'a [DiffusePoint],
    /// Solids at this frame (a moving sphere at its current centre).
    pub solids: &'a [Solid],
}

/// The look: every key has a default (`[render]` keys of a scene file use these names).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Look {
    /// Absorption coefficient σ of the liquid per channel (1/m): Beer–Lambert tint.
    pub absorption: [f32; 3],
    /// Colour of the light scattered inside deep liquid (linear RGB).
    pub deep_color: [f32; 3],
    /// Screen-space refraction strength: background offset per metre of thickness, in
    /// units of the image height.
    pub refraction: f32,
    /// Narrow-range filter iterations (each a horizontal and a vertical pass); 0 = off.
    pub smoothing_iterations: u32,
    /// Filter half-width, in d_p (projected to pixels at each pixel's depth).
    pub smoothing_radius: f32,
    /// Depth range μ of the filter, in d_p: samples more than μ in front are ignored,
    /// samples more than μ behind (or without liquid) are clamped to μ behind.
    pub smoothing_range: f32,
    /// Largest filter half-width in pixels.
    pub smoothing_max_px: u32,
    /// σ of the thickness blur, in d_p (at the domain centre's depth); 0 = off.
    pub thickness_blur: f32,
    /// Sprite diameter of spray, foam and bubbles, in d_p.
    pub diffuse_size: [f32; 3],
    /// Opacity gained per sprite at its centre: spray, foam, bubble.
    pub diffuse_strength: [f32; 3],
    /// Draw the floor as a checkerboard (false: plain).
    pub checker: bool,
    /// Opacity of the far tank walls (0: none).
    pub wall_alpha: f32,
}

impl Default for Look {
    fn default() -> Self {
        Self {
            absorption: [9.0, 2.6, 1.3],
            deep_color: [0.02, 0.09, 0.14],
            refraction: 0.08,
            smoothing_iterations: 3,
            smoothing_radius: 4.0,
            smoothing_range: 3.0,
            smoothing_max_px: 24,
            thickness_blur: 1.0,
            diffuse_size: spindrift_core::particles::SPRITE_DIAMETER,
            diffuse_strength: [0.9, 0.35, 0.25],
            checker: true,
            wall_alpha: 0.12,
        }
    }
}

impl Look {
    /// Checks every value is finite and in range.
    pub fn validate(&self) -> Result<(), RenderError> {
        let fin = |name: &str, v: &[f32], lo: f32| {
            if v.iter().all(|x| x.is_finite() && *x >= lo) {
                Ok(())
            } else {
                Err(RenderError::Look(format!(
                    "{name} = {v:?}: must be finite and ≥ {lo}"
                )))
            }
        };
        fin("absorption", &self.absorption, 0.0)?;
        fin("deep_color", &self.deep_color, 0.0)?;
        fin("refraction", &[self.refraction], 0.0)?;
        fin("smoothing_radius", &[self.smoothing_radius], 0.0)?;
        fin("smoothing_range", &[self.smoothing_range], 0.0)?;
        fin("thickness_blur", &[self.thickness_blur], 0.0)?;
        fin("diffuse_size", &self.diffuse_size, 0.0)?;
        fin("diffuse_strength", &self.diffuse_strength, 0.0)?;
        fin("wall_alpha", &[self.wall_alpha], 0.0)?;
        if self.smoothing_max_px > 64 || self.smoothing_iterations > 16 {
            return Err(RenderError::Look(
                "smoothing_max_px must be ≤ 64 and smoothing_iterations ≤ 16".into(),
            ));
        }
        Ok(())
    }

    /// The largest depth change the filter can make at any pixel, in d_p: each pass
    /// averages values within ±μ of the pixel's current depth.
    pub fn smoothing_bound(&self) -> f32 {
        2.0 * self.smoothing_iterations as f32 * self.smoothing_range
    }
}

/// A solid over time: a sphere may oscillate, `c(t) = c + amplitude·sin(2πt/period +
/// phase)` (the motion of `spindrift run`'s kinematic sphere); other solids are static.
#[derive(Clone, Debug, PartialEq)]
pub struct SolidTrack {
    /// The solid at rest.
    pub solid: Solid,
    /// Amplitude of the sphere's motion.
    pub amplitude: Vec3,
    /// Period (s).
    pub period: f32,
    /// Phase (rad).
    pub phase: f32,
}

impl SolidTrack {
    /// A static solid.
    pub fn fixed(solid: Solid) -> SolidTrack {
        SolidTrack {
            solid,
            amplitude: Vec3::ZERO,
            period: 1.0,
            phase: 0.0,
        }
    }

    /// The solid at time `t`.
    pub fn at(&self, t: f64) -> Solid {
        match &self.solid {
            Solid::Sphere { center, radius } if self.period > 0.0 => {
                let s = (std::f64::consts::TAU * t / self.period as f64 + self.phase as f64).sin()
                    as f32;
                Solid::Sphere {
                    center: *center + self.amplitude * s,
                    radius: *radius,
                }
            }
            s => s.clone(),
        }
    }
}
