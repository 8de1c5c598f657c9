//! The suite, generic over the kernel traits: each function runs one stage on a backend for
//! every case, and compares the result with the float64 reference and, when given, with the
//! CPU backend (the reference implementation of every GPU kernel).
//!
//! (Over 600 lines: one function per stage of the suite, generic over the traits; splitting
//! per stage is issue 13's work.)

use crate::cases::{self, GuidedCase};
use crate::compare::{compare, values, values32, Stats, Want};
use crate::reference::{self as r64, Analysis};
use crate::{tolerance, Tolerance};
use spindrift_core::analysis::Analyzer;
use spindrift_core::params::{AnalysisParams, SceneScales, SolverKind};
use spindrift_core::reduce::{chunk_count, CHUNK};
use spindrift_core::reference::{self, Kernels};
use spindrift_core::regression::{model_vector, packed, Moments, RegressionKernels, YUpdate};
use spindrift_core::traits::{AnalysisBackend, Backend, Regression};
use spindrift_core::{Dims, EMPTY};
use spindrift_cpu::CpuBackend;
use std::fmt::{Display, Write};

/// A backend (or the CPU oracle) failed to run a stage at all.
#[derive(Clone, Debug, PartialEq)]
pub struct SuiteError(pub String);

impl Display for SuiteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for SuiteError {}

fn e<E: Display>(stage: &'static str) -> impl Fn(E) -> SuiteError {
    move |err| SuiteError(format!("{stage}: {err}"))
}

/// What every suite function returns.
pub type SuiteResult = Result<Vec<Outcome>, SuiteError>;

/// The outcome of one stage against one oracle.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Stage name (a row of [`crate::TOLERANCES`]).
    pub stage: &'static str,
    /// The backend checked.
    pub backend: String,
    /// The oracle: `reference` (float64) or `cpu`.
    pub against: &'static str,
    /// Errors over every case.
    pub stats: Stats,
    /// The case holding the worst element.
    pub worst_case: String,
    /// The tolerance applied.
    pub tol: Tolerance,
    /// What else the stage reports (bit differences, ambiguous decisions); may be empty.
    pub note: String,
}

impl Outcome {
    /// True when within the tolerance.
    pub fn passes(&self) -> bool {
        self.stats.passes(&self.tol)
    }
    /// One line of the printed table.
    pub fn line(&self) -> String {
        let s = &self.stats;
        let mut l = format!(
            "{:<18} {:<10} vs {:<9} n={:<8} mean_abs={:<9.2e} max_abs={:<9.2e} max_ulp={:<6} tol(ulp {}, abs {:.0e}, mean {:.0e}) {}",
            self.stage,
            short(&self.backend),
            self.against,
            s.n,
            s.mean_abs,
            s.max_abs,
            if s.max_ulp == u64::MAX { "inf".to_string() } else { s.max_ulp.to_string() },
            self.tol.max_ulp,
            self.tol.max_abs,
            self.tol.mean_abs,
            if self.passes() { "ok" } else { "FAIL" }
        );
        if !self.note.is_empty() {
            let _ = write!(l, "\n    {}", self.note);
        }
        if !self.passes() || s.failures > 0 {
            let _ = write!(
                l,
                "\n    {} outside, {} sentinel mismatches; worst {:?} in `{}`",
                s.failures, s.sentinel_mismatches, s.worst, self.worst_case
            );
        }
        l
    }
}

fn short(name: &str) -> String {
    name.split_whitespace().next().unwrap_or(name).to_string()
}

/// One stage's statistics over its cases, with the name of the case that holds the worst
/// error (a failing case first): the accumulator of the capture and particle suites.
#[derive(Default)]
pub(crate) struct CaseAcc {
    stats: Stats,
    worst: String,
}

impl CaseAcc {
    /// Adds one case's statistics.
    pub(crate) fn add(&mut self, s: Stats, case: &str) {
        let failing = s.failures + s.sentinel_mismatches > 0;
        if s.worst.is_some() && (self.worst.is_empty() || failing || s.max_abs > self.stats.max_abs)
        {
            self.worst = case.to_string();
        }
        self.stats.merge(&s);
    }
    /// The stage's outcome with its tolerance.
    pub(crate) fn outcome(
        self,
        stage: &'static str,
        backend: &str,
        against: &'static str,
        note: String,
    ) -> Outcome {
        Outcome {
            stage,
            backend: backend.to_string(),
            against,
            stats: self.stats,
            worst_case: self.worst,
            tol: tolerance(stage),
            note,
        }
    }
}

/// Accumulates the statistics of several cases into outcomes per oracle.
struct Acc {
    stage: &'static str,
    backend: String,
    reference: Stats,
    reference_worst: String,
    cpu: Option<(Stats, String)>,
}

impl Acc {
    fn new<B: Backend>(stage: &'static str, b: &B, with_cpu: bool) -> Self {
        Self {
            stage,
            backend: b.name().to_string(),
            reference: Stats::default(),
            reference_worst: String::new(),
            cpu: with_cpu.then(|| (Stats::default(), String::new())),
        }
    }
    fn add(slot: &mut Stats, worst: &mut String, s: Stats, case: &str) {
        let replaces = s.worst.is_some()
            && (slot.worst.is_none()
                || s.failures + s.sentinel_mismatches > 0
                    && slot.failures + slot.sentinel_mismatches == 0
                || s.max_abs > slot.max_abs);
        if replaces {
            *worst = case.to_string();
        }
        slot.merge(&s);
    }
    fn reference(&mut self, s: Stats, case: &str) {
        Self::add(&mut self.reference, &mut self.reference_worst, s, case);
    }
    fn cpu(&mut self, s: Stats, case: &str) {
        if let Some((slot, worst)) = &mut self.cpu {
            Self::add(slot, worst, s, case);
        }
    }
    fn finish(self) -> Vec<Outcome> {
        let tol = tolerance(self.stage);
        let mut v = vec![Outcome {
            stage: self.stage,
            backend: self.backend.clone(),
            against: "reference",
            stats: self.reference,
            worst_case: self.reference_worst,
            tol,
            note: String::new(),
        }];
        if let Some((stats, worst_case)) = self.cpu {
            v.push(Outcome {
                stage: self.stage,
                backend: self.backend,
                against: "cpu",
                stats,
                worst_case,
                tol,
                note: String::new(),
            });
        }
        v
    }
}

fn upload<B: Backend>(b: &B, data: &[f32]) -> Result<B::Buffer, B::Error> {
    let mut buf = b.alloc(data.len())?;
    b.upload(&mut buf, data)?;
    Ok(buf)
}

fn download<B: Backend>(b: &B, buf: &B::Buffer) -> Result<Vec<f32>, B::Error> {
    let mut v = vec![0.0; b.len(buf)];
    b.download(buf, &mut v)?;
    Ok(v)
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Oracle values with a per-element error scale; NaN means no fluid.
fn scaled<'a>(v: &'a [f64], scale: &'a [f64]) -> impl Iterator<Item = Want> + 'a {
    v.iter().zip(scale).map(|(&v, &scale)| {
        if v.is_nan() {
            Want::Empty
        } else {
            Want::Value { v, scale }
        }
    })
}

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

fn moments_flat(m: &Moments<f64>) -> Vec<f64> {
    let mut v = vec![m.count, m.mass[0], m.mass[1], m.cost[0], m.cost[1]];
    for c in 0..2 {
        v.extend_from_slice(&m.grad[c]);
        v.extend_from_slice(&m.hess[c]);
    }
    v
}

/// `logistic_moments`: the class-split sums, each component's error measured in units of
/// Σ|term| (the scale of the fixed order's bound, `core::reduce`).
pub fn logistic_moments<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "logistic_moments";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    for c in cases::regression_cases() {
        let n = c.dims.len();
        let fb = upload(b, &c.features).map_err(e::<B::Error>(STAGE))?;
        let yb = upload(b, &c.y).map_err(e::<B::Error>(STAGE))?;
        let f64f = f64s(&c.features);
        let th64 = c.theta.map(|t| t as f64);
        for (intercept, hessian) in [(true, true), (false, false), (true, false)] {
            let name = format!("{} intercept {intercept} hessian {hessian}", c.name);
            let got = b
                .logistic_moments(c.dims, &fb, &yb, &c.theta, intercept, hessian)
                .map_err(e::<B::Error>(STAGE))?;
            let mut k = Kernels {
                features: &f64f,
                y_prev: &[],
                y: f64s(&c.y),
                intercept,
            };
            let Ok(want) = k.moments(&th64, hessian);
            let mut scale = Moments::<f64>::default();
            for i in 0..n {
                let f = [
                    f64f[4 * i],
                    f64f[4 * i + 1],
                    f64f[4 * i + 2],
                    f64f[4 * i + 3],
                ];
                scale = scale.add(moment_scale(f, c.y[i] as f64, &th64, intercept, hessian));
            }
            let g = moments_flat(&got.to_f64());
            let g32: Vec<f32> = g.iter().map(|&v| v as f32).collect();
            let wants: Vec<Want> = moments_flat(&want)
                .into_iter()
                .zip(moments_flat(&scale))
                .map(|(v, s)| Want::Value {
                    v,
                    scale: s.max(1.0),
                })
                .collect();
            acc.reference(compare(&g32, wants, &tol), &name);
            if let Some(cpu) = cpu {
                let theirs = cpu
                    .logistic_moments(
                        c.dims,
                        &c.features.clone(),
                        &c.y.clone(),
                        &c.theta,
                        intercept,
                        hessian,
                    )
                    .map_err(e::<spindrift_cpu::CpuError>(STAGE))?;
                let wants: Vec<Want> = moments_flat(&theirs.to_f64())
                    .into_iter()
                    .zip(moments_flat(&scale))
                    .map(|(v, s)| Want::Value {
                        v,
                        scale: s.max(1.0),
                    })
                    .collect();
                acc.cpu(compare(&g32, wants, &tol), &name);
            }
        }
    }
    Ok(acc.finish())
}

/// The magnitude that bounds the float32 rounding error of one pixel's moment term, per
/// component: the term with every factor replaced by its size, where a factor's size is
/// `1 + Σ|θ_j·x̂_j|` for the parts computed from the logit (h − y, h(1 − h), the softplus
/// pair, whose absolute error follows z's) — so a term that cancels inside (h ≈ y, h ≈ 1)
/// is judged by the scale of its parts, not by its tiny value. Summed over the pixels it is
/// the Σ|x| of the fixed-order bound in `core::reduce`.
pub fn moment_scale(
    f: [f64; 4],
    y: f64,
    theta: &[f64; 4],
    intercept: bool,
    hessian: bool,
) -> Moments<f64> {
    let mut m = Moments::<f64>::default();
    if f[3] <= 0.0 || f[3].is_nan() {
        return m;
    }
    let xm = model_vector(f, intercept);
    let zabs: f64 = (0..4).map(|j| (theta[j] * xm[j]).abs()).sum();
    let size = 1.0 + zabs;
    let cls = [y, 1.0 - y];
    m.count = 1.0;
    for (c, &w) in cls.iter().enumerate() {
        m.mass[c] = w;
        m.cost[c] = w * (size + zabs);
        for (g, x) in m.grad[c].iter_mut().zip(xm) {
            *g = w * size * x.abs();
        }
        if hessian {
            for j in 0..4 {
                for k in j..4 {
                    m.hess[c][packed(j, k)] = w * size * (xm[j] * xm[k]).abs();
                }
            }
        }
    }
    m
}

/// The chunk count and summation bound of `core::reduce` for `n` terms, in units of
/// u·Σ|x| (u = 2⁻²⁴): CHUNK − 1 additions in a chunk, ⌈log2 chunks⌉ tree levels.
pub fn reduction_bound(n: usize) -> f64 {
    let chunks = chunk_count(n).max(1);
    (CHUNK - 1) as f64 + (chunks as f64).log2().ceil()
}

fn run_update<B: AnalysisBackend>(
    b: &B,
    c: &cases::RegressionCase,
    intercept: bool,
    step: YUpdate<f32>,
) -> Result<(Vec<f32>, f32), B::Error> {
    let fb = upload(b, &c.features)?;
    let yp = upload(b, &c.y_prev)?;
    let mut y = upload(b, &c.y)?;
    let d = b.update_y(c.dims, &fb, &yp, &c.theta, intercept, step, &mut y)?;
    Ok((download(b, &y)?, d))
}

/// `update_y`: the new y per pixel and the returned max |Δy| (exact step with μ = 5, 1e6 and
/// 0, eq. 12's explicit step).
pub fn update_y<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "update_y";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    let steps = [
        YUpdate::Exact { inv_two_mu: 0.1f32 },
        YUpdate::Exact { inv_two_mu: 0.5e-6 },
        // μ = 0: 1/(2μ) = ∞, the hard threshold.
        YUpdate::Exact {
            inv_two_mu: f32::INFINITY,
        },
        YUpdate::Explicit {
            alpha2: 0.01,
            mu: 5.0,
        },
        YUpdate::Brier { kappa: 0.5 },
        YUpdate::Brier { kappa: 1.0 },
    ];
    for c in cases::regression_cases() {
        for step in steps {
            for intercept in [true, false] {
                let name = format!("{} {step:?} intercept {intercept}", c.name);
                let (mut got, dmax) =
                    run_update(b, &c, intercept, step).map_err(e::<B::Error>(STAGE))?;
                let step64 = match step {
                    YUpdate::Exact { inv_two_mu } => YUpdate::Exact {
                        inv_two_mu: inv_two_mu as f64,
                    },
                    YUpdate::Explicit { alpha2, mu } => YUpdate::Explicit {
                        alpha2: alpha2 as f64,
                        mu: mu as f64,
                    },
                    YUpdate::Brier { kappa } => YUpdate::Brier {
                        kappa: kappa as f64,
                    },
                };
                let f64f = f64s(&c.features);
                let yp = f64s(&c.y_prev);
                let mut k = Kernels {
                    features: &f64f,
                    y_prev: &yp,
                    y: f64s(&c.y),
                    intercept,
                };
                let Ok(want_d) = k.update_y(&c.theta.map(|t| t as f64), step64);
                let mut want = k.y;
                // The max |Δy| is one more element of the comparison.
                got.push(dmax);
                want.push(want_d);
                acc.reference(compare(&got, values(&want), &tol), &name);
                if let Some(cpu) = cpu {
                    let (mut theirs, d) =
                        run_update(cpu, &c, intercept, step)
                            .map_err(e::<spindrift_cpu::CpuError>(STAGE))?;
                    theirs.push(d);
                    acc.cpu(compare(&got, values32(&theirs), &tol), &name);
                }
            }
        }
    }
    Ok(acc.finish())
}

/// Runs the analyzer over a sequence; y per frame per layer.
fn run_analysis<B: AnalysisBackend>(
    b: &B,
    seq: &cases::Sequence,
    params: AnalysisParams,
    scales: SceneScales,
) -> Result<Vec<Vec<Vec<f32>>>, B::Error> {
    let nl = seq.frames[0].len();
    let mut an = Analyzer::new(b, seq.dims, nl, params, scales)?;
    let mut scratch = vec![0.0f32; 4 * seq.dims.len()];
    let mut out = Vec::new();
    for frame in &seq.frames {
        for (l, (d, v)) in frame.iter().enumerate() {
            an.set_layer(b, l, d, v.as_deref(), &mut scratch)?;
        }
        for l in 0..nl {
            an.analyze_layer(b, l)?;
        }
        an.analyze_levels(b)?;
        let mut ys = Vec::new();
        for l in 0..nl {
            ys.push(download(b, an.y(l))?);
        }
        an.end_frame(b)?;
        out.push(ys);
    }
    Ok(out)
}

/// The sequences and schedules of the full-analysis check. The gradient schedules have
/// their iteration caps lowered (each iteration is a read-back on a GPU; what is checked is
/// that the backends agree along the schedule, not that it converges).
pub fn analysis_runs() -> Vec<(cases::Sequence, AnalysisParams)> {
    use cases::sequence;
    let newton = AnalysisParams::with_solver(SolverKind::Newton);
    let mut balanced = AnalysisParams::with_solver(SolverKind::Balanced);
    balanced.solver.max_theta_iters = 60;
    // The literal schedule of the paper (explicit y steps, no intercept).
    let mut paper = AnalysisParams::with_solver(SolverKind::Paper);
    paper.solver.max_theta_iters = 40;
    paper.solver.max_y_iters = 40;
    vec![
        (
            sequence("1 layer", Dims::new(96, 48), 9, 1, 1.0, (3, 7)),
            newton,
        ),
        (
            sequence("1 layer", Dims::new(64, 32), 5, 1, 1.0, (2, 4)),
            balanced,
        ),
        (
            sequence("1 layer", Dims::new(48, 24), 3, 1, 1.0, (1, 3)),
            paper,
        ),
        // Depths up to 1e6 world units, normalised first; four peeled layers.
        (
            sequence(
                "4 layers, scene size 1e6",
                Dims::new(64, 32),
                7,
                4,
                1.0e6,
                (2, 5),
            ),
            newton,
        ),
    ]
}

/// `analysis`: the y maps of [`Analyzer`] over short synthetic sequences, frame by frame
/// and layer by layer, against the float64 pipeline of [`r64::Analysis`].
pub fn analysis<B: AnalysisBackend>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "analysis";
    let tol = tolerance(STAGE);
    let mut acc = Acc::new(STAGE, b, cpu.is_some());
    for (seq, params) in analysis_runs() {
        let kind = params.solver_kind;
        let scales = seq.scales();
        let got = run_analysis(b, &seq, params, scales).map_err(e::<B::Error>(STAGE))?;
        let mut oracle = Analysis::new(seq.dims, seq.frames[0].len(), params, scales);
        let theirs = match cpu {
            Some(cpu) => Some(run_analysis(cpu, &seq, params, scales).map_err(e::<
                spindrift_cpu::CpuError,
            >(
                STAGE
            ))?),
            None => None,
        };
        for (k, frame) in seq.frames.iter().enumerate() {
            let want = oracle.frame(frame);
            for l in 0..frame.len() {
                let name = format!("{} {} frame {k} layer {l}", seq.name, kind.name());
                acc.reference(compare(&got[k][l], values(&want[l]), &tol), &name);
                if let Some(t) = &theirs {
                    acc.cpu(compare(&got[k][l], values32(&t[k][l]), &tol), &name);
                }
            }
        }
    }
    Ok(acc.finish())
}

/// Every stage, in the order of [`crate::TOLERANCES`].
pub fn all<B: AnalysisBackend + spindrift_core::capture::Capture>(
    b: &B,
    cpu: Option<&CpuBackend>,
) -> SuiteResult {
    let mut v = guided_filter(b, cpu)?;
    v.extend(surface_features(b, cpu)?);
    v.extend(level_features(b, cpu)?);
    v.extend(blend(b, cpu)?);
    v.extend(logistic_moments(b, cpu)?);
    v.extend(update_y(b, cpu)?);
    v.extend(crate::capture::capture(b, cpu)?);
    v.extend(crate::capture::peel(b, cpu)?);
    v.extend(analysis(b, cpu)?);
    Ok(v)
}
