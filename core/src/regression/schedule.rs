//! The host schedule of the regression (Algorithm 1 lines 7–12, with the fixes of
//! docs/DESIGN.md §3.4): θ phases of Newton (or gradient) steps on the class-split moments
//! and y phases of the temporal update, alternated in float64 over a backend's two kernels.

use super::{max_norm, objective_anchored, solve_spd4, Moments, YUpdate, THETA_INIT};
use crate::params::{AnalysisParams, SolverConfig, ThetaStep, YStep};

/// The per-layer state carried from frame to frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegressionState {
    /// θ after the last frame (1 before the first).
    pub theta: [f64; 4],
    /// Frames solved so far.
    pub frames: u64,
}

impl Default for RegressionState {
    fn default() -> Self {
        Self {
            theta: [THETA_INIT; 4],
            frames: 0,
        }
    }
}

impl RegressionState {
    /// The state before the first frame of a schedule: θ = its `theta_init`.
    pub fn new(cfg: &SolverConfig) -> Self {
        Self {
            theta: cfg.theta_init.map(|t| t as f64),
            frames: 0,
        }
    }
}

/// What one frame's solve did.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SolveReport {
    /// Outer (θ, y) alternations run.
    pub outer_iters: u32,
    /// θ iterations run in total.
    pub theta_iters: u32,
    /// y sweeps run in total.
    pub y_sweeps: u32,
    /// Moment reductions run in total (the dominant cost).
    pub reductions: u32,
    /// True when the last θ phase met `tol_grad` (or was skipped) and the last y phase
    /// met `tol_y`.
    pub converged: bool,
    /// True when the last y phase met `tol_y` (always, for the exact step).
    pub y_converged: bool,
    /// True when θ was held because a soft class was nearly empty.
    pub theta_held: bool,
    /// Max-norm of ∇_θ E_s at the end.
    pub grad_norm: f64,
    /// E_s at the end.
    pub cost: f64,
}

/// The two kernels the schedule needs, over one layer's buffers (the backend binds them).
pub trait RegressionKernels {
    /// Backend error.
    type Error;
    /// Class-split moments at θ of the current y.
    fn moments(&mut self, theta: &[f64; 4], hessian: bool) -> Result<Moments<f64>, Self::Error>;
    /// Updates y in place for θ; returns the largest |Δy|.
    fn update_y(&mut self, theta: &[f64; 4], step: YUpdate<f64>) -> Result<f64, Self::Error>;
}

/// Runs one frame's schedule (Algorithm 1 lines 7–12, with the docs/DESIGN.md §3.4 fixes selected by
/// `params.solver`). y must hold the previous frame's result on entry (the kernels keep
/// y' separately); θ is read from and written to `state`.
pub fn solve<K: RegressionKernels>(
    k: &mut K,
    state: &mut RegressionState,
    params: &AnalysisParams,
) -> Result<SolveReport, K::Error> {
    let cfg: &SolverConfig = &params.solver;
    let r = params.r as f64;
    let mu = params.mu as f64;
    let active = [true, true, true, cfg.intercept];
    let y_step = match cfg.y_step {
        // μ = 0: 1/(2μ) = ∞, and clamp01(y' + z·∞) is 1 for z > 0, else 0 (NaN → 0).
        YStep::Exact => YUpdate::Exact {
            inv_two_mu: if mu > 0.0 { 0.5 / mu } else { f64::INFINITY },
        },
        YStep::Brier => {
            let beta = params.beta as f64;
            YUpdate::Brier {
                kappa: if beta + mu > 0.0 {
                    beta / (beta + mu)
                } else {
                    1.0
                },
            }
        }
        YStep::Explicit => YUpdate::Explicit {
            alpha2: params.alpha2 as f64,
            mu,
        },
    };
    let mut rep = SolveReport::default();
    let mut theta = state.theta;
    for _ in 0..cfg.max_outer.max(1) {
        rep.outer_iters += 1;
        let theta_before = theta;
        let mut y_change = 0.0;
        let mut theta_ok = true;
        let mut y_ok = true;
        for phase in 0..2 {
            let do_y = (phase == 0) == cfg.y_first;
            if do_y {
                let (dy, ok) = y_phase(k, &theta, y_step, cfg, &mut rep)?;
                y_change = dy;
                y_ok = ok;
            } else {
                theta_ok = theta_phase(k, &mut theta, r, active, params, &mut rep)?;
            }
        }
        rep.converged = theta_ok && y_ok;
        rep.y_converged = y_ok;
        let dtheta = max_norm(&[
            theta[0] - theta_before[0],
            theta[1] - theta_before[1],
            theta[2] - theta_before[2],
            theta[3] - theta_before[3],
        ]);
        if rep.converged && dtheta <= cfg.tol_grad as f64 && y_change <= cfg.tol_y as f64 {
            break;
        }
    }
    state.theta = theta;
    state.frames += 1;
    Ok(rep)
}

fn y_phase<K: RegressionKernels>(
    k: &mut K,
    theta: &[f64; 4],
    step: YUpdate<f64>,
    cfg: &SolverConfig,
    rep: &mut SolveReport,
) -> Result<(f64, bool), K::Error> {
    let sweeps = match step {
        YUpdate::Exact { .. } | YUpdate::Brier { .. } => 1,
        YUpdate::Explicit { .. } => cfg.max_y_iters.max(1),
    };
    let mut last = 0.0;
    for s in 0..sweeps {
        let dy = k.update_y(theta, step)?;
        rep.y_sweeps += 1;
        last = if s == 0 { dy } else { last.max(0.0).min(dy) };
        if matches!(step, YUpdate::Exact { .. } | YUpdate::Brier { .. }) {
            return Ok((dy, true));
        }
        if dy <= cfg.tol_y as f64 {
            return Ok((dy, true));
        }
    }
    Ok((last, false))
}

/// The θ phase alone, for fixed labels y (what the kernels hold): eq. 11 iterations or
/// damped Newton until `‖∇E_s‖∞ ≤ tol_grad` or `max_theta_iters`. Returns whether it
/// converged; `rep` counts the work.
pub fn fit_theta<K: RegressionKernels>(
    k: &mut K,
    theta: &mut [f64; 4],
    params: &AnalysisParams,
    rep: &mut SolveReport,
) -> Result<bool, K::Error> {
    let active = [true, true, true, params.solver.intercept];
    theta_phase(k, theta, params.r as f64, active, params, rep)
}

fn theta_phase<K: RegressionKernels>(
    k: &mut K,
    theta: &mut [f64; 4],
    r: f64,
    active: [bool; 4],
    params: &AnalysisParams,
    rep: &mut SolveReport,
) -> Result<bool, K::Error> {
    let cfg = &params.solver;
    let prior = cfg.theta_init.map(|t| t as f64);
    let anchor = (&prior, cfg.anchor as f64);
    let newton = cfg.theta_step == ThetaStep::Newton;
    let mut m = k.moments(theta, newton)?;
    rep.reductions += 1;
    if m.count <= 0.0 {
        rep.theta_held = true;
        return Ok(true);
    }
    if cfg.balanced {
        let min_mass = cfg.min_class_fraction as f64 * m.count;
        if m.mass[0] <= min_mass || m.mass[1] <= min_mass {
            rep.theta_held = true;
            let o = objective_anchored(&m, theta, anchor, r, false, active);
            rep.grad_norm = max_norm(&o.grad);
            rep.cost = o.cost;
            return Ok(true);
        }
    }
    let mut o = objective_anchored(&m, theta, anchor, r, cfg.balanced, active);
    for _ in 0..cfg.max_theta_iters {
        rep.grad_norm = max_norm(&o.grad);
        rep.cost = o.cost;
        if rep.grad_norm <= cfg.tol_grad as f64 {
            return Ok(true);
        }
        rep.theta_iters += 1;
        if newton {
            let dir = solve_spd4(&o.hess, &o.grad).unwrap_or(o.grad);
            let slope: f64 = (0..4).map(|j| o.grad[j] * dir[j]).sum();
            let mut t = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                let trial = [
                    theta[0] - t * dir[0],
                    theta[1] - t * dir[1],
                    theta[2] - t * dir[2],
                    theta[3] - t * dir[3],
                ];
                let mt = k.moments(&trial, true)?;
                rep.reductions += 1;
                let ot = objective_anchored(&mt, &trial, anchor, r, cfg.balanced, active);
                // Armijo: sufficient decrease (a backtracked Newton step never diverges).
                // Near the minimum the decrease drops below the rounding of E itself (a
                // float32 sum: ~1e-7 relative);
                // there a step that keeps E within rounding and shrinks ∇E is taken.
                let armijo = ot.cost <= o.cost - 1e-4 * t * slope;
                let at_floor = (ot.cost - o.cost).abs() <= 1e-6 * o.cost.abs().max(1e-300)
                    && max_norm(&ot.grad) < max_norm(&o.grad);
                if ot.cost.is_finite() && (armijo || at_floor) {
                    *theta = trial;
                    m = mt;
                    o = ot;
                    accepted = true;
                    break;
                }
                t *= 0.5;
            }
            if !accepted {
                // No decrease is representable: we are at the rounding floor.
                return Ok(true);
            }
        } else {
            let a1 = params.alpha1 as f64;
            for j in 0..4 {
                theta[j] -= a1 * o.grad[j];
            }
            m = k.moments(theta, false)?;
            rep.reductions += 1;
            o = objective_anchored(&m, theta, anchor, r, cfg.balanced, active);
        }
    }
    let _ = m;
    rep.grad_norm = max_norm(&o.grad);
    rep.cost = o.cost;
    Ok(rep.grad_norm <= cfg.tol_grad as f64)
}
