//! `spindrift analyze`: space and time–space analysis over a sequence of depth frames.

use crate::backend::BackendChoice;
use crate::outdir::OutputDir;
use anyhow::{anyhow, bail, Context, Result};
use spindrift_core::analysis::Analyzer;
use spindrift_core::params::SetError;
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{AnalysisParams, Dims, SceneScales};
use spindrift_pipeline::io::{read_npy, write_atomic, write_npy_f32};
use spindrift_pipeline::preview::{finite_range, heat_map_png};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `spindrift analyze`.
#[derive(clap::Args)]
pub struct AnalyzeArgs {
    /// Glob of depth frames: 2-D float32/float64 `.npy` (h, w), world units below the
    /// camera; NaN/±inf = no fluid, |depth| must be below 1e19. Sorted by name.
    #[arg(long)]
    pub depth: String,
    /// Glob of velocity frames: `.npy` of shape (h, w, 3), one per depth frame.
    #[arg(long)]
    pub velocity: Option<String>,
    /// Pixel side in world units.
    #[arg(long)]
    pub pixel_size: f32,
    /// Particle diameter d_p in world units.
    #[arg(long)]
    pub particle_diameter: f32,
    /// Output folder (created if missing; refused when not empty, unless --force).
    #[arg(long)]
    pub output: PathBuf,
    /// Write into a non-empty --output: spindrift's earlier outputs there are deleted
    /// first, other files kept.
    #[arg(long)]
    pub force: bool,
    /// Backend.
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
    /// Override a parameter: eps, r, mu, alpha1, alpha2, omega1, omega2, solver
    /// (paper|balanced|newton), the solver details, depth_scale (world length of one unit
    /// of normalised depth; default: the deepest fluid pixel of the first frame), v_ref.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Do not write heat-map PNGs.
    #[arg(long)]
    pub no_images: bool,
}

/// One validated input frame.
pub struct Frame {
    pub depth: Vec<f32>,
    pub velocity: Option<Vec<f32>>,
}

fn expand(pattern: &str, what: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = glob::glob(pattern)
        .with_context(|| format!("bad {what} pattern `{pattern}`"))?
        .filter_map(|p| p.ok())
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("no {what} files match `{pattern}`");
    }
    Ok(v)
}

/// Reads and validates every frame before anything is written.
pub fn load_frames(depth: &str, velocity: Option<&str>) -> Result<(Dims, Vec<Frame>)> {
    let dpaths = expand(depth, "depth")?;
    let vpaths = match velocity {
        Some(p) => {
            let v = expand(p, "velocity")?;
            if v.len() != dpaths.len() {
                bail!(
                    "{} depth frames but {} velocity frames",
                    dpaths.len(),
                    v.len()
                );
            }
            Some(v)
        }
        None => None,
    };
    let mut dims: Option<(usize, usize)> = None;
    let mut frames = Vec::with_capacity(dpaths.len());
    for (k, dp) in dpaths.iter().enumerate() {
        let a = read_npy(dp)?;
        let s = a.shape().to_vec();
        if s.len() != 2 || s[0] == 0 || s[1] == 0 {
            bail!(
                "{}: expected a non-empty 2-D array (h, w), found shape {:?}",
                dp.display(),
                s
            );
        }
        match dims {
            None => dims = Some((s[0], s[1])),
            Some(d) if d != (s[0], s[1]) => bail!(
                "{}: shape {:?} differs from the first frame's ({}, {})",
                dp.display(),
                s,
                d.0,
                d.1
            ),
            _ => {}
        }
        spindrift_pipeline::limits::check_values(
            dp,
            a.to_f32().iter().map(|&v| v as f64),
            s[1],
            1,
        )?;
        let depth = a.to_f32();
        let velocity = match &vpaths {
            Some(vp) => {
                let va = read_npy(&vp[k])?;
                let vs = va.shape().to_vec();
                if vs != [s[0], s[1], 3] {
                    bail!(
                        "{}: expected velocity shape ({}, {}, 3), found {:?}",
                        vp[k].display(),
                        s[0],
                        s[1],
                        vs
                    );
                }
                let v = va.to_f32();
                spindrift_pipeline::limits::check_values(
                    &vp[k],
                    v.iter().map(|&c| c as f64),
                    s[1],
                    3,
                )?;
                for (i, &d) in depth.iter().enumerate() {
                    if d.is_finite() && !(v[3 * i..3 * i + 3].iter().all(|c| c.is_finite())) {
                        bail!(
                            "{}: non-finite velocity at a fluid pixel (row {}, column {})",
                            vp[k].display(),
                            i / s[1],
                            i % s[1]
                        );
                    }
                }
                Some(v)
            }
            None => None,
        };
        frames.push(Frame { depth, velocity });
    }
    let (h, w) = dims.ok_or_else(|| anyhow!("empty sequence"))?;
    Ok((Dims::new(w as u32, h as u32), frames))
}

/// Applies `--set KEY=VALUE` overrides; returns (params, depth_scale, v_ref) overrides.
pub fn apply_sets(
    sets: &[String],
    params: &mut AnalysisParams,
) -> Result<(Option<f32>, Option<f32>)> {
    let mut depth_scale = None;
    let mut v_ref = None;
    for s in sets {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| anyhow!("--set expects KEY=VALUE, got `{s}`"))?;
        let (k, v) = (k.trim(), v.trim());
        let num = || -> Result<f32> {
            let x: f32 = v
                .parse()
                .map_err(|_| anyhow!("--set {k}: `{v}` is not a number"))?;
            if !(x.is_finite() && x > 0.0) {
                bail!("--set {k}: must be a finite value > 0, got {x}");
            }
            Ok(x)
        };
        match k {
            "depth_scale" => depth_scale = Some(num()?),
            "v_ref" => v_ref = Some(num()?),
            _ => match params.set(k, v) {
                Ok(()) => {}
                Err(SetError::UnknownKey) => bail!(
                    "--set: unknown key `{k}` (known: {}, depth_scale, v_ref)",
                    AnalysisParams::KEYS.join(", ")
                ),
                Err(SetError::BadValue) => {
                    return Err(
                        spindrift_pipeline::limits::bad_value(&format!("--set {k}"), k, v).into(),
                    )
                }
            },
        }
    }
    Ok((depth_scale, v_ref))
}

pub fn main(a: AnalyzeArgs) -> Result<()> {
    for (name, v) in [
        ("--pixel-size", a.pixel_size),
        ("--particle-diameter", a.particle_diameter),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} must be a finite value > 0, got {v}");
        }
    }
    let mut params = AnalysisParams::default();
    let (ds, vr) = apply_sets(&a.set, &mut params)?;
    spindrift_pipeline::limits::check_solver(&params, "--set ")?;
    let (dims, frames) = load_frames(&a.depth, a.velocity.as_deref())?;
    let depth_scale = ds.unwrap_or_else(|| {
        let m = frames[0]
            .depth
            .iter()
            .filter(|d| d.is_finite())
            .fold(0.0f32, |m, &d| m.max(d.abs()));
        if m > 0.0 {
            m
        } else {
            1.0
        }
    });
    let mut scales = SceneScales::new(a.particle_diameter, a.pixel_size, depth_scale);
    if let Some(v) = vr {
        scales.v_ref = v;
    }
    scales.validate()?;
    #[cfg(not(feature = "wgpu"))]
    if a.backend == BackendChoice::Wgpu {
        return Err(crate::backend::wgpu_unavailable());
    }
    let out = OutputDir::prepare(&a.output, a.force)?;
    let res = match a.backend {
        BackendChoice::Cpu => {
            let b = spindrift_cpu::CpuBackend::new();
            run_sequence(&b, dims, &frames, params, scales, &out, !a.no_images)
        }
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                let b = spindrift_wgpu::WgpuBackend::new()?;
                run_sequence(&b, dims, &frames, params, scales, &out, !a.no_images)
            }
            #[cfg(not(feature = "wgpu"))]
            {
                Err(crate::backend::wgpu_unavailable())
            }
        }
    };
    // Dropped unfinished, `out` removes what was written.
    res?;
    out.finish()
}

/// Runs the analysis and writes outputs through a staging folder (an unpredictable name,
/// created exclusively) that is moved into place only when every frame succeeded; on
/// failure `out` removes everything.
pub fn run_sequence<B: AnalysisBackend>(
    b: &B,
    dims: Dims,
    frames: &[Frame],
    params: AnalysisParams,
    scales: SceneScales,
    out: &OutputDir,
    images: bool,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let out_dir = out.path();
    let (staging, _guard) = crate::outdir::temp_dir_in(out_dir, ".spindrift-staging-")?;
    let stage = staging.path();
    let res = (|| -> Result<Vec<PathBuf>> {
        let mut written = Vec::new();
        let mut an = Analyzer::new(b, dims, 1, params, scales)?;
        let n = dims.len();
        let (w, h) = (dims.width as usize, dims.height as usize);
        let mut scratch = vec![0.0f32; 4 * n];
        let mut y = vec![0.0f32; n];
        let mut feats = vec![0.0f32; 4 * n];
        let mut log = Vec::new();
        for (k, fr) in frames.iter().enumerate() {
            an.set_layer(b, 0, &fr.depth, fr.velocity.as_deref(), &mut scratch)?;
            let rep = an.analyze_layer(b, 0)?;
            an.analyze_levels(b)?;
            b.download(an.y(0), &mut y)?;
            let name = format!("y_{k:04}.npy");
            write_npy_f32(&stage.join(&name), &[h, w], y.clone())?;
            written.push(PathBuf::from(name));
            let th = an.theta(0);
            writeln!(
                log,
                "{{\"frame\":{k},\"theta\":[{},{},{},{}],\"outer_iters\":{},\"theta_iters\":{},\"y_sweeps\":{},\"converged\":{},\"theta_held\":{},\"grad_norm\":{:e}}}",
                th[0], th[1], th[2], th[3], rep.outer_iters, rep.theta_iters, rep.y_sweeps,
                rep.converged, rep.theta_held, rep.grad_norm
            )?;
            if images {
                b.download(an.last_features(), &mut feats)?;
                let mask = |i: usize| fr.depth[i].is_finite();
                let (lo, hi) = finite_range(&fr.depth, &mask);
                let mut outs: Vec<(String, Vec<f32>, f32, f32)> =
                    vec![(format!("depth_{k:04}.png"), fr.depth.clone(), lo, hi)];
                for c in 0..3 {
                    let v: Vec<f32> = (0..n).map(|i| feats[4 * i + c]).collect();
                    let (_, hi) = finite_range(&v, &mask);
                    outs.push((format!("x{}_{k:04}.png", c + 1), v, 0.0, hi.max(1e-6)));
                }
                outs.push((format!("y_{k:04}.png"), y.clone(), 0.0, 1.0));
                for (name, v, lo, hi) in outs {
                    heat_map_png(&stage.join(&name), w, h, &v, &mask, lo, hi)?;
                    written.push(PathBuf::from(name));
                }
            }
            an.end_frame(b)?;
        }
        write_atomic(&stage.join("analysis.jsonl"), |f| Ok(f.write_all(&log)?))?;
        written.push(PathBuf::from("analysis.jsonl"));
        Ok(written)
    })();
    for f in res? {
        let to = out_dir.join(&f);
        crate::outdir::publish(
            || {
                std::fs::rename(stage.join(&f), &to)
                    .with_context(|| format!("cannot move output into {}", to.display()))
            },
            &to,
        )?;
    }
    Ok(())
}
