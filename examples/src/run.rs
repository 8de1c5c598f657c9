//! `spindrift run SCENE.toml|PRESET`: simulates a scene (docs/DESIGN.md §1 and §6) with
//! the library's [`Pipeline`] and writes its outputs.
//!
//! Outputs, each written atomically (a temporary name renamed into place):
//! `stats.jsonl` (one object per frame, rewritten whole after each frame), binary
//! little-endian `fluid_NNNN.ply` (float x y z vx vy vz, uint id, float pscale; not with
//! `output.fluid_ply = false`), `diffuse_NNNN.ply` (docs/interop.md),
//! `preview_NNNN.png` and heat maps per layer (`depth_L{l}_NNNN.png`, `y_L{l}_NNNN.png`)
//! for the frames `[output]` selects. The scene is validated and the solver built before
//! the output folder is created: a bad scene writes nothing. This file is the command:
//! its arguments, the output folder, the progress and the end-of-run summary.

use crate::backend::BackendChoice;
use crate::outdir::OutputDir;
use anyhow::{bail, Result};
use glam::Vec3;
use spindrift_core::traits::AnalysisBackend;
use spindrift_cpu::diffuse::ply_file_name;
use spindrift_pipeline::io::StatsLog;
use spindrift_pipeline::ply::{diffuse_ply_options, write_diffuse_ply, write_fluid_ply};
use spindrift_pipeline::preview::{write_frame_preview, write_heat_maps};
use spindrift_pipeline::{scene, DiffuseCounts, FrameStats, Pipeline};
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
        let d_p = s.particle_diameter;
        if ply_now && s.output.fluid_ply {
            write_fluid_ply(
                &out_dir.join(format!("fluid_{f:04}.ply")),
                pipe.solver().positions(),
                pipe.solver().velocities(),
                pipe.solver().ids(),
                0.5 * d_p,
                s.output.up.is_z(),
            )?;
        }
        if let (Some(sys), Some(tags)) = (pipe.diffuse(), pipe.diffuse_tags()) {
            if ply_now {
                let opt = diffuse_ply_options(s.render.look.diffuse_size, d_p, s.output.up);
                write_diffuse_ply(&out_dir.join(ply_file_name(f)), sys, tags, Vec3::ZERO, &opt)?;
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
