//! The suite, generic over the kernel traits: each function runs one stage on a backend for
//! every case, and compares the result with the float64 reference and, when given, with the
//! CPU backend (the reference implementation of every GPU kernel).
//!
//! The framework (outcomes, accumulators, buffers) and [`all`]; the stages' checks are in
//! `image`, `regression` and `analysis` (and the capture and particle files), re-exported
//! here.

pub use crate::analysis::*;
use crate::compare::{Stats, Want};
pub use crate::image::*;
pub use crate::regression::*;
use crate::{tolerance, Tolerance};
use spindrift_core::traits::{AnalysisBackend, Backend};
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

pub(crate) fn e<E: Display>(stage: &'static str) -> impl Fn(E) -> SuiteError {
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

pub(crate) fn short(name: &str) -> String {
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
pub(crate) struct Acc {
    stage: &'static str,
    backend: String,
    reference: Stats,
    reference_worst: String,
    cpu: Option<(Stats, String)>,
}

impl Acc {
    pub(crate) fn new<B: Backend>(stage: &'static str, b: &B, with_cpu: bool) -> Self {
        Self {
            stage,
            backend: b.name().to_string(),
            reference: Stats::default(),
            reference_worst: String::new(),
            cpu: with_cpu.then(|| (Stats::default(), String::new())),
        }
    }
    pub(crate) fn add(slot: &mut Stats, worst: &mut String, s: Stats, case: &str) {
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
    pub(crate) fn reference(&mut self, s: Stats, case: &str) {
        Self::add(&mut self.reference, &mut self.reference_worst, s, case);
    }
    pub(crate) fn cpu(&mut self, s: Stats, case: &str) {
        if let Some((slot, worst)) = &mut self.cpu {
            Self::add(slot, worst, s, case);
        }
    }
    pub(crate) fn finish(self) -> Vec<Outcome> {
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

pub(crate) fn upload<B: Backend>(b: &B, data: &[f32]) -> Result<B::Buffer, B::Error> {
    let mut buf = b.alloc(data.len())?;
    b.upload(&mut buf, data)?;
    Ok(buf)
}

pub(crate) fn download<B: Backend>(b: &B, buf: &B::Buffer) -> Result<Vec<f32>, B::Error> {
    let mut v = vec![0.0; b.len(buf)];
    b.download(buf, &mut v)?;
    Ok(v)
}

pub(crate) fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Oracle values with a per-element error scale; NaN means no fluid.
pub(crate) fn scaled<'a>(v: &'a [f64], scale: &'a [f64]) -> impl Iterator<Item = Want> + 'a {
    v.iter().zip(scale).map(|(&v, &scale)| {
        if v.is_nan() {
            Want::Empty
        } else {
            Want::Value { v, scale }
        }
    })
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
