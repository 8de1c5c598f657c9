//! `capture_frame`: a backend's whole-frame capture ([`Capture::capture_frame`], what the
//! pipeline runs, over the particles as host slices) against the chain of its own [`Capture::capture_layer`] and
//! [`Capture::peel`] calls, bit for bit — depths, velocities, the flags left after the
//! last peel and the peel counts — over every case of [`capture_cases`] with #D = the
//! case's chain length + 1 (so the last peel's flags matter to nothing but the check).

use crate::capture::{
    capture_cases, download as down, exact32 as exact, upload as up, CaptureCase,
};
use crate::compare::compare;
use crate::suite::{CaseAcc, SuiteError, SuiteResult};
use crate::tolerance;
use spindrift_core::capture::Capture;
use std::fmt::Display;

/// Everything a frame produces, on the host: depths and velocities per layer, the flags
/// after the last peel, the peel counts.
type Frame = (Vec<Vec<f32>>, Vec<Vec<f32>>, Vec<f32>, Vec<usize>);

/// The frame by the trait's whole-frame method (`chain: false`) or by the chain of
/// per-layer calls (`chain: true`, the trait's default route).
fn run<B: Capture>(b: &B, c: &CaptureCase, layers: usize, chain: bool) -> Result<Frame, B::Error> {
    let px = c.params.dims().len();
    let mut act = up(b, &c.active)?;
    let mut ds = (0..layers)
        .map(|_| b.alloc(px))
        .collect::<Result<Vec<_>, _>>()?;
    let mut vs = (0..layers)
        .map(|_| b.alloc(3 * px))
        .collect::<Result<Vec<_>, _>>()?;
    let mut k = vec![usize::MAX; layers];
    if chain {
        let (pos, vel) = (up(b, &c.positions)?, up(b, &c.velocities)?);
        for l in 0..layers {
            b.capture_layer(&c.params, &pos, &vel, &act, &mut ds[l], &mut vs[l])?;
            k[l] = if l + 1 < layers {
                b.peel(&c.params, &pos, &ds[l], c.lambda, &mut act)?
            } else {
                0
            };
        }
    } else {
        b.capture_frame(
            &c.params,
            &c.positions,
            &c.velocities,
            c.lambda,
            &mut act,
            &mut ds,
            &mut vs,
            &mut k,
        )?;
    }
    let d = ds.iter().map(|x| down(b, x)).collect::<Result<_, _>>()?;
    let v = vs.iter().map(|x| down(b, x)).collect::<Result<_, _>>()?;
    Ok((d, v, down(b, &act)?, k))
}

fn err<E: Display>(e: E) -> SuiteError {
    SuiteError(format!("capture_frame: {e}"))
}

/// `capture_frame` of `b` against its own chain of trait calls (see the module docs).
pub fn capture_frame<B: Capture>(b: &B) -> SuiteResult {
    const STAGE: &str = "capture_frame";
    let tol = tolerance(STAGE);
    let mut acc = CaseAcc::default();
    let mut differ = 0usize;
    let mut compared = 0usize;
    for c in capture_cases() {
        let layers = c.layers + 1;
        let want = run(b, &c, layers, true).map_err(err)?;
        let got = run(b, &c, layers, false).map_err(err)?;
        let flat = |f: &Frame| {
            let mut all: Vec<f32> = f.0.concat();
            all.extend(f.1.concat());
            all.extend(&f.2);
            all.extend(f.3.iter().map(|&k| k as f32));
            all
        };
        let (g, w) = (flat(&got), flat(&want));
        if got.3 != want.3 {
            return Err(SuiteError(format!(
                "capture_frame: `{}`: peel counts {:?}, the chain's {:?}",
                c.name, got.3, want.3
            )));
        }
        compared += g.len();
        differ += g
            .iter()
            .zip(&w)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
        acc.add(compare(&g, exact(&w), &tol), &c.name);
    }
    let note = format!("{differ} of {compared} values differ in their bits from the chain");
    if differ > 0 {
        return Err(SuiteError(format!("capture_frame: {note}")));
    }
    Ok(vec![acc.outcome(STAGE, b.name(), "chain", note)])
}
