//! `spindrift run SCENE.toml|PRESET`: simulates a scene (docs/DESIGN.md §1 and §6).
//!
//! Per frame: the FLIP update (CFL substeps), then the [`Enhancer`] over the solver's
//! particles: depth capture of #D layers with peeling between them, the analysis through
//! `spindrift_core::analysis::Analyzer`, and the diffuse stage.
//! [`Pipeline::step_frame`] returns a [`FrameOutput`] that keeps each layer's depth,
//! velocity and final criterion y.
//!
//! Outputs, each written atomically (a temporary name renamed into place):
//! `stats.jsonl` (one object per frame, rewritten whole after each frame), binary
//! little-endian `fluid_NNNN.ply` (float x y z vx vy vz, uint id), and heat maps per layer
//! (`depth_L{l}_NNNN.png`, `y_L{l}_NNNN.png`) for the frames `[output]` selects. The scene
//! is validated and the solver built before the output folder is created: a bad scene
//! writes nothing.
//!
//! (Over 600 lines: the `Pipeline` of one frame and the `run` command's driver with its
//! progress and end-of-run summary; moving the `Pipeline` into a library crate is issue 13's
//! work.)

use crate::backend::BackendChoice;
use crate::enhancer::{
    write_diffuse_ply, write_frame_preview, write_heat_maps, Enhancer, EnhancerConfig, StatsLog,
};
use crate::io::write_atomic;
use crate::outdir::OutputDir;
use crate::scene::{self, Scene};
use anyhow::{anyhow, bail, Result};
use glam::Vec3;
use serde::Serialize;
use spindrift_core::particles::bulk_count;
use spindrift_core::traits::AnalysisBackend;
use spindrift_cpu::capture::LayerCapture;
use spindrift_cpu::diffuse::{
    ply_file_name, Aabb, Collider, DiffuseConfig, DiffuseParticle, ProjectedGrid, SceneGeometry,
};
use spindrift_cpu::flip::{FlipSolver, StepTimings};
use spindrift_cpu::CpuBackend;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `spindrift run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Scene file (TOML) or preset name (`spindrift presets` lists them).
    pub scene: String,
    /// Number of frames (overrides time.frames).
    #[arg(long)]
    pub frames: Option<u32>,
    /// Output folder [out/NAME].
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Backend.
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
    /// Seed of the particle jitter and every other random draw (overrides particles.seed).
    #[arg(long)]
    pub seed: Option<u32>,
    /// Override a scene key: `section.key=VALUE` (VALUE in TOML syntax), repeatable.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub out: crate::outdir::OutputArgs,
}

pub use crate::enhancer::DiffuseCounts;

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
}

/// The solver's solids as a collider for the diffuse particles.
struct SolverSolids<'a>(&'a FlipSolver);

impl Collider for SolverSolids<'_> {
    fn sdf(&self, p: Vec3) -> f32 {
        self.0.solid_distance(p.to_array())
    }
}

/// The diffuse system's configuration from the scene's `[diffuse]` section, with the
/// classification's bulk count derived from the FLIP particle density.
pub fn diffuse_config(s: &Scene) -> Result<DiffuseConfig> {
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
        .map_err(|e| anyhow!("diffuse: {e}"))?;
    let ppc = (s.flip.particles_per_axis as f32).powi(3);
    c.thresholds.bulk_count = bulk_count(
        c.classify_radius * s.particle_diameter,
        ppc / (dx * dx * dx),
    );
    c.validate().map_err(|e| anyhow!("diffuse: {e}"))?;
    Ok(c)
}

/// The enhancer's configuration of a scene: its camera, layers, analysis and (when
/// `[diffuse] enabled`) the diffuse system over the domain `[0, size]`.
pub fn enhancer_config(s: &Scene) -> Result<EnhancerConfig> {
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
        lambda: s.lambda,
        params: s.params,
        scales: s.scales,
        fps: s.fps,
        diffuse,
    })
}

impl Pipeline<CpuBackend> {
    /// Builds the solver (seeding the fluid) and the analyzer on the CPU backend.
    pub fn new(scene: Scene) -> Result<Self> {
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
    pub fn with_backend(scene: Scene, backend: B) -> Result<Self> {
        crate::limits::check_scene(&scene)?;
        let mut solver = FlipSolver::new(scene.flip, scene.solids.clone(), scene.emitters.clone())
            .map_err(|e| anyhow!("{e}"))?;
        solver.seed(&scene.fluid).map_err(|e| anyhow!("{e}"))?;
        let enhancer = Enhancer::with_backend(enhancer_config(&scene)?, backend)?;
        Ok(Self {
            scene,
            solver,
            enhancer,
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

    /// The solver.
    pub fn solver(&self) -> &FlipSolver {
        &self.solver
    }

    /// Runs one frame: FLIP, then capture and peeling, analysis and the diffuse stage.
    pub fn step_frame(&mut self) -> Result<FrameOutput> {
        let s = &self.scene;
        let frame = self.enhancer.frame();
        let clock = Instant::now();
        let flip = self
            .solver
            .advance_frame((1.0 / s.fps) as f32)
            .map_err(|e| anyhow!("frame {frame}: {e}"))?;
        let flip_ms = ms(clock);
        let solids = SolverSolids(&self.solver);
        let collider: Option<&dyn Collider> = if s.solids.is_empty() {
            None
        } else {
            Some(&solids)
        };
        let e =
            self.enhancer
                .process(self.solver.positions(), self.solver.velocities(), collider)?;
        let c = self.solver.counters();
        let floor = 2.0 * s.particle_diameter;
        let front_x = self
            .solver
            .positions()
            .iter()
            .filter(|p| p[1] <= floor)
            .map(|p| p[0])
            .reduce(f32::max);
        let t = e.times;
        let stats = FrameStats {
            frame,
            time: self.solver.time(),
            fluid_particles: self.solver.particle_count(),
            diffuse: e.diffuse,
            dropped_seeds: e.dropped_seeds,
            born: e.born,
            born_centroid: e.born_centroid,
            diffuse_backend: e.diffuse_backend,
            max_speed: self.solver.max_speed(),
            front_x,
            layers: s.layers,
            flip: flip_ms,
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
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Writes the fluid particles as binary little-endian PLY (float x y z vx vy vz, uint id:
/// the particle's stable id, the same in every frame).
pub fn write_ply(path: &Path, pos: &[[f32; 3]], vel: &[[f32; 3]], ids: &[u32]) -> Result<()> {
    write_atomic(path, |f| {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment spindrift fluid particles\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nproperty uint id\nend_header\n",
            pos.len()
        )?;
        for ((p, v), id) in pos.iter().zip(vel).zip(ids) {
            for c in p.iter().chain(v) {
                w.write_all(&c.to_le_bytes())?;
            }
            w.write_all(&id.to_le_bytes())?;
        }
        w.flush()?;
        Ok(())
    })
}

pub fn main(a: RunArgs) -> Result<()> {
    #[cfg(not(feature = "wgpu"))]
    if a.backend == BackendChoice::Wgpu {
        return Err(crate::backend::wgpu_unavailable());
    }
    let mut sets = a.set.clone();
    sets.extend(a.out.sets());
    if let Some(n) = a.frames {
        if n == 0 {
            bail!("--frames must be at least 1");
        }
        sets.push(format!("time.frames={n}"));
    }
    if let Some(s) = a.seed {
        sets.push(format!("particles.seed={s}"));
    }
    a.out.apply_memory_budget()?;
    let scene = scene::load(&a.scene, &sets)?;
    let out_dir = a
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
    match a.backend {
        BackendChoice::Cpu => run_frames(Pipeline::new(scene)?, &out_dir, a.out.force, a.backend),
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                // Capture, peeling, the analysis and the diffuse stage run on the GPU; FLIP
                // stays on the CPU.
                let g = spindrift_wgpu::WgpuBackend::new()?;
                let mut pipe = Pipeline::with_backend(scene, g)?;
                pipe.use_gpu_capture();
                pipe.use_gpu_diffuse()?;
                run_frames(pipe, &out_dir, a.out.force, a.backend)
            }
            #[cfg(not(feature = "wgpu"))]
            Err(crate::backend::wgpu_unavailable())
        }
    }
}

#[cfg(feature = "wgpu")]
impl Pipeline<spindrift_wgpu::WgpuBackend> {
    /// Captures and peels on the GPU from now on (`Enhancer::use_gpu_capture`).
    pub fn use_gpu_capture(&mut self) {
        self.enhancer.use_gpu_capture();
    }

    /// Runs the diffuse stage on the GPU from now on (`Enhancer::use_gpu_diffuse`; before
    /// the first frame).
    pub fn use_gpu_diffuse(&mut self) -> Result<()> {
        self.enhancer.use_gpu_diffuse()
    }
}

/// Runs every frame of the scene and writes its outputs; a failure removes them
/// ([`OutputDir::abandon`]).
/// With `[render]`, the frames are rendered on `backend` too.
fn run_frames<B: AnalysisBackend>(
    pipe: Pipeline<B>,
    out_dir: &Path,
    force: bool,
    backend: BackendChoice,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let out = OutputDir::prepare(out_dir, force)?;
    let (frames, name) = (pipe.scene().frames, pipe.scene().name.clone());
    // What it does goes to stdout, so that stderr holds nothing but an error's one line.
    println!(
        "spindrift run {name}: {frames} frames into {}",
        out_dir.display()
    );
    let mut done = 0;
    let start = Instant::now();
    let render = crate::render::RunRender::new(pipe.scene(), out_dir, backend)?;
    // `write_frames` takes the pipeline and drops it before the render allocates its images.
    let res = write_frames(pipe, out_dir, &mut done).and_then(|summary| {
        let secs = start.elapsed().as_secs_f64();
        let line = render.map(crate::render::RunRender::render).transpose()?;
        Ok((summary, secs, line))
    });
    match res {
        Ok((summary, secs, line)) => {
            out.finish()?;
            println!("{}", summary.report(out_dir, secs));
            if let Some(l) = line {
                println!("{l}");
            }
            Ok(())
        }
        Err(e) => Err(out.abandon(e, done)),
    }
}

/// What a finished run says it did (printed on stdout).
#[derive(Default)]
struct RunSummary {
    frames: u32,
    fluid: usize,
    left_domain: u64,
    peak_alive: u64,
    peak_frame: u32,
    last: DiffuseCounts,
    born: DiffuseCounts,
    dropped: u64,
    diffuse: bool,
}

impl RunSummary {
    fn push(&mut self, s: &FrameStats) {
        self.frames += 1;
        self.fluid = s.fluid_particles;
        self.left_domain = s.left_domain;
        let alive = s.diffuse.spray + s.diffuse.foam + s.diffuse.bubble;
        if alive > self.peak_alive {
            (self.peak_alive, self.peak_frame) = (alive, s.frame);
        }
        self.last = s.diffuse;
        self.born.spray += s.born.spray;
        self.born.foam += s.born.foam;
        self.born.bubble += s.born.bubble;
        self.dropped += s.dropped_seeds;
        self.diffuse |= s.diffuse_backend.is_some();
    }

    /// Lines: the time, the fluid, the whitewater, and each kind of file written.
    fn report(&self, dir: &Path, secs: f64) -> String {
        let mut out = format!(
            "done: {} frames in {:.1} s ({:.2} s per frame); {} fluid particles at the end",
            self.frames,
            secs,
            secs / self.frames.max(1) as f64,
            self.fluid
        );
        if self.left_domain > 0 {
            out += &format!(", {} left through open sides", self.left_domain);
        }
        if self.diffuse {
            let (l, b) = (&self.last, &self.born);
            out += &format!(
                "\nwhitewater: most alive {} (frame {}); at the end {} spray, {} foam, {} bubbles; born {} spray, {} foam, {} bubbles; {} seeds dropped",
                self.peak_alive, self.peak_frame, l.spray, l.foam, l.bubble, b.spray, b.foam,
                b.bubble, self.dropped
            );
        }
        out += &format!("\nwrote {}:", dir.display());
        for (what, n) in written_files(dir) {
            out += &format!("\n  {what}: {n}");
        }
        out
    }
}

/// The kinds of file in `dir` (`fluid_*.ply`, `preview_*.png`, …) and how many of each.
fn written_files(dir: &Path) -> Vec<(String, usize)> {
    let mut kinds: std::collections::BTreeMap<String, usize> = Default::default();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        // `depth_L0_0030.png` → `depth_L0_*.png`; `stats.jsonl` stays itself.
        let kind = match (name.rfind('_'), name.rfind('.')) {
            (Some(u), Some(d)) if u < d && name[u + 1..d].bytes().all(|c| c.is_ascii_digit()) => {
                format!("{}_*{}", &name[..u], &name[d..])
            }
            _ => name,
        };
        *kinds.entry(kind).or_default() += 1;
    }
    kinds.into_iter().collect()
}

fn write_frames<B: AnalysisBackend>(
    mut pipe: Pipeline<B>,
    out_dir: &Path,
    done: &mut u32,
) -> Result<RunSummary>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let frames = pipe.scene().frames;
    let bar = progress_bar(frames as u64);
    let mut lines = ProgressLines::new(frames);
    let mut summary = RunSummary::default();
    let mut log = StatsLog::new(out_dir);
    for _ in 0..frames {
        let fo = pipe.step_frame()?;
        let f = fo.frame;
        let s = pipe.scene();
        let ply_now = s.output.ply && f.is_multiple_of(s.output.ply_every);
        if ply_now {
            write_ply(
                &out_dir.join(format!("fluid_{f:04}.ply")),
                pipe.solver().positions(),
                pipe.solver().velocities(),
                pipe.solver().ids(),
            )?;
        }
        if let Some(sys) = pipe.diffuse() {
            if ply_now {
                write_diffuse_ply(&out_dir.join(ply_file_name(f)), sys, Vec3::ZERO)?;
            }
            if s.output.preview {
                write_frame_preview(
                    &out_dir.join(format!("preview_{f:04}.png")),
                    pipe.solver().grid().size(),
                    pipe.solver().positions(),
                    sys,
                )?;
            }
        }
        write_heat_maps(out_dir, &s.output, &s.capture, f, &fo.layers, &fo.y)?;
        log.push(&fo.stats)?;
        bar.set_message(format!(
            "{} particles, flip {:.0} ms",
            fo.stats.fluid_particles, fo.stats.flip
        ));
        bar.inc(1);
        lines.frame(&fo.stats);
        summary.push(&fo.stats);
        *done += 1;
    }
    bar.finish_and_clear();
    Ok(summary)
}

/// Without a terminal on stderr (a log, CI, a pipe), a progress line on stdout every
/// [`ProgressLines::EVERY`] seconds instead of the bar.
struct ProgressLines {
    on: bool,
    frames: u32,
    start: Instant,
    last: Instant,
}

impl ProgressLines {
    const EVERY: f64 = 5.0;

    fn new(frames: u32) -> Self {
        use std::io::IsTerminal;
        let now = Instant::now();
        Self {
            on: !std::io::stderr().is_terminal(),
            frames,
            start: now,
            last: now,
        }
    }

    fn frame(&mut self, s: &FrameStats) {
        if !self.on || self.last.elapsed().as_secs_f64() < Self::EVERY {
            return;
        }
        self.last = Instant::now();
        let alive = s.diffuse.spray + s.diffuse.foam + s.diffuse.bubble;
        let el = self.start.elapsed().as_secs_f64();
        let k = s.frame + 1;
        let eta = el / k as f64 * (self.frames - k.min(self.frames)) as f64;
        println!(
            "frame {k}/{} (t = {:.2} s): {} fluid, {alive} diffuse; {el:.0} s elapsed, ~{eta:.0} s left",
            self.frames, s.time, s.fluid_particles
        );
    }
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
pub(crate) fn progress_bar(n: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{bar:40} {pos}/{len} frames [{elapsed_precise}<{eta_precise}] {msg}",
    ) {
        bar.set_style(style);
    }
    bar
}
