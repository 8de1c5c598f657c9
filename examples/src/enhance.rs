//! `spindrift enhance`: spray, foam and bubbles for particle sequences from any simulator
//! (SPH, FLIP in Blender or Houdini, FleX, …). The command line over
//! [`spindrift_pipeline::enhance`], which reads and checks the files, decides the domain,
//! the camera and the image, and runs the [`spindrift_pipeline::Enhancer`] over the frames
//! (its module docs say what is read, how velocities are found and what is written). Here:
//! the arguments, the progress bar, the output folder ([`OutputDir`]: refused when not
//! empty unless `--force`, removed again when a frame fails) and `--render`.

use crate::backend::BackendChoice;
use crate::outdir::OutputDir;
use anyhow::Result;
use spindrift_core::traits::AnalysisBackend;
use spindrift_pipeline::enhance::{Domain, EnhanceOptions, Plan};
use spindrift_pipeline::Enhancer;
use std::path::{Path, PathBuf};

/// Arguments of `spindrift enhance`.
#[derive(clap::Args)]
pub struct EnhanceArgs {
    /// Particle files, one frame each: a glob such as 'DIR/frame_*.ply' (.ply or .npy).
    #[arg(long)]
    pub particles: String,
    /// Particle diameter d_p (world units).
    #[arg(long)]
    pub particle_diameter: f32,
    /// Frames per second of the sequence.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// The domain box (walls, and the camera at its top) [the particles' bounding box, ½ d_p
    /// lower and half its height higher].
    #[arg(
        long,
        value_name = "XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
        allow_hyphen_values = true
    )]
    pub domain: Option<String>,
    /// Depth-buffer pixel side (world units) [the particle diameter].
    #[arg(long)]
    pub pixel_size: Option<f32>,
    /// Output folder.
    #[arg(long)]
    pub output: PathBuf,
    /// Backend of the analysis.
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
    /// Seed of the diffuse stage's random numbers (1, as `run`'s default particles.seed).
    #[arg(long, default_value_t = 1)]
    pub seed: u32,
    /// Override a setting: `section.key=VALUE` (analysis, capture, diffuse, output,
    /// domain.gravity), repeatable.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub out: crate::outdir::OutputArgs,
}

impl EnhanceArgs {
    /// The library's options: the arguments as given, `--render` as its `--set`.
    fn options(&self) -> EnhanceOptions {
        EnhanceOptions {
            particles: self.particles.clone(),
            particle_diameter: self.particle_diameter,
            fps: self.fps,
            domain: self
                .domain
                .clone()
                .map_or(Domain::FromParticles, Domain::Text),
            pixel_size: self.pixel_size,
            seed: self.seed,
            sets: [self.set.clone(), self.out.sets()].concat(),
        }
    }
}

pub fn main(a: EnhanceArgs) -> Result<()> {
    #[cfg(not(feature = "wgpu"))]
    if a.backend == BackendChoice::Wgpu {
        return Err(crate::backend::wgpu_unavailable());
    }
    a.out.apply_memory_budget()?;
    let p = Plan::new(&a.options())?;
    match a.backend {
        BackendChoice::Cpu => {
            let e = Enhancer::with_backend(*p.config(), spindrift_cpu::CpuBackend::new())?;
            enhance_frames(e, p, &a.output, a.out.force, a.backend)
        }
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                let g = spindrift_wgpu::WgpuBackend::new()?;
                let mut e = Enhancer::with_backend(*p.config(), g)?;
                e.use_gpu_capture();
                e.use_gpu_diffuse()?;
                enhance_frames(e, p, &a.output, a.out.force, a.backend)
            }
            #[cfg(not(feature = "wgpu"))]
            Err(crate::backend::wgpu_unavailable())
        }
    }
}

/// The frames into `out` ([`OutputDir`]: refused when not empty unless `force`, removed
/// again when a frame fails), with a progress bar, then the render of `--render`.
fn enhance_frames<B: AnalysisBackend>(
    e: Enhancer<B>,
    p: Plan,
    out: &Path,
    force: bool,
    backend: BackendChoice,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let dir = OutputDir::prepare(out, force)?;
    let render = render_step(&p, out, backend)?;
    let mut done = 0;
    // `write_frames` takes the enhancer and drops it before the render allocates its images.
    let res = write_frames(e, &p, out, &mut done)
        .and_then(|()| render.map(crate::render::RunRender::render).transpose());
    match res {
        Ok(line) => {
            dir.finish()?;
            if let Some(l) = line {
                println!("{l}");
            }
            Ok(())
        }
        Err(err) => Err(dir.abandon(err, done)),
    }
}

/// `--set render.enabled=true`: the render of the output over the input particles (PLY
/// only: the renderer reads PLY), the frames matched as `output.ply_every` wrote them.
fn render_step(
    p: &Plan,
    out: &Path,
    backend: BackendChoice,
) -> Result<Option<crate::render::RunRender>> {
    let st = p.settings();
    if !st.render.enabled {
        return Ok(None);
    }
    let every = st.output.ply_every as usize;
    let files = p.paths().iter().step_by(every.max(1)).cloned().collect();
    let domain = p.domain();
    let place = crate::render::Placement {
        domain: (domain.min, domain.max),
        particle_diameter: p.summary().particle_diameter,
        fps: p.summary().fps,
        solids: Vec::new(),
    };
    crate::render::RunRender::with(
        &st.render,
        place,
        out,
        spindrift_render::sequence::FluidInput::Files(files),
        backend,
    )
}

/// Every frame through the library's loop, with a progress bar; `done` counts the frames
/// written.
fn write_frames<B: AnalysisBackend>(
    e: Enhancer<B>,
    p: &Plan,
    out: &Path,
    done: &mut u32,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let bar = crate::run::progress_bar(p.paths().len() as u64);
    p.write_frames(e, out, |_| {
        bar.inc(1);
        *done += 1;
    })?;
    bar.finish_and_clear();
    Ok(())
}
