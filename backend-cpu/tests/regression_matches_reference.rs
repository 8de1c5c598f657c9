//! The regression kernels and schedule on the CPU against the float64 reference (issue 2).

mod common;
use common::noise;
use spindrift_core::reference;
use spindrift_core::regression::{fit_theta, max_norm, RegressionState, SolveReport, YUpdate};
use spindrift_core::traits::{BoundKernels, Regression};
use spindrift_core::{AnalysisParams, Dims, SolverKind};
use spindrift_cpu::CpuBackend;

/// Seeded features with 5% masked pixels, and soft labels correlated with them.
fn problem(n: usize, seed: u32) -> (Vec<f32>, Vec<f32>) {
    let mut f = vec![0.0f32; 4 * n];
    let mut y = vec![0.0f32; n];
    for i in 0..n {
        let u = |k| 0.5 + 0.5 * noise(seed, 0, i as u32, k);
        if u(9) < 0.05 {
            continue;
        }
        let (x1, x2, x3) = (3.0 * u(0), 2.0 * u(1), 4.0 * u(2));
        f[4 * i..4 * i + 4].copy_from_slice(&[x1, x2, x3, 1.0]);
        let s = 0.8 * x1 + 0.3 * x2 + 0.5 * x3 - 3.0 + noise(seed, 1, i as u32, 0);
        y[i] = 1.0 / (1.0 + (-2.0 * s).exp());
    }
    (f, y)
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

#[test]
fn theta_iteration_converges_to_the_true_minimiser() {
    let n = 2000;
    let (f, y) = problem(n, 11);
    let (f64f, y64) = (f64s(&f), f64s(&y));
    // Eq. 9 alone (anchor 0), balanced or not, and the default anchored fit
    // (a‖θ − θ₀‖² with a = 1 and θ₀ the calibrated detector), whose minimiser differs.
    let detector = AnalysisParams::with_solver(SolverKind::Newton)
        .solver
        .theta_init;
    for (balanced, intercept, a) in [
        (false, false, 0.0f32),
        (false, true, 0.0),
        (true, true, 0.0),
        (false, false, 1.0),
        (false, true, 1.0),
    ] {
        let mut prior = detector.map(|t| t as f64);
        if !intercept {
            prior[3] = 0.0;
        }
        let anchor = (&prior, a as f64);
        let (theta_star, g) =
            reference::fit_theta(&f64f, &y64, 0.01, anchor, balanced, intercept, 1e-10);
        assert!(g <= 1e-10, "reference Newton: gradient norm {g:e}");

        let mut params = AnalysisParams::with_solver(SolverKind::Newton);
        params.solver.balanced = balanced;
        params.solver.intercept = intercept;
        params.solver.anchor = a;
        params.solver.theta_init = prior.map(|t| t as f32);
        params.solver.tol_grad = 1e-10;
        params.solver.max_theta_iters = 50;
        // The schedule's Newton θ step in float64 reaches the same point.
        let mut k = reference::Kernels {
            features: &f64f,
            y_prev: &y64,
            y: y64.clone(),
            intercept,
        };
        let mut theta = [1.0; 4];
        if !intercept {
            theta[3] = 0.0;
        }
        let mut rep = SolveReport::default();
        let Ok(ok) = fit_theta(&mut k, &mut theta, &params, &mut rep);
        assert!(ok && rep.grad_norm <= 1e-10, "{rep:?}");
        for j in 0..3 {
            assert!(
                (theta[j] - theta_star[j]).abs() < 1e-8,
                "newton θ{j} {theta:?} vs {theta_star:?}"
            );
        }

        // Eq. 11 gradient descent with the paper's α1 gets there too, only slower.
        params.solver.theta_step = spindrift_core::params::ThetaStep::Gradient;
        params.solver.max_theta_iters = 40_000;
        let mut theta_gd = [1.0; 4];
        let mut rep_gd = SolveReport::default();
        let Ok(ok) = fit_theta(&mut k, &mut theta_gd, &params, &mut rep_gd);
        assert!(ok, "GD did not converge: {rep_gd:?}");
        for j in 0..3 {
            assert!((theta_gd[j] - theta_star[j]).abs() < 1e-6, "gd θ{j}");
        }
        eprintln!(
            "balanced={balanced} intercept={intercept} anchor={a}: θ* = {theta_star:.4?}; newton {} reductions, gradient descent {} reductions",
            rep.reductions, rep_gd.reductions
        );

        // The float32 CPU kernels: Newton to the float32 floor.
        let b = CpuBackend::new();
        let dims = Dims::new(n as u32, 1);
        let mut ycpu = y.clone();
        let mut kc = BoundKernels::new(&b, dims, &f, &y, &mut ycpu, intercept);
        params.solver.theta_step = spindrift_core::params::ThetaStep::Newton;
        params.solver.tol_grad = 1e-5;
        params.solver.max_theta_iters = 20;
        let mut theta32 = [1.0; 4];
        let mut rep32 = SolveReport::default();
        fit_theta(&mut kc, &mut theta32, &params, &mut rep32).unwrap();
        eprintln!("f32 newton: {rep32:?}");
        // Judged in float64: the float32 result is a minimiser to within its tolerance
        // (θ error ≈ ‖∇E‖/λ_min(H), so θ itself agrees to ~1e-3 relative).
        let Ok(m) = spindrift_core::regression::RegressionKernels::moments(&mut k, &theta32, false);
        let o = spindrift_core::regression::objective_anchored(
            &m,
            &theta32,
            anchor,
            0.01,
            balanced,
            [true, true, true, intercept],
        );
        assert!(
            max_norm(&o.grad) <= 2e-5,
            "f32 Newton: f64 gradient {:e}",
            max_norm(&o.grad)
        );
        for j in 0..if intercept { 4 } else { 3 } {
            let scale = theta_star[j].abs().max(1.0);
            assert!(
                (theta32[j] - theta_star[j]).abs() / scale < 1e-3,
                "f32 θ{j}: {theta32:?} vs {theta_star:?}"
            );
        }
    }
}

#[test]
fn logistic_moments_matches_reference() {
    let b = CpuBackend::new();
    for (n, seed) in [(1usize, 1u32), (63, 2), (64, 3), (65, 4), (41472, 5)] {
        let (f, y) = problem(n, seed);
        let theta = [0.7f32, -0.3, 0.4, 1.2];
        let dims = Dims::new(n as u32, 1);
        let m = b
            .logistic_moments(dims, &f, &y, &theta, true, true)
            .unwrap()
            .to_f64();
        let mut k = reference::Kernels {
            features: &f64s(&f),
            y_prev: &f64s(&y),
            y: f64s(&y),
            intercept: true,
        };
        let t64 = [0.7f32 as f64, -0.3f32 as f64, 0.4f32 as f64, 1.2f32 as f64];
        let Ok(r) = spindrift_core::regression::RegressionKernels::moments(&mut k, &t64, true);
        // Bound of the fixed order: (CHUNK + log2 chunks + a few per-term ops)·u·Σ|term|;
        // Σ|term| ≤ n·max|term|, terms are O(10) here.
        let u = f32::EPSILON as f64 / 2.0;
        let bound = |sum_abs: f64| (64.0 + 20.0 + 10.0) * u * sum_abs.max(1.0);
        assert_eq!(m.count, r.count);
        for c in 0..2 {
            assert!((m.mass[c] - r.mass[c]).abs() <= bound(r.mass[c].abs()));
            assert!((m.cost[c] - r.cost[c]).abs() <= bound(r.cost[c].abs() * 2.0));
            for j in 0..4 {
                assert!(
                    (m.grad[c][j] - r.grad[c][j]).abs() <= bound(n as f64 * 5.0),
                    "grad"
                );
            }
            for j in 0..10 {
                assert!(
                    (m.hess[c][j] - r.hess[c][j]).abs() <= bound(n as f64 * 16.0),
                    "hess"
                );
            }
        }
    }
}

#[test]
fn update_y_matches_reference() {
    let b = CpuBackend::new();
    let n = 5000;
    let (f, yp) = problem(n, 7);
    let dims = Dims::new(n as u32, 1);
    let theta = [0.5f32, 0.25, 0.125, 1.0];
    for step in [
        YUpdate::Exact { inv_two_mu: 0.1f32 },
        YUpdate::Explicit {
            alpha2: 0.01f32,
            mu: 5.0,
        },
        YUpdate::Brier { kappa: 0.5f32 },
    ] {
        let mut y = yp.clone();
        b.update_y(dims, &f, &yp, &theta, true, step, &mut y)
            .unwrap();
        for i in 0..n {
            let fx = [
                f[4 * i] as f64,
                f[4 * i + 1] as f64,
                f[4 * i + 2] as f64,
                f[4 * i + 3] as f64,
            ];
            let s64 = step.to_f64();
            let t64 = [0.5, 0.25, 0.125, 1.0];
            let r = spindrift_core::regression::update_y_pixel(
                fx,
                yp[i] as f64,
                yp[i] as f64,
                &t64,
                true,
                s64,
            );
            assert!(
                (y[i] as f64 - r).abs() <= 4.0 * f32::EPSILON as f64,
                "{i}: {} vs {r}",
                y[i]
            );
            assert!((0.0..=1.0).contains(&y[i]));
        }
    }
}

#[test]
fn full_solve_matches_reference() {
    let b = CpuBackend::new();
    let n = 3000;
    let (f, yp) = problem(n, 13);
    let dims = Dims::new(n as u32, 1);
    for kind in SolverKind::ALL {
        let params = AnalysisParams::with_solver(kind);
        let mut s32 = RegressionState::default();
        let mut s64 = RegressionState::default();
        let mut y = vec![0.0f32; n];
        let mut y_prev = yp.clone();
        let mut y_prev64 = f64s(&yp);
        let mut worst = 0.0f64;
        for _frame in 0..5 {
            b.regress(dims, &f, &y_prev, &mut y, &mut s32, &params)
                .unwrap();
            let (y64, _) = reference::regress(&f64s(&f), &y_prev64, &mut s64, &params);
            for i in 0..n {
                worst = worst.max((y[i] as f64 - y64[i]).abs());
            }
            y_prev.copy_from_slice(&y);
            y_prev64 = y64;
        }
        eprintln!(
            "{}: y after 5 frames, max abs error vs float64 schedule {worst:e}",
            kind.name()
        );
        assert!(worst <= 1e-4, "{}: {worst:e}", kind.name());
        let _ = max_norm;
    }
}
