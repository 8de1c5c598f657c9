//! The image stages of the suite (`guided_filter`, `surface_features`, `level_features`,
//! `blend`): every case on a backend against the float64 reference and the CPU.

use crate::cases::{self, GuidedCase};
use crate::compare::{compare, values, values32};
use crate::reference as r64;
use crate::suite::{download, e, f64s, scaled, upload, Acc, SuiteResult};
use crate::tolerance;
use spindrift_core::reference;
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{Dims, EMPTY};
use spindrift_cpu::CpuBackend;

fn run_guided<B: AnalysisBackend>(b: &B, c: &GuidedCase) -> Result<Vec<f32>, B::Error> {
    let input = upload(b, &c.image)?;
    let mut out = b.alloc(c.image.len())?;
    b.guided_filter(c.dims, &input, c.radius, c.eps, &mut out)?;
    download(b, &out)
}

/// `guided_filter`: every case of [`cases::guided_cases`].
pub fn guided_filter<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "guided_filter";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    for c in cases::guided_cases() {
        let got = run_guided(b, &c).map_err(e::<B::Error>(STAGE))?;
        let want =
            reference::guided_filter(c.dims, &f64s(&c.image), c.radius as usize, c.eps as f64);
        // Errors in units of the image's magnitude (the rounding of its largest values).
        let magnitude = c
            .image
            .iter()
            .filter(|v| v.abs() < 1e38)
            .fold(0.0f64, |m, &v| m.max((v as f64).abs()))
            .max(f64::MIN_POSITIVE);
        let unit = vec![magnitude; want.len()];
        acc.reference(compare(&got, scaled(&want, &unit), &tol), &c.name);
        if let Some(cpu) = cpu {
            let theirs = run_guided(cpu, &c).map_err(e::<spindrift_cpu::CpuError>(STAGE))?;
            let theirs: Vec<f64> = theirs
                .iter()
                .map(|&v| if v < 1e38 { v as f64 } else { f64::NAN })
                .collect();
            acc.cpu(compare(&got, scaled(&theirs, &unit), &tol), &c.name);
        }
    }
    Ok(acc.finish())
}

/// The three guided outputs of a surface case, as float32 (the same input for every
/// backend and for the reference).
fn surface_q(c: &cases::SurfaceCase) -> [Vec<f32>; 3] {
    let d = f64s(&c.depth);
    c.radii.map(|r| {
        reference::guided_filter(c.dims, &d, r as usize, c.eps as f64)
            .iter()
            .map(|&v| if v.is_nan() { EMPTY } else { v as f32 })
            .collect()
    })
}

fn run_surface<B: AnalysisBackend>(
    b: &B,
    c: &cases::SurfaceCase,
    q: &[Vec<f32>; 3],
) -> Result<Vec<f32>, B::Error> {
    let depth = upload(b, &c.depth)?;
    let qb = [upload(b, &q[0])?, upload(b, &q[1])?, upload(b, &q[2])?];
    let vel = match &c.velocity {
        Some((v, p)) => Some((upload(b, v)?, upload(b, p)?)),
        None => None,
    };
    let mut out = b.alloc(4 * c.dims.len())?;
    b.surface_features(
        c.dims,
        &depth,
        [&qb[0], &qb[1], &qb[2]],
        vel.as_ref().map(|(v, p)| (v, p)),
        &c.scales,
        &mut out,
    )?;
    download(b, &out)
}

/// `surface_features`: every case of [`cases::surface_cases`].
pub fn surface_features<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "surface_features";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    for c in cases::surface_cases() {
        let q = surface_q(&c);
        let got = run_surface(b, &c, &q).map_err(e::<B::Error>(STAGE))?;
        let q64 = q.clone().map(|v| f64s(&v));
        let v64 = c.velocity.as_ref().map(|(v, p)| (f64s(v), f64s(p)));
        let want = reference::surface_features(
            c.dims,
            &f64s(&c.depth),
            [&q64[0], &q64[1], &q64[2]],
            v64.as_ref().map(|(v, p)| (v.as_slice(), p.as_slice())),
            &c.scales,
        );
        let scale = r64::surface_feature_scales(c.dims, &q64[0], &c.scales);
        acc.reference(compare(&got, scaled(&want, &scale), &tol), &c.name);
        if let Some(cpu) = cpu {
            let theirs = run_surface(cpu, &c, &q).map_err(e::<spindrift_cpu::CpuError>(STAGE))?;
            acc.cpu(compare(&got, scaled(&f64s(&theirs), &scale), &tol), &c.name);
        }
    }
    Ok(acc.finish())
}

fn run_level<B: AnalysisBackend>(
    b: &B,
    c: &cases::LevelCase,
    l: usize,
) -> Result<Vec<f32>, B::Error> {
    let d: Vec<B::Buffer> = c
        .depths
        .iter()
        .map(|d| upload(b, d))
        .collect::<Result<_, _>>()?;
    let v: Option<Vec<B::Buffer>> = match &c.velocities {
        Some(vs) => Some(vs.iter().map(|v| upload(b, v)).collect::<Result<_, _>>()?),
        None => None,
    };
    let dr: Vec<&B::Buffer> = d.iter().collect();
    let vr: Option<Vec<&B::Buffer>> = v.as_ref().map(|v| v.iter().collect());
    let mut out = b.alloc(4 * c.dims.len())?;
    b.level_features(c.dims, l, &dr, vr.as_deref(), &c.scales, &mut out)?;
    download(b, &out)
}

/// `level_features`: every layer ≥ 1 of every case of [`cases::level_cases`].
pub fn level_features<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "level_features";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    for c in cases::level_cases() {
        let d64: Vec<Vec<f64>> = c.depths.iter().map(|d| f64s(d)).collect();
        let v64: Option<Vec<Vec<f64>>> = c
            .velocities
            .as_ref()
            .map(|vs| vs.iter().map(|v| f64s(v)).collect());
        for l in 1..c.depths.len() {
            let name = format!("{} layer {l}", c.name);
            let got = run_level(b, &c, l).map_err(e::<B::Error>(STAGE))?;
            let want = r64::level_features(c.dims, l, &d64, v64.as_deref(), &c.scales);
            acc.reference(compare(&got, values(&want), &tol), &name);
            if let Some(cpu) = cpu {
                let theirs = run_level(cpu, &c, l).map_err(e::<spindrift_cpu::CpuError>(STAGE))?;
                acc.cpu(compare(&got, values32(&theirs), &tol), &name);
            }
        }
    }
    Ok(acc.finish())
}

fn run_blend<B: AnalysisBackend>(
    b: &B,
    dims: Dims,
    l: usize,
    y1: &[f32],
    level: Option<(&[f32], &[f32])>,
    omega: [f32; 2],
) -> Result<Vec<f32>, B::Error> {
    let y1b = upload(b, y1)?;
    let lv = match level {
        Some((y2, f)) => Some((upload(b, y2)?, upload(b, f)?)),
        None => None,
    };
    let mut out = b.alloc(dims.len())?;
    b.blend(
        dims,
        l,
        &y1b,
        lv.as_ref().map(|(a, c)| (a, c)),
        omega,
        &mut out,
    )?;
    download(b, &out)
}

/// `blend`: surface and deeper layers, with and without the level term, ω from the paper and
/// weights that push y outside [0, 1] before the clamp.
pub fn blend<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "blend";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    let dims = Dims::new(77, 31);
    let n = dims.len();
    let mut r = cases::Rng::new(300, 9);
    let y1: Vec<f32> = (0..n).map(|_| r.u()).collect();
    let y2: Vec<f32> = (0..n).map(|_| r.u()).collect();
    let f: Vec<f32> = (0..4 * n)
        .map(|k| {
            if k % 4 == 3 {
                (r.u() > 0.2) as u32 as f32
            } else {
                r.u()
            }
        })
        .collect();
    for (l, omega, with_level) in [
        (0usize, [0.7f32, 0.3], true),
        (1, [0.7, 0.3], true),
        (3, [0.7, 0.3], false),
        (2, [1.5, 0.9], true),
        (2, [-2.0, 0.5], true),
    ] {
        let name = format!("layer {l} omega {omega:?} level {with_level}");
        let level = with_level.then_some((y2.as_slice(), f.as_slice()));
        let got = run_blend(b, dims, l, &y1, level, omega).map_err(e::<B::Error>(STAGE))?;
        let want: Vec<f64> = (0..n)
            .map(|i| {
                let valid = with_level && f[4 * i + 3] > 0.0;
                r64::blend(
                    l,
                    y1[i] as f64,
                    y2[i] as f64,
                    valid,
                    [omega[0] as f64, omega[1] as f64],
                )
            })
            .collect();
        acc.reference(compare(&got, values(&want), &tol), &name);
        if let Some(cpu) = cpu {
            let theirs = run_blend(cpu, dims, l, &y1, level, omega)
                .map_err(e::<spindrift_cpu::CpuError>(STAGE))?;
            acc.cpu(compare(&got, values32(&theirs), &tol), &name);
        }
    }
    Ok(acc.finish())
}
