//! `spindrift run SCENE.toml|PRESET`: simulates a scene (SPEC §1 and §5).
//!
//! Per frame: the FLIP update (CFL substeps), depth capture of #D layers with peeling
//! between them, then the analysis through `spindrift_core::analysis::Analyzer` on the CPU
//! backend (`set_layer` and `analyze_layer` per layer, `analyze_levels`, `end_frame`).
//! [`Pipeline::step_frame`] returns a [`FrameOutput`] that keeps each layer's depth,
//! velocity and final criterion y for the diffuse-seeding stage.
//!
//! Outputs, each written atomically (a temporary name renamed into place):
//! `stats.jsonl` (one object per frame, rewritten whole after each frame), binary
//! little-endian `fluid_NNNN.ply` (float x y z vx vy vz), and heat maps per layer
//! (`depth_L{l}_NNNN.png`, `y_L{l}_NNNN.png`) for the frames `[output]` selects. The scene
//! is validated and the solver built before the output folder is created: a bad scene
//! writes nothing.

use crate::backend::BackendChoice;
use crate::io::{finite_range, heat_map_png, write_atomic};
use crate::scene::{self, Scene};
use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use spindrift_core::analysis::Analyzer;
use spindrift_core::traits::Backend;
use spindrift_cpu::capture::{capture_frame, CaptureScratch, LayerCapture};
use spindrift_cpu::flip::FlipSolver;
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
}

/// Diffuse particle counts per class (the diffuse stage is integrated separately; zeros
/// until then).
#[derive(Serialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct DiffuseCounts {
    /// Spray.
    pub spray: u64,
    /// Foam.
    pub foam: u64,
    /// Bubbles.
    pub bubble: u64,
}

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
    pub flip_stages: FlipStages,
}

/// The FLIP stages of a frame (ms).
#[derive(Serialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct FlipStages {
    /// Boundaries: face fractions and solid velocities.
    pub solids: f64,
    /// Counting sort by cell.
    pub sort: f64,
    /// Emitters and cell classification.
    pub emit: f64,
    /// Particle-to-grid.
    pub p2g: f64,
    /// Velocity extrapolation.
    pub extrapolate: f64,
    /// Pressure projection (assembly, PCG, update).
    pub pressure: f64,
    /// The PCG iterations alone.
    pub pcg: f64,
    /// Grid-to-particle.
    pub g2p: f64,
    /// Advection and collisions.
    pub advect: f64,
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

/// The simulation and analysis of one scene, frame by frame.
pub struct Pipeline {
    scene: Scene,
    solver: FlipSolver,
    backend: CpuBackend,
    analyzer: Analyzer<CpuBackend>,
    scratch: Vec<f32>,
    capture_scratch: CaptureScratch,
    active: Vec<bool>,
    frame: u32,
}

impl Pipeline {
    /// Builds the solver (seeding the fluid) and the analyzer.
    pub fn new(scene: Scene) -> Result<Self> {
        let mut solver = FlipSolver::new(scene.flip, scene.solids.clone(), scene.emitters.clone())
            .map_err(|e| anyhow!("{e}"))?;
        solver.seed(&scene.fluid).map_err(|e| anyhow!("{e}"))?;
        let backend = CpuBackend::new();
        let dims = scene.capture.dims();
        let analyzer = Analyzer::new(&backend, dims, scene.layers, scene.params, scene.scales)
            .map_err(|e| anyhow!("analysis: {e}"))?;
        Ok(Self {
            scratch: vec![0.0; 4 * dims.len()],
            scene,
            solver,
            backend,
            analyzer,
            capture_scratch: CaptureScratch::default(),
            active: Vec::new(),
            frame: 0,
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The solver.
    pub fn solver(&self) -> &FlipSolver {
        &self.solver
    }

    /// Runs one frame: FLIP, capture and peeling, analysis.
    pub fn step_frame(&mut self) -> Result<FrameOutput> {
        let s = &self.scene;
        let b = &self.backend;
        let clock = Instant::now();
        let flip = self
            .solver
            .advance_frame((1.0 / s.fps) as f32)
            .map_err(|e| anyhow!("frame {}: {e}", self.frame))?;
        let flip_ms = ms(clock);
        let (layers, ct) = capture_frame(
            &s.capture,
            self.solver.positions(),
            self.solver.velocities(),
            s.layers,
            s.lambda,
            &mut self.capture_scratch,
            &mut self.active,
        );
        let multi = s.layers > 1;
        let (mut an, mut and_) = (0.0, 0.0);
        for (l, layer) in layers.iter().enumerate() {
            let clock = Instant::now();
            self.analyzer.set_layer(
                b,
                l,
                &layer.depth,
                Some(&layer.velocity),
                &mut self.scratch,
            )?;
            self.analyzer.analyze_layer(b, l)?;
            let t = ms(clock);
            if l == 0 {
                an = t;
            }
            and_ += t;
        }
        let clock = Instant::now();
        self.analyzer.analyze_levels(b)?;
        let anl = if multi { ms(clock) } else { 0.0 };
        let npx = s.capture.dims().len();
        let mut y = Vec::with_capacity(layers.len());
        for l in 0..layers.len() {
            let mut v = vec![0.0f32; npx];
            b.download(self.analyzer.y(l), &mut v)?;
            y.push(v);
        }
        self.analyzer.end_frame(b)?;
        let c = self.solver.counters();
        let floor = 2.0 * s.particle_diameter;
        let front_x = self
            .solver
            .positions()
            .iter()
            .filter(|p| p[1] <= floor)
            .map(|p| p[0])
            .reduce(f32::max);
        let stats = FrameStats {
            frame: self.frame,
            time: self.solver.time(),
            fluid_particles: self.solver.particle_count(),
            diffuse: DiffuseCounts::default(),
            dropped_seeds: 0,
            max_speed: self.solver.max_speed(),
            front_x,
            layers: s.layers,
            flip: flip_ms,
            an,
            dp: 0.0,
            and_: if multi { and_ } else { 0.0 },
            anl,
            dpp: 0.0,
            capture: 1e3 * ct.capture,
            peel: 1e3 * ct.peel,
            substeps: flip.substeps,
            pcg_iterations: flip.pcg_iterations,
            pcg_max_iterations: flip.pcg_max_iterations,
            pcg_residual: flip.pcg_max_residual,
            pressure_cells: flip.pressure_cells,
            fluid_pixels: layers.iter().map(|l| l.fluid_pixels()).collect(),
            emitted: c.emitted,
            left_domain: c.left_domain,
            lost_in_solid: c.lost_in_solid,
            solid_pushouts: flip.solid_pushouts,
            flip_stages: {
                let t = &flip.timings;
                FlipStages {
                    solids: 1e3 * t.solids,
                    sort: 1e3 * t.sort,
                    emit: 1e3 * t.emit,
                    p2g: 1e3 * t.p2g,
                    extrapolate: 1e3 * t.extrapolate,
                    pressure: 1e3 * t.pressure,
                    pcg: 1e3 * t.pcg,
                    g2p: 1e3 * t.g2p,
                    advect: 1e3 * t.advect,
                }
            },
        };
        let out = FrameOutput {
            frame: self.frame,
            layers,
            y,
            stats,
        };
        self.frame += 1;
        Ok(out)
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Writes the fluid particles as binary little-endian PLY (float x y z vx vy vz).
pub fn write_ply(path: &Path, pos: &[[f32; 3]], vel: &[[f32; 3]]) -> Result<()> {
    write_atomic(path, |f| {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment spindrift fluid particles\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nend_header\n",
            pos.len()
        )?;
        for (p, v) in pos.iter().zip(vel) {
            for c in p.iter().chain(v) {
                w.write_all(&c.to_le_bytes())?;
            }
        }
        w.flush()?;
        Ok(())
    })
}

pub fn main(a: RunArgs) -> Result<()> {
    if a.backend == BackendChoice::Wgpu {
        #[cfg(not(feature = "wgpu"))]
        return Err(crate::backend::wgpu_unavailable());
        #[cfg(feature = "wgpu")]
        bail!(
            "--backend wgpu is not yet supported for run (the simulation runs on the CPU backend)"
        );
    }
    let mut sets = a.set.clone();
    if let Some(n) = a.frames {
        if n == 0 {
            bail!("--frames must be at least 1");
        }
        sets.push(format!("time.frames={n}"));
    }
    if let Some(s) = a.seed {
        sets.push(format!("particles.seed={s}"));
    }
    let scene = scene::load(&a.scene, &sets)?;
    let out_dir = a
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
    let frames = scene.frames;
    let mut pipe = Pipeline::new(scene)?;
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let bar = progress_bar(frames as u64);
    let mut log = Vec::<u8>::new();
    for _ in 0..frames {
        let fo = pipe.step_frame()?;
        let f = fo.frame;
        let s = pipe.scene();
        if s.output.ply && f.is_multiple_of(s.output.ply_every) {
            write_ply(
                &out_dir.join(format!("fluid_{f:04}.ply")),
                pipe.solver().positions(),
                pipe.solver().velocities(),
            )?;
        }
        if s.output.heatmaps_at(f) {
            let dims = s.capture.dims();
            let (w, h) = (dims.width as usize, dims.height as usize);
            for (l, layer) in fo.layers.iter().enumerate() {
                let mask = |i: usize| layer.depth[i].is_finite();
                let (lo, hi) = finite_range(&layer.depth, &mask);
                heat_map_png(
                    &out_dir.join(format!("depth_L{l}_{f:04}.png")),
                    w,
                    h,
                    &layer.depth,
                    &mask,
                    lo,
                    hi,
                )?;
                heat_map_png(
                    &out_dir.join(format!("y_L{l}_{f:04}.png")),
                    w,
                    h,
                    &fo.y[l],
                    &mask,
                    0.0,
                    1.0,
                )?;
            }
        }
        serde_json::to_writer(&mut log, &fo.stats)?;
        log.push(b'\n');
        write_atomic(&out_dir.join("stats.jsonl"), |file| {
            Ok(file.write_all(&log)?)
        })?;
        bar.set_message(format!(
            "{} particles, flip {:.0} ms",
            fo.stats.fluid_particles, fo.stats.flip
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
fn progress_bar(n: u64) -> indicatif::ProgressBar {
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
