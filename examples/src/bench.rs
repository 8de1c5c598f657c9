//! `spindrift bench`: in-process timings. With no subcommand, the paper's Table 1 for the
//! presets ([`crate::tables`]); `bench table2`, `bench growth`; `bench filter` times the
//! guided filter on a seeded depth-like image and prints `median_us=<number>` last;
//! `bench analysis` one layer's analysis on synthetic frames; `bench interactive` the
//! small dam break's frame rate; `bench capture` the capture of one frame.

use crate::backend::BackendChoice;
use anyhow::{bail, Result};
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::Dims;
use std::time::Instant;

/// Arguments of `spindrift bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: Option<BenchWhat>,
    /// Table 1 options (with no subcommand).
    #[command(flatten)]
    pub table: crate::tables::TableArgs,
    /// Backend.
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu, global = true)]
    pub backend: BackendChoice,
}

#[derive(clap::Subcommand)]
pub enum BenchWhat {
    /// The paper's Table 2: the pouring scene with #D = 1…5 and λ = 1…4·d_p.
    Table2(crate::tables::TableArgs),
    /// The whole pipeline of a 64×32×16 dam break with whitewater and #D = 4, no files:
    /// frames per second.
    Interactive(crate::interactive::InteractiveArgs),
    /// The capture and peeling of one simulated frame of a preset, alone: medians of the
    /// whole and its parts, and a hash of the outputs.
    Capture(crate::capture_bench::CaptureArgs),
    /// Growth of the analysis with pixels and #D, and of the guided filter with r (CPU).
    Growth(crate::tables::GrowthArgs),
    /// Time the guided filter.
    Filter {
        #[arg(long, default_value_t = 288)]
        width: u32,
        #[arg(long, default_value_t = 144)]
        height: u32,
        #[arg(long, default_value_t = 5)]
        radius: u32,
        #[arg(long, default_value_t = 0.01)]
        eps: f32,
        #[arg(long, default_value_t = 50)]
        repeat: u32,
        /// Time on this 2-D float32 `.npy` image instead of the built-in depth-like one.
        #[arg(long)]
        input: Option<std::path::PathBuf>,
    },
    /// Time one layer's analysis (filter at three scales, features, regression).
    Analysis {
        #[arg(long, default_value_t = 288)]
        width: u32,
        #[arg(long, default_value_t = 144)]
        height: u32,
        #[arg(long, default_value_t = 50)]
        repeat: u32,
        /// Solver schedule.
        #[arg(long, default_value = "newton")]
        solver: String,
    },
}

/// A seeded depth-like image in [0, 1]: smooth waves, a step edge and fine ripples.
pub fn depth_like(dims: Dims, seed: u32) -> Vec<f32> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let mut v = vec![0.0f32; w * h];
    for z in 0..h {
        for x in 0..w {
            let (fx, fz) = (x as f32 / w.max(1) as f32, z as f32 / h.max(1) as f32);
            let smooth = 0.5 + 0.15 * (6.0 * fx).sin() * (4.0 * fz).cos();
            let step = if fx > 0.6 { -0.2 } else { 0.0 };
            let noise = 0.01
                * (uniform(Counter {
                    seed,
                    frame: 0,
                    node: (z * w + x) as u32,
                    index: 0,
                }) - 0.5);
            v[z * w + x] = (smooth + step + noise).clamp(0.0, 1.0);
        }
    }
    v
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

pub fn main(a: BenchArgs) -> Result<()> {
    match a.what {
        Some(BenchWhat::Filter {
            mut width,
            mut height,
            radius,
            eps,
            repeat,
            input,
        }) => {
            let img = match input {
                Some(p) => {
                    let a = spindrift_pipeline::io::read_npy(&p)?;
                    let s = a.shape().to_vec();
                    if s.len() != 2 {
                        bail!("{}: expected a 2-D array, found shape {s:?}", p.display());
                    }
                    (height, width) = (s[0] as u32, s[1] as u32);
                    a.to_f32()
                }
                None => depth_like(Dims::new(width, height), 1),
            };
            if width == 0 || height == 0 || radius == 0 || repeat == 0 {
                bail!("--width, --height, --radius and --repeat must be at least 1");
            }
            let dims = Dims::new(width, height);
            let mut out = vec![0.0f32; dims.len()];
            let mut times = Vec::with_capacity(repeat as usize);
            match a.backend {
                BackendChoice::Cpu => {
                    spindrift_cpu::guided::guided_filter(dims, &img, radius, eps as f64, &mut out)?;
                    for _ in 0..repeat {
                        let t = Instant::now();
                        spindrift_cpu::guided::guided_filter(
                            dims, &img, radius, eps as f64, &mut out,
                        )?;
                        times.push(t.elapsed().as_secs_f64() * 1e6);
                    }
                }
                BackendChoice::Wgpu => {
                    #[cfg(feature = "wgpu")]
                    {
                        use spindrift_core::traits::{Backend, ImageStages};
                        let g = spindrift_wgpu::WgpuBackend::new()?;
                        let mut input = g.alloc(dims.len())?;
                        g.upload(&mut input, &img)?;
                        let mut o = g.alloc(dims.len())?;
                        g.guided_filter(dims, &input, radius, eps, &mut o)?;
                        g.download(&o, &mut out)?;
                        for _ in 0..repeat {
                            let t = Instant::now();
                            g.guided_filter(dims, &input, radius, eps, &mut o)?;
                            g.download(&o, &mut out[..])?;
                            times.push(t.elapsed().as_secs_f64() * 1e6);
                        }
                    }
                    #[cfg(not(feature = "wgpu"))]
                    return Err(crate::backend::wgpu_unavailable());
                }
            }
            println!(
                "guided filter {width}x{height} r={radius} eps={eps} backend={:?} repeat={repeat}",
                a.backend
            );
            println!("median_us={:.1}", median(times));
            Ok(())
        }
        Some(BenchWhat::Analysis {
            width,
            height,
            repeat,
            solver,
        }) => bench_analysis(a.backend, width, height, repeat, &solver),
        Some(BenchWhat::Table2(t)) => crate::tables::table2(a.backend, &t),
        Some(BenchWhat::Growth(g)) => crate::tables::growth(&g),
        Some(BenchWhat::Interactive(i)) => crate::interactive::main(a.backend, &i),
        Some(BenchWhat::Capture(c)) => crate::capture_bench::main(&c),
        None => crate::tables::table1(a.backend, &a.table),
    }
}

/// A synthetic frame sequence at d_p = pixel = 1/288 of a 1 m domain: a calm surface with
/// 1% noise and, in a disc covering ~5% of the image, a breaking bump with ripples and a
/// velocity that jumps every frame, so the regression has two classes to separate.
pub fn synthetic_frame(dims: Dims, k: u32) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let dp = 1.0 / 288.0f32;
    let mut d = vec![0.0f32; w * h];
    let mut v = vec![0.0f32; 3 * w * h];
    let u = |node: usize, index: u32| {
        2.0 * uniform(Counter {
            seed: 5,
            frame: k,
            node: node as u32,
            index,
        }) - 1.0
    };
    let (cx, cz, rad) = (w as f32 * 0.5, h as f32 * 0.5, h as f32 * 0.2);
    for z in 0..h {
        for x in 0..w {
            let i = z * w + x;
            d[i] = 0.5 + 0.01 * dp * u(i, 0);
            if (x as f32 - cx).hypot(z as f32 - cz) < rad {
                d[i] -= 2.5 * dp
                    + 1.5 * dp * ((x as f32 * 2.1 + k as f32).sin() * (z as f32 * 2.1).cos());
                for c in 0..3 {
                    v[3 * i + c] = u(i, 1 + c as u32);
                }
            }
        }
    }
    (d, v)
}

fn bench_analysis(
    b: BackendChoice,
    width: u32,
    height: u32,
    repeat: u32,
    solver: &str,
) -> Result<()> {
    use spindrift_core::{AnalysisParams, SceneScales, SolverKind};
    if width == 0 || height == 0 || repeat == 0 {
        bail!("--width, --height and --repeat must be at least 1");
    }
    let kind =
        SolverKind::parse(solver).ok_or_else(|| anyhow::anyhow!("unknown solver `{solver}`"))?;
    let dims = Dims::new(width, height);
    let params = AnalysisParams::with_solver(kind);
    let dp = 1.0 / 288.0;
    let scales = SceneScales::new(dp, dp, 1.0);
    let frames: Vec<_> = (0..8).map(|k| synthetic_frame(dims, k)).collect();
    match b {
        BackendChoice::Cpu => {
            let be = spindrift_cpu::CpuBackend::new();
            analysis_frames(&be, "cpu", dims, params, scales, &frames, repeat, solver)
        }
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                let be = spindrift_wgpu::WgpuBackend::new()?;
                analysis_frames(&be, "wgpu", dims, params, scales, &frames, repeat, solver)
            }
            #[cfg(not(feature = "wgpu"))]
            Err(crate::backend::wgpu_unavailable())
        }
    }
}

/// Times `analyze_layer` over the repeated synthetic frames on one backend.
#[allow(clippy::too_many_arguments)]
fn analysis_frames<B: spindrift_core::traits::AnalysisBackend>(
    be: &B,
    name: &str,
    dims: Dims,
    params: spindrift_core::AnalysisParams,
    scales: spindrift_core::SceneScales,
    frames: &[(Vec<f32>, Vec<f32>)],
    repeat: u32,
    solver: &str,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    use spindrift_core::analysis::Analyzer;
    let (width, height) = (dims.width, dims.height);
    let mut an = Analyzer::new(be, dims, 1, params, scales)?;
    let mut scratch = vec![0.0f32; 4 * dims.len()];
    let mut times = Vec::new();
    let mut iters = Vec::new();
    // Warm up long enough for the splash class to form (about 20 frames).
    let warm = 30;
    for k in 0..(repeat + warm) {
        let (d, v) = &frames[(k % 8) as usize];
        an.set_layer(be, 0, d, Some(v), &mut scratch)?;
        let t = Instant::now();
        let rep = an.analyze_layer(be, 0)?;
        let dt = t.elapsed().as_secs_f64() * 1e6;
        an.end_frame(be)?;
        if k >= warm {
            times.push(dt);
            iters.push(rep.reductions as f64);
        }
    }
    println!("analysis {width}x{height} solver={solver} backend={name} frames={repeat} median_reductions={}", median(iters));
    println!("median_us={:.1}", median(times));
    Ok(())
}
