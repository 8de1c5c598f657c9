//! FLIP solver on the CPU (rayon), paper §3.1: a MAC grid, particles seeded n³ per cell
//! (jittered, counter-based random numbers), particle-to-grid and grid-to-particle
//! transfers with the PIC/FLIP blend of eq. 3 (a = 0.95), gravity, a free-surface pressure
//! projection by preconditioned conjugate gradients with face-fraction solid boundaries
//! (Batty et al. 2007), solid walls, static boxes, a height-field terrain and kinematic
//! spheres (velocity boundary condition, no two-way coupling), emitters, CFL-limited
//! substeps inside a frame and RK2 particle advection.
//!
//! ## One substep ([`FlipSolver::step`])
//! 1. Boundaries at the end time of the step: open fractions θ of the faces, the solid
//!    velocity on closed faces (moving spheres, emitter nozzles).
//! 2. Counting sort of particles by cell; emitters fill their empty sub-cells.
//! 3. Particle-to-grid (trilinear), closed faces take the solid velocity, extrapolation.
//! 4. Gravity, pressure projection (see [`PressureConfig`]), extrapolation.
//! 5. Grid-to-particle (eq. 3), RK2 advection through the projected grid velocity,
//!    collisions with the walls and solids.
//!
//! ## Particle accounting
//! No particle disappears silently. A particle that crosses an open side of the domain is
//! removed and counted in [`ParticleCounters::left_domain`]; one that would enter a solid
//! is pushed back to its surface (counted in [`ParticleCounters::solid_pushouts`]) or,
//! where that fails, removed and counted in [`ParticleCounters::lost_in_solid`]. Always
//! `particles = seeded + emitted − left_domain − lost_in_solid`.
//!
//! ## Determinism
//! Every parallel loop either maps element by element or reduces over fixed chunks in a
//! fixed order (see `transfer` and `pressure`), so a seeded run is bit-identical for any
//! number of rayon threads.
//!
//! (Over 600 lines: one solver struct whose step runs boundaries, transfers, pressure and
//! advection in order; transfers, pressure and solids already live in their own files, and
//! splitting the step driver further is issue 13's file-split work.)

mod pressure;
mod solids;
mod transfer;

pub use pressure::{Preconditioner, PressureConfig, PressureReport};
pub use solids::{HeightField, Solid};

use pressure::{apply_pressure, PressureSolver, AIR, EMITTER, FLUID};
use rayon::prelude::*;
use solids::{face_corners, face_fractions, static_node_phi, SolidSet};
use spindrift_core::flip::{
    advection_substeps, cfl_dt, cfl_speed, face_open_fraction, interpolate_mean_velocity,
    interpolate_velocity, jittered_position, rk2, rk2_from, sphere_sdf, split_substep, MacGrid,
    PIC_FLIP_BLEND,
};
use std::time::Instant;

/// Errors of the FLIP solver.
#[derive(Clone, Debug, PartialEq)]
pub enum FlipError {
    /// A parameter out of its documented range.
    InvalidParameter {
        /// What it is.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The simulation produced a non-finite velocity (it blew up).
    NonFinite {
        /// Where it was found.
        what: &'static str,
    },
    /// The CFL step collapsed: at the current step the frame would need more than
    /// [`MAX_SUBSTEPS`] substeps.
    TooManySubsteps {
        /// Substeps the frame would need at the current step.
        needed: f64,
        /// The current step (s).
        dt: f64,
        /// The fastest particle (m/s).
        speed: f64,
    },
}

impl core::fmt::Display for FlipError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FlipError::InvalidParameter { name, value } => {
                write!(f, "FLIP parameter `{name}` = {value} is out of range")
            }
            FlipError::NonFinite { what } => write!(f, "FLIP: non-finite {what}"),
            FlipError::TooManySubsteps { needed, dt, speed } => write!(
                f,
                "FLIP: the CFL step fell to {dt:.3e} s (particles at {speed:.3e} m/s): the frame would need {needed:.3e} substeps, more than {MAX_SUBSTEPS}"
            ),
        }
    }
}
impl std::error::Error for FlipError {}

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

    fn layers(&self) -> u32 {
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
    fn add(&mut self, o: &Self) {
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

struct EmitterState {
    e: Emitter,
    cells: Vec<u32>,
}

/// The 8 corner offsets of a cell.
/// The most substeps [`FlipSolver::advance_frame`] takes for one frame before it gives up
/// with an error (a CFL step that collapsed: a speed no physical flow of the scene reaches).
pub const MAX_SUBSTEPS: u32 = 1_000;

const CORNERS: [(u32, u32, u32); 8] = [
    (0, 0, 0),
    (1, 0, 0),
    (0, 1, 0),
    (1, 1, 0),
    (0, 0, 1),
    (1, 0, 1),
    (0, 1, 1),
    (1, 1, 1),
];

const KEEP: u8 = 0;
const LEFT: u8 = 1;
const LOST: u8 = 2;
const PUSHED: u8 = 3;

/// The FLIP solver. See the module docs.
pub struct FlipSolver {
    cfg: FlipConfig,
    solids: SolidSet,
    emitters: Vec<EmitterState>,
    /// 0 outside emitters, e + 1 in the cells of emitter e.
    emitter_of: Vec<u16>,
    time: f64,
    emit_stream: u32,
    pos: Vec<[f32; 3]>,
    vel: Vec<[f32; 3]>,
    /// Per particle, the order in which it was created (kept through every sort).
    ids: Vec<u32>,
    next_id: u32,
    counters: ParticleCounters,
    u: [Vec<f32>; 3],
    u_old: [Vec<f32>; 3],
    valid: [Vec<u8>; 3],
    theta_base: [Vec<f32>; 3],
    theta: [Vec<f32>; 3],
    u_solid: [Vec<f32>; 3],
    node_phi_static: Vec<f32>,
    node_phi: Vec<f32>,
    cell_type: Vec<u8>,
    keys: Vec<u32>,
    cell_start: Vec<u32>,
    perm: Vec<u32>,
    tmp3: Vec<[f32; 3]>,
    slabs: transfer::SlabBuffers,
    frontier: Vec<u32>,
    next: Vec<u32>,
    pic: Vec<[f32; 3]>,
    flags: Vec<u8>,
    ps: PressureSolver,
    dynamic: bool,
}

impl FlipSolver {
    /// A solver with no particles yet (see [`Self::seed`]).
    pub fn new(
        cfg: FlipConfig,
        solids: Vec<Solid>,
        emitters: Vec<Emitter>,
    ) -> Result<Self, FlipError> {
        cfg.validate()?;
        for s in &solids {
            s.validate()?;
        }
        let g = cfg.grid;
        let solids = SolidSet::new(solids, &g);
        let mut emitter_of = vec![0u16; g.cell_count()];
        let mut states = Vec::new();
        if emitters.len() > u16::MAX as usize - 1 {
            return Err(FlipError::InvalidParameter {
                name: "emitters",
                value: emitters.len() as f64,
            });
        }
        for (ei, e) in emitters.iter().enumerate() {
            let fin = e
                .min
                .iter()
                .chain(&e.max)
                .chain(&e.velocity)
                .all(|v| v.is_finite());
            if !fin || e.start.is_nan() || e.end.is_nan() || e.end < e.start {
                return Err(FlipError::InvalidParameter {
                    name: "emitter",
                    value: ei as f64,
                });
            }
            let mut cells = Vec::new();
            for k in 0..g.nz {
                for j in 0..g.ny {
                    for i in 0..g.nx {
                        let c = [
                            (i as f32 + 0.5) * g.dx,
                            (j as f32 + 0.5) * g.dx,
                            (k as f32 + 0.5) * g.dx,
                        ];
                        if (0..3).all(|a| c[a] >= e.min[a] && c[a] < e.max[a]) {
                            let ci = g.cell_index(i, j, k);
                            if emitter_of[ci] == 0 {
                                emitter_of[ci] = ei as u16 + 1;
                                cells.push(ci as u32);
                            }
                        }
                    }
                }
            }
            if cells.is_empty() {
                return Err(FlipError::InvalidParameter {
                    name: "emitter (covers no cell centre)",
                    value: ei as f64,
                });
            }
            states.push(EmitterState { e: *e, cells });
        }
        let mut node_phi_static = Vec::new();
        static_node_phi(&g, &solids, &mut node_phi_static);
        let mut theta_base: [Vec<f32>; 3] = Default::default();
        for (a, t) in theta_base.iter_mut().enumerate() {
            face_fractions(&g, a, &node_phi_static, &cfg.open, t);
        }
        let dynamic = solids.has_moving() || !states.is_empty();
        let zeros = |a: usize| vec![0.0f32; g.face_count(a)];
        Ok(Self {
            cfg,
            emitters: states,
            emitter_of,
            time: 0.0,
            emit_stream: 0,
            pos: Vec::new(),
            vel: Vec::new(),
            ids: Vec::new(),
            next_id: 0,
            counters: ParticleCounters::default(),
            u: [zeros(0), zeros(1), zeros(2)],
            u_old: [zeros(0), zeros(1), zeros(2)],
            valid: [
                vec![0; g.face_count(0)],
                vec![0; g.face_count(1)],
                vec![0; g.face_count(2)],
            ],
            theta: theta_base.clone(),
            theta_base,
            u_solid: [zeros(0), zeros(1), zeros(2)],
            node_phi: node_phi_static.clone(),
            node_phi_static,
            cell_type: vec![AIR; g.cell_count()],
            keys: Vec::new(),
            cell_start: Vec::new(),
            perm: Vec::new(),
            tmp3: Vec::new(),
            slabs: Default::default(),
            frontier: Vec::new(),
            next: Vec::new(),
            pic: Vec::new(),
            flags: Vec::new(),
            ps: PressureSolver::default(),
            solids,
            dynamic,
        })
    }

    /// Seeds the fluid boxes: every sub-cell sample (jittered) that lies in a box, inside
    /// the domain and outside the solids becomes a particle with that box's velocity (the
    /// first box that contains it). Returns the number seeded.
    pub fn seed(&mut self, boxes: &[FluidBox]) -> Result<usize, FlipError> {
        let g = self.cfg.grid;
        let size = g.size();
        for (bi, b) in boxes.iter().enumerate() {
            let fin = b
                .min
                .iter()
                .chain(&b.max)
                .chain(&b.velocity)
                .all(|v| v.is_finite());
            if !fin || (0..3).any(|a| b.max[a] <= b.min[a]) {
                return Err(FlipError::InvalidParameter {
                    name: "fluid box",
                    value: bi as f64,
                });
            }
        }
        let n = self.cfg.particles_per_axis;
        let before = self.pos.len();
        let margin = self.solid_margin();
        let t = self.time as f32;
        for k in 0..g.nz {
            for j in 0..g.ny {
                for i in 0..g.nx {
                    let lo = [i as f32 * g.dx, j as f32 * g.dx, k as f32 * g.dx];
                    let hits_any = boxes
                        .iter()
                        .any(|b| (0..3).all(|a| b.max[a] > lo[a] && b.min[a] < lo[a] + g.dx));
                    if !hits_any {
                        continue;
                    }
                    for sub in 0..n * n * n {
                        let p = jittered_position(
                            &g,
                            [i, j, k],
                            n,
                            sub,
                            self.cfg.jitter,
                            self.cfg.seed,
                            0,
                        );
                        if !(0..3).all(|a| p[a] >= 0.0 && p[a] <= size[a]) {
                            continue;
                        }
                        let Some(b) = boxes
                            .iter()
                            .find(|b| (0..3).all(|a| p[a] >= b.min[a] && p[a] < b.max[a]))
                        else {
                            continue;
                        };
                        if !self.solids.is_empty() && self.solids.sdf(p, t).0 < margin {
                            continue;
                        }
                        self.pos.push(p);
                        self.vel.push(b.velocity);
                        self.push_id();
                    }
                }
            }
        }
        let added = self.pos.len() - before;
        self.counters.seeded += added as u64;
        Ok(added)
    }

    /// Adds particles as they are (counted as seeded); positions must be finite. They are
    /// collided with the walls and solids by the next step.
    pub fn add_particles(&mut self, pos: &[[f32; 3]], vel: &[[f32; 3]]) -> Result<(), FlipError> {
        if pos.len() != vel.len() {
            return Err(FlipError::InvalidParameter {
                name: "velocities (one per position)",
                value: vel.len() as f64,
            });
        }
        if !pos.iter().chain(vel).flatten().all(|v| v.is_finite()) {
            return Err(FlipError::NonFinite {
                what: "particle given to add_particles",
            });
        }
        self.pos.extend_from_slice(pos);
        self.vel.extend_from_slice(vel);
        for _ in pos {
            self.push_id();
        }
        self.counters.seeded += pos.len() as u64;
        Ok(())
    }

    /// Replaces the pressure-solve settings (to compare preconditioners on one state).
    pub fn set_pressure(&mut self, p: PressureConfig) -> Result<(), FlipError> {
        let mut cfg = self.cfg;
        cfg.pressure = p;
        cfg.validate()?;
        self.cfg = cfg;
        Ok(())
    }

    /// The settings.
    pub fn config(&self) -> &FlipConfig {
        &self.cfg
    }
    /// The grid.
    pub fn grid(&self) -> &MacGrid {
        &self.cfg.grid
    }
    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Particle positions (sorted by cell as of the last step).
    pub fn positions(&self) -> &[[f32; 3]] {
        &self.pos
    }
    /// Particle velocities, in the order of [`Self::positions`].
    pub fn velocities(&self) -> &[[f32; 3]] {
        &self.vel
    }
    /// A stable id per particle, in the order of [`Self::positions`]: the order in which
    /// the particle was created (seeded, added or emitted; 0, 1, 2, …, wrapping after
    /// 2³²), the same from frame to frame while the particles are re-sorted by cell, so
    /// that a renderer can follow each one (motion blur, trails).
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    fn push_id(&mut self) {
        self.ids.push(self.next_id);
        self.next_id = self.next_id.wrapping_add(1);
    }
    /// Number of fluid particles.
    pub fn particle_count(&self) -> usize {
        self.pos.len()
    }
    /// The particle accounting.
    pub fn counters(&self) -> ParticleCounters {
        self.counters
    }
    /// Signed distance to the nearest solid at the current time (∞ without solids).
    pub fn solid_distance(&self, p: [f32; 3]) -> f32 {
        self.solids.sdf(p, self.time as f32).0
    }
    /// The largest particle speed (a max-reduction: exact in any order).
    pub fn max_speed(&self) -> f32 {
        self.vel
            .par_iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .reduce(|| 0.0, |a, b| if b > a || b.is_nan() { b } else { a })
    }

    fn solid_margin(&self) -> f32 {
        0.01 * self.cfg.grid.dx
    }

    /// The substep the CFL condition allows now.
    pub fn cfl_step(&self) -> Result<f32, FlipError> {
        let dx = self.cfg.grid.dx;
        Ok(cfl_dt(
            self.speed_bound()?,
            dx,
            self.cfg.cfl,
            self.cfg.max_dt,
        ))
    }

    /// The speed the CFL condition bounds a step by: the fastest particle, emitter or
    /// sphere plus `√(5·dx·|g|)` ([`cfl_speed`]).
    fn speed_bound(&self) -> Result<f32, FlipError> {
        let mut s = self.max_speed();
        if !s.is_finite() {
            return Err(FlipError::NonFinite {
                what: "particle velocity",
            });
        }
        for e in &self.emitters {
            let v = e.e.velocity;
            s = s.max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
        }
        for sd in &self.solids.solids {
            if let Solid::Sphere(m) = sd {
                let a = m.amplitude;
                let amp = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                s = s.max(amp * std::f32::consts::TAU / m.period);
            }
        }
        let g = self.cfg.gravity;
        let gmag = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        Ok(cfl_speed(s, self.cfg.grid.dx, gmag))
    }

    /// Advances one frame of `frame_dt` seconds in CFL-limited substeps.
    pub fn advance_frame(&mut self, frame_dt: f32) -> Result<FrameReport, FlipError> {
        if !(frame_dt.is_finite() && frame_dt > 0.0) {
            return Err(FlipError::InvalidParameter {
                name: "frame dt",
                value: frame_dt as f64,
            });
        }
        let mut rep = FrameReport {
            pcg_converged: true,
            dt_range: [f32::INFINITY, 0.0],
            ..Default::default()
        };
        let mut remaining = frame_dt;
        while remaining > 0.0 {
            let dt = split_substep(remaining, self.cfl_step()?);
            // Give up as soon as the step collapses, not MAX_SUBSTEPS steps later.
            let needed = rep.substeps as f64 + (remaining as f64 / dt as f64).ceil();
            if needed.is_nan() || needed > MAX_SUBSTEPS as f64 {
                return Err(FlipError::TooManySubsteps {
                    needed,
                    dt: dt as f64,
                    speed: self.max_speed() as f64,
                });
            }
            let s = self.step(dt)?;
            remaining = if dt >= remaining { 0.0 } else { remaining - dt };
            rep.substeps += 1;
            rep.timings.add(&s.timings);
            rep.pcg_iterations += s.pressure.iterations;
            rep.pcg_max_iterations = rep.pcg_max_iterations.max(s.pressure.iterations);
            rep.pcg_max_residual = rep.pcg_max_residual.max(s.pressure.residual);
            rep.pcg_converged &= s.pressure.converged;
            rep.pressure_cells = rep.pressure_cells.max(s.pressure.cells);
            rep.pressure_released += s.pressure.released;
            rep.emitted += s.emitted;
            rep.left_domain += s.left_domain;
            rep.lost_in_solid += s.lost_in_solid;
            rep.solid_pushouts += s.solid_pushouts;
            rep.dt_range = [rep.dt_range[0].min(dt), rep.dt_range[1].max(dt)];
        }
        Ok(rep)
    }

    /// One substep of `dt` seconds (see the module docs).
    pub fn step(&mut self, dt: f32) -> Result<StepReport, FlipError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FlipError::InvalidParameter {
                name: "dt",
                value: dt as f64,
            });
        }
        let g = self.cfg.grid;
        let mut rep = StepReport {
            dt,
            ..Default::default()
        };
        let t0 = self.time as f32;
        let t1 = (self.time + dt as f64) as f32;

        let clock = Instant::now();
        self.prepare_boundaries(t0, t1);
        rep.timings.solids = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.sort();
        rep.timings.sort = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        rep.emitted = self.emit(t0);
        if rep.emitted > 0 {
            self.sort();
        }
        self.classify_cells(t0);
        rep.timings.emit = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        transfer::p2g(
            &g,
            &self.pos,
            &self.vel,
            &self.cell_start,
            &mut self.slabs,
            &mut self.u,
            &mut self.valid,
        );
        self.close_faces();
        rep.timings.p2g = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        // Rings of extrapolation: as many as the step moves a particle (its CFL number,
        // rounded up) plus two, at most the configured `⌈cfl⌉ + 2`: a step shorter than
        // the CFL limit (capped by max_dt or the frame) needs fewer.
        let rings = self.step_rings(dt);
        self.extrapolate(rings);
        rep.timings.extrapolate = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        for a in 0..3 {
            self.u_old[a].clone_from(&self.u[a]);
        }
        self.add_gravity(dt);
        self.ps.assemble(
            &g,
            &self.cell_type,
            [&self.theta[0], &self.theta[1], &self.theta[2]],
            [&self.u[0], &self.u[1], &self.u[2]],
            [&self.u_solid[0], &self.u_solid[1], &self.u_solid[2]],
        );
        let pcg_clock = Instant::now();
        rep.pressure = self.ps.solve(&self.cfg.pressure);
        if self.cfg.pressure.separating {
            self.separate_walls(&mut rep.pressure);
        }
        rep.timings.pcg = pcg_clock.elapsed().as_secs_f64();
        for a in 0..3 {
            apply_pressure(
                &g,
                a,
                &self.ps,
                &self.theta[a],
                &mut self.u[a],
                &mut self.valid[a],
            );
        }
        rep.timings.pressure = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.extrapolate(rings);
        rep.timings.extrapolate += clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        for a in 0..3 {
            let (u, du) = (&self.u[a], &mut self.u_old[a]);
            du.par_iter_mut()
                .zip(u.par_iter())
                .for_each(|(d, &n)| *d = n - *d);
        }
        transfer::g2p(
            &g,
            &self.pos,
            &mut self.vel,
            &mut self.pic,
            [&self.u[0], &self.u[1], &self.u[2]],
            [&self.u_old[0], &self.u_old[1], &self.u_old[2]],
            step_blend(self.cfg.blend, self.cfg.blend_step, dt),
            self.cfg.mean_velocity_advection,
        );
        self.emitter_velocities(t0);
        rep.timings.g2p = clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let (left, lost, pushed) = self.advect(dt, t1);
        rep.left_domain = left;
        rep.lost_in_solid = lost;
        rep.solid_pushouts = pushed;
        rep.timings.advect = clock.elapsed().as_secs_f64();

        self.time += dt as f64;
        self.counters.emitted += rep.emitted as u64;
        self.counters.left_domain += left as u64;
        self.counters.lost_in_solid += lost as u64;
        self.counters.solid_pushouts += pushed as u64;
        Ok(rep)
    }

    fn sort(&mut self) {
        transfer::sort_by_cell(
            &self.cfg.grid,
            &mut self.pos,
            &mut self.vel,
            &mut self.ids,
            &mut self.keys,
            &mut self.cell_start,
            &mut self.perm,
            &mut self.tmp3,
        );
    }

    fn emitter_active(e: &Emitter, t: f32) -> bool {
        t >= e.start && t < e.end
    }

    /// Open fractions and solid velocities at the end of the step: static fractions, the
    /// moving spheres folded in around their bounding boxes, active emitters' faces.
    fn prepare_boundaries(&mut self, t0: f32, t1: f32) {
        if !self.dynamic {
            return;
        }
        let g = self.cfg.grid;
        for a in 0..3 {
            self.theta[a].copy_from_slice(&self.theta_base[a]);
            self.u_solid[a].fill(0.0);
        }
        let boxes = self.solids.moving_node_boxes(&g, t1);
        if !boxes.is_empty() {
            self.node_phi.copy_from_slice(&self.node_phi_static);
            let nd = g.node_dims();
            for bx in &boxes {
                for k in bx[2][0]..bx[2][1] {
                    for j in bx[1][0]..bx[1][1] {
                        for i in bx[0][0]..bx[0][1] {
                            let p = [i as f32 * g.dx, j as f32 * g.dx, k as f32 * g.dx];
                            let ni = g.node_index(i, j, k);
                            let mut phi = self.node_phi_static[ni];
                            for s in &self.solids.solids {
                                if let Solid::Sphere(m) = s {
                                    phi = phi.min(sphere_sdf(p, m.centre_at(t1), m.radius));
                                }
                            }
                            self.node_phi[ni] = phi;
                        }
                    }
                }
                for a in 0..3 {
                    let fd = g.face_dims(a);
                    let lim = |ax: usize| {
                        let lo = bx[ax][0];
                        let hi = bx[ax][1].min(fd[ax]);
                        (lo, hi)
                    };
                    let (x0, x1) = lim(0);
                    let (y0, y1) = lim(1);
                    let (z0, z1) = lim(2);
                    for k in z0..z1 {
                        for j in y0..y1 {
                            for i in x0..x1 {
                                let c = [i, j, k];
                                // Faces whose corners leave the node grid do not exist.
                                if (0..3).any(|ax| ax != a && c[ax] + 1 >= nd[ax]) {
                                    continue;
                                }
                                let f = g.face_index(a, i, j, k);
                                let idx = c[a];
                                let n = g.cells()[a];
                                let wall = (idx == 0 && !self.cfg.open[2 * a])
                                    || (idx == n && !self.cfg.open[2 * a + 1]);
                                let th = if wall {
                                    0.0
                                } else {
                                    let cs = face_corners(&g, a, i, j, k);
                                    face_open_fraction(cs.map(|q| self.node_phi[q]))
                                };
                                self.theta[a][f] = th;
                                let fp = g.face_position(a, i, j, k);
                                for s in &self.solids.solids {
                                    if let Solid::Sphere(m) = s {
                                        if sphere_sdf(fp, m.centre_at(t1), m.radius) < g.dx {
                                            self.u_solid[a][f] = m.velocity_at(t1)[a];
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // Active emitters: closed faces carrying the nozzle velocity.
        let n = g.cells();
        for (ei, es) in self.emitters.iter().enumerate() {
            if !Self::emitter_active(&es.e, t0) {
                continue;
            }
            let v = es.e.velocity;
            for &c in &es.cells {
                let c = c as usize;
                let ijk = [
                    (c % n[0] as usize) as u32,
                    ((c / n[0] as usize) % n[1] as usize) as u32,
                    (c / (n[0] as usize * n[1] as usize)) as u32,
                ];
                for a in 0..3 {
                    for side in 0..2u32 {
                        let mut fi = ijk;
                        fi[a] += side;
                        let f = g.face_index(a, fi[0], fi[1], fi[2]);
                        let sign = if side == 1 { 1.0 } else { -1.0 };
                        let mut nb = ijk;
                        let inside = if side == 1 {
                            nb[a] += 1;
                            nb[a] < n[a]
                        } else if nb[a] > 0 {
                            nb[a] -= 1;
                            true
                        } else {
                            false
                        };
                        let interior = inside
                            && self.emitter_of[g.cell_index(nb[0], nb[1], nb[2])] as usize
                                == ei + 1;
                        self.theta[a][f] = 0.0;
                        self.u_solid[a][f] = if interior || sign * v[a] > 0.0 {
                            v[a]
                        } else {
                            0.0
                        };
                    }
                }
            }
        }
    }

    /// Fills the empty sub-cells of active emitters; returns the number added.
    fn emit(&mut self, t0: f32) -> u32 {
        if self.emitters.is_empty() {
            return 0;
        }
        let g = self.cfg.grid;
        let n = self.cfg.particles_per_axis;
        let n3 = n * n * n;
        let nn = g.cells();
        let stream = self.emit_stream.wrapping_add(1);
        self.emit_stream = stream;
        let mut added = 0u32;
        for es in &self.emitters {
            if !Self::emitter_active(&es.e, t0) {
                continue;
            }
            for &c in &es.cells {
                let c = c as usize;
                let ijk = [
                    (c % nn[0] as usize) as u32,
                    ((c / nn[0] as usize) % nn[1] as usize) as u32,
                    (c / (nn[0] as usize * nn[1] as usize)) as u32,
                ];
                let mut occupied = 0u64;
                for p in self.cell_start[c]..self.cell_start[c + 1] {
                    let x = self.pos[p as usize];
                    let mut s = 0u32;
                    let mut mul = 1u32;
                    for a in 0..3 {
                        let local = (x[a] / g.dx - ijk[a] as f32) * n as f32;
                        let si = (local.floor().max(0.0) as u32).min(n - 1);
                        s += si * mul;
                        mul *= n;
                    }
                    occupied |= 1 << s;
                }
                for sub in 0..n3 {
                    if occupied & (1 << sub) == 0 {
                        let p = jittered_position(
                            &g,
                            ijk,
                            n,
                            sub,
                            self.cfg.jitter,
                            self.cfg.seed,
                            stream,
                        );
                        self.pos.push(p);
                        self.vel.push(es.e.velocity);
                        self.ids.push(self.next_id);
                        self.next_id = self.next_id.wrapping_add(1);
                        added += 1;
                    }
                }
            }
        }
        added
    }

    fn classify_cells(&mut self, t0: f32) {
        let cs = &self.cell_start;
        let em = &self.emitter_of;
        let active: Vec<bool> = self
            .emitters
            .iter()
            .map(|e| Self::emitter_active(&e.e, t0))
            .collect();
        self.cell_type
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, t)| {
                let e = em[c];
                *t = if e > 0 && active[e as usize - 1] {
                    EMITTER
                } else if cs[c + 1] > cs[c] {
                    FLUID
                } else {
                    AIR
                };
            });
        if self.solids.is_empty() {
            return;
        }
        // The liquid extends into the solids (as Batty et al. extrapolate the liquid level
        // set): an empty cell whose centre is inside a solid is liquid when a face
        // neighbour holds particles, not a free surface (which would be a p = 0 hole in
        // the water next to every obstacle).
        let g = self.cfg.grid;
        let n = g.cells();
        let (np, cs) = (&self.node_phi, &self.cell_start);
        let has = |c: usize| cs[c + 1] > cs[c] && em[c] == 0;
        self.cell_type
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, t)| {
                if *t != AIR {
                    return;
                }
                let i = (c % n[0] as usize) as u32;
                let j = ((c / n[0] as usize) % n[1] as usize) as u32;
                let k = (c / (n[0] as usize * n[1] as usize)) as u32;
                let mut phi = 0.0f32;
                for (di, dj, dk) in CORNERS {
                    phi += np[g.node_index(i + di, j + dj, k + dk)];
                }
                if phi.is_nan() || phi >= 0.0 {
                    return;
                }
                let nb = [
                    (i > 0).then(|| c - 1),
                    (i + 1 < n[0]).then(|| c + 1),
                    (j > 0).then(|| c - n[0] as usize),
                    (j + 1 < n[1]).then(|| c + n[0] as usize),
                    (k > 0).then(|| c - (n[0] * n[1]) as usize),
                    (k + 1 < n[2]).then(|| c + (n[0] * n[1]) as usize),
                ];
                if nb.iter().flatten().any(|&m| has(m)) {
                    *t = FLUID;
                }
            });
    }

    /// The separating-wall rule ([`PressureConfig::separating`]): cells pulled by a wall
    /// become air and the system is solved again, at most [`pressure::SEPARATION_PASSES`]
    /// times. The report keeps the last solve's residual and sums the iterations.
    fn separate_walls(&mut self, rep: &mut PressureReport) {
        let g = self.cfg.grid;
        for _ in 0..pressure::SEPARATION_PASSES {
            let threshold = self.cfg.pressure.tolerance * rep.initial;
            let theta = [&self.theta[0][..], &self.theta[1][..], &self.theta[2][..]];
            let cells = self.ps.wall_tension_cells(&g, theta, threshold);
            if cells.is_empty() {
                return;
            }
            for &c in &cells {
                self.cell_type[c as usize] = AIR;
            }
            self.ps.assemble(
                &g,
                &self.cell_type,
                theta,
                [&self.u[0], &self.u[1], &self.u[2]],
                [&self.u_solid[0], &self.u_solid[1], &self.u_solid[2]],
            );
            let again = self.ps.solve(&self.cfg.pressure);
            *rep = PressureReport {
                cells: again.cells,
                iterations: rep.iterations + again.iterations,
                residual: again.residual,
                initial: rep.initial,
                converged: again.converged,
                released: rep.released + cells.len() as u32,
                solves: rep.solves + 1,
            };
        }
    }

    /// Closed faces (θ = 0) take the solid velocity and count as known.
    fn close_faces(&mut self) {
        for a in 0..3 {
            let (th, us) = (&self.theta[a], &self.u_solid[a]);
            self.u[a]
                .par_iter_mut()
                .zip(self.valid[a].par_iter_mut())
                .enumerate()
                .for_each(|(f, (u, v))| {
                    if th[f] <= 0.0 {
                        *u = us[f];
                        *v = 1;
                    }
                });
        }
    }

    fn extrapolate(&mut self, layers: u32) {
        for a in 0..3 {
            transfer::extrapolate(
                self.cfg.grid.face_dims(a),
                &mut self.u[a],
                &mut self.valid[a],
                layers,
                &mut self.frontier,
                &mut self.next,
            );
        }
    }

    /// The extrapolation rings a step of `dt` needs (see `step`).
    fn step_rings(&self, dt: f32) -> u32 {
        let max = self.cfg.layers();
        if self.cfg.extrapolation_layers > 0 {
            return max;
        }
        match self.speed_bound() {
            Ok(s) => {
                let cells = (s * dt / self.cfg.grid.dx).ceil();
                if cells.is_finite() {
                    (cells.max(1.0) as u32 + 2).min(max)
                } else {
                    max
                }
            }
            Err(_) => max,
        }
    }

    fn add_gravity(&mut self, dt: f32) {
        for a in 0..3 {
            let gv = self.cfg.gravity[a] * dt;
            if gv == 0.0 {
                continue;
            }
            let th = &self.theta[a];
            self.u[a].par_iter_mut().enumerate().for_each(|(f, u)| {
                if th[f] > 0.0 {
                    *u += gv;
                }
            });
        }
    }

    /// Particles inside active emitters move with the nozzle.
    fn emitter_velocities(&mut self, t0: f32) {
        for es in &self.emitters {
            if !Self::emitter_active(&es.e, t0) {
                continue;
            }
            for &c in &es.cells {
                let c = c as usize;
                for p in self.cell_start[c]..self.cell_start[c + 1] {
                    self.vel[p as usize] = es.e.velocity;
                }
            }
        }
    }

    /// RK2 advection, collisions, removal of the particles that left or were lost.
    fn advect(&mut self, dt: f32, t1: f32) -> (u32, u32, u32) {
        let g = self.cfg.grid;
        let n = self.pos.len();
        self.flags.resize(n, KEEP);
        let u = [&self.u[0][..], &self.u[1][..], &self.u[2][..]];
        let du = [&self.u_old[0][..], &self.u_old[1][..], &self.u_old[2][..]];
        let avg = self.cfg.mean_velocity_advection;
        let size = g.size();
        let wall = 1e-3 * g.dx;
        let open = self.cfg.open;
        let solids = &self.solids;
        let sm = self.solid_margin();
        let pic = &self.pic;
        self.pos
            .par_iter_mut()
            .zip(self.vel.par_iter_mut())
            .zip(self.flags.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((p, v), fl))| {
                // RK2 (midpoint) in sub-steps of at most a cell (`advection_substeps`: one
                // for all but the fast particles of a step above CFL 1); the first stage
                // u(x) was sampled by grid-to-particle. Walls and solids after each.
                let vel = |q| {
                    if avg {
                        interpolate_mean_velocity(&g, u, du, q)
                    } else {
                        interpolate_velocity(&g, u, q)
                    }
                };
                // k1 = vel(p), sampled by grid-to-particle.
                let n = advection_substeps(pic[i], dt, g.dx);
                let h = if n == 1 { dt } else { dt / n as f32 };
                let mut x = rk2_from(*p, h, pic[i], vel);
                *fl = collide(&mut x, *p, v, size, wall, &open, solids, sm, t1);
                let mut k = 1;
                while k < n && (*fl == KEEP || *fl == PUSHED) {
                    let prev = x;
                    x = rk2(prev, h, vel);
                    match collide(&mut x, prev, v, size, wall, &open, solids, sm, t1) {
                        KEEP => {}
                        f => *fl = f,
                    }
                    k += 1;
                }
                *p = x;
            });
        let (mut left, mut lost, mut pushed) = (0u32, 0u32, 0u32);
        for &f in &self.flags {
            match f {
                LEFT => left += 1,
                LOST => lost += 1,
                PUSHED => pushed += 1,
                _ => {}
            }
        }
        if left + lost > 0 {
            let mut w = 0;
            for r in 0..n {
                if self.flags[r] != LEFT && self.flags[r] != LOST {
                    self.pos[w] = self.pos[r];
                    self.vel[w] = self.vel[r];
                    self.ids[w] = self.ids[r];
                    w += 1;
                }
            }
            self.pos.truncate(w);
            self.vel.truncate(w);
            self.ids.truncate(w);
        }
        (left, lost, pushed)
    }
}

/// Walls and solids for one particle after advection from `prev`; returns KEEP, LEFT,
/// LOST or PUSHED. A particle inside a solid is projected to its surface along the
/// distance gradient (a few Newton steps, enough for concave corners between solids in
/// most cases); if that fails it goes back to `prev` when `prev` is outside every solid,
/// and only if both fail is it lost (and counted).
#[allow(clippy::too_many_arguments)]
#[inline]
fn collide(
    x: &mut [f32; 3],
    prev: [f32; 3],
    v: &mut [f32; 3],
    size: [f32; 3],
    wall: f32,
    open: &[bool; 6],
    solids: &SolidSet,
    margin: f32,
    t: f32,
) -> u8 {
    if !x.iter().all(|c| c.is_finite()) {
        return LOST;
    }
    for a in 0..3 {
        if x[a] < wall {
            if open[2 * a] {
                return LEFT;
            }
            x[a] = wall;
            v[a] = v[a].max(0.0);
        } else if x[a] > size[a] - wall {
            if open[2 * a + 1] {
                return LEFT;
            }
            x[a] = size[a] - wall;
            v[a] = v[a].min(0.0);
        }
    }
    if solids.is_empty() {
        return KEEP;
    }
    let (mut phi, _) = solids.sdf(*x, t);
    if phi >= margin {
        return KEEP;
    }
    for _ in 0..8 {
        let nrm = solids.normal(*x, t);
        let push = margin - phi;
        for a in 0..3 {
            x[a] = (x[a] + push * nrm[a]).clamp(wall, size[a] - wall);
        }
        phi = solids.sdf(*x, t).0;
        if phi >= 0.5 * margin {
            break;
        }
    }
    if phi < 0.0 {
        let (back, vs) = solids.sdf(prev, t);
        if back < 0.0 {
            return LOST;
        }
        *x = prev;
        *v = vs;
        return PUSHED;
    }
    let (_, vs) = solids.sdf(*x, t);
    let nrm = solids.normal(*x, t);
    let vn = (v[0] - vs[0]) * nrm[0] + (v[1] - vs[1]) * nrm[1] + (v[2] - vs[2]) * nrm[2];
    if vn < 0.0 {
        for a in 0..3 {
            v[a] -= vn * nrm[a];
        }
    }
    PUSHED
}
