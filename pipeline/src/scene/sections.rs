//! The sections of a scene file as serde reads them (unknown keys refused), before
//! `validate` checks their values.

use crate::Error;
use serde::Deserialize;
use spindrift_cpu::diffuse::{DiffuseConfig, DragModel};

/// A scene file as read.
#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct SceneFile {
    pub(super) name: Option<String>,
    #[allow(dead_code)]
    pub(super) description: Option<String>,
    pub(super) domain: DomainDef,
    pub(super) time: TimeDef,
    #[serde(default)]
    pub(super) particles: ParticlesDef,
    #[serde(default)]
    pub(super) flip: FlipDef,
    pub(super) column: Option<ColumnDef>,
    #[serde(default)]
    pub(super) fluid: Vec<FluidDef>,
    #[serde(default)]
    pub(super) emitter: Vec<EmitterDef>,
    #[serde(default)]
    pub(super) solid: Vec<SolidDef>,
    #[serde(default)]
    pub(super) capture: CaptureDef,
    #[serde(default)]
    pub(super) analysis: toml::Table,
    #[serde(default)]
    pub(super) diffuse: DiffuseDef,
    #[serde(default)]
    pub(super) output: OutputDef,
    #[serde(default)]
    pub(super) render: spindrift_render::RenderSection,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct DomainDef {
    pub(super) size: [f64; 3],
    pub(super) cells: [i64; 3],
    #[serde(default)]
    pub(super) open: Vec<String>,
    pub(super) gravity: Option<[f64; 3]>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct TimeDef {
    pub(super) frames: i64,
    pub(super) fps: f64,
    pub(super) max_dt: Option<f64>,
    pub(super) cfl: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
pub(super) struct ParticlesDef {
    pub(super) per_cell: i64,
    pub(super) seed: i64,
    pub(super) jitter: f64,
    pub(super) diameter: Option<f64>,
}
impl Default for ParticlesDef {
    fn default() -> Self {
        Self {
            per_cell: 8,
            seed: 1,
            jitter: 1.0,
            diameter: None,
        }
    }
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
pub(super) struct FlipDef {
    pub(super) blend: f64,
    pub(super) preconditioner: String,
    pub(super) pressure_tol: f64,
    pub(super) max_iterations: i64,
    pub(super) extrapolation_layers: i64,
    pub(super) separating: bool,
}
impl Default for FlipDef {
    fn default() -> Self {
        Self {
            blend: spindrift_core::flip::PIC_FLIP_BLEND as f64,
            preconditioner: "mic0".into(),
            pressure_tol: 1e-6,
            max_iterations: 1000,
            extrapolation_layers: 0,
            separating: true,
        }
    }
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct ColumnDef {
    pub(super) width: f64,
    pub(super) height: f64,
    pub(super) depth: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct FluidDef {
    pub(super) min: [f64; 3],
    pub(super) max: [f64; 3],
    #[serde(default)]
    pub(super) velocity: [f64; 3],
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct EmitterDef {
    pub(super) min: [f64; 3],
    pub(super) max: [f64; 3],
    pub(super) velocity: [f64; 3],
    #[serde(default)]
    pub(super) start: f64,
    pub(super) end: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub(super) enum SolidDef {
    Box {
        min: [f64; 3],
        max: [f64; 3],
    },
    Sphere {
        center: [f64; 3],
        radius: f64,
        #[serde(default)]
        amplitude: [f64; 3],
        #[serde(default = "one")]
        period: f64,
        #[serde(default)]
        phase: f64,
    },
    Terrain {
        heights: Vec<Vec<f64>>,
    },
}

pub(super) fn one() -> f64 {
    1.0
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
pub(super) struct CaptureDef {
    pub(super) pixel_size: Option<f64>,
    pub(super) kernel_radius: f64,
}
impl Default for CaptureDef {
    fn default() -> Self {
        Self {
            pixel_size: None,
            kernel_radius: 2.0,
        }
    }
}

/// `[diffuse]`: spray, foam and bubbles (defaults: `spindrift_cpu::diffuse::DiffuseConfig`).
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DiffuseDef {
    /// Run the diffuse stage at all.
    pub enabled: bool,
    /// Expected seeds per node per unit of the scene time scale τ = √(d_p/g) at y = 1.
    pub rate: f32,
    /// Candidate slots per node per step (the paper's n_seed).
    pub n_seed: u32,
    /// Criterion below which nothing is emitted.
    pub y_min: f32,
    /// Pool room beyond one full step of seeds (the paper's n_max).
    pub n_max: usize,
    /// Emission scale per class [spray, foam, bubble].
    pub emission: [f32; 3],
    /// Lifetime scale per class [spray, foam, bubble] (t_life = L·|v_f|/g).
    pub lifetime: [f32; 3],
    /// Buoyancy coefficient k_b.
    pub buoyancy: f32,
    /// Bubble drag: "exact" (rate form, c_d per τ) or "per-step" (Ihmsen's k_d).
    pub drag: String,
    /// c_d (per τ) for "exact", k_d for "per-step".
    pub drag_coefficient: f32,
    /// Kinetic gate: no emission below this fluid speed, in units of √(g·ℓ), ℓ = the scene's
    /// width / 192 (the particle spacing at the presets' 96 cells across; the same m/s at
    /// every resolution).
    pub speed_min: f32,
    /// Kinetic gate fully open at this speed (same units); 0: no gate.
    pub speed_max: f32,
    /// No emission in gaps between layers wider than this (particle diameters).
    pub max_gap: f32,
    /// Classification radius in particle diameters (3; 0.5 to 10): spray has fewer than
    /// 1/5 of the bulk's fluid neighbours within it, bubbles more than 2/3.
    pub classify_radius: f32,
}

impl DiffuseDef {
    /// The diffuse system's configuration of these keys (the classification's bulk count
    /// is left at its default: `run` derives it from the FLIP density, `enhance` from the
    /// particles). Not validated: the caller sets the bulk count first.
    pub fn to_config(&self, seed: u32, gravity: glam::Vec3) -> Result<DiffuseConfig, Error> {
        let mut c = DiffuseConfig {
            seed,
            n_max: self.n_max,
            k_b: self.buoyancy,
            gravity,
            ..DiffuseConfig::default()
        };
        c.seeding.rate = self.rate;
        c.seeding.n_seed = self.n_seed;
        c.seeding.y_min = self.y_min;
        c.seeding.emission_scale = self.emission;
        c.seeding.lifetime_scale = self.lifetime;
        c.seeding.speed_min = self.speed_min;
        c.seeding.speed_max = self.speed_max;
        c.seeding.max_gap = self.max_gap;
        if !(0.5..=10.0).contains(&self.classify_radius) {
            return Err(Error::key_value(
                "diffuse.classify_radius",
                self.classify_radius,
                "must be from 0.5 to 10 (particle diameters)",
            ));
        }
        c.classify_radius = self.classify_radius;
        c.drag = match self.drag.as_str() {
            "exact" => DragModel::Rate {
                c_d: self.drag_coefficient,
            },
            "per-step" => DragModel::PerStep {
                k_d: self.drag_coefficient,
            },
            other => {
                return Err(Error::key(
                    "diffuse.drag",
                    format!("expected \"exact\" or \"per-step\", got \"{other}\""),
                ))
            }
        };
        Ok(c)
    }
}
impl Default for DiffuseDef {
    fn default() -> Self {
        let c = spindrift_cpu::diffuse::DiffuseConfig::default();
        Self {
            enabled: true,
            rate: c.seeding.rate,
            n_seed: c.seeding.n_seed,
            y_min: c.seeding.y_min,
            n_max: c.n_max,
            emission: c.seeding.emission_scale,
            lifetime: c.seeding.lifetime_scale,
            buoyancy: c.k_b,
            drag: "exact".into(),
            drag_coefficient: 0.5,
            speed_min: c.seeding.speed_min,
            speed_max: c.seeding.speed_max,
            max_gap: c.seeding.max_gap,
            classify_radius: c.classify_radius,
        }
    }
}

/// `output.up`: the axis that points up in the PLY files.
#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum Up {
    /// The simulation's own axes (y up; Houdini, Maya).
    #[default]
    Y,
    /// Z up (Blender): `(x, y, z)` → `(x, −z, y)` for positions and velocities, a rotation
    /// by +90° about x (right-handed to right-handed).
    Z,
}

impl Up {
    /// True for [`Up::Z`].
    pub fn is_z(self) -> bool {
        self == Up::Z
    }
}

/// `[output]`: what `spindrift run` writes.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputDef {
    /// Write the PLY files (`fluid_NNNN.ply`, `diffuse_NNNN.ply`).
    pub ply: bool,
    /// Write `fluid_NNNN.ply` too (false: whitewater only, the diffuse files alone).
    pub fluid_ply: bool,
    /// The up axis of the PLY files (`"y"`, `"z"`).
    pub up: Up,
    /// Every how many frames a PLY is written.
    pub ply_every: u32,
    /// Heat maps every this many frames (0: never).
    pub heatmap_every: u32,
    /// Heat maps at these frames too.
    pub heatmap_frames: Vec<u32>,
    /// Write `preview_NNNN.png` (front view, diffuse particles by class) every frame.
    pub preview: bool,
}
impl Default for OutputDef {
    fn default() -> Self {
        Self {
            ply: true,
            fluid_ply: true,
            up: Up::Y,
            ply_every: 1,
            heatmap_every: 30,
            heatmap_frames: Vec::new(),
            preview: true,
        }
    }
}

impl OutputDef {
    /// Whether frame `f` gets heat maps.
    pub fn heatmaps_at(&self, f: u32) -> bool {
        (self.heatmap_every > 0 && f.is_multiple_of(self.heatmap_every))
            || self.heatmap_frames.contains(&f)
    }
}
