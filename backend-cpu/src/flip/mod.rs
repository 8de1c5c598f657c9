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
//! This file holds the solver, its accessors and the one step driver that runs the stages
//! in order. The parts live in their own files: `config` (inputs, configuration, reports),
//! `error` ([`FlipError`]), `boundaries` (fractions, cell types, walls, emitters),
//! `transfer` (p2g/g2p), `pressure`, `motion` (extrapolation, gravity, advection,
//! collisions), `solids`.

mod boundaries;
mod config;
mod error;
mod motion;
mod pressure;
mod solids;
mod transfer;

pub use config::*;
pub use error::FlipError;
pub use pressure::{Preconditioner, PressureConfig, PressureReport};
pub use solids::{HeightField, Solid, SolidsAt};

use pressure::{apply_pressure, PressureSolver, AIR, EMITTER, FLUID};
use rayon::prelude::*;
use solids::{face_corners, face_fractions, static_node_phi, SolidSet};

use spindrift_core::flip::{
    advection_substeps, cfl_dt, cfl_speed, face_open_fraction, interpolate_mean_velocity,
    interpolate_velocity, jittered_position, rk2, rk2_from, sphere_sdf, split_substep, MacGrid,
    PIC_FLIP_BLEND,
};
use std::time::Instant;

struct EmitterState {
    e: Emitter,
    cells: Vec<u32>,
}

/// The most substeps [`FlipSolver::advance_frame`] takes for one frame before it gives up
/// with an error (a CFL step that collapsed: a speed no physical flow of the scene reaches).
pub const MAX_SUBSTEPS: u32 = 1_000;

/// The 8 corner offsets of a cell.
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
    extrapolation: [transfer::ExtrapolationScratch; 3],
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
            extrapolation: Default::default(),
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
    /// The solids as they stand now, detached from the solver: [`SolidsAt::distance`] is
    /// [`Self::solid_distance`] at this time while the solver steps on (`Pipeline`'s
    /// overlapped frames hand it to the diffuse stage of the frame before).
    pub fn solids_now(&self) -> SolidsAt {
        SolidsAt::new(self.solids.clone(), self.time as f32)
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
}
