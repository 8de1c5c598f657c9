//! The per-frame pipeline of `spindrift run` (docs/DESIGN.md §1): the FLIP update (CFL
//! substeps), then the [`Enhancer`] over the solver's particles: depth capture of #D
//! layers with peeling between them, the analysis through
//! `spindrift_core::analysis::Analyzer`, and the diffuse stage.
//! [`Pipeline::step_frame`] returns a [`FrameOutput`] that keeps each layer's depth,
//! velocity and final criterion y, and the frame's [`FrameStats`] (one line of
//! `stats.jsonl`). Nothing here writes a file: the `spindrift` binary writes the outputs
//! (docs/DESIGN.md §6.2) with [`crate::ply`], [`crate::preview`] and [`crate::io`].

use crate::enhancer::{DiffuseCounts, Enhancer, EnhancerConfig};
use crate::scene::Scene;
use crate::Error;
use glam::Vec3;
use serde::Serialize;
use spindrift_core::particles::bulk_count;
use spindrift_core::traits::AnalysisBackend;
use spindrift_cpu::capture::LayerCapture;
use spindrift_cpu::diffuse::{
    Aabb, Collider, DiffuseConfig, DiffuseParticle, ProjectedGrid, SceneGeometry,
};
use spindrift_cpu::flip::{FlipSolver, FrameReport, ParticleCounters, SolidsAt, StepTimings};
use spindrift_cpu::CpuBackend;
use std::time::Instant;

/// One line of `stats.jsonl`. Stage times in milliseconds, named as in Table 1 (0 for a
/// stage the scene does not run): `an` the analysis of layer 0, `and` of all layers (0 for
/// #D = 1), `anl` the level analysis (0 for #D = 1), `dp`/`dpp` the diffuse stages (not run
/// here). `capture`, `peel` and the solver fields are additions.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct FrameStats {
    /// Frame index (0-based; the state after frame + 1 frame intervals).
    pub frame: u32,
    /// Simulated time at the end of the frame (s).
    pub time: f64,
    /// Fluid particles.
    pub fluid_particles: usize,
    /// Diffuse particles per class.
    pub diffuse: DiffuseCounts,
    /// Seeds dropped because the diffuse pool was full.
    pub dropped_seeds: u64,
    /// Diffuse particles born in the frame, per class at birth.
    pub born: DiffuseCounts,
    /// Centroid of the frame's births, world units (null: no births, or the wgpu stage).
    pub born_centroid: Option<[f32; 3]>,
    /// Where the diffuse stage ran: "cpu" or "wgpu" (null: diffuse off).
    pub diffuse_backend: Option<&'static str>,
    /// Largest fluid particle speed (m/s).
    pub max_speed: f32,
    /// Largest x of the fluid particles within 2·d_p of the floor (null: none there).
    pub front_x: Option<f32>,
    /// #D.
    pub layers: usize,
    /// FLIP update (ms).
    pub flip: f64,
    /// Analysis of layer 0 (ms).
    pub an: f64,
    /// Diffuse generation and advection (ms).
    pub dp: f64,
    /// Analysis of all layers (ms).
    #[serde(rename = "and")]
    pub and_: f64,
    /// Level analysis (ms).
    pub anl: f64,
    /// Diffuse generation after peeling (ms).
    pub dpp: f64,
    /// Depth and velocity capture of all layers (ms).
    pub capture: f64,
    /// Peeling (ms).
    pub peel: f64,
    /// FLIP substeps in the frame.
    pub substeps: u32,
    /// PCG iterations summed over the substeps.
    pub pcg_iterations: u32,
    /// Largest PCG iteration count of a substep.
    pub pcg_max_iterations: u32,
    /// Largest final relative residual ‖r‖∞/‖b‖∞.
    pub pcg_residual: f64,
    /// Pressure unknowns (largest over the substeps).
    pub pressure_cells: u32,
    /// Cells the separating-wall rule released to air, summed over the substeps.
    pub pressure_released: u32,
    /// Fluid pixels per layer.
    pub fluid_pixels: Vec<usize>,
    /// Particles emitted so far.
    pub emitted: u64,
    /// Particles that left through open sides so far.
    pub left_domain: u64,
    /// Particles lost in solids so far.
    pub lost_in_solid: u64,
    /// Push-outs from solids in this frame.
    pub solid_pushouts: u32,
    /// The FLIP update split by stage (ms, summed over the substeps).
    pub flip_stages: StepTimings,
}

/// What one frame produced: the captured layers, the criterion per layer, the stats.
pub struct FrameOutput {
    /// Frame index.
    pub frame: u32,
    /// The captured layers (depth, velocity).
    pub layers: Vec<LayerCapture>,
    /// The final criterion y per layer (0 where there is no fluid), for diffuse seeding.
    pub y: Vec<Vec<f32>>,
    /// The stats line.
    pub stats: FrameStats,
}

/// The simulation of one scene, frame by frame: the FLIP solver, then the [`Enhancer`]
/// (capture, peeling, analysis, diffuse stage) over the solver's particles.
pub struct Pipeline<B: AnalysisBackend = CpuBackend> {
    scene: Scene,
    solver: FlipSolver,
    enhancer: Enhancer<B>,
    /// A frame the solver has simulated and the enhancer not yet processed (overlapped
    /// stepping, [`Pipeline::step_frame_overlapped`]).
    /// (An error of that frame's simulation waits here for the next call.)
    pending: Option<Result<Pending, Error>>,
}

/// The solids of a simulated frame, detached from the solver, as a collider for the
/// diffuse particles.
struct FrameSolids<'a>(&'a SolidsAt);

impl Collider for FrameSolids<'_> {
    fn sdf(&self, p: Vec3) -> f32 {
        self.0.distance(p.to_array())
    }
}

/// What a frame's stats need of the solver, read right after its `advance_frame`.
struct Simulated {
    report: FrameReport,
    ms: f64,
    time: f64,
    fluid_particles: usize,
    max_speed: f32,
    front_x: Option<f32>,
    counters: ParticleCounters,
}

impl Simulated {
    /// Advances the solver one frame of `s` (frame index `frame` for errors).
    fn run(solver: &mut FlipSolver, s: &Scene, frame: u32) -> Result<Self, Error> {
        let clock = Instant::now();
        let report = solver
            .advance_frame((1.0 / s.fps) as f32)
            .map_err(|e| Error::Flip(e).in_frame(frame))?;
        let ms = ms(clock);
        let floor = 2.0 * s.particle_diameter;
        let front_x = solver
            .positions()
            .iter()
            .filter(|p| p[1] <= floor)
            .map(|p| p[0])
            .reduce(f32::max);
        Ok(Self {
            report,
            ms,
            time: solver.time(),
            fluid_particles: solver.particle_count(),
            max_speed: solver.max_speed(),
            front_x,
            counters: solver.counters(),
        })
    }
}

/// A simulated frame with its own copy of the particles and solids, waiting for the
/// enhancer while the solver runs the next one.
struct Pending {
    sim: Simulated,
    pos: Vec<[f32; 3]>,
    vel: Vec<[f32; 3]>,
    solids: SolidsAt,
}

impl Pending {
    fn take(sim: Simulated, solver: &FlipSolver) -> Self {
        Self {
            sim,
            pos: solver.positions().to_vec(),
            vel: solver.velocities().to_vec(),
            solids: solver.solids_now(),
        }
    }
}

/// The enhancer over one simulated frame, and its output.
fn enhance<B: AnalysisBackend>(
    enhancer: &mut Enhancer<B>,
    s: &Scene,
    sim: Simulated,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    solids: Option<&dyn Collider>,
) -> Result<FrameOutput, Error>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let frame = enhancer.frame();
    let collider = if s.solids.is_empty() { None } else { solids };
    let e = enhancer.process(pos, vel, collider)?;
    let (flip, c, t) = (&sim.report, sim.counters, e.times);
    let stats = FrameStats {
        frame,
        time: sim.time,
        fluid_particles: sim.fluid_particles,
        diffuse: e.diffuse,
        dropped_seeds: e.dropped_seeds,
        born: e.born,
        born_centroid: e.born_centroid,
        diffuse_backend: e.diffuse_backend,
        max_speed: sim.max_speed,
        front_x: sim.front_x,
        layers: s.layers,
        flip: sim.ms,
        an: t.an,
        // DP: the whole diffuse stage; DPP: the same when it seeds from peeled layers.
        dp: t.dp,
        and_: t.and_,
        anl: t.anl,
        dpp: t.dpp,
        capture: t.capture,
        peel: t.peel,
        substeps: flip.substeps,
        pcg_iterations: flip.pcg_iterations,
        pcg_max_iterations: flip.pcg_max_iterations,
        pcg_residual: flip.pcg_max_residual,
        pressure_cells: flip.pressure_cells,
        pressure_released: flip.pressure_released,
        fluid_pixels: e.layers.iter().map(|l| l.fluid_pixels()).collect(),
        emitted: c.emitted,
        left_domain: c.left_domain,
        lost_in_solid: c.lost_in_solid,
        solid_pushouts: flip.solid_pushouts,
        flip_stages: flip.timings.scaled(1e3),
    };
    Ok(FrameOutput {
        frame,
        layers: e.layers,
        y: e.y,
        stats,
    })
}

/// The diffuse system's configuration from the scene's `[diffuse]` section, with the
/// classification's bulk count derived from the FLIP particle density.
pub fn diffuse_config(s: &Scene) -> Result<DiffuseConfig, Error> {
    let mut c = s
        .diffuse
        .to_config(s.flip.seed, Vec3::from_array(s.flip.gravity))?;
    let dx = s.flip.grid.dx;
    let n = s.flip.grid.cells();
    c.seeding = c
        .seeding
        .for_scene(
            s.capture.pixel_size,
            s.particle_diameter,
            dx * n[0] as f32,
            dx * n[2] as f32,
        )
        .map_err(|e| Error::Core(e).within("diffuse"))?;
    let ppc = (s.flip.particles_per_axis as f32).powi(3);
    c.thresholds.bulk_count = bulk_count(
        c.classify_radius * s.particle_diameter,
        ppc / (dx * dx * dx),
    );
    c.validate().map_err(|e| Error::Cpu(e).within("diffuse"))?;
    Ok(c)
}

/// The enhancer's configuration of a scene: its camera, layers, analysis and (when
/// `[diffuse] enabled`) the diffuse system over the domain `[0, size]`.
pub fn enhancer_config(s: &Scene) -> Result<EnhancerConfig, Error> {
    let diffuse = if s.diffuse_enabled {
        let cp = &s.capture;
        let geometry = SceneGeometry {
            domain: Aabb::new(Vec3::ZERO, Vec3::from_array(s.flip.grid.size())),
            grid: ProjectedGrid {
                dims: cp.dims(),
                origin_x: 0.0,
                origin_z: 0.0,
                pixel_size: cp.pixel_size,
                camera_y: cp.camera_y,
            },
            particle_diameter: s.particle_diameter,
            open: s.flip.open,
        };
        Some((diffuse_config(s)?, geometry))
    } else {
        None
    };
    Ok(EnhancerConfig {
        capture: s.capture,
        layers: s.layers,
        params: s.params,
        scales: s.scales,
        fps: s.fps,
        diffuse,
    })
}

impl Pipeline<CpuBackend> {
    /// Builds the solver (seeding the fluid) and the analyzer on the CPU backend.
    pub fn new(scene: Scene) -> Result<Self, Error> {
        Self::with_backend(scene, CpuBackend::new())
    }
}

impl<B: AnalysisBackend> Pipeline<B>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    /// Builds the solver (seeding the fluid) and the analyzer on `backend` (the FLIP
    /// solver runs on the CPU; the capture and the diffuse stage too, unless
    /// `use_gpu_capture` and `use_gpu_diffuse` move them to the GPU).
    pub fn with_backend(scene: Scene, backend: B) -> Result<Self, Error> {
        crate::limits::check_scene(&scene)?;
        let mut solver = FlipSolver::new(scene.flip, scene.solids.clone(), scene.emitters.clone())?;
        solver.seed(&scene.fluid)?;
        let enhancer = Enhancer::with_backend(enhancer_config(&scene)?, backend)?;
        Ok(Self {
            scene,
            solver,
            enhancer,
            pending: None,
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The living diffuse particles (None when `[diffuse] enabled = false`).
    pub fn diffuse(&self) -> Option<&[DiffuseParticle]> {
        self.enhancer.diffuse()
    }

    /// Ids and ages of [`Self::diffuse`], in the same order.
    pub fn diffuse_tags(&self) -> Option<&spindrift_cpu::diffuse::DiffuseTags> {
        self.enhancer.diffuse_tags()
    }

    /// The solver.
    pub fn solver(&self) -> &FlipSolver {
        &self.solver
    }

    /// Runs one frame: FLIP, then capture and peeling, analysis and the diffuse stage.
    /// After [`Self::step_frame_overlapped`] it first processes the frame that call left
    /// simulated (and simulates nothing), so the outputs come in order either way.
    pub fn step_frame(&mut self) -> Result<FrameOutput, Error> {
        if let Some(p) = self.pending.take() {
            let p = p?;
            let solids = FrameSolids(&p.solids);
            return enhance(
                &mut self.enhancer,
                &self.scene,
                p.sim,
                &p.pos,
                &p.vel,
                Some(&solids),
            );
        }
        let sim = Simulated::run(&mut self.solver, &self.scene, self.enhancer.frame())?;
        let at = self.solver.solids_now();
        let solids = FrameSolids(&at);
        let (pos, vel) = (self.solver.positions(), self.solver.velocities());
        enhance(
            &mut self.enhancer,
            &self.scene,
            sim,
            pos,
            vel,
            Some(&solids),
        )
    }

    /// One frame with the two halves overlapped: the enhancer processes the frame the
    /// solver simulated last (from a copy of its particles and solids) while the solver
    /// simulates the next, on the same thread pool, so that either fills the cores the
    /// other leaves idle (the pressure solve runs on one thread). Returns the same
    /// outputs, bit for bit and in the same order, as [`Self::step_frame`]; the solver is
    /// one frame ahead ([`Self::solver`] shows the next frame), and the first call
    /// simulates two frames. Costs a copy of the particles (24 bytes each) per frame.
    pub fn step_frame_overlapped(&mut self) -> Result<FrameOutput, Error>
    where
        Enhancer<B>: Send,
    {
        let frame = self.enhancer.frame();
        let p = match self.pending.take() {
            Some(p) => p?,
            None => Pending::take(
                Simulated::run(&mut self.solver, &self.scene, frame)?,
                &self.solver,
            ),
        };
        let (scene, enhancer, solver) = (&self.scene, &mut self.enhancer, &mut self.solver);
        let (out, next) = rayon::join(
            || {
                let solids = FrameSolids(&p.solids);
                enhance(enhancer, scene, p.sim, &p.pos, &p.vel, Some(&solids))
            },
            || Simulated::run(solver, scene, frame + 1),
        );
        // The next frame (or its error) waits for the next call, whatever this one gave.
        self.pending = Some(next.map(|sim| Pending::take(sim, &self.solver)));
        out
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

#[cfg(feature = "wgpu")]
impl Pipeline<spindrift_wgpu::WgpuBackend> {
    /// Captures and peels on the GPU from now on (`Enhancer::use_gpu_capture`).
    pub fn use_gpu_capture(&mut self) {
        self.enhancer.use_gpu_capture();
    }

    /// Runs the diffuse stage on the GPU from now on (`Enhancer::use_gpu_diffuse`; before
    /// the first frame).
    pub fn use_gpu_diffuse(&mut self) -> Result<(), Error> {
        self.enhancer.use_gpu_diffuse()
    }
}
