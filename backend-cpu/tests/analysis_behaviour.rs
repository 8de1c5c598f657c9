//! Behaviour of the whole analysis on synthetic sequences (issue 2, "Must hold").

mod common;
use common::*;
use spindrift_core::analysis::Analyzer;
use spindrift_core::traits::Backend;
use spindrift_core::{AnalysisParams, Dims, SceneScales, SolverKind};
use spindrift_cpu::CpuBackend;

fn scales() -> SceneScales {
    SceneScales::new(DP, DP, 1.0)
}

/// Runs `frames` through a one-layer analyzer; returns y per frame.
fn run(
    dims: Dims,
    params: AnalysisParams,
    frames: impl Iterator<Item = (Vec<f32>, Vec<f32>)>,
) -> Vec<Vec<f32>> {
    let b = CpuBackend::new();
    let mut an = Analyzer::new(&b, dims, 1, params, scales()).unwrap();
    let mut scratch = vec![0.0; 4 * dims.len()];
    let mut out = Vec::new();
    for (d, v) in frames {
        an.set_layer(&b, 0, &d, Some(&v), &mut scratch).unwrap();
        an.analyze_layer(&b, 0).unwrap();
        an.analyze_levels(&b).unwrap();
        let mut y = vec![0.0; dims.len()];
        b.download(an.y(0), &mut y).unwrap();
        an.end_frame(&b).unwrap();
        out.push(y);
    }
    out
}

/// Mean y inside and outside the splash disc.
fn split_means(dims: Dims, y: &[f32]) -> (f32, f32) {
    let (mut si, mut so, mut ni, mut no) = (0.0, 0.0, 0, 0);
    for (i, &v) in y.iter().enumerate() {
        if in_splash(dims, i) {
            si += v;
            ni += 1;
        } else {
            so += v;
            no += 1;
        }
    }
    (si / ni as f32, so / no as f32)
}

/// 10 calm frames, 25 splash frames, 25 calm frames.
fn splash_sequence(dims: Dims) -> impl Iterator<Item = (Vec<f32>, Vec<f32>)> {
    (0..60u32).map(move |k| {
        if (10..35).contains(&k) {
            splash_frame(dims, k)
        } else {
            calm_frame(dims, k, 0.01)
        }
    })
}

#[test]
fn tank_at_rest_gives_low_y_everywhere() {
    let dims = Dims::new(96, 48);
    for kind in [SolverKind::Newton, SolverKind::Balanced] {
        let ys = run(
            dims,
            AnalysisParams::with_solver(kind),
            (0..40).map(|k| calm_frame(dims, k, 0.01)),
        );
        for (k, y) in ys.iter().enumerate() {
            let low = y.iter().filter(|&&v| v < 0.5).count();
            assert!(
                low as f64 >= 0.99 * y.len() as f64,
                "{kind:?} frame {k}: {low}/{}",
                y.len()
            );
            assert!(y.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
        }
    }
}

#[test]
fn synthetic_splash_gets_high_y_there_and_low_y_elsewhere() {
    let dims = Dims::new(96, 48);
    for kind in [SolverKind::Newton, SolverKind::Balanced] {
        let ys = run(
            dims,
            AnalysisParams::with_solver(kind),
            splash_sequence(dims),
        );
        let (inside, outside) = split_means(dims, &ys[34]);
        eprintln!("{kind:?}: end of splash: inside {inside:.3}, outside {outside:.4}");
        assert!(inside > 0.8, "{kind:?}: splash region y = {inside}");
        assert!(outside < 0.02, "{kind:?}: calm region y = {outside}");
        // Calm before the splash.
        assert!(split_means(dims, &ys[9]).0 < 0.01);
        // The map decays once the splash has ended.
        let (after, _) = split_means(dims, &ys[59]);
        assert!(after < 0.1, "{kind:?}: after the splash y = {after}");
        // The rise takes frames, not one step: the temporal term at work.
        let (first, _) = split_means(dims, &ys[10]);
        assert!(
            first < 0.9 && first < inside,
            "{kind:?}: first splash frame y = {first}"
        );
    }
}

#[test]
fn literal_paper_schedule_collapses_to_a_blank_map() {
    let dims = Dims::new(96, 48);
    let b = CpuBackend::new();
    let mut an = Analyzer::new(
        &b,
        dims,
        1,
        AnalysisParams::with_solver(SolverKind::Paper),
        scales(),
    )
    .unwrap();
    let mut scratch = vec![0.0; 4 * dims.len()];
    let mut y = vec![0.0; dims.len()];
    let mut max_inside = 0.0f32;
    for (d, v) in splash_sequence(dims) {
        an.set_layer(&b, 0, &d, Some(&v), &mut scratch).unwrap();
        an.analyze_layer(&b, 0).unwrap();
        b.download(an.y(0), &mut y).unwrap();
        max_inside = max_inside.max(split_means(dims, &y).0);
        an.end_frame(&b).unwrap();
    }
    let theta = an.theta(0);
    eprintln!("paper schedule: max mean y in the splash {max_inside:e}, final θ {theta:?}");
    // With y = 0 labels and non-negative features, eq. 11 drives θ negative and eq. 12
    // then pins y at 0: a blank map even through a violent splash.
    assert!(max_inside < 0.01, "{max_inside}");
    assert!(
        theta[..3].iter().all(|&t| t < 0.0),
        "θ should have been driven negative: {theta:?}"
    );
}

/// Mean |y_t − y_{t−1}| over the pixels and frames of a sequence.
fn flicker(ys: &[Vec<f32>]) -> f64 {
    let mut s = 0.0f64;
    let mut n = 0usize;
    for w in ys.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]) {
            s += (a - b).abs() as f64;
            n += 1;
        }
    }
    s / n as f64
}

#[test]
fn temporal_term_reduces_flicker() {
    // A noisy sequence: a surface whose depth and velocity noise (1 d_p, 1 v_ref) puts
    // many pixels' logits near 0 every frame. Without the temporal term (μ = 0, the exact
    // y step is then a hard threshold) y flips between 0 and 1; with μ = 5 it moves by at
    // most θ·x/10 per frame.
    let dims = Dims::new(64, 32);
    let seq = || (0..40u32).map(move |k| calm_frame(dims, k, 1.0));
    let with = run(dims, AnalysisParams::default(), seq());
    let p0 = AnalysisParams {
        mu: 0.0,
        ..Default::default()
    };
    let without = run(dims, p0, seq());
    let (fw, fo) = (flicker(&with), flicker(&without));
    eprintln!("flicker (mean |y_t − y_t−1|): mu=5 {fw:.4}, mu=0 {fo:.4}");
    assert!(
        fo > 0.1,
        "the sequence must be noisy enough to flicker without μ: {fo}"
    );
    assert!(
        fw < 0.1 * fo,
        "temporal term should cut flicker tenfold: {fw} vs {fo}"
    );
}

#[test]
fn explicit_y_step_goes_unstable_once_two_alpha2_mu_reaches_two() {
    // The paper's explicit y step (eq. 12): error factor 1 − 2·α2·μ per sweep.
    let dims = Dims::new(64, 32);
    let b = CpuBackend::new();
    let mut results = Vec::new();
    for alpha2 in [0.05f32, 0.15, 0.25] {
        let mut p = AnalysisParams::with_solver(SolverKind::Balanced);
        p.solver.y_step = spindrift_core::params::YStep::Explicit;
        p.solver.max_y_iters = 100;
        p.alpha2 = alpha2;
        let mut an = Analyzer::new(&b, dims, 1, p, scales()).unwrap();
        let mut scratch = vec![0.0; 4 * dims.len()];
        let mut converged_all = true;
        let mut y = vec![0.0; dims.len()];
        for k in 0..20u32 {
            let (d, v) = if k >= 2 {
                splash_frame(dims, k)
            } else {
                calm_frame(dims, k, 0.01)
            };
            an.set_layer(&b, 0, &d, Some(&v), &mut scratch).unwrap();
            let rep = an.analyze_layer(&b, 0).unwrap();
            converged_all &= rep.y_converged;
            b.download(an.y(0), &mut y).unwrap();
            // Clamped to [0, 1] even while unstable: never NaN.
            assert!(y.iter().all(|v| (0.0..=1.0).contains(v)));
            an.end_frame(&b).unwrap();
        }
        results.push((alpha2, 2.0 * alpha2 * p.mu, converged_all));
    }
    eprintln!("explicit y step (α2, 2α2μ, converged every frame): {results:?}");
    assert!(
        results[0].2 && results[1].2,
        "stable steps must converge: {results:?}"
    );
    assert!(
        !results[2].2,
        "2·α2·μ = 2.5 must fail to converge: {results:?}"
    );
}
