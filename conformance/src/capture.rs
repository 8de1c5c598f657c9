//! Depth capture and peeling ([`spindrift_core::capture::Capture`]): seeded particle clouds
//! and the extreme cases, the float64 brute force (every particle against every pixel), and
//! the suite functions [`capture`] and [`peel`].
//!
//! ## The oracle
//! * Depth: per pixel, the minimum over the active particles of the sphere depth evaluated
//!   in float64 from the float32 inputs (pixel centre as the core computes it, centre,
//!   radius). Which spheres cover a pixel centre is the core's float32 predicate
//!   ([`sphere_depth`](spindrift_core::capture::sphere_depth)`.is_some()`), so that a centre within rounding of a rim does not turn
//!   into a sentinel mismatch; the value is float64. The error is measured in units of the
//!   depth's conditioning `|camera_y − y| + r + r²/√(r² − ρ²)` (the square root's argument
//!   cancels at the rim), the larger of the float64 and the float32 winner's.
//! * Velocity: per fluid pixel of the backend's own depth, `Σ W·v / Σ W` in float64 over
//!   every active particle. Error in units of `(Σ (W + 1)·‖v‖∞ + 2^−15·k·v_max) / Σ W`
//!   (k contributors): the `+ 1` carries the absolute float32 error of each weight (its
//!   `1 − d²/h²` cancels at the kernel's edge), the last term the GPU's fixed-point
//!   rounding (`backend-wgpu/src/capture.rs`).
//! * Peel: the test in float64 at the float64 pixel of the centre. A decision within
//!   rounding of the threshold (or a centre within rounding of a pixel edge) is ambiguous:
//!   it is counted and reported, not compared. Against the CPU every flag and the count
//!   must be equal.
//!
//! The cases are in `capture/cases.rs`, the float64 oracle in `capture/reference.rs`; this
//! file holds the suite functions and their comparisons.

use crate::compare::{compare, Want};
use crate::suite::{CaseAcc, SuiteError, SuiteResult};
use crate::tolerance;
use spindrift_core::capture::Capture;
use spindrift_core::image::is_fluid;
use spindrift_core::traits::Backend;
use spindrift_cpu::CpuBackend;
use std::fmt::Display;

mod cases;
mod reference;

pub use cases::{capture_cases, fluid, CaptureCase};
pub use reference::{reference_depth, reference_peel, reference_velocity};

fn err<E: Display>(stage: &'static str) -> impl Fn(E) -> SuiteError {
    move |e| SuiteError(format!("{stage}: {e}"))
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

/// One layer captured on a backend: (depth, velocity).
pub fn run_capture<B: Capture>(
    b: &B,
    c: &CaptureCase,
    active: &[f32],
) -> Result<(Vec<f32>, Vec<f32>), B::Error> {
    let px = c.params.dims().len();
    let pos = upload(b, &c.positions)?;
    let vel = upload(b, &c.velocities)?;
    let act = upload(b, active)?;
    let mut depth = b.alloc(px)?;
    let mut velocity = b.alloc(3 * px)?;
    b.capture_layer(&c.params, &pos, &vel, &act, &mut depth, &mut velocity)?;
    Ok((download(b, &depth)?, download(b, &velocity)?))
}

/// One peel on a backend: (flags after, count).
pub fn run_peel<B: Capture>(
    b: &B,
    c: &CaptureCase,
    depth: &[f32],
    active: &[f32],
) -> Result<(Vec<f32>, usize), B::Error> {
    let pos = upload(b, &c.positions)?;
    let d = upload(b, depth)?;
    let mut act = upload(b, active)?;
    let k = b.peel(&c.params, &pos, &d, c.lambda, &mut act)?;
    Ok((download(b, &act)?, k))
}

/// The flags of each layer of a case's peeling chain, on the CPU backend (the inputs the
/// capture check uses): layer 0 from the case's flags.
fn chain_flags(cpu: &CpuBackend, c: &CaptureCase) -> Result<Vec<Vec<f32>>, SuiteError> {
    let mut flags = vec![c.active.clone()];
    for _ in 1..c.layers {
        let last = flags.last().cloned().unwrap_or_default();
        let (d, _) =
            run_capture(cpu, c, &last).map_err(err::<spindrift_cpu::CpuError>("capture"))?;
        let (next, _) =
            run_peel(cpu, c, &d, &last).map_err(err::<spindrift_cpu::CpuError>("capture"))?;
        flags.push(next);
    }
    Ok(flags)
}

fn depth_wants<'a>(d: &'a [f64], cond: &'a [f64]) -> impl Iterator<Item = Want> + 'a {
    d.iter().zip(cond).map(|(&v, &scale)| {
        if v.is_nan() {
            Want::Empty
        } else {
            Want::Value { v, scale }
        }
    })
}

pub(crate) fn exact32(v: &[f32]) -> impl Iterator<Item = Want> + '_ {
    v.iter().map(|&v| {
        if is_fluid(v) {
            Want::Value {
                v: v as f64,
                scale: 1.0,
            }
        } else {
            Want::Empty
        }
    })
}

/// Counts of bit-level differences from the CPU, reported with the outcome.
#[derive(Default)]
struct Bits {
    compared: usize,
    differ: usize,
}

impl Bits {
    fn add(&mut self, a: &[f32], b: &[f32]) {
        self.compared += a.len();
        self.differ += a
            .iter()
            .zip(b)
            .filter(|(x, y)| x.to_bits() != y.to_bits())
            .count();
    }
    fn note(&self) -> String {
        format!(
            "{} of {} values differ in their bits from the cpu",
            self.differ, self.compared
        )
    }
}

/// `capture`: depth (`capture_depth`) and velocity (`capture_velocity`) of every layer of
/// every case of [`capture_cases`] (the flags of layer i from the CPU's peeling chain),
/// against the float64 brute force and, when given, the CPU backend.
pub fn capture<B: Capture>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "capture";
    let (td, tv) = (tolerance("capture_depth"), tolerance("capture_velocity"));
    let (mut dref, mut vref, mut dcpu, mut vcpu) = (
        CaseAcc::default(),
        CaseAcc::default(),
        CaseAcc::default(),
        CaseAcc::default(),
    );
    let (mut dbits, mut vbits) = (Bits::default(), Bits::default());
    let oracle = crate::cpu();
    for c in capture_cases() {
        for (l, flags) in chain_flags(oracle, &c)?.iter().enumerate() {
            let name = format!("{} layer {l}", c.name);
            let (d, v) = run_capture(b, &c, flags).map_err(err::<B::Error>(STAGE))?;
            let (want, cond) = reference_depth(&c, flags);
            dref.add(compare(&d, depth_wants(&want, &cond), &td), &name);
            let (vwant, vscale) = reference_velocity(&c, flags, &d);
            if !c.depth_only {
                let vw = vwant
                    .iter()
                    .zip(&vscale)
                    .map(|(&v, &scale)| Want::Value { v, scale });
                vref.add(compare(&v, vw, &tv), &name);
            }
            if let Some(cpu) = cpu {
                let (cd, cv) =
                    run_capture(cpu, &c, flags).map_err(err::<spindrift_cpu::CpuError>(STAGE))?;
                dcpu.add(compare(&d, exact32(&cd), &td), &name);
                dbits.add(&d, &cd);
                if !c.depth_only {
                    let vw = cv
                        .iter()
                        .zip(&vscale)
                        .map(|(&v, &scale)| Want::Value { v: v as f64, scale });
                    vcpu.add(compare(&v, vw, &tv), &name);
                    vbits.add(&v, &cv);
                }
            }
        }
    }
    let name = b.name().to_string();
    let mut out = vec![
        dref.outcome("capture_depth", &name, "reference", String::new()),
        vref.outcome("capture_velocity", &name, "reference", String::new()),
    ];
    if cpu.is_some() {
        out.push(dcpu.outcome("capture_depth", &name, "cpu", dbits.note()));
        out.push(vcpu.outcome("capture_velocity", &name, "cpu", vbits.note()));
    }
    Ok(out)
}

/// `peel`: every step of every case's peeling chain on the backend (capture, then peel
/// with the backend's own depth and flags; a last step with λ = ∞ must peel everything),
/// the flags and the count against the float64 decision and against the CPU's peel of the
/// same inputs (every flag and the count equal). Decisions that differ from the float64
/// one are counted; those within rounding of the threshold or a pixel edge are allowed
/// (reported in the note), any other fails.
pub fn peel<B: Capture>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "peel";
    let tol = tolerance(STAGE);
    let (mut sref, mut scpu) = (CaseAcc::default(), CaseAcc::default());
    let (mut decisions, mut peeled, mut ambiguous, mut differ) = (0usize, 0usize, 0usize, 0usize);
    let mut cpu_differ = 0usize;
    for c in capture_cases() {
        let mut flags = c.active.clone();
        for l in 0..=c.layers {
            let name = format!("{} layer {l}", c.name);
            let (d, _) = run_capture(b, &c, &flags).map_err(err::<B::Error>(STAGE))?;
            let lambda = if l == c.layers {
                f32::INFINITY
            } else {
                c.lambda
            };
            let case = CaptureCase {
                lambda,
                ..c.clone()
            };
            let (next, k) = run_peel(b, &case, &d, &flags).map_err(err::<B::Error>(STAGE))?;
            let mut want = Vec::with_capacity(next.len() + 1);
            let mut count = 0usize;
            for i in 0..case.len() {
                if flags[i] <= 0.5 {
                    want.push(Want::Value { v: 0.0, scale: 1.0 });
                    continue;
                }
                decisions += 1;
                let (peel64, amb) = reference_peel(&case, &d, i);
                let got_peel = next[i] <= 0.5;
                ambiguous += amb as usize;
                differ += (got_peel != peel64) as usize;
                // An ambiguous decision is the backend's to make.
                let p = if amb { got_peel } else { peel64 };
                count += p as usize;
                want.push(Want::Value {
                    v: if p { 0.0 } else { 1.0 },
                    scale: 1.0,
                });
            }
            want.push(Want::Value {
                v: count as f64,
                scale: 1.0,
            });
            let mut got = next.clone();
            got.push(k as f32);
            peeled += k;
            sref.add(compare(&got, want, &tol), &name);
            if l == c.layers && next.iter().any(|&a| a > 0.5) {
                return Err(SuiteError(format!(
                    "peel: `{name}`: λ = ∞ left particles active"
                )));
            }
            if let Some(cpu) = cpu {
                let (mut theirs, _) =
                    run_peel(cpu, &case, &d, &flags)
                        .map_err(err::<spindrift_cpu::CpuError>(STAGE))?;
                // A device whose division rounds differently may put a centre within
                // rounding of a pixel edge into the other pixel: an ambiguous decision is
                // the backend's here too (counted).
                for i in 0..case.len() {
                    if flags[i] > 0.5 && theirs[i] != next[i] {
                        cpu_differ += 1;
                        if reference_peel(&case, &d, i).1 {
                            theirs[i] = next[i];
                        }
                    }
                }
                let kc = theirs
                    .iter()
                    .zip(&flags)
                    .filter(|(t, f)| **f > 0.5 && **t <= 0.5)
                    .count();
                theirs.push(kc as f32);
                scpu.add(compare(&got, exact32(&theirs), &tol), &name);
            }
            flags = next;
        }
    }
    let name = b.name().to_string();
    let note = format!(
        "{decisions} decisions, {peeled} peeled; {differ} differ from float64 (allowed only \
         within rounding of the threshold or a pixel edge: {ambiguous} decisions lie that close)"
    );
    let mut out = vec![sref.outcome(STAGE, &name, "reference", note)];
    if cpu.is_some() {
        let note =
            format!("{cpu_differ} decisions differ from the cpu (allowed only where ambiguous)");
        out.push(scpu.outcome(STAGE, &name, "cpu", note));
    }
    Ok(out)
}
