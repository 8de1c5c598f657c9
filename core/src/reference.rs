//! Float64 reference implementations (feature `alloc`): written plainly — direct window
//! loops, sequential sums — so that they share no shortcut with the backends they check.
//! The conformance crate and the tests compare every stage against these.

use alloc::vec;
use alloc::vec::Vec;

use crate::image::Dims;
use crate::params::AnalysisParams;
use crate::regression::{
    moment_term, objective_anchored, solve, solve_spd4, update_y_pixel, Moments, RegressionKernels,
    RegressionState, SolveReport, YUpdate,
};
use crate::surface::{x1_detail, x2_curvature, x3_velocity_change, FeatureScales};

/// True where a reference depth value is fluid (finite and below the EMPTY threshold).
#[inline]
pub fn fluid(d: f64) -> bool {
    d.is_finite() && d < crate::image::EMPTY_THRESHOLD as f64
}

/// The guided filter (eq. 4–8) by direct window loops in float64: O(r²) per pixel.
/// Non-fluid pixels are left out of the first-stage means and give NaN.
pub fn guided_filter(dims: Dims, p: &[f64], r: usize, eps: f64) -> Vec<f64> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let mut a = vec![0.0; w * h];
    let mut b = vec![0.0; w * h];
    for kz in 0..h {
        for kx in 0..w {
            let (mut n, mut s) = (0.0, 0.0);
            for z in kz.saturating_sub(r)..=(kz + r).min(h - 1) {
                for x in kx.saturating_sub(r)..=(kx + r).min(w - 1) {
                    let v = p[z * w + x];
                    if fluid(v) {
                        n += 1.0;
                        s += v;
                    }
                }
            }
            if n > 0.0 {
                let mean = s / n;
                let mut var = 0.0;
                for z in kz.saturating_sub(r)..=(kz + r).min(h - 1) {
                    for x in kx.saturating_sub(r)..=(kx + r).min(w - 1) {
                        let v = p[z * w + x];
                        if fluid(v) {
                            var += (v - mean) * (v - mean);
                        }
                    }
                }
                var /= n; // two-pass variance: no cancellation in the reference
                let ak = if var + eps > 0.0 {
                    var / (var + eps)
                } else {
                    0.0
                };
                a[kz * w + kx] = ak;
                b[kz * w + kx] = mean - ak * mean;
            }
        }
    }
    let mut q = vec![f64::NAN; w * h];
    for iz in 0..h {
        for ix in 0..w {
            let v = p[iz * w + ix];
            if !fluid(v) {
                continue;
            }
            let (mut n, mut sa, mut sb) = (0.0, 0.0, 0.0);
            for z in iz.saturating_sub(r)..=(iz + r).min(h - 1) {
                for x in ix.saturating_sub(r)..=(ix + r).min(w - 1) {
                    n += 1.0;
                    sa += a[z * w + x];
                    sb += b[z * w + x];
                }
            }
            q[iz * w + ix] = sa / n * v + sb / n;
        }
    }
    q
}

/// Surface features `[x1, x2, x3, valid]` per pixel in float64 (4 floats per pixel).
pub fn surface_features(
    dims: Dims,
    depth: &[f64],
    q: [&[f64]; 3],
    velocity: Option<(&[f64], &[f64])>,
    s: &FeatureScales,
) -> Vec<f64> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let mut out = vec![0.0; 4 * w * h];
    let ds = s.depth_scale as f64;
    let dp = s.particle_diameter as f64;
    for z in 0..h {
        for x in 0..w {
            let i = z * w + x;
            let c = depth[i];
            if !fluid(c) {
                continue;
            }
            let detail = ((c - q[0][i]).abs() + (c - q[1][i]).abs() + (c - q[2][i]).abs()) / 3.0;
            let x1 = x1_detail(detail, ds, dp);
            // Curvature of the finest guided output q_2 (see core::surface).
            let qc = q[0][i];
            let mut n = [[0.0f64; 3]; 3];
            for (dz, row) in n.iter_mut().enumerate() {
                for (dx, v) in row.iter_mut().enumerate() {
                    let xx = x as i64 + dx as i64 - 1;
                    let zz = z as i64 + dz as i64 - 1;
                    let mut d = qc;
                    if xx >= 0 && zz >= 0 && (xx as usize) < w && (zz as usize) < h {
                        let nd = q[0][zz as usize * w + xx as usize];
                        if fluid(nd) {
                            d = nd;
                        }
                    }
                    *v = -(d - qc) * ds;
                }
            }
            let x2 = x2_curvature(&n, s.pixel_size as f64, dp);
            let x3 = match velocity {
                Some((v, p)) => x3_velocity_change(
                    [v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]],
                    [p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]],
                    s.inv_v_ref as f64,
                ),
                None => 0.0,
            };
            out[4 * i..4 * i + 4].copy_from_slice(&[x1, x2, x3, 1.0]);
        }
    }
    out
}

/// Regression kernels in float64 with plain sequential sums.
pub struct Kernels<'a> {
    /// 4-channel features.
    pub features: &'a [f64],
    /// Previous frame's y.
    pub y_prev: &'a [f64],
    /// The iterate.
    pub y: Vec<f64>,
    /// Intercept feature on.
    pub intercept: bool,
}

impl RegressionKernels for Kernels<'_> {
    type Error = core::convert::Infallible;
    fn moments(&mut self, theta: &[f64; 4], hessian: bool) -> Result<Moments<f64>, Self::Error> {
        let mut m = Moments::default();
        for (i, &y) in self.y.iter().enumerate() {
            let f = [
                self.features[4 * i],
                self.features[4 * i + 1],
                self.features[4 * i + 2],
                self.features[4 * i + 3],
            ];
            m = m.add(moment_term(f, y, theta, self.intercept, hessian));
        }
        Ok(m)
    }
    fn update_y(&mut self, theta: &[f64; 4], step: YUpdate<f64>) -> Result<f64, Self::Error> {
        let mut dmax = 0.0f64;
        for i in 0..self.y.len() {
            let f = [
                self.features[4 * i],
                self.features[4 * i + 1],
                self.features[4 * i + 2],
                self.features[4 * i + 3],
            ];
            let ny = update_y_pixel(f, self.y[i], self.y_prev[i], theta, self.intercept, step);
            dmax = dmax.max((ny - self.y[i]).abs());
            self.y[i] = ny;
        }
        Ok(dmax)
    }
}

/// One frame's regression in float64: returns the new y and the report.
pub fn regress(
    features: &[f64],
    y_prev: &[f64],
    state: &mut RegressionState,
    params: &AnalysisParams,
) -> (Vec<f64>, SolveReport) {
    let mut k = Kernels {
        features,
        y_prev,
        y: y_prev.to_vec(),
        intercept: params.solver.intercept,
    };
    let rep = match solve(&mut k, state, params) {
        Ok(r) => r,
        Err(e) => match e {},
    };
    (k.y, rep)
}

/// The minimiser of eq. 9 plus the anchor term `a‖θ − θ₀‖²` (`anchor = (θ₀, a)`; `a = 0`
/// is eq. 9 alone) over θ for fixed labels y, by undamped-then-damped Newton in float64
/// until ‖∇E_s‖∞ ≤ `tol` (or 100 iterations). Returns θ and the final gradient norm.
pub fn fit_theta(
    features: &[f64],
    y: &[f64],
    r: f64,
    anchor: (&[f64; 4], f64),
    balanced: bool,
    intercept: bool,
    tol: f64,
) -> ([f64; 4], f64) {
    let mut k = Kernels {
        features,
        y_prev: y,
        y: y.to_vec(),
        intercept,
    };
    let active = [true, true, true, intercept];
    let mut theta = [0.0f64; 4];
    let Ok(mut m) = k.moments(&theta, true);
    let mut o = objective_anchored(&m, &theta, anchor, r, balanced, active);
    for _ in 0..100 {
        let g = crate::regression::max_norm(&o.grad);
        if g <= tol {
            return (theta, g);
        }
        let dir = solve_spd4(&o.hess, &o.grad).unwrap_or(o.grad);
        let mut t = 1.0;
        loop {
            let trial = [
                theta[0] - t * dir[0],
                theta[1] - t * dir[1],
                theta[2] - t * dir[2],
                theta[3] - t * dir[3],
            ];
            let Ok(mt) = k.moments(&trial, true);
            let ot = objective_anchored(&mt, &trial, anchor, r, balanced, active);
            let at_floor = (ot.cost - o.cost).abs() <= 1e-12 * o.cost.abs()
                && crate::regression::max_norm(&ot.grad) < crate::regression::max_norm(&o.grad);
            if ot.cost <= o.cost || at_floor || t < 1e-12 {
                theta = trial;
                m = mt;
                o = ot;
                break;
            }
            t *= 0.5;
        }
    }
    let _ = m;
    (theta, crate::regression::max_norm(&o.grad))
}
