//! The seeding stage's controls (see the parent module's docs): the camera's pixel grid in
//! the world, the scene-unit parameters, and the per-frame constants derived from them.

use super::{speed_scale, time_scale};
use crate::error::CoreError;
use crate::image::Dims;

/// The orthographic camera's pixel grid in the world: pixel (i, j) covers
/// `x ∈ [origin_x + i·s, origin_x + (i+1)·s)`, `z ∈ [origin_z + j·s, origin_z + (j+1)·s)`
/// (`s` = pixel size), and a depth `d` (world units, distance below the camera plane) is
/// the height `y = camera_y − d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedGrid {
    /// Pixels (nodes) per row and rows.
    pub dims: Dims,
    /// World x of the left edge of column 0.
    pub origin_x: f32,
    /// World z of the edge of row 0.
    pub origin_z: f32,
    /// Pixel side, world units.
    pub pixel_size: f32,
    /// World height of the camera plane.
    pub camera_y: f32,
}

impl ProjectedGrid {
    /// Finite values and a positive pixel size.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(self.pixel_size.is_finite() && self.pixel_size > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "pixel_size",
                value: self.pixel_size as f64,
            });
        }
        for (name, v) in [
            ("origin_x", self.origin_x),
            ("origin_z", self.origin_z),
            ("camera_y", self.camera_y),
        ] {
            if !v.is_finite() {
                return Err(CoreError::InvalidParameter {
                    name,
                    value: v as f64,
                });
            }
        }
        Ok(())
    }
}

/// The seeding controls, all in scene units (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeedParams {
    /// Candidate slots per node per step (the paper's `n_seed`).
    pub n_seed: u32,
    /// Expected seeds per node of weight 1 per unit τ at full criterion and emission scale 1.
    pub rate: f32,
    /// The node's weight `w`: every node's emission is multiplied by it. Front ends set
    /// [`crate::params::node_weight`] of the pixel size, d_p and the captured area, the
    /// node's share of the fluid (∝ pixel²/d_p³), so the amount per fluid particle does not
    /// depend on the resolution; 1 (the default) is the plain per-node law.
    pub node_weight: f32,
    /// Criterion below which nothing is emitted, in [0, 1).
    pub y_min: f32,
    /// Emission scale `e_c` per class, indexed by the class code (spray, foam, bubble).
    pub emission_scale: [f32; 3],
    /// Lifetime scale `L_c` per class (dimensionless; `t_life = L_c·|v_f|/|g|`).
    pub lifetime_scale: [f32; 3],
    /// Extra depth below the deepest layer, in particle diameters.
    pub column_pad: f32,
    /// Half-width of the v_random cube, in units of `√(|g|·d_p)`.
    pub jitter: f32,
    /// The kinetic gate ([`kinetic_gate`](super::kinetic_gate)): below this fluid speed, in units of
    /// `√(|g|·ℓ)` (ℓ = [`SeedParams::speed_length`]), a slot emits nothing.
    pub speed_min: f32,
    /// At and above this speed (same units) the gate is open; 0 turns the gate off.
    pub speed_max: f32,
    /// The length ℓ (world units) of the gate's speed unit `√(|g|·ℓ)`; 0 means ℓ = d_p.
    /// Front ends set [`crate::params::speed_length`] of the scene's width, so the gate
    /// opens at the same speed in m/s at every resolution of a scene (with ℓ = d_p a finer
    /// grid would gate less); scaling the scene scales ℓ with it.
    pub speed_length: f32,
    /// Air between layers: a slot whose depth lies more than this many particle diameters
    /// below the layer above it emits nothing (a gap larger than the peel thickness λ is
    /// air, not liquid). The default 4 is λ = 3 d_p with one d_p to spare.
    pub max_gap: f32,
}

impl Default for SeedParams {
    fn default() -> Self {
        Self {
            n_seed: 4,
            rate: 3.0,
            node_weight: 1.0,
            y_min: 0.1,
            emission_scale: [1.0; 3],
            lifetime_scale: [10.0; 3],
            column_pad: 0.5,
            jitter: 0.25,
            speed_min: 2.0,
            speed_max: 4.0,
            speed_length: 0.0,
            max_gap: 4.0,
        }
    }
}

impl SeedParams {
    /// Finite, non-negative controls and `y_min ∈ [0, 1)`.
    pub fn validate(&self) -> Result<(), CoreError> {
        let nonneg = crate::error::check_nonneg;
        nonneg("rate", self.rate)?;
        nonneg("node_weight", self.node_weight)?;
        nonneg("column_pad", self.column_pad)?;
        nonneg("jitter", self.jitter)?;
        nonneg("speed_min", self.speed_min)?;
        nonneg("speed_max", self.speed_max)?;
        nonneg("speed_length", self.speed_length)?;
        nonneg("max_gap", self.max_gap)?;
        if self.speed_max > 0.0 && self.speed_max <= self.speed_min {
            return Err(CoreError::InvalidParameter {
                name: "speed_max",
                value: self.speed_max as f64,
            });
        }
        for &e in &self.emission_scale {
            nonneg("emission_scale", e)?;
        }
        for &l in &self.lifetime_scale {
            nonneg("lifetime_scale", l)?;
        }
        if !(self.y_min.is_finite() && (0.0..1.0).contains(&self.y_min)) {
            return Err(CoreError::InvalidParameter {
                name: "y_min",
                value: self.y_min as f64,
            });
        }
        Ok(())
    }

    /// The same controls for a scene captured with pixels of `pixel_size` over an area
    /// `width × depth` (world units, x and z) with particles of diameter `particle_diameter`:
    /// the kinetic gate's length ℓ = [`crate::params::speed_length`] of the larger side and
    /// the [`crate::params::node_weight`], as `spindrift run` and `enhance` set them.
    pub fn for_scene(
        mut self,
        pixel_size: f32,
        particle_diameter: f32,
        width: f32,
        depth: f32,
    ) -> Result<Self, CoreError> {
        self.node_weight = crate::params::node_weight(pixel_size, particle_diameter, width, depth)?;
        self.speed_length = crate::params::speed_length(width.max(depth));
        Ok(self)
    }

    /// The largest emission scale.
    pub fn max_emission_scale(&self) -> f32 {
        self.emission_scale.iter().fold(0.0f32, |a, &b| a.max(b))
    }

    /// The longest step for which no slot saturates (`p_k < 1` everywhere), so that the
    /// emitted amount is exactly proportional to dt: `n_seed·τ/(rate·w·max e_c)` (∞ without
    /// emission).
    pub fn max_invariant_dt(&self, particle_diameter: f32, g: f32) -> f32 {
        let r = self.rate * self.node_weight * self.max_emission_scale();
        if r > 0.0 {
            self.n_seed as f32 * time_scale(particle_diameter, g) / r
        } else {
            f32::INFINITY
        }
    }
}

/// Everything the seeding kernel needs for one step, in world units (a GPU uniform block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeedContext {
    /// The run's seed.
    pub seed: u32,
    /// The step number (the counter's frame word).
    pub step: u32,
    /// The projected grid.
    pub grid: ProjectedGrid,
    /// Slots per node.
    pub n_seed: u32,
    /// `rate·w·(dt/τ)/n_seed`: a slot's acceptance probability per unit ramp and class scale.
    pub p_unit: f32,
    /// The ramp's threshold.
    pub y_min: f32,
    /// `e_c` per class code.
    pub emission_scale: [f32; 3],
    /// `max e_c`: candidates with `u ≥ p_unit·ρ·max e_c` are rejected before classification.
    pub max_emission_scale: f32,
    /// `L_c/|g|` per class code, s²/m.
    pub lifetime_per_speed: [f32; 3],
    /// `column_pad·d_p`, world units.
    pub pad: f32,
    /// `jitter·√(|g|·d_p)`, world units per second.
    pub jitter: f32,
    /// `(speed_min·√(|g|·d_p))²`, (m/s)².
    pub gate_lo2: f32,
    /// `1/((speed_max² − speed_min²)·|g|·d_p)`, or 0 without a gate.
    pub gate_inv_span: f32,
    /// `max_gap·d_p`, world units.
    pub max_gap: f32,
}

impl SeedContext {
    /// The context of step `step` of length `dt` (seconds, finite, ≥ 0) for a scene with
    /// particle diameter `d_p` and gravity magnitude `g`.
    pub fn new(
        params: &SeedParams,
        grid: &ProjectedGrid,
        particle_diameter: f32,
        g: f32,
        seed: u32,
        step: u32,
        dt: f32,
    ) -> Result<Self, CoreError> {
        params.validate()?;
        grid.validate()?;
        if !(particle_diameter.is_finite() && particle_diameter > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "particle_diameter",
                value: particle_diameter as f64,
            });
        }
        if !(g.is_finite() && g > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "gravity",
                value: g as f64,
            });
        }
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "dt",
                value: dt as f64,
            });
        }
        let tau = time_scale(particle_diameter, g);
        let p_unit = if params.n_seed == 0 {
            0.0
        } else {
            params.rate * params.node_weight * (dt / tau) / params.n_seed as f32
        };
        let l = params.lifetime_scale;
        let gate_gl = g * if params.speed_length > 0.0 {
            params.speed_length
        } else {
            particle_diameter
        };
        Ok(Self {
            seed,
            step,
            grid: *grid,
            n_seed: params.n_seed,
            p_unit,
            y_min: params.y_min,
            emission_scale: params.emission_scale,
            max_emission_scale: params.max_emission_scale(),
            lifetime_per_speed: [l[0] / g, l[1] / g, l[2] / g],
            pad: params.column_pad * particle_diameter,
            jitter: params.jitter * speed_scale(particle_diameter, g),
            gate_lo2: params.speed_min * params.speed_min * gate_gl,
            gate_inv_span: if params.speed_max > 0.0 {
                1.0 / ((params.speed_max * params.speed_max - params.speed_min * params.speed_min)
                    * gate_gl)
            } else {
                0.0
            },
            max_gap: params.max_gap * particle_diameter,
        })
    }
}
