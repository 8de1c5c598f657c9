//! Logistic time–space regression (paper §4.3, eq. 9–12; docs/DESIGN.md §3.4).
//!
//! Per pixel i with features `x = (x1, x2, x3)` the model vector is
//! `x̂ = (x1, x2, x3, −1)` (the last entry only with the intercept enabled) and the logit
//! `z = θ·x̂`, `h = σ(z)`. The cost is `E = E_s + μ·E_t` with
//! `E_s = (1/m) Σ w_i [y_i·softplus(−z_i) + (1−y_i)·softplus(z_i)] + r‖θ‖²` (eq. 9 with
//! `log h = −softplus(−z)`, `log(1−h) = −softplus(z)`: no overflow, never −∞) and
//! `E_t = Σ (y_i − y'_i)²` (y' the previous frame's result).
//!
//! Backends provide two kernels, [`crate::traits::Regression::logistic_moments`] (the
//! class-split sums below, in the fixed order of [`crate::reduce`]) and
//! [`crate::traits::Regression::update_y`]; [`solve`] runs the schedule on the host in
//! float64 (θ has four entries; its solve costs nothing).
//!
//! This file holds the per-pixel math and the moments that the CPU, WGSL and float64
//! reference mirror; `regression/schedule.rs` the host schedule ([`solve`], [`fit_theta`]).

use crate::math::{clamp01, Real};

/// Number of θ entries (three features and the intercept).
pub const N_THETA: usize = 4;

/// θ as every kernel receives it.
pub type Theta<T> = [T; N_THETA];

/// The value θ starts from on the first frame (paper: 1).
pub const THETA_INIT: f64 = 1.0;

/// `softplus(z) = ln(1 + e^z)`, evaluated as `max(z, 0) + ln_1p(e^{−|z|})`: finite for every
/// finite z, exact to rounding at ±1e4.
#[inline]
pub fn softplus<T: Real>(z: T) -> T {
    z.max(T::ZERO) + (-z.abs()).exp().ln_1p()
}

/// `ln σ(z) = −softplus(−z)`, never −∞ for finite z.
#[inline]
pub fn log_sigmoid<T: Real>(z: T) -> T {
    -softplus(-z)
}

/// `σ(z) = 1 / (1 + e^{−z})` without overflow.
#[inline]
pub fn sigmoid<T: Real>(z: T) -> T {
    let e = (-z.abs()).exp();
    if z >= T::ZERO {
        T::ONE / (T::ONE + e)
    } else {
        e / (T::ONE + e)
    }
}

/// The model vector `x̂` of a feature pixel `[x1, x2, x3, valid]`.
#[inline]
pub fn model_vector<T: Real>(f: [T; 4], intercept: bool) -> [T; 4] {
    [f[0], f[1], f[2], if intercept { -f[3] } else { T::ZERO }]
}

/// `z = θ·x̂`, summed in index order.
#[inline]
pub fn logit<T: Real>(theta: &Theta<T>, xm: &[T; 4]) -> T {
    theta[0] * xm[0] + theta[1] * xm[1] + theta[2] * xm[2] + theta[3] * xm[3]
}

/// Index of (j, k), j ≤ k, in the packed upper triangle of a symmetric 4×4 matrix.
#[inline]
pub const fn packed(j: usize, k: usize) -> usize {
    // rows: (0,0..4) → 0..4, (1,1..4) → 4..7, (2,2..4) → 7..9, (3,3) → 9
    const START: [usize; 4] = [0, 4, 7, 9];
    START[j] + (k - j)
}

/// Class-split sums over the fluid pixels: each quantity is summed once weighted by y
/// ("splash" class) and once by 1 − y ("calm" class), so that any per-class weighting is
/// applied afterwards without a second pass.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Moments<T> {
    /// Number of fluid pixels, m.
    pub count: T,
    /// Σ y and Σ (1 − y).
    pub mass: [T; 2],
    /// Σ c·(h − y)·x̂ for c = y and c = 1 − y.
    pub grad: [[T; 4]; 2],
    /// Σ c·h(1 − h)·x̂x̂ᵀ, packed upper triangle (zero when not requested).
    pub hess: [[T; 10]; 2],
    /// Σ c·ℓ with ℓ = y·softplus(−z) + (1 − y)·softplus(z).
    pub cost: [T; 2],
}

impl<T: Real> Moments<T> {
    /// Element-wise sum (the `add` of the fixed-order reduction; also `+`).
    #[inline]
    #[allow(clippy::should_implement_trait)]
    pub fn add(mut self, o: Self) -> Self {
        self.count += o.count;
        for c in 0..2 {
            self.mass[c] += o.mass[c];
            self.cost[c] += o.cost[c];
            for j in 0..4 {
                self.grad[c][j] += o.grad[c][j];
            }
            for j in 0..10 {
                self.hess[c][j] += o.hess[c][j];
            }
        }
        self
    }

    /// Converts to float64 for the host-side solve.
    pub fn to_f64(&self) -> Moments<f64> {
        let mut m = Moments::<f64> {
            count: self.count.to_f64(),
            ..Default::default()
        };
        for c in 0..2 {
            m.mass[c] = self.mass[c].to_f64();
            m.cost[c] = self.cost[c].to_f64();
            for j in 0..4 {
                m.grad[c][j] = self.grad[c][j].to_f64();
            }
            for j in 0..10 {
                m.hess[c][j] = self.hess[c][j].to_f64();
            }
        }
        m
    }
}

impl<T: Real> core::ops::Add for Moments<T> {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Moments::add(self, o)
    }
}

/// One pixel's contribution to [`Moments`]: `f` its features `[x1, x2, x3, valid]`, `y`
/// its current label. Zero for a pixel without fluid.
#[inline]
pub fn moment_term<T: Real>(
    f: [T; 4],
    y: T,
    theta: &Theta<T>,
    intercept: bool,
    hessian: bool,
) -> Moments<T> {
    let mut m = Moments::<T>::default();
    if !(f[3] > T::ZERO) {
        return m;
    }
    let xm = model_vector(f, intercept);
    let z = logit(theta, &xm);
    let e = (-z.abs()).exp();
    let h = if z >= T::ZERO {
        T::ONE / (T::ONE + e)
    } else {
        e / (T::ONE + e)
    };
    let sp = z.max(T::ZERO) + e.ln_1p(); // softplus(z)
    let sp_neg = sp - z; // softplus(−z)
    let loss = y * sp_neg + (T::ONE - y) * sp;
    let cls = [y, T::ONE - y];
    let r = h - y;
    let curv = h * (T::ONE - h);
    m.count = T::ONE;
    for c in 0..2 {
        m.mass[c] = cls[c];
        m.cost[c] = cls[c] * loss;
        for j in 0..4 {
            m.grad[c][j] = cls[c] * r * xm[j];
        }
        if hessian {
            for j in 0..4 {
                for k in j..4 {
                    m.hess[c][packed(j, k)] = cls[c] * curv * xm[j] * xm[k];
                }
            }
        }
    }
    m
}

/// Adds one pixel's [`moment_term`] into `acc` in place, with the same operations in the
/// same order (so the fixed-order sums are bit-identical to summing the terms), without
/// materialising the term: what a backend's inner loop calls.
#[inline]
pub fn accumulate_moment<T: Real>(
    acc: &mut Moments<T>,
    f: [T; 4],
    y: T,
    theta: &Theta<T>,
    intercept: bool,
    hessian: bool,
) {
    if !(f[3] > T::ZERO) {
        // A zero term: adding +0.0 leaves every partial sum unchanged, except −0.0 → +0.0,
        // which cannot occur (sums start at +0.0).
        return;
    }
    let xm = model_vector(f, intercept);
    let z = logit(theta, &xm);
    let e = (-z.abs()).exp();
    let h = if z >= T::ZERO {
        T::ONE / (T::ONE + e)
    } else {
        e / (T::ONE + e)
    };
    let sp = z.max(T::ZERO) + e.ln_1p();
    let sp_neg = sp - z;
    let loss = y * sp_neg + (T::ONE - y) * sp;
    let cls = [y, T::ONE - y];
    let r = h - y;
    let curv = h * (T::ONE - h);
    acc.count += T::ONE;
    for c in 0..2 {
        acc.mass[c] += cls[c];
        acc.cost[c] += cls[c] * loss;
        for j in 0..4 {
            acc.grad[c][j] += cls[c] * r * xm[j];
        }
        if hessian {
            for j in 0..4 {
                for k in j..4 {
                    acc.hess[c][packed(j, k)] += cls[c] * curv * xm[j] * xm[k];
                }
            }
        }
    }
}

/// The y update of one pixel for fixed θ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum YUpdate<T> {
    /// Exact minimiser `y = clamp(y' + z/(2μ))`; holds `1/(2μ)`.
    Exact {
        /// 1 / (2μ).
        inv_two_mu: T,
    },
    /// The exact minimiser of the Brier-form y problem `β(y − h_θ(x))² + μ(y − y')²`:
    /// `y = clamp(y' + κ(σ(z) − y'))` with `κ = β/(β + μ)`; holds κ. The criterion is a
    /// convex combination of the model's probability and the previous frame's value, so
    /// it follows a recurring splash and cannot run away (the paper's y term is linear in
    /// y and integrates the logit instead).
    Brier {
        /// κ = β/(β + μ) ∈ [0, 1].
        kappa: T,
    },
    /// Eq. 12: `y ← clamp(y − α2(−z + 2μ(y − y')))`.
    Explicit {
        /// Step α2.
        alpha2: T,
        /// μ.
        mu: T,
    },
}

impl<T> YUpdate<T> {
    /// The same update with `f` applied to each parameter.
    pub fn map<U>(self, f: impl Fn(T) -> U) -> YUpdate<U> {
        match self {
            Self::Exact { inv_two_mu } => YUpdate::Exact {
                inv_two_mu: f(inv_two_mu),
            },
            Self::Explicit { alpha2, mu } => YUpdate::Explicit {
                alpha2: f(alpha2),
                mu: f(mu),
            },
            Self::Brier { kappa } => YUpdate::Brier { kappa: f(kappa) },
        }
    }
}

impl YUpdate<f64> {
    /// The same update in float32 (what the backends' kernels take).
    pub fn to_f32(self) -> YUpdate<f32> {
        self.map(|x| x as f32)
    }
}

impl YUpdate<f32> {
    /// The same update in float64 (for the references).
    pub fn to_f64(self) -> YUpdate<f64> {
        self.map(f64::from)
    }
}

/// Eq. 12 without the clamp, for the stability analysis: the error to the fixed point is
/// multiplied by `1 − 2α2μ` per step, so it grows once `2α2μ > 2`.
#[inline]
pub fn explicit_y_step_unclamped<T: Real>(y: T, y_prev: T, z: T, alpha2: T, mu: T) -> T {
    y - alpha2 * (-z + T::from_f64(2.0) * mu * (y - y_prev))
}

/// One pixel's new y. Pixels without fluid get 0.
#[inline]
pub fn update_y_pixel<T: Real>(
    f: [T; 4],
    y: T,
    y_prev: T,
    theta: &Theta<T>,
    intercept: bool,
    step: YUpdate<T>,
) -> T {
    if !(f[3] > T::ZERO) {
        return T::ZERO;
    }
    let z = logit(theta, &model_vector(f, intercept));
    match step {
        YUpdate::Exact { inv_two_mu } => clamp01(y_prev + z * inv_two_mu),
        YUpdate::Brier { kappa } => clamp01(y_prev + kappa * (sigmoid(z) - y_prev)),
        YUpdate::Explicit { alpha2, mu } => {
            clamp01(explicit_y_step_unclamped(y, y_prev, z, alpha2, mu))
        }
    }
}

/// Gradient, Hessian and cost E_s of eq. 9 (with the chosen weighting) from the moments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Objective {
    /// E_s.
    pub cost: f64,
    /// ∇_θ E_s (eq. 11's bracket).
    pub grad: [f64; 4],
    /// ∇²_θ E_s.
    pub hess: [[f64; 4]; 4],
}

/// Combines the class-split moments into eq. 9's objective. With `balanced`, pixel i has
/// weight `w_i = (m/2)(y_i/Σy + (1 − y_i)/Σ(1 − y))`; otherwise 1. `active[j]` false
/// removes θ_j from the problem (zero gradient, identity Hessian row).
pub fn objective(
    m: &Moments<f64>,
    theta: &[f64; 4],
    r: f64,
    balanced: bool,
    active: [bool; 4],
) -> Objective {
    objective_anchored(m, theta, (&[0.0; 4], 0.0), r, balanced, active)
}

/// [`objective`] plus the anchor term `a‖θ − θ₀‖²` (`anchor = (θ₀, a)`), which keeps the
/// self-labelled regression (its labels are its own earlier output) near a calibrated
/// detector instead of letting it drift to any θ that explains its own history.
pub fn objective_anchored(
    m: &Moments<f64>,
    theta: &[f64; 4],
    anchor: (&[f64; 4], f64),
    r: f64,
    balanced: bool,
    active: [bool; 4],
) -> Objective {
    let (prior, a) = anchor;
    let count = m.count.max(1.0);
    let scale = if balanced {
        [
            0.5 / m.mass[0].max(f64::MIN_POSITIVE),
            0.5 / m.mass[1].max(f64::MIN_POSITIVE),
        ]
    } else {
        [1.0 / count, 1.0 / count]
    };
    let mut o = Objective {
        cost: 0.0,
        grad: [0.0; 4],
        hess: [[0.0; 4]; 4],
    };
    for c in 0..2 {
        o.cost += scale[c] * m.cost[c];
        for j in 0..4 {
            o.grad[j] += scale[c] * m.grad[c][j];
            for k in j..4 {
                let v = scale[c] * m.hess[c][packed(j, k)];
                o.hess[j][k] += v;
                if k != j {
                    o.hess[k][j] += v;
                }
            }
        }
    }
    for j in 0..4 {
        if active[j] {
            o.cost += r * theta[j] * theta[j];
            o.grad[j] += 2.0 * r * theta[j];
            o.hess[j][j] += 2.0 * r;
            if a > 0.0 {
                let d = theta[j] - prior[j];
                o.cost += a * d * d;
                o.grad[j] += 2.0 * a * d;
                o.hess[j][j] += 2.0 * a;
            }
        } else {
            o.grad[j] = 0.0;
            for k in 0..4 {
                o.hess[j][k] = 0.0;
                o.hess[k][j] = 0.0;
            }
            o.hess[j][j] = 1.0;
        }
    }
    o
}

/// Solves `H·x = g` for symmetric positive definite H by Cholesky; `None` if H is not
/// positive definite (or not finite).
pub fn solve_spd4(h: &[[f64; 4]; 4], g: &[f64; 4]) -> Option<[f64; 4]> {
    let mut l = [[0.0f64; 4]; 4];
    for i in 0..4 {
        for j in 0..=i {
            let mut s = h[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i][i] = libm::sqrt(s);
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; 4];
    for i in 0..4 {
        let mut s = g[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0f64; 4];
    for i in (0..4).rev() {
        let mut s = y[i];
        for k in i + 1..4 {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    if x.iter().all(|v| v.is_finite()) {
        Some(x)
    } else {
        None
    }
}

/// Max-norm of a vector.
#[inline]
pub fn max_norm(v: &[f64; 4]) -> f64 {
    v.iter().fold(0.0, |a, &b| a.max(libm::fabs(b)))
}

mod schedule;

pub use schedule::{fit_theta, solve, RegressionKernels, RegressionState, SolveReport};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_sigmoid_is_finite_at_extreme_logits() {
        for z in [-1e4f32, -1000.0, -50.0, 0.0, 50.0, 1000.0, 1e4] {
            let ls = log_sigmoid(z);
            let l1 = log_sigmoid(-z);
            assert!(ls.is_finite() && l1.is_finite(), "{z}");
            let s = sigmoid(z);
            assert!((0.0..=1.0).contains(&s));
        }
        assert_eq!(log_sigmoid(-1e4f64), -1e4);
        assert_eq!(softplus(1e4f32), 1e4);
        assert!((softplus(0.0f64) - core::f64::consts::LN_2).abs() < 1e-15);
    }

    #[test]
    fn packed_indices_cover_the_triangle_once() {
        let mut seen = [false; 10];
        for j in 0..4 {
            for k in j..4 {
                assert!(!seen[packed(j, k)]);
                seen[packed(j, k)] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn cholesky_solves_a_known_system() {
        let h = [
            [4.0, 1.0, 0.0, 0.0],
            [1.0, 3.0, 0.5, 0.0],
            [0.0, 0.5, 2.0, 0.1],
            [0.0, 0.0, 0.1, 1.0],
        ];
        let x = [1.0, -2.0, 0.5, 3.0];
        let mut g = [0.0; 4];
        for i in 0..4 {
            for j in 0..4 {
                g[i] += h[i][j] * x[j];
            }
        }
        let s = solve_spd4(&h, &g).unwrap();
        for i in 0..4 {
            assert!((s[i] - x[i]).abs() < 1e-12);
        }
        let mut bad = h;
        bad[0][0] = -1.0;
        assert!(solve_spd4(&bad, &g).is_none());
    }

    #[test]
    fn explicit_step_error_factor_is_one_minus_two_alpha_mu() {
        // Fixed point y* = y' + z/(2μ); error e ← (1 − 2α2μ)e.
        let (yp, z, mu) = (0.2f64, 0.5, 5.0);
        let ystar = yp + z / (2.0 * mu);
        for alpha2 in [0.01, 0.1, 0.19, 0.25, 0.5] {
            let mut y = 0.0;
            let e0: f64 = (y - ystar).abs();
            for _ in 0..50 {
                y = explicit_y_step_unclamped(y, yp, z, alpha2, mu);
            }
            let e = (y - ystar).abs();
            if 2.0 * alpha2 * mu < 2.0 {
                assert!(e < e0, "alpha2 {alpha2}: {e}");
            } else {
                assert!(e > 1e3 * e0, "alpha2 {alpha2} should diverge: {e}");
            }
        }
    }
}
