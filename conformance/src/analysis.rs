//! `analysis`: whole sequences through the core's `Analyzer` on a backend against the
//! float64 `Analysis` and the CPU.

use crate::cases;
use crate::compare::{compare, values, values32};
use crate::reference::Analysis;
use crate::suite::{download, e, Acc, SuiteResult};
use crate::tolerance;
use spindrift_core::analysis::Analyzer;
use spindrift_core::params::{AnalysisParams, SceneScales, SolverKind};
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::Dims;
use spindrift_cpu::CpuBackend;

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
/// and layer by layer, against the float64 pipeline of [`Analysis`].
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
