//! The regression stages of the suite (`logistic_moments`, `update_y`) and the fixed-order
//! reduction bound their tolerances are stated against.

use crate::cases;
use crate::compare::{compare, values, values32, Want};
use crate::suite::{download, e, f64s, upload, Acc, SuiteResult};
use crate::tolerance;
use spindrift_core::reduce::{chunk_count, CHUNK};
use spindrift_core::reference::Kernels;
use spindrift_core::regression::{model_vector, packed, Moments, RegressionKernels, YUpdate};
use spindrift_core::traits::{AnalysisBackend, Regression};
use spindrift_cpu::CpuBackend;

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
                let step64 = step.to_f64();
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
