//! Stiff and extreme inputs (issue 2): results are finite with y ∈ [0, 1], or a typed
//! error — never a panic, never NaN.

mod common;
use common::*;
use spindrift_core::analysis::Analyzer;
use spindrift_core::regression::{sigmoid, softplus};
use spindrift_core::traits::{Backend, Regression};
use spindrift_core::{AnalysisParams, Dims, ErrorKind, SceneScales, SolverKind};
use spindrift_cpu::CpuBackend;

fn check_y(y: &[f32]) {
    for &v in y {
        assert!(v.is_finite() && (0.0..=1.0).contains(&v), "y = {v}");
    }
}

/// Runs a short splash sequence with the given params/scales/frames and checks every y.
fn run_checked(
    dims: Dims,
    params: AnalysisParams,
    scales: SceneScales,
    layers: usize,
    frame: impl Fn(u32) -> (Vec<f32>, Vec<f32>),
) -> Vec<f32> {
    let b = CpuBackend::new();
    let mut an = Analyzer::new(&b, dims, layers, params, scales).unwrap();
    let mut scratch = vec![0.0; 4 * dims.len()];
    let mut y = vec![0.0; dims.len()];
    for k in 0..6u32 {
        let (d, v) = frame(k);
        for l in 0..layers {
            // Deeper layers: the same surface a few d_p further down.
            let dl: Vec<f32> = d
                .iter()
                .map(|x| x + 3.0 * l as f32 * scales.particle_diameter)
                .collect();
            an.set_layer(&b, l, &dl, Some(&v), &mut scratch).unwrap();
            an.analyze_layer(&b, l).unwrap();
        }
        an.analyze_levels(&b).unwrap();
        for l in 0..layers {
            b.download(an.y(l), &mut y).unwrap();
            check_y(&y);
        }
        an.end_frame(&b).unwrap();
    }
    y
}

fn base_scales() -> SceneScales {
    SceneScales::new(DP, DP, 1.0)
}

fn splashy(dims: Dims) -> impl Fn(u32) -> (Vec<f32>, Vec<f32>) {
    move |k| {
        if k >= 1 {
            splash_frame(dims, k)
        } else {
            calm_frame(dims, k, 0.01)
        }
    }
}

#[test]
fn huge_mu_and_alpha2_stay_finite() {
    let dims = Dims::new(48, 24);
    for kind in SolverKind::ALL {
        for mu in [5.0f32, 1e3, 1e6] {
            for alpha2 in [0.01f32, 1.0, 10.0] {
                let mut p = AnalysisParams::with_solver(kind);
                p.mu = mu;
                p.alpha2 = alpha2;
                p.solver.max_y_iters = p.solver.max_y_iters.min(50);
                run_checked(dims, p, base_scales(), 1, splashy(dims));
            }
        }
    }
}

#[test]
fn large_alpha1_with_newton_and_gradient_stays_finite() {
    let dims = Dims::new(48, 24);
    for kind in [SolverKind::Balanced, SolverKind::Paper, SolverKind::Newton] {
        let mut p = AnalysisParams::with_solver(kind);
        p.alpha1 = 50.0;
        p.solver.max_theta_iters = p.solver.max_theta_iters.min(50);
        run_checked(dims, p, base_scales(), 1, splashy(dims));
    }
}

#[test]
fn vanishing_eps_stays_finite() {
    let dims = Dims::new(48, 24);
    for eps in [1e-6f32, 1e-12, 1e-30, 0.0] {
        let p = AnalysisParams {
            eps,
            ..Default::default()
        };
        run_checked(dims, p, base_scales(), 1, splashy(dims));
    }
}

#[test]
fn extreme_logits_are_finite() {
    for z in [-1e4f32, -1e3, 1e3, 1e4] {
        assert!(softplus(z).is_finite() && softplus(-z).is_finite());
        assert!((0.0..=1.0).contains(&sigmoid(z)));
    }
    // Features at their clamp and θ = ±10 give logits of ±3e4 inside the kernels.
    let b = CpuBackend::new();
    let dims = Dims::new(8, 1);
    let f: Vec<f32> = (0..8).flat_map(|_| [1e3f32, 1e3, 1e3, 1.0]).collect();
    let y = vec![0.5f32; 8];
    for t in [10.0f32, -10.0] {
        let m = b
            .logistic_moments(dims, &f, &y, &[t, t, t, t], true, true)
            .unwrap();
        let m = m.to_f64();
        assert!(m.cost.iter().all(|c| c.is_finite()));
        assert!(m.grad.iter().flatten().all(|g| g.is_finite()));
        assert!(m.hess.iter().flatten().all(|g| g.is_finite()));
    }
}

#[test]
fn huge_and_tiny_depths_are_normalised_first() {
    let dims = Dims::new(48, 24);
    let mut ys = Vec::new();
    for scale in [1.0f32, 1e-6, 1e6] {
        // The same scene scaled: depth, d_p and pixel size all × scale.
        let s = SceneScales::new(DP * scale, DP * scale, 1.0 * scale);
        let f = move |k: u32| {
            let (d, v) = splashy(dims)(k);
            (
                d.iter().map(|x| x * scale).collect::<Vec<f32>>(),
                v.iter().map(|x| x * scale.sqrt()).collect(),
            )
        };
        let y = run_checked(dims, AnalysisParams::default(), s, 1, f);
        ys.push(y);
    }
    // Dimensionless features: the criterion does not depend on the scene's scale.
    for y in &ys[1..] {
        let d = y
            .iter()
            .zip(&ys[0])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(d < 1e-3, "criterion changed with scale by {d}");
    }
}

#[test]
fn non_finite_pixels_are_masked_and_get_zero() {
    let dims = Dims::new(48, 24);
    let f = move |k: u32| {
        let (mut d, mut v) = splashy(dims)(k);
        for i in (0..d.len()).step_by(7) {
            d[i] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][i % 3];
        }
        for i in (3..d.len()).step_by(11) {
            v[3 * i] = f32::NAN; // non-finite velocity: no velocity at that pixel
        }
        (d, v)
    };
    let b = CpuBackend::new();
    let mut an = Analyzer::new(&b, dims, 1, AnalysisParams::default(), base_scales()).unwrap();
    let mut scratch = vec![0.0; 4 * dims.len()];
    let mut y = vec![0.0; dims.len()];
    for k in 0..8 {
        let (d, v) = f(k);
        an.set_layer(&b, 0, &d, Some(&v), &mut scratch).unwrap();
        an.analyze_layer(&b, 0).unwrap();
        b.download(an.y(0), &mut y).unwrap();
        check_y(&y);
        for i in (0..d.len()).step_by(7) {
            assert_eq!(y[i], 0.0, "masked pixel {i}");
        }
        an.end_frame(&b).unwrap();
    }
}

#[test]
fn tiny_and_empty_images() {
    for (w, h) in [(1, 1), (1, 17), (17, 1), (2, 2)] {
        let dims = Dims::new(w, h);
        run_checked(
            dims,
            AnalysisParams::default(),
            base_scales(),
            2,
            splashy(dims),
        );
    }
    // No pixels at all, and pixels but no fluid.
    let b = CpuBackend::new();
    let dims = Dims::new(0, 0);
    let mut an = Analyzer::new(&b, dims, 2, AnalysisParams::default(), base_scales()).unwrap();
    an.set_layer(&b, 0, &[], None, &mut []).unwrap();
    an.analyze_layer(&b, 0).unwrap();
    an.analyze_layer(&b, 1).unwrap();
    an.analyze_levels(&b).unwrap();
    let dims = Dims::new(5, 5);
    let mut an = Analyzer::new(&b, dims, 1, AnalysisParams::default(), base_scales()).unwrap();
    let mut scratch = vec![0.0; 100];
    an.set_layer(&b, 0, &[f32::INFINITY; 25], None, &mut scratch)
        .unwrap();
    let rep = an.analyze_layer(&b, 0).unwrap();
    assert!(rep.theta_held);
    let mut y = vec![1.0; 25];
    b.download(an.y(0), &mut y).unwrap();
    assert!(y.iter().all(|&v| v == 0.0));
}

#[test]
fn calm_multi_layer_tank_has_low_level_criterion() {
    let dims = Dims::new(48, 24);
    let y = run_checked(dims, AnalysisParams::default(), base_scales(), 4, |k| {
        calm_frame(Dims::new(48, 24), k, 0.01)
    });
    assert!(y.iter().all(|&v| v < 0.5));
}

#[test]
fn bad_parameters_and_shapes_are_typed_errors() {
    let b = CpuBackend::new();
    let dims = Dims::new(4, 4);
    let p = AnalysisParams {
        eps: -1.0,
        ..Default::default()
    };
    let e = Analyzer::new(&b, dims, 1, p, base_scales()).err().unwrap();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::InvalidParameter);
    let e = Analyzer::new(&b, dims, 9, AnalysisParams::default(), base_scales())
        .err()
        .unwrap();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::InvalidParameter);
    let mut s = base_scales();
    s.particle_diameter = 0.0;
    assert!(Analyzer::new(&b, dims, 1, AnalysisParams::default(), s).is_err());
    let mut an = Analyzer::new(&b, dims, 1, AnalysisParams::default(), base_scales()).unwrap();
    let mut scratch = vec![0.0; 64];
    let e = an
        .set_layer(&b, 0, &[0.5; 15], None, &mut scratch)
        .unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
    let e = an
        .set_layer(&b, 0, &[0.5; 16], Some(&[0.0; 47]), &mut scratch)
        .unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
    let e = an
        .set_layer(&b, 3, &[0.5; 16], None, &mut scratch)
        .unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::InvalidParameter);
}
