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

/// Mean |y_t − y_{t−1}| over the splash disc, frames `from..`.
fn region_change(dims: Dims, ys: &[Vec<f32>], from: usize) -> f64 {
    let mut s = 0.0f64;
    let mut n = 0usize;
    for k in from.max(1)..ys.len() {
        for i in (0..dims.len()).filter(|&i| in_splash(dims, i)) {
            s += (ys[k][i] - ys[k - 1][i]).abs() as f64;
            n += 1;
        }
    }
    s / n as f64
}

/// Whether the splash is present in frame k: a seeded fair coin per frame.
fn coin(k: u32) -> bool {
    let mut h = k.wrapping_mul(0x9e37_79b9) ^ 0x5bd1_e995;
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h & 1 == 1
}

#[test]
fn a_recurring_splash_is_remembered_and_calm_water_stays_calm() {
    // The splash region is present in a random half of 75 frames. The default criterion
    // (Brier y step, κ = β/(β + μ) = ½) must keep it high on the frames where it is
    // present, and change less from frame to frame than without the temporal term.
    let dims = Dims::new(96, 48);
    let present: Vec<bool> = (0..75).map(coin).collect();
    let frames = || {
        present.clone().into_iter().enumerate().map(move |(k, on)| {
            if on {
                splash_frame(dims, k as u32)
            } else {
                calm_frame(dims, k as u32, 0.01)
            }
        })
    };
    let with = run(dims, AnalysisParams::default(), frames());
    let p0 = AnalysisParams {
        mu: 0.0,
        ..Default::default()
    };
    let without = run(dims, p0, frames());
    let mut lowest = 1.0f32;
    for k in 25..75 {
        if present[k] {
            lowest = lowest.min(split_means(dims, &with[k]).0);
        }
    }
    let (cw, c0) = (
        region_change(dims, &with, 25),
        region_change(dims, &without, 25),
    );
    eprintln!(
        "present frames after 25: lowest mean y {lowest:.3}; mean |Δy| mu=5 {cw:.3}, mu=0 {c0:.3}"
    );
    assert!(present[25..].iter().filter(|&&p| p).count() >= 15);
    assert!(lowest >= 0.3, "the criterion forgot the splash: {lowest}");
    assert!(c0 > 0.3, "without μ the region must toggle: {c0}");
    assert!(cw <= 0.8 * c0, "temporal term: {cw} vs {c0} without it");
    // A calm, noisy surface (1 d_p of depth noise, 1 v_ref of velocity noise) keeps fewer
    // than 1% of its pixels above 0.5 in every frame.
    let calm = run(
        dims,
        AnalysisParams::default(),
        (0..40u32).map(|k| calm_frame(dims, k, 1.0)),
    );
    for (k, y) in calm.iter().enumerate() {
        let high = y.iter().filter(|&&v| v > 0.5).count();
        assert!(
            (high as f64) < 0.01 * y.len() as f64,
            "frame {k}: {high} pixels above 0.5"
        );
    }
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
