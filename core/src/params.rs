//! Analysis parameters by the paper's names, and the fixed scene scales that make features
//! dimensionless.

use crate::error::CoreError;

/// The named solver schedules of the time–space regression (docs/DESIGN.md §3.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// The literal schedule of Algorithm 1: θ by gradient descent (eq. 11, α1), then y by the
    /// explicit step (eq. 12, α2), features x1..x3 only, uniform weights. Kept to show its
    /// collapse to a blank map; not for production.
    Paper,
    /// The exact y minimiser first, then θ by gradient descent with soft-class-balanced
    /// weights and an intercept feature.
    Balanced,
    /// Like [`SolverKind::Balanced`] with a damped Newton step for θ (4×4 Hessian).
    /// The default: unconditionally stable and converges in a few iterations.
    Newton,
}

impl SolverKind {
    /// Parses the names accepted by `--set solver=…`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "paper" => Some(Self::Paper),
            "balanced" => Some(Self::Balanced),
            "newton" => Some(Self::Newton),
            _ => None,
        }
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Balanced => "balanced",
            Self::Newton => "newton",
        }
    }
    /// All schedules, for reports.
    pub const ALL: [SolverKind; 3] = [Self::Paper, Self::Balanced, Self::Newton];
}

/// How y is updated for fixed θ.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YStep {
    /// Eq. 12 iterated with step α2; stable only while 2·α2·μ < 2.
    Explicit,
    /// The exact minimiser `clamp(y' + θ·x / (2μ))` of the quadratic-in-y part.
    Exact,
    /// The exact minimiser `clamp(y' + κ(h_θ(x) − y'))`, `κ = β/(β + μ)`, of the
    /// Brier-form y problem `β(y − h_θ(x))² + μ(y − y')²` (the default; see
    /// [`crate::regression::YUpdate::Brier`]).
    Brier,
}

/// How θ is updated for fixed y.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThetaStep {
    /// Eq. 11 with step α1.
    Gradient,
    /// Newton with the 4×4 Hessian and Armijo backtracking on E_s.
    Newton,
}

/// The full solver configuration behind a [`SolverKind`]; every field can be overridden.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverConfig {
    /// y update.
    pub y_step: YStep,
    /// θ update.
    pub theta_step: ThetaStep,
    /// Soft-class-balanced weights `w_i = (m/2)(y_i/Σy + (1−y_i)/Σ(1−y))`.
    pub balanced: bool,
    /// Adds the intercept feature x4 = −1 (θ4 starts at 1 like the others).
    pub intercept: bool,
    /// Runs the y update before the θ update in each outer iteration.
    pub y_first: bool,
    /// Outer (θ, y) alternations per frame.
    pub max_outer: u32,
    /// θ iterations per outer iteration.
    pub max_theta_iters: u32,
    /// Explicit y iterations per outer iteration.
    pub max_y_iters: u32,
    /// θ converged when the max-norm of ∇_θ E_s is below this.
    pub tol_grad: f32,
    /// y converged when no pixel's y moves by more than this.
    pub tol_y: f32,
    /// θ is left unchanged while either soft class holds less than this fraction of pixels.
    pub min_class_fraction: f32,
    /// θ before the first frame (`[θ1, θ2, θ3, θ4]`, θ4 the intercept's).
    pub theta_init: [f32; 4],
    /// Weight `a` of the anchor term `a‖θ − θ_init‖²` added to eq. 9's ridge `r‖θ‖²` (0:
    /// the paper's objective). The labels of this regression are its own earlier output;
    /// without an anchor θ drifts to whatever explains that history (measured on the dam
    /// break: θ3 fell from 2.0 to 0.7 in 50 frames with `r` alone).
    pub anchor: f32,
}

/// The calibrated detector the default schedule starts from and is anchored to:
/// `z = θ1·x1 + θ2·x2 + θ3·x3 − θ4` over the dimensionless features (detail and curvature
/// in particle diameters, velocity change per frame in units of `√(g·d_p)`). See the
/// README's "Where whitewater is born" for how it was measured.
pub const DETECTOR_THETA: [f32; 4] = [0.2, 0.25, 2.0, 6.0];

impl SolverConfig {
    /// The configuration of a named schedule.
    pub fn of(kind: SolverKind) -> Self {
        match kind {
            SolverKind::Paper => Self {
                y_step: YStep::Explicit,
                theta_step: ThetaStep::Gradient,
                balanced: false,
                intercept: false,
                y_first: false,
                max_outer: 4,
                max_theta_iters: 200,
                max_y_iters: 200,
                tol_grad: 1e-5,
                tol_y: 1e-5,
                min_class_fraction: 0.0,
                theta_init: [1.0; 4],
                anchor: 0.0,
            },
            SolverKind::Balanced => Self {
                y_step: YStep::Exact,
                theta_step: ThetaStep::Gradient,
                balanced: true,
                intercept: true,
                y_first: true,
                max_outer: 1,
                max_theta_iters: 400,
                max_y_iters: 1,
                tol_grad: 1e-5,
                tol_y: 1e-5,
                min_class_fraction: 1e-3,
                theta_init: [1.0; 4],
                anchor: 0.0,
            },
            SolverKind::Newton => Self {
                theta_step: ThetaStep::Newton,
                // 8 left the level regression unconverged on the dam break (relative error
                // 0.13 of y against the tight float64 solve, `spindrift report
                // error-vs-time`); 16 reaches 2e-6 at the same measured cost.
                max_theta_iters: 16,
                y_step: YStep::Brier,
                balanced: false,
                theta_init: DETECTOR_THETA,
                anchor: 1.0,
                ..Self::of(SolverKind::Balanced)
            },
        }
    }
}

/// Parameters of the analysis, by the paper's names. Defaults are the paper's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalysisParams {
    /// Guided-filter regulariser ε, in units of normalised depth squared (depth divided by
    /// the scene's depth scale, so depth ∈ [0, 1] from camera plane to floor).
    pub eps: f32,
    /// Guided-filter radii; the windows are (2r+1)² = 5², 11², 15².
    pub radii: [u32; 3],
    /// Ridge coefficient r of eq. 9.
    pub r: f32,
    /// Temporal weight μ of eq. 10.
    pub mu: f32,
    /// θ step α1 of eq. 11.
    pub alpha1: f32,
    /// y step α2 of eq. 12.
    pub alpha2: f32,
    /// Weight β of the Brier consistency term of the default y step (`κ = β/(β + μ)`).
    pub beta: f32,
    /// Weight of the surface term, ω1.
    pub omega1: f32,
    /// Weight of the level term, ω2.
    pub omega2: f32,
    /// Which schedule; `solver` overrides its fields.
    pub solver_kind: SolverKind,
    /// The schedule's details.
    pub solver: SolverConfig,
}

impl Default for AnalysisParams {
    fn default() -> Self {
        Self::with_solver(SolverKind::Newton)
    }
}

impl AnalysisParams {
    /// The most (θ, y) alternations per frame [`Self::validate`] accepts.
    pub const MAX_OUTER: u32 = 64;
    /// The most θ or y iterations per alternation [`Self::validate`] accepts.
    pub const MAX_INNER_ITERS: u32 = 10_000;

    /// Paper defaults with the given schedule.
    pub fn with_solver(kind: SolverKind) -> Self {
        Self {
            eps: 0.01,
            radii: [2, 5, 7],
            r: 0.01,
            mu: 5.0,
            alpha1: 0.1,
            alpha2: 0.01,
            beta: 5.0,
            omega1: 0.7,
            omega2: 0.3,
            solver_kind: kind,
            solver: SolverConfig::of(kind),
        }
    }

    /// Rejects values outside the documented ranges. ε may be as small as one likes (even
    /// 0: constant windows then give the input back), but not negative or non-finite.
    pub fn validate(&self) -> Result<(), CoreError> {
        let nonneg = crate::error::check_nonneg;
        nonneg("eps", self.eps)?;
        nonneg("r", self.r)?;
        nonneg("alpha1", self.alpha1)?;
        nonneg("alpha2", self.alpha2)?;
        nonneg("beta", self.beta)?;
        nonneg("omega1", self.omega1)?;
        nonneg("omega2", self.omega2)?;
        // μ = 0 is allowed: no temporal term (the exact y step is then a hard threshold).
        nonneg("mu", self.mu)?;
        for &r in &self.radii {
            if r == 0 || r > 1024 {
                return Err(CoreError::InvalidParameter {
                    name: "radius",
                    value: r as f64,
                });
            }
        }
        let s = &self.solver;
        nonneg("tol_grad", s.tol_grad)?;
        nonneg("tol_y", s.tol_y)?;
        nonneg("min_class_fraction", s.min_class_fraction)?;
        nonneg("anchor", s.anchor)?;
        // Iteration caps: a frame's solve is bounded (the CLI refuses more up front too).
        for (name, v, max) in [
            ("max_outer", s.max_outer, Self::MAX_OUTER),
            ("max_theta_iters", s.max_theta_iters, Self::MAX_INNER_ITERS),
            ("max_y_iters", s.max_y_iters, Self::MAX_INNER_ITERS),
        ] {
            if v > max {
                return Err(CoreError::InvalidParameter {
                    name,
                    value: v as f64,
                });
            }
        }
        for &t in &s.theta_init {
            if !t.is_finite() {
                return Err(CoreError::InvalidParameter {
                    name: "theta_init",
                    value: t as f64,
                });
            }
        }
        Ok(())
    }
}

/// Particle spacings across the scene's width at the resolution the presets are built at
/// (96 cells across, two particles per cell per axis): the speed unit's length ℓ is one
/// such spacing (`dx/2` there, 0.81·d_p for 8 particles per cell).
pub const REFERENCE_WIDTH_DP: f32 = 192.0;

/// The length ℓ of the scene's speed unit `√(g·ℓ)`: `width / REFERENCE_WIDTH_DP`, with
/// `width` the scene's larger horizontal side (world units). Speed thresholds in this unit
/// (the velocity feature's `v_ref`, the seeding's kinetic gate) are the same in m/s at
/// every resolution of a scene, and scale with √(size) when the scene is scaled (Froude).
pub fn speed_length(width: f32) -> f32 {
    width / REFERENCE_WIDTH_DP
}

/// The fluid count of a node at the presets' resolution (96 cells across, three pixels a
/// cell, 8 particles a cell): `(s/d_p)²·(L/d_p)` ≈ 32 there. [`node_weight`] is relative to it.
pub const REFERENCE_NODE_FLUID: f32 = 32.0;

/// The seeding's node weight ([`crate::seeding::SeedParams::node_weight`]): the d_p-cubes of
/// fluid in a column of one node's footprint (`pixel_size²`) and depth `L = √(width·depth)`
/// (the captured area's sides, world units), over [`REFERENCE_NODE_FLUID`]. It grows as
/// 1/d_p at a fixed pixel-to-particle ratio, so a finer grid of one scene makes as many
/// diffuse particles per fluid particle as a coarser one; it is unchanged when a scene is
/// scaled (every length alike). Every input must be finite and positive.
pub fn node_weight(
    pixel_size: f32,
    particle_diameter: f32,
    width: f32,
    depth: f32,
) -> Result<f32, CoreError> {
    for (name, v) in [
        ("pixel_size", pixel_size),
        ("particle_diameter", particle_diameter),
        ("width", width),
        ("depth", depth),
    ] {
        crate::error::check_positive(name, v)?;
    }
    let s = pixel_size / particle_diameter;
    let l = libm::sqrtf(width) * libm::sqrtf(depth) / particle_diameter;
    let w = s * s * l / REFERENCE_NODE_FLUID;
    if w.is_finite() {
        Ok(w)
    } else {
        Err(CoreError::InvalidParameter {
            name: "node_weight",
            value: w as f64,
        })
    }
}

/// Fixed scene scales that make features dimensionless (never per-frame statistics).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneScales {
    /// Particle diameter d_p, world units.
    pub particle_diameter: f32,
    /// Pixel side, world units.
    pub pixel_size: f32,
    /// World length of one unit of normalised depth (the camera-to-floor distance).
    pub depth_scale: f32,
    /// Reference speed for the velocity features, world units per second; `√(g·d_p)` by
    /// default, `√(g·ℓ)` after [`SceneScales::with_scene_width`].
    pub v_ref: f32,
    /// Peeling threshold λ, world units (level feature x1 is the gap beyond it).
    pub lambda: f32,
}

impl SceneScales {
    /// Scales with `v_ref = √(g·d_p)` for g = 9.81 and λ = 3·d_p.
    pub fn new(particle_diameter: f32, pixel_size: f32, depth_scale: f32) -> Self {
        Self {
            particle_diameter,
            pixel_size,
            depth_scale,
            v_ref: libm::sqrtf(9.81 * particle_diameter),
            lambda: 3.0 * particle_diameter,
        }
    }

    /// The same scales with `v_ref = √(g·ℓ)`, ℓ = [`speed_length`]`(width)` (g = 9.81):
    /// the velocity feature then reads the same speeds alike at every resolution.
    pub fn with_scene_width(mut self, width: f32) -> Self {
        self.v_ref = libm::sqrtf(9.81 * speed_length(width));
        self
    }

    /// All scales must be finite and positive.
    pub fn validate(&self) -> Result<(), CoreError> {
        for (name, v) in [
            ("particle_diameter", self.particle_diameter),
            ("pixel_size", self.pixel_size),
            ("depth_scale", self.depth_scale),
            ("v_ref", self.v_ref),
        ] {
            crate::error::check_positive(name, v)?;
        }
        crate::error::check_nonneg("lambda", self.lambda)
    }
}

/// Why `AnalysisParams::set` rejected a key or value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetError {
    /// No parameter of that name.
    UnknownKey,
    /// The value does not parse or is out of range.
    BadValue,
}

fn parse_bool(v: &str) -> Result<bool, SetError> {
    match v {
        "true" | "1" | "yes" | "on" => Ok(true),
        "false" | "0" | "no" | "off" => Ok(false),
        _ => Err(SetError::BadValue),
    }
}

impl AnalysisParams {
    /// Names accepted by [`AnalysisParams::set`].
    pub const KEYS: &'static [&'static str] = &[
        "eps",
        "r",
        "mu",
        "alpha1",
        "alpha2",
        "beta",
        "omega1",
        "omega2",
        "solver",
        "y_step",
        "theta_step",
        "balanced",
        "intercept",
        "y_first",
        "max_outer",
        "max_theta_iters",
        "max_y_iters",
        "tol_grad",
        "tol_y",
        "min_class_fraction",
        "radius1",
        "radius2",
        "radius3",
        "theta1",
        "theta2",
        "theta3",
        "theta4",
        "anchor",
    ];

    /// Overrides one parameter by the paper's name (`eps`, `r`, `mu`, `alpha1`, `alpha2`,
    /// `omega1`, `omega2`), the schedule (`solver` = `paper` | `balanced` | `newton`, which
    /// resets the schedule's details), or a detail of the schedule (see [`Self::KEYS`]).
    /// The result is validated.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), SetError> {
        let value = value.trim().trim_matches('"');
        let f = || value.parse::<f32>().map_err(|_| SetError::BadValue);
        let u = || value.parse::<u32>().map_err(|_| SetError::BadValue);
        let mut next = *self;
        match key {
            "eps" => next.eps = f()?,
            "r" => next.r = f()?,
            "mu" => next.mu = f()?,
            "alpha1" => next.alpha1 = f()?,
            "alpha2" => next.alpha2 = f()?,
            "beta" => next.beta = f()?,
            "omega1" => next.omega1 = f()?,
            "omega2" => next.omega2 = f()?,
            "solver" => {
                let k = SolverKind::parse(value).ok_or(SetError::BadValue)?;
                next.solver_kind = k;
                next.solver = SolverConfig::of(k);
            }
            "y_step" => {
                next.solver.y_step = match value {
                    "exact" => YStep::Exact,
                    "explicit" => YStep::Explicit,
                    "brier" => YStep::Brier,
                    _ => return Err(SetError::BadValue),
                }
            }
            "theta_step" => {
                next.solver.theta_step = match value {
                    "gradient" => ThetaStep::Gradient,
                    "newton" => ThetaStep::Newton,
                    _ => return Err(SetError::BadValue),
                }
            }
            "balanced" => next.solver.balanced = parse_bool(value)?,
            "intercept" => next.solver.intercept = parse_bool(value)?,
            "y_first" => next.solver.y_first = parse_bool(value)?,
            "max_outer" => next.solver.max_outer = u()?,
            "max_theta_iters" => next.solver.max_theta_iters = u()?,
            "max_y_iters" => next.solver.max_y_iters = u()?,
            "tol_grad" => next.solver.tol_grad = f()?,
            "tol_y" => next.solver.tol_y = f()?,
            "min_class_fraction" => next.solver.min_class_fraction = f()?,
            "radius1" => next.radii[0] = u()?,
            "radius2" => next.radii[1] = u()?,
            "radius3" => next.radii[2] = u()?,
            "theta1" => next.solver.theta_init[0] = f()?,
            "theta2" => next.solver.theta_init[1] = f()?,
            "theta3" => next.solver.theta_init[2] = f()?,
            "theta4" => next.solver.theta_init[3] = f()?,
            "anchor" => next.solver.anchor = f()?,
            _ => return Err(SetError::UnknownKey),
        }
        next.validate().map_err(|_| SetError::BadValue)?;
        *self = next;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iteration_caps_and_the_new_keys_are_validated() {
        let mut p = AnalysisParams::default();
        assert_eq!(p.solver.y_step, YStep::Brier);
        assert_eq!(p.solver.theta_init, DETECTOR_THETA);
        assert!(p.set("max_theta_iters", "4294967295").is_err());
        assert!(p.set("max_y_iters", "10001").is_err());
        assert!(p.set("max_outer", "65").is_err());
        assert!(p.set("max_theta_iters", "10000").is_ok());
        assert!(p.set("theta3", "inf").is_err());
        assert!(p.set("anchor", "-1").is_err());
        assert!(p.set("beta", "0").is_ok() && p.beta == 0.0);
        assert!(p.set("y_step", "brier").is_ok());
        // `solver=` resets the schedule's details, the anchor and the start included.
        assert!(p.set("solver", "balanced").is_ok());
        assert_eq!(p.solver.anchor, 0.0);
        assert_eq!(p.solver.theta_init, [1.0; 4]);
        assert_eq!(p.solver.y_step, YStep::Exact);
    }

    #[test]
    fn the_velocity_reference_of_a_scene_width_does_not_change_with_the_resolution() {
        let w = 1.5;
        let at = |cells: f32| {
            let dp = w / (2.0 * cells);
            SceneScales::new(dp, dp, 1.0).with_scene_width(w).v_ref
        };
        assert_eq!(at(48.0), at(96.0));
        assert_eq!(at(96.0), at(144.0));
        // At 192 particle diameters across it is √(g·d_p), the default of `new`.
        let dp = w / 192.0;
        assert_eq!(at(96.0), SceneScales::new(dp, dp, 1.0).v_ref);
        // Scaling the scene by 4 doubles it (Froude).
        let big = SceneScales::new(4.0 * dp, 4.0 * dp, 4.0).with_scene_width(4.0 * w);
        assert!((big.v_ref / at(96.0) - 2.0).abs() < 1e-6);
    }

    #[test]
    fn the_node_weight_keeps_the_fluid_per_node_and_is_scale_free() {
        // The dam break at 96 cells: dx = 1.5/96, d_p = 0.6204·dx, three pixels a cell.
        let at = |cells: f32, scale: f32| {
            let dx = scale * 1.5 / cells;
            let dp = dx * (6.0 / (8.0 * core::f32::consts::PI)).powf(1.0 / 3.0);
            node_weight(dx / 3.0, dp, 1.5 * scale, 0.75 * scale).unwrap()
        };
        let w96 = at(96.0, 1.0);
        assert!((w96 - 1.0).abs() < 0.03, "{w96}");
        // Twice / half the cells: twice / half the weight (4× / ¼ the nodes).
        assert!((at(192.0, 1.0) / w96 - 2.0).abs() < 1e-4);
        assert!((at(48.0, 1.0) / w96 - 0.5).abs() < 1e-4);
        // Scaled scene: the same weight.
        assert!((at(96.0, 7.0) / w96 - 1.0).abs() < 1e-4);
        // Pixels twice as wide: 4× the weight, so a quarter of the nodes emit the same.
        let dp = 0.01;
        let a = node_weight(dp, dp, 1.0, 1.0).unwrap();
        let b = node_weight(2.0 * dp, dp, 1.0, 1.0).unwrap();
        assert!((b / a - 4.0).abs() < 1e-5);
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert!(node_weight(bad, dp, 1.0, 1.0).is_err());
            assert!(node_weight(dp, bad, 1.0, 1.0).is_err());
            assert!(node_weight(dp, dp, bad, 1.0).is_err());
            assert!(node_weight(dp, dp, 1.0, bad).is_err());
        }
        // Overflow is an error, not ∞.
        assert!(node_weight(1e30, 1e-30, 1e30, 1e30).is_err());
    }
}
