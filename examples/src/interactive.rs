//! `spindrift bench interactive`: the whole pipeline of a small dam break at interactive
//! size — 64×32×16 cells (36,864 particles), #D = 4, whitewater on, no files written — timed
//! frame by frame as an engine would call it, in both schedules: `Pipeline::step_frame`
//! (FLIP, then the enhancer) and `Pipeline::step_frame_overlapped` (the enhancer of a frame
//! beside the FLIP of the next; the same outputs). Prints the median frame time of each,
//! the per-stage medians and the FLIP stages; `fps=<number>` last (the overlapped
//! schedule's), for scripts.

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

/// Frame times and stats of the sequential schedule, then of the overlapped one.
type Timed = [Vec<(f64, FrameStats)>; 2];

fn time_frames<B: AnalysisBackend>(
    mut make: impl FnMut() -> Result<Pipeline<B>>,
    a: &InteractiveArgs,
) -> Result<Timed>
where
    B::Error: std::error::Error + Send + Sync + 'static,
    spindrift_pipeline::enhancer::Enhancer<B>: Send,
{
    Ok([
        time_schedule(make()?, a, false)?,
        time_schedule(make()?, a, true)?,
    ])
}

fn time_schedule<B: AnalysisBackend>(
    mut p: Pipeline<B>,
    a: &InteractiveArgs,
    overlapped: bool,
) -> Result<Vec<(f64, FrameStats)>>
where
    B::Error: std::error::Error + Send + Sync + 'static,
    spindrift_pipeline::enhancer::Enhancer<B>: Send,
{
    let mut out = Vec::with_capacity(a.frames as usize);
    for k in 0..a.warmup + a.frames {
        let t = Instant::now();
        let fo = if overlapped {
            p.step_frame_overlapped()?
        } else {
            p.step_frame()?
        };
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
    let [seq, frames] = match backend {
        BackendChoice::Cpu => time_frames(|| Ok(Pipeline::new(s.clone())?), a)?,
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                time_frames(
                    || {
                        let b = spindrift_wgpu::WgpuBackend::new()?;
                        let mut p = Pipeline::with_backend(s.clone(), b)?;
                        p.use_gpu_capture();
                        p.use_gpu_diffuse()?;
                        Ok(p)
                    },
                    a,
                )?
            }
            #[cfg(not(feature = "wgpu"))]
            return Err(crate::backend::wgpu_unavailable());
        }
    };
    // The sequential schedule gives the stage split (the stages do not overlap there).
    let med = |f: &dyn Fn(&(f64, FrameStats)) -> f64| median(seq.iter().map(f).collect());
    let whole = |fr: &[(f64, FrameStats)]| {
        let mut v: Vec<f64> = fr.iter().map(|f| f.0).collect();
        v.sort_by(f64::total_cmp);
        let p90 = v[(v.len() * 9 / 10).min(v.len() - 1)];
        (median(v), p90)
    };
    let (seq_frame, seq_p90) = whole(&seq);
    let (frame, p90) = whole(&frames);
    let alive = seq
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
        "sequential: frame median {seq_frame:.1} ms (p90 {seq_p90:.1}) = FLIP {:.1} + CAP {:.1} + AN {:.1} + DP {:.1} ms (medians; the rest is bookkeeping), {:.1} fps",
        med(&|f| f.1.flip),
        med(&|f| f.1.capture + f.1.peel),
        med(&|f| f.1.an + f.1.and_ + f.1.anl),
        med(&|f| f.1.dp),
        1e3 / seq_frame,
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
    // Both schedules give the same frames: checked here on what they report.
    let same = seq.iter().zip(&frames).all(|(x, y)| {
        (
            x.1.frame,
            x.1.fluid_particles,
            x.1.diffuse,
            &x.1.fluid_pixels,
        ) == (
            y.1.frame,
            y.1.fluid_particles,
            y.1.diffuse,
            &y.1.fluid_pixels,
        )
    });
    println!(
        "overlapped (enhancer of frame n beside the FLIP of frame n + 1): frame median {frame:.1} ms (p90 {p90:.1}), {:.1} fps; {}",
        1e3 / frame,
        if same { "same frames" } else { "FRAMES DIFFER" },
    );
    if !same {
        bail!("the overlapped schedule gave other frames than the sequential one");
    }
    println!("fps={:.1}", 1e3 / frame);
    Ok(())
}
