//! The FLIP solver's inputs and reports: the fluid boxes and emitters, the configuration
//! and its validation, the step blend, the counters, timings and step/frame reports.

use super::*;

/// A box of fluid seeded at the start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FluidBox {
    /// Lower corner.
    pub min: [f32; 3],
    /// Upper corner.
    pub max: [f32; 3],
    /// Initial velocity.
    pub velocity: [f32; 3],
}

/// The step the default blend a = 0.95 is given for, in units of the grid's time scale
/// `√(dx/|g|)`: 0.0696, so that on the presets' grids (dx = 1.5/96 m) it is 1/360 s, the
/// mean substep they were tuned with at CFL 1 (5.9 per 60 fps frame). Scaling with
/// `√dx` keeps the blend Froude-invariant: a scene scaled by s with every time scaled by
/// √s damps alike.
pub const BLEND_STEP_SCALE: f32 = 0.0696;

/// [`FlipConfig::blend_step`] for a grid spacing and gravity: `BLEND_STEP_SCALE·√(dx/|g|)`
/// (for no gravity, `|g|` = 9.81).
pub fn blend_step_for(dx: f32, gravity: [f32; 3]) -> f32 {
    let g = (gravity[0] * gravity[0] + gravity[1] * gravity[1] + gravity[2] * gravity[2]).sqrt();
    let g = if g > 0.0 && g.is_finite() { g } else { 9.81 };
    BLEND_STEP_SCALE * (dx / g).sqrt()
}

/// The blend of one step of `dt`: `a^(dt/blend_step)` (`a` itself for `blend_step` 0).
#[inline]
pub fn step_blend(a: f32, blend_step: f32, dt: f32) -> f32 {
    if blend_step > 0.0 {
        a.powf(dt / blend_step)
    } else {
        a
    }
}

/// An inflow nozzle: the cells whose centres lie in the box become a velocity source while
/// the emitter is active. Faces inside the nozzle and its outflow faces (outward normal
/// along `velocity`) carry the nozzle velocity, its other faces are closed; empty
/// sub-cells of the nozzle are refilled with particles every substep. Works above and below
/// the water level alike (below it the prescribed outflow adds volume).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emitter {
    /// Lower corner.
    pub min: [f32; 3],
    /// Upper corner.
    pub max: [f32; 3],
    /// Nozzle velocity.
    pub velocity: [f32; 3],
    /// Active from this time (s).
    pub start: f32,
    /// Active until this time (s); `f32::INFINITY` for ever.
    pub end: f32,
}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlipConfig {
    /// The grid (domain `[0, n·dx]³`, y up).
    pub grid: MacGrid,
    /// Gravity (world units / s²).
    pub gravity: [f32; 3],
    /// PIC/FLIP blend `a` of eq. 3 (FLIP share), for a step of `blend_step` seconds.
    pub blend: f32,
    /// The step `blend` is given for: a step of `dt` blends with `a^(dt/blend_step)`, so
    /// the PIC share's damping per second does not depend on the number of substeps (a
    /// CFL-5 step is 4× longer than a CFL-1 one and would otherwise damp 4× less per
    /// second). 0: `a` per step, whatever its length.
    pub blend_step: f32,
    /// CFL number of the substeps.
    pub cfl: f32,
    /// Upper bound of one substep (s).
    pub max_dt: f32,
    /// Particles per cell along each axis (2 → 8 per cell).
    pub particles_per_axis: u32,
    /// Jitter of seeded positions inside their sub-cell, 0..1.
    pub jitter: f32,
    /// Seed of the counter-based random numbers.
    pub seed: u32,
    /// Open sides (−x, +x, −y, +y, −z, +z): fluid may leave there; others are walls.
    pub open: [bool; 6],
    /// Pressure solve.
    pub pressure: PressureConfig,
    /// Rings of velocity extrapolation into the air (0: `⌈cfl⌉ + 2`).
    pub extrapolation_layers: u32,
    /// Advect the particles through the mean of the grid velocity before and after the
    /// step's forces (trapezoidal in time: exact for a steady acceleration) rather than
    /// through the velocity after them, whose first-order error puts an accelerating
    /// front ahead by ½·a·t·dt — 0.1 column widths of a dam break at 60 fps steps.
    pub mean_velocity_advection: bool,
}

impl FlipConfig {
    /// Defaults for a grid: g = 9.81 down, a = 0.95 per [`blend_step_for`] the grid, CFL 1, max_dt 1/120 s, 8 particles
    /// per cell, full jitter, seed 1, closed walls, MIC(0)-PCG to 1e-6, mean-velocity
    /// advection.
    pub fn new(grid: MacGrid) -> Self {
        Self {
            grid,
            gravity: [0.0, -9.81, 0.0],
            blend: PIC_FLIP_BLEND,
            blend_step: blend_step_for(grid.dx, [0.0, -9.81, 0.0]),
            cfl: 1.0,
            max_dt: 1.0 / 120.0,
            particles_per_axis: 2,
            jitter: 1.0,
            seed: 1,
            open: [false; 6],
            pressure: PressureConfig::default(),
            extrapolation_layers: 0,
            mean_velocity_advection: true,
        }
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<(), FlipError> {
        let bad = |name: &'static str, value: f64| Err(FlipError::InvalidParameter { name, value });
        let g = &self.grid;
        for (name, n) in [("nx", g.nx), ("ny", g.ny), ("nz", g.nz)] {
            if n == 0 || n > 4096 {
                return bad(name, n as f64);
            }
        }
        if g.cell_count() > 1 << 28 {
            return bad("cells", g.cell_count() as f64);
        }
        if !(self.blend_step.is_finite() && self.blend_step >= 0.0) {
            return bad("blend_step", self.blend_step as f64);
        }
        if !(g.dx.is_finite() && g.dx > 0.0) {
            return bad("dx", g.dx as f64);
        }
        if !self.gravity.iter().all(|v| v.is_finite()) {
            return bad("gravity", f64::NAN);
        }
        if !(0.0..=1.0).contains(&self.blend) {
            return bad("blend", self.blend as f64);
        }
        if !(self.cfl.is_finite() && self.cfl > 0.0 && self.cfl <= 10.0) {
            return bad("cfl", self.cfl as f64);
        }
        if !(self.max_dt.is_finite() && self.max_dt > 0.0) {
            return bad("max_dt", self.max_dt as f64);
        }
        if !(1..=4).contains(&self.particles_per_axis) {
            return bad("particles_per_axis", self.particles_per_axis as f64);
        }
        if !(0.0..=1.0).contains(&self.jitter) {
            return bad("jitter", self.jitter as f64);
        }
        let p = &self.pressure;
        if !(p.tolerance.is_finite() && p.tolerance > 0.0 && p.tolerance < 1.0) {
            return bad("pressure tolerance", p.tolerance);
        }
        if p.max_iterations == 0 {
            return bad("pressure max_iterations", 0.0);
        }
        if self.extrapolation_layers > 64 {
            return bad("extrapolation_layers", self.extrapolation_layers as f64);
        }
        Ok(())
    }

    pub(super) fn layers(&self) -> u32 {
        if self.extrapolation_layers > 0 {
            self.extrapolation_layers
        } else {
            self.cfl.ceil() as u32 + 2
        }
    }
}

/// Running totals of the particle accounting (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ParticleCounters {
    /// Seeded in the initial fluid (and by [`FlipSolver::add_particles`]).
    pub seeded: u64,
    /// Added by emitters.
    pub emitted: u64,
    /// Removed after crossing an open side.
    pub left_domain: u64,
    /// Removed because they could not be pushed out of a solid.
    pub lost_in_solid: u64,
    /// Times a particle was pushed back out of a solid (it stays).
    pub solid_pushouts: u64,
}

/// Wall-clock seconds per stage of a substep.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct StepTimings {
    /// Boundaries (θ, solid velocities).
    pub solids: f64,
    /// Counting sort (and the re-sort after emission).
    pub sort: f64,
    /// Emitters.
    pub emit: f64,
    /// Particle-to-grid and closed-face velocities.
    pub p2g: f64,
    /// Both velocity extrapolations.
    pub extrapolate: f64,
    /// Assembly, PCG and the face update.
    pub pressure: f64,
    /// The PCG iterations alone (part of `pressure`).
    pub pcg: f64,
    /// Grid-to-particle.
    pub g2p: f64,
    /// RK2 advection, collisions and removal.
    pub advect: f64,
}

impl StepTimings {
    /// Sum of all stages.
    pub fn total(&self) -> f64 {
        self.solids
            + self.sort
            + self.emit
            + self.p2g
            + self.extrapolate
            + self.pressure
            + self.g2p
            + self.advect
    }
    /// Every stage multiplied by `k` (e.g. 1e3 for milliseconds).
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            solids: k * self.solids,
            sort: k * self.sort,
            emit: k * self.emit,
            p2g: k * self.p2g,
            extrapolate: k * self.extrapolate,
            pressure: k * self.pressure,
            pcg: k * self.pcg,
            g2p: k * self.g2p,
            advect: k * self.advect,
        }
    }
    /// The transfers: sort, particle-to-grid, extrapolation and grid-to-particle.
    pub fn transfer(&self) -> f64 {
        self.sort + self.p2g + self.extrapolate + self.g2p
    }
    pub(super) fn add(&mut self, o: &Self) {
        self.solids += o.solids;
        self.sort += o.sort;
        self.emit += o.emit;
        self.p2g += o.p2g;
        self.extrapolate += o.extrapolate;
        self.pressure += o.pressure;
        self.pcg += o.pcg;
        self.g2p += o.g2p;
        self.advect += o.advect;
    }
}

/// What one substep did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Step size (s).
    pub dt: f32,
    /// Stage timings.
    pub timings: StepTimings,
    /// The pressure solve.
    pub pressure: PressureReport,
    /// Particles emitted.
    pub emitted: u32,
    /// Particles that left through an open side.
    pub left_domain: u32,
    /// Particles lost in solids.
    pub lost_in_solid: u32,
    /// Push-outs from solids.
    pub solid_pushouts: u32,
}

/// What one frame (all its substeps) did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameReport {
    /// Substeps taken.
    pub substeps: u32,
    /// Summed stage timings.
    pub timings: StepTimings,
    /// Total PCG iterations.
    pub pcg_iterations: u32,
    /// Largest PCG iteration count of a substep.
    pub pcg_max_iterations: u32,
    /// Largest final relative residual of a substep.
    pub pcg_max_residual: f64,
    /// Whether every solve met its tolerance.
    pub pcg_converged: bool,
    /// Largest number of pressure unknowns.
    pub pressure_cells: u32,
    /// Cells released to air by the separating-wall rule, summed over the substeps.
    pub pressure_released: u32,
    /// Particles emitted.
    pub emitted: u32,
    /// Particles that left.
    pub left_domain: u32,
    /// Particles lost in solids.
    pub lost_in_solid: u32,
    /// Push-outs.
    pub solid_pushouts: u32,
    /// Smallest and largest substep.
    pub dt_range: [f32; 2],
}
