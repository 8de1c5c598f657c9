//! `spindrift bench interactive`: the whole pipeline of a small dam break at interactive
//! size — 64×32×16 cells (36,864 particles), #D = 4, whitewater on, no files written — timed
//! frame by frame as an engine would call it (`Pipeline::step_frame`). Prints the median
//! frame time, the frames per second it allows and the per-stage medians; `fps=<number>`
//! last, for scripts.

use crate::backend::BackendChoice;
use crate::bench::median;
use anyhow::{bail, Result};
use spindrift_core::traits::AnalysisBackend;
use spindrift_pipeline::scene::{self, Scene};
use spindrift_pipeline::{FrameStats, Pipeline};
use std::time::Instant;

/// The scene: the dam-break preset on a 64×32×16 grid of the same cell size along x (the
/// column keeps its size, 12 × 24 cells across all 16 of z).
pub const SCENE_SETS: [&str; 2] = ["domain.cells=[64,32,16]", "domain.size=[1.5,0.75,0.375]"];

/// Options of `bench interactive`.
#[derive(clap::Args, Clone, Debug)]
pub struct InteractiveArgs {
    /// Timed frames (after the warm-up).
    #[arg(long, default_value_t = 90)]
    pub frames: u32,
    /// Frames simulated before timing starts.
    #[arg(long, default_value_t = 10)]
    pub warmup: u32,
    /// More scene overrides `section.key=VALUE`, applied after the bench's own.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// Loads the bench's scene with the user's overrides.
pub fn scene(a: &InteractiveArgs) -> Result<Scene> {
    let mut sets: Vec<String> = SCENE_SETS.iter().map(|s| s.to_string()).collect();
    sets.extend(a.sets.iter().cloned());
    Ok(scene::load("dam-break", &sets)?)
}

fn time_frames<B: AnalysisBackend>(
    mut p: Pipeline<B>,
    a: &InteractiveArgs,
) -> Result<Vec<(f64, FrameStats)>>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let mut out = Vec::with_capacity(a.frames as usize);
    for k in 0..a.warmup + a.frames {
        let t = Instant::now();
        let fo = p.step_frame()?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        if k >= a.warmup {
            out.push((ms, fo.stats));
        }
    }
    Ok(out)
}

/// Runs the bench and prints its report.
pub fn main(backend: BackendChoice, a: &InteractiveArgs) -> Result<()> {
    if a.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let s = scene(a)?;
    let (cells, px, layers) = (
        [s.flip.grid.nx, s.flip.grid.ny, s.flip.grid.nz],
        (s.capture.width, s.capture.height),
        s.layers,
    );
    let frames = match backend {
        BackendChoice::Cpu => time_frames(Pipeline::new(s)?, a)?,
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                let mut p = Pipeline::with_backend(s, spindrift_wgpu::WgpuBackend::new()?)?;
                p.use_gpu_capture();
                p.use_gpu_diffuse()?;
                time_frames(p, a)?
            }
            #[cfg(not(feature = "wgpu"))]
            return Err(crate::backend::wgpu_unavailable());
        }
    };
    let med = |f: &dyn Fn(&(f64, FrameStats)) -> f64| median(frames.iter().map(f).collect());
    let mut whole: Vec<f64> = frames.iter().map(|f| f.0).collect();
    whole.sort_by(f64::total_cmp);
    let frame = median(whole.clone());
    let p90 = whole[(whole.len() * 9 / 10).min(whole.len() - 1)];
    let alive = frames
        .iter()
        .map(|f| f.1.diffuse.spray + f.1.diffuse.foam + f.1.diffuse.bubble)
        .max()
        .unwrap_or(0);
    println!(
        "interactive dam break ({backend:?}): {}×{}×{} cells, {} fluid particles, {}×{} pixels, #D = {layers}, whitewater (most alive {alive}); {} frames after {} warm-up",
        cells[0],
        cells[1],
        cells[2],
        med(&|f| f.1.fluid_particles as f64) as usize,
        px.0,
        px.1,
        a.frames,
        a.warmup,
    );
    println!(
        "frame median {frame:.1} ms (p90 {p90:.1}) = FLIP {:.1} + CAP {:.1} + AN {:.1} + DP {:.1} ms (medians; the rest is bookkeeping)",
        med(&|f| f.1.flip),
        med(&|f| f.1.capture + f.1.peel),
        med(&|f| f.1.an + f.1.and_ + f.1.anl),
        med(&|f| f.1.dp),
    );
    println!(
        "FLIP stages: sort {:.1} + p2g {:.1} + extrapolate {:.1} + pressure {:.1} (pcg {:.1}) + g2p {:.1} + advect {:.1} ms; {:.0} substeps",
        med(&|f| f.1.flip_stages.sort),
        med(&|f| f.1.flip_stages.p2g),
        med(&|f| f.1.flip_stages.extrapolate),
        med(&|f| f.1.flip_stages.pressure),
        med(&|f| f.1.flip_stages.pcg),
        med(&|f| f.1.flip_stages.g2p),
        med(&|f| f.1.flip_stages.advect),
        med(&|f| f.1.substeps as f64),
    );
    println!("fps={:.1}", 1e3 / frame);
    Ok(())
}
