//! `spindrift report error-vs-time` (docs/DESIGN.md §6.5): the analysis's error against a float64
//! reference run to tight convergence, against its run time, over solver schedules,
//! iteration caps and tolerances, depth-buffer resolutions, #D and backends.
//!
//! How it works:
//! 1. The scene (default: the dam-break preset) is simulated with the same FLIP solver and
//!    capture `run` uses; frames `start .. start + frames` are captured at every
//!    resolution the sweep needs (4 layers at the scene's own resolution, 1 layer at the
//!    others) and kept in memory.
//! 2. Float64 references (`spindrift_reference::Analysis`, direct-loop guided
//!    filters, sequential sums) run the same model (same objective: class balancing and
//!    intercept as the setting's schedule) to tight convergence: exact y step, Newton θ,
//!    up to 50 alternations, ‖∇E‖∞ ≤ 1e-9, |Δy| ≤ 1e-9.
//! 3. Every setting runs the analysis (`core::analysis::Analyzer`, the code `run` uses) on
//!    its backend from frame `start` on; its time is the median over the frames of the
//!    whole analysis step (AN of every layer + ANL); its error is the relative L2 norm and
//!    the max abs of y − y_ref over the masked pixels of all frames and layers. For the
//!    resolution rows the reference is the float64 run at the finest resolution, sampled
//!    at each pixel's centre, so they show what the resolution itself costs.
//! 4. Per-stage rows (filter, features, level, regression) time one backend call and
//!    compare it with the float64 kernel given the same input, so each stage's own error
//!    is shown.
//!
//! Outputs: `error_vs_time.csv` and `error_vs_time.svg` (log-log, Pareto front of the
//! whole-step rows marked), written through a staging directory.
//!
//! The per-stage errors are in `report/stages.rs`, the CSV, plot and table in
//! `report/output.rs`.

mod output;
mod stages;

use crate::bench::median;
use anyhow::{anyhow, bail, Context, Result};
use output::{mark_pareto, print_table, write_outputs};
use spindrift_core::analysis::Analyzer;
use spindrift_core::capture::CaptureParams;
use spindrift_core::image::{is_fluid, normalise_depth};
use spindrift_core::level::LevelScales;
use spindrift_core::params::{AnalysisParams, SceneScales, SolverKind, ThetaStep, YStep};
use spindrift_core::surface::FeatureScales;
use spindrift_core::traits::AnalysisBackend;
use spindrift_cpu::capture::{capture_frame, CaptureScratch};
use spindrift_pipeline::io::write_atomic;
use spindrift_pipeline::scene::{self, Scene};
use spindrift_pipeline::Pipeline;
use stages::stages;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `spindrift report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    #[command(subcommand)]
    pub what: ReportWhat,
}

/// The reports.
#[derive(clap::Subcommand)]
pub enum ReportWhat {
    /// Error against a float64 reference versus run time (CSV + SVG plot).
    ErrorVsTime(ErrorVsTimeArgs),
}

/// Which backends the sweep runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backends {
    /// CPU only.
    Cpu,
    /// wgpu only (the backend rows; needs the `wgpu` feature).
    Wgpu,
    /// Both: the whole sweep on the CPU, the backend and stage rows on both.
    Both,
}

/// Arguments of `spindrift report error-vs-time`.
#[derive(clap::Args)]
pub struct ErrorVsTimeArgs {
    /// Scene file or preset.
    #[arg(long, default_value = "dam-break")]
    pub scene: String,
    /// Scene overrides `section.key=VALUE`, as for `run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// First analysed frame (the frames before it are only simulated).
    #[arg(long, default_value_t = 30)]
    pub start: u32,
    /// Analysed frames.
    #[arg(long, default_value_t = 12)]
    pub frames: u32,
    /// Pixels per particle diameter of the finest resolution (the resolution reference).
    #[arg(long, default_value_t = 5.0)]
    pub finest: f32,
    /// Independent copies of each setting run side by side; the time is the median over
    /// every copy and frame (the machines are noisy).
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Backends.
    #[arg(long, value_enum, default_value_t = Backends::Cpu)]
    pub backend: Backends,
    /// Output directory (created; `error_vs_time.csv`, `error_vs_time.svg`).
    #[arg(long)]
    pub output: PathBuf,
}

/// One captured frame at one resolution: per layer (world depth, 3-channel velocity).
type Frame = Vec<(Vec<f32>, Vec<f32>)>;

/// A depth-buffer resolution of the sweep.
struct Resolution {
    /// Pixels per particle diameter.
    ppp: f32,
    capture: CaptureParams,
    scales: SceneScales,
    layers: usize,
    frames: Vec<Frame>,
}

/// The float64 reference of a setting: the same objective (class balancing, intercept,
/// class-fraction hold) and the same outer schedule (alternations per frame, y first or
/// θ first), every inner minimisation solved exactly: the exact (or Brier) y step, θ by Newton to
/// ‖∇E‖∞ ≤ 1e-9 (up to 100 iterations). More alternations per frame are a different
/// schedule, not a tighter one: iterated to a fixed point the (θ, y) alternation drifts to
/// the trivial labelling y → 0 (the report's `outer` rows and their `mean_y` show it).
fn tight(mut p: AnalysisParams) -> AnalysisParams {
    let s = &mut p.solver;
    // The explicit step iterated to convergence is the exact one; the Brier step is exact.
    if s.y_step == YStep::Explicit {
        s.y_step = YStep::Exact;
    }
    s.theta_step = ThetaStep::Newton;
    s.max_theta_iters = 100;
    s.max_y_iters = 1;
    s.tol_grad = 1e-9;
    s.tol_y = 1e-9;
    p
}

/// One row of the report.
#[derive(Clone, Debug)]
pub struct Row {
    /// What the row varies: solver, cap, tolerance, resolution, layers, backend, stage.
    pub group: &'static str,
    /// The setting.
    pub setting: String,
    /// The stage (`analysis` for the whole step).
    pub stage: &'static str,
    /// Backend name.
    pub backend: String,
    /// Median milliseconds per frame.
    pub ms: f64,
    /// ‖e‖₂ / ‖ref‖₂ over the masked pixels (NaN when the reference is all zero).
    pub rel_l2: f64,
    /// max |e| over the masked pixels.
    pub max_abs: f64,
    /// Masked pixels compared (all frames and layers).
    pub pixels: u64,
    /// Mean y of the setting over those pixels (how much it marks as splash).
    pub mean_y: f64,
    /// Mean y of the reference over the same pixels.
    pub mean_ref: f64,
    /// On the Pareto front of the whole-step rows.
    pub pareto: bool,
}

/// Error accumulator.
#[derive(Default, Clone, Copy)]
struct Err2 {
    e2: f64,
    r2: f64,
    max: f64,
    n: u64,
    sum: f64,
    sum_ref: f64,
}

impl Err2 {
    fn add(&mut self, v: f64, r: f64) {
        let e = v - r;
        self.e2 += e * e;
        self.r2 += r * r;
        self.max = self.max.max(e.abs());
        self.n += 1;
        self.sum += v;
        self.sum_ref += r;
    }
    fn means(&self) -> (f64, f64) {
        let n = self.n.max(1) as f64;
        (self.sum / n, self.sum_ref / n)
    }
    fn rel(&self) -> f64 {
        // A blank reference (y_ref = 0 on every pixel) has no relative error.
        if self.r2 > 0.0 {
            (self.e2 / self.r2).sqrt()
        } else {
            f64::NAN
        }
    }
}

/// A whole-step setting of the sweep.
#[derive(Clone)]
struct Setting {
    group: &'static str,
    name: String,
    params: AnalysisParams,
    /// Index into the resolutions.
    res: usize,
    layers: usize,
}

pub fn main(a: ErrorVsTimeArgs) -> Result<()> {
    if a.frames == 0 || a.repeat == 0 {
        bail!("--frames and --repeat must be at least 1");
    }
    if !(a.finest.is_finite() && a.finest > 0.0) {
        bail!("--finest must be a positive number of pixels per particle");
    }
    #[cfg(not(feature = "wgpu"))]
    if a.backend != Backends::Cpu {
        return Err(crate::backend::wgpu_unavailable());
    }
    let mut scene = scene::load(&a.scene, &a.sets)?;
    scene.diffuse_enabled = false;
    let layers = scene.layers.max(4);
    let mut res = resolutions(&scene, layers, a.finest)?;
    record(&scene, &mut res, a.start, a.frames)?;
    let base = 0; // the scene's own resolution
    let settings = settings(&scene, base, &res);

    // Float64 references: one per (model, resolution), each over as many layers as any
    // setting that uses it.
    eprintln!("float64 references …");
    let mut refs: Vec<(AnalysisParams, usize, Vec<Vec<f64>>)> = Vec::new();
    let mut ref_of = Vec::with_capacity(settings.len());
    for s in &settings {
        let r_res = if s.group == "resolution" {
            res.len() - 1
        } else {
            s.res
        };
        let model = tight(s.params);
        let key = refs.iter().position(|(m, r, _)| *r == r_res && *m == model);
        let k = match key {
            Some(k) => k,
            None => {
                refs.push((model, r_res, Vec::new()));
                refs.len() - 1
            }
        };
        ref_of.push(k);
    }
    for (model, r, ys) in refs.iter_mut() {
        let rs = &res[*r];
        let mut an =
            spindrift_reference::Analysis::new(rs.capture.dims(), rs.layers, *model, rs.scales);
        for f in &rs.frames {
            let input: Vec<(Vec<f32>, Option<Vec<f32>>)> = f
                .iter()
                .map(|(d, v)| (d.clone(), Some(v.clone())))
                .collect();
            ys.push(an.frame(&input).into_iter().flatten().collect());
        }
    }

    let mut rows = Vec::new();
    let cpu = spindrift_cpu::CpuBackend::new();
    let run_cpu = a.backend != Backends::Wgpu;
    #[cfg(feature = "wgpu")]
    let gpu = if a.backend != Backends::Cpu {
        Some(spindrift_wgpu::WgpuBackend::new()?)
    } else {
        None
    };
    for (i, s) in settings.iter().enumerate() {
        let (_, r_res, ys) = &refs[ref_of[i]];
        let reference = RefView {
            res: &res[*r_res],
            ys,
        };
        let cpu_row = run_cpu || s.group == "backend";
        if cpu_row && run_cpu {
            eprintln!("{} {} (cpu) …", s.group, s.name);
            rows.push(sweep(&cpu, "cpu", s, &res[s.res], &reference, a.repeat)?);
        }
        #[cfg(feature = "wgpu")]
        if let (Some(g), "backend") = (&gpu, s.group) {
            eprintln!("{} {} (wgpu) …", s.group, s.name);
            rows.push(sweep(g, "wgpu", s, &res[s.res], &reference, a.repeat)?);
        }
    }
    // Per-stage rows at the scene's resolution and parameters.
    if run_cpu {
        rows.extend(stages(&cpu, "cpu", &scene.params, &res[base])?);
    }
    #[cfg(feature = "wgpu")]
    if let Some(g) = &gpu {
        rows.extend(stages(g, "wgpu", &scene.params, &res[base])?);
    }
    mark_pareto(&mut rows);
    write_outputs(&a.output, &rows)?;
    print_table(&rows);
    Ok(())
}

/// The resolutions: the scene's own first (with all layers), then ½×, 1× and `finest`×
/// pixels per particle diameter (one layer each); the finest is last.
fn resolutions(scene: &Scene, layers: usize, finest: f32) -> Result<Vec<Resolution>> {
    let dp = scene.particle_diameter;
    let own = dp / scene.capture.pixel_size;
    if finest <= own {
        bail!("--finest ({finest}) must be finer than the scene's {own:.2} pixels per particle");
    }
    let size = scene.flip.grid.size();
    let c = &scene.capture;
    let mut list = vec![(own, layers)];
    for ppp in [0.5, 1.0, finest] {
        if (ppp - own).abs() > 1e-3 {
            list.push((ppp, 1));
        }
    }
    let mut out = Vec::new();
    for (ppp, l) in list {
        let pixel = dp / ppp;
        let capture = CaptureParams::new(size[0], size[2], c.camera_y, dp, pixel, c.kernel_radius)
            .map_err(|e| anyhow!("resolution {ppp} px per particle: {e}"))?;
        let mut scales = scene.scales;
        scales.pixel_size = pixel;
        out.push(Resolution {
            ppp,
            capture,
            scales,
            layers: l,
            frames: Vec::new(),
        });
    }
    Ok(out)
}

/// Simulates the scene and captures frames `start..start + frames` at every resolution.
fn record(scene: &Scene, res: &mut [Resolution], start: u32, frames: u32) -> Result<()> {
    let mut sim = scene.clone();
    sim.layers = 1; // the pipeline's own analysis is not used here
    let mut p = Pipeline::new(sim)?;
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    for k in 0..start + frames {
        p.step_frame()?;
        if k < start {
            continue;
        }
        eprintln!("captured frame {k}");
        let s = p.solver();
        for r in res.iter_mut() {
            let (layers, _) = capture_frame(
                &r.capture,
                s.positions(),
                s.velocities(),
                r.layers,
                scene.scales.lambda,
                &mut scratch,
                &mut active,
            );
            if layers.first().map(|l| l.fluid_pixels()).unwrap_or(0) == 0 {
                bail!("frame {k}: the capture saw no fluid");
            }
            r.frames
                .push(layers.into_iter().map(|l| (l.depth, l.velocity)).collect());
        }
    }
    Ok(())
}

/// The sweep (see the module docs).
fn settings(scene: &Scene, base: usize, res: &[Resolution]) -> Vec<Setting> {
    let p = scene.params;
    let mut out = Vec::new();
    let mut add = |group, name: String, params: AnalysisParams, res: usize, layers: usize| {
        out.push(Setting {
            group,
            name,
            params,
            res,
            layers,
        })
    };
    for kind in SolverKind::ALL {
        let mut q = AnalysisParams::with_solver(kind);
        q.mu = p.mu;
        q.eps = p.eps;
        q.r = p.r;
        add("solver", kind.name().to_string(), q, base, 1);
    }
    for cap in [25u32, 50, 100, 400] {
        let mut q = AnalysisParams::with_solver(SolverKind::Paper);
        q.mu = p.mu;
        q.solver.max_theta_iters = cap;
        q.solver.max_y_iters = cap;
        add("cap", format!("paper iters={cap}"), q, base, 1);
    }
    for outer in [2u32, 4, 8] {
        let mut q = p;
        q.solver.max_outer = outer;
        add(
            "outer",
            format!("{} outer={outer}", p.solver_kind.name()),
            q,
            base,
            1,
        );
    }
    for theta in [1u32, 2, 4] {
        let mut q = p;
        q.solver.max_theta_iters = theta;
        add(
            "cap",
            format!("{} theta_iters={theta}", p.solver_kind.name()),
            q,
            base,
            1,
        );
    }
    let nl = res[base].layers;
    for theta in [8u32, 16, 32] {
        let mut q = p;
        q.solver.max_theta_iters = theta;
        add(
            "cap",
            format!("{} #D={nl} theta_iters={theta}", p.solver_kind.name()),
            q,
            base,
            nl,
        );
    }
    for tol in [1e-2f32, 1e-3, 1e-7] {
        let mut q = p;
        q.solver.tol_grad = tol;
        add(
            "tolerance",
            format!("{} tol_grad={tol:e}", p.solver_kind.name()),
            q,
            base,
            1,
        );
    }
    for (i, r) in res.iter().enumerate() {
        add("resolution", format!("{:.2} px/particle", r.ppp), p, i, 1);
    }
    for layers in [1usize, 2, 3, 4, 5] {
        if layers <= nl {
            add("layers", format!("#D={layers}"), p, base, layers);
        }
    }
    add("backend", format!("#D={nl}"), p, base, nl);
    out
}

/// A reference run: its resolution and y per frame (layers flattened).
struct RefView<'a> {
    res: &'a Resolution,
    ys: &'a [Vec<f64>],
}

/// Runs one setting on a backend over the recorded frames.
fn sweep<B: AnalysisBackend>(
    b: &B,
    name: &str,
    s: &Setting,
    r: &Resolution,
    reference: &RefView<'_>,
    repeat: u32,
) -> Result<Row>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let dims = r.capture.dims();
    let n = dims.len();
    let mut copies = (0..repeat)
        .map(|_| Analyzer::new(b, dims, s.layers, s.params, r.scales))
        .collect::<Result<Vec<_>, _>>()?;
    let mut scratch = vec![0.0f32; 4 * n];
    let mut y = vec![0.0f32; n];
    let mut times = Vec::new();
    let mut err = Err2::default();
    let same = std::ptr::eq(reference.res, r);
    let rd = reference.res.capture.dims();
    for (k, f) in r.frames.iter().enumerate() {
        for an in copies.iter_mut() {
            for (l, (d, v)) in f.iter().take(s.layers).enumerate() {
                an.set_layer(b, l, d, Some(v), &mut scratch)?;
            }
            let t = Instant::now();
            for l in 0..s.layers {
                an.analyze_layer(b, l)?;
            }
            an.analyze_levels(b)?;
            // A readback ends the frame on every backend (the GPU's work is done).
            b.download(an.y(0), &mut y)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let an = &mut copies[0];
        for (l, (depth, _)) in f.iter().enumerate().take(s.layers) {
            b.download(an.y(l), &mut y)?;
            let yr = &reference.ys[k][l * rd.len()..(l + 1) * rd.len()];
            let rdepth = &reference.res.frames[k][l].0;
            for i in 0..n {
                if !depth[i].is_finite() {
                    continue;
                }
                let j = if same {
                    i
                } else {
                    let (x, z) = (i as u32 % dims.width, i as u32 / dims.width);
                    let (cx, cz) = r.capture.pixel_centre(x, z);
                    let (fx, fz) = reference.res.capture.pixel_of(cx, cz);
                    (fz * rd.width + fx) as usize
                };
                if rdepth[j].is_finite() {
                    err.add(y[i] as f64, yr[j]);
                }
            }
        }
        for an in copies.iter_mut() {
            an.end_frame(b)?;
        }
    }
    Ok(Row {
        group: s.group,
        setting: s.name.clone(),
        stage: "analysis",
        backend: name.to_string(),
        ms: median(times),
        rel_l2: err.rel(),
        max_abs: err.max,
        pixels: err.n,
        mean_y: err.means().0,
        mean_ref: err.means().1,
        pareto: false,
    })
}
