//! Diffuse-particle force laws (paper §5.2, eq. 15, after Ihmsen et al. 2012), with the
//! sign of the drag corrected (docs/DESIGN.md §4.2): drag pulls a bubble *toward* the fluid velocity.
//!
//! * Spray is ballistic: [`spray_step`] integrates gravity exactly (a parabola).
//! * Foam moves with the fluid: [`foam_step`].
//! * Bubbles feel buoyancy `−k_b·g` and drag. Two forms: Ihmsen's per-step
//!   [`bubble_velocity_step`] (`k_d = 1` snaps to the fluid, the paper's choice) and the
//!   rate form `dv/dt = −k_b·g + c_d·(v_f − v)` integrated exactly
//!   ([`bubble_velocity_exact`], stable for any `c_d·dt`); [`bubble_velocity_euler`] is the
//!   explicit Euler step of the rate form, unstable once `c_d·dt > 2`, kept for the test
//!   that shows it.

use glam::Vec3;

/// The class of a diffuse particle (the `class` property of the PLY output).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Class {
    /// In the air: ballistic.
    Spray = 0,
    /// At the surface: carried by the fluid, loses lifetime.
    Foam = 1,
    /// Under the surface: buoyancy and drag.
    Bubble = 2,
}

impl Class {
    /// From the PLY code.
    pub fn from_code(c: u8) -> Option<Self> {
        match c {
            0 => Some(Self::Spray),
            1 => Some(Self::Foam),
            2 => Some(Self::Bubble),
            _ => None,
        }
    }
}

/// Classification thresholds as fractions of the bulk neighbour count (Ihmsen: spray < 6,
/// bubble > 20 at a bulk count near 30).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassThresholds {
    /// Fluid particles within the radius deep inside the bulk.
    pub bulk_count: f32,
    /// Spray below `spray_fraction · bulk_count` neighbours.
    pub spray_fraction: f32,
    /// Bubble above `bubble_fraction · bulk_count` neighbours.
    pub bubble_fraction: f32,
}

impl Default for ClassThresholds {
    fn default() -> Self {
        Self {
            bulk_count: 30.0,
            spray_fraction: 6.0 / 30.0,
            bubble_fraction: 20.0 / 30.0,
        }
    }
}

/// Spray if `n < spray_fraction·bulk`, bubble if `n > bubble_fraction·bulk`, else foam.
#[inline]
pub fn classify(neighbours: u32, t: &ClassThresholds) -> Class {
    let n = neighbours as f32;
    if n < t.spray_fraction * t.bulk_count {
        Class::Spray
    } else if n > t.bubble_fraction * t.bulk_count {
        Class::Bubble
    } else {
        Class::Foam
    }
}

/// Exact ballistic step: `x + v·dt + ½·g·dt²`, `v + g·dt`.
#[inline]
pub fn spray_step(x: Vec3, v: Vec3, g: Vec3, dt: f32) -> (Vec3, Vec3) {
    (x + v * dt + g * (0.5 * dt * dt), v + g * dt)
}

/// Foam is advected with the fluid velocity: `(x + v_f·dt, v_f)`.
#[inline]
pub fn foam_step(x: Vec3, v_f: Vec3, dt: f32) -> (Vec3, Vec3) {
    (x + v_f * dt, v_f)
}

/// Ihmsen's per-step bubble update `v + dt·(−k_b·g) + k_d·(v_f − v)`; `k_d ∈ [0, 1]`
/// (1 snaps to the fluid velocity). Stable for `k_d ∈ [0, 2)`.
#[inline]
pub fn bubble_velocity_step(v: Vec3, v_f: Vec3, g: Vec3, k_b: f32, k_d: f32, dt: f32) -> Vec3 {
    v + g * (-k_b * dt) + (v_f - v) * k_d
}

/// Exact integral over dt of `dv/dt = −k_b·g + c_d·(v_f − v)` for constant v_f:
/// `v_∞ + (v − v_∞)·e^{−c_d·dt}` with `v_∞ = v_f − k_b·g/c_d`, written with `expm1` so that
/// `c_d → 0` gives `v − k_b·g·dt` and `c_d·dt → ∞` gives `v_∞`, both without cancellation.
#[inline]
pub fn bubble_velocity_exact(v: Vec3, v_f: Vec3, g: Vec3, k_b: f32, c_d: f32, dt: f32) -> Vec3 {
    let cdt = c_d * dt;
    // φ = 1 − e^{−c·dt}; φ/c → dt as c → 0.
    let phi = -libm::expm1f(-cdt);
    let phi_over_c = if cdt > 1e-6 {
        phi / c_d
    } else {
        dt * (1.0 - 0.5 * cdt)
    };
    v + (v_f - v) * phi + g * (-k_b * phi_over_c)
}

/// Explicit Euler step of the rate form: `v + dt·(−k_b·g + c_d·(v_f − v))`. The error to
/// the fluid velocity is multiplied by `1 − c_d·dt` per step: divergent for `c_d·dt > 2`.
#[inline]
pub fn bubble_velocity_euler(v: Vec3, v_f: Vec3, g: Vec3, k_b: f32, c_d: f32, dt: f32) -> Vec3 {
    v + (g * (-k_b) + (v_f - v) * c_d) * dt
}

/// Initial lifetime `t_life = |v_f| · scale` (paper §5.1; the scale has units of s²/m so
/// that the product is a time, and is given per class by the scene).
#[inline]
pub fn initial_lifetime(v_f: Vec3, scale: f32) -> f32 {
    v_f.length() * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: Vec3 = Vec3::new(0.0, -9.81, 0.0);

    #[test]
    fn thresholds_are_honoured_exactly() {
        let t = ClassThresholds::default();
        assert_eq!(classify(5, &t), Class::Spray);
        assert_eq!(classify(6, &t), Class::Foam);
        assert_eq!(classify(20, &t), Class::Foam);
        assert_eq!(classify(21, &t), Class::Bubble);
    }

    #[test]
    fn spray_follows_the_parabola() {
        let (mut x, mut v) = (Vec3::ZERO, Vec3::new(1.0, 2.0, 0.0));
        let dt = 0.01;
        for _ in 0..100 {
            (x, v) = spray_step(x, v, G, dt);
        }
        let t = 1.0;
        let expect = Vec3::new(1.0 * t, 2.0 * t - 0.5 * 9.81 * t * t, 0.0);
        assert!((x - expect).length() < 1e-4, "{x} vs {expect}");
    }

    #[test]
    fn exact_drag_is_stable_and_euler_is_not_when_stiff() {
        let vf = Vec3::new(1.0, 0.0, 0.0);
        let (kb, cd, dt) = (0.5, 500.0, 0.01); // c_d·dt = 5
        let vinf = vf - G * (kb / cd);
        let (mut ve, mut vx) = (Vec3::ZERO, Vec3::ZERO);
        for _ in 0..20 {
            ve = bubble_velocity_euler(ve, vf, G, kb, cd, dt);
            vx = bubble_velocity_exact(vx, vf, G, kb, cd, dt);
        }
        assert!((vx - vinf).length() < 1e-5, "{vx}");
        assert!(ve.length() > 1e6, "Euler should diverge: {ve}");
        // Moderate c_d·dt: Euler converges too.
        let mut ve = Vec3::ZERO;
        for _ in 0..200 {
            ve = bubble_velocity_euler(ve, vf, G, kb, 50.0, dt);
        }
        assert!((ve - (vf - G * (kb / 50.0))).length() < 1e-4);
    }

    #[test]
    fn exact_drag_without_drag_is_pure_buoyancy() {
        let v = bubble_velocity_exact(Vec3::ZERO, Vec3::ONE, G, 2.0, 0.0, 0.1);
        assert!((v - Vec3::new(0.0, 2.0 * 9.81 * 0.1, 0.0)).length() < 1e-5);
    }

    #[test]
    fn per_step_drag_one_snaps_to_fluid() {
        let v = bubble_velocity_step(Vec3::new(5.0, 5.0, 5.0), Vec3::X, G, 0.0, 1.0, 0.1);
        assert_eq!(v, Vec3::X);
    }
}

/// Closed forms the force laws are checked against (issue 4).
#[cfg(test)]
mod closed_form_tests {
    use super::*;

    const G: Vec3 = Vec3::new(0.0, -9.81, 0.0);

    #[test]
    fn bubble_in_still_fluid_follows_the_analytic_rise_to_terminal_velocity() {
        // dv/dt = −k_b·g − c_d·v from rest: v(t) = v_∞·(1 − e^{−c_d·t}), v_∞ = −k_b·g/c_d.
        let (kb, cd, dt) = (0.5, 8.0, 0.01);
        let v_inf = G * (-kb / cd);
        let mut v = Vec3::ZERO;
        for n in 1..=200 {
            v = bubble_velocity_exact(v, Vec3::ZERO, G, kb, cd, dt);
            let t = n as f32 * dt;
            let expect = v_inf * (1.0 - libm::expf(-cd * t));
            assert!((v - expect).length() < 1e-5, "step {n}: {v} vs {expect}");
        }
        assert!((v - v_inf).length() < 1e-5 * v_inf.length());
        assert!(v.y > 0.0, "buoyancy points up");
    }

    #[test]
    fn per_step_drag_reaches_its_fixed_point() {
        // v = v + dt·(−k_b·g) + k_d·(v_f − v) has the fixed point v_f − k_b·g·dt/k_d.
        let (kb, kd, dt) = (0.5, 0.5, 0.01);
        let vf = Vec3::new(0.3, 0.0, -0.2);
        let mut v = Vec3::new(-1.0, 2.0, 0.0);
        for _ in 0..100 {
            v = bubble_velocity_step(v, vf, G, kb, kd, dt);
        }
        let fixed = vf - G * (kb * dt / kd);
        assert!((v - fixed).length() < 1e-6, "{v} vs {fixed}");
    }

    #[test]
    fn explicit_euler_diverges_just_past_cd_dt_2_and_the_exact_form_does_not() {
        let vf = Vec3::new(1.0, 0.0, 0.0);
        let (kb, dt) = (0.5, 0.01);
        for (cdt, diverges) in [(1.9f32, false), (2.1, true), (10.0, true)] {
            let cd = cdt / dt;
            let v_inf = vf - G * (kb / cd);
            let (mut ve, mut vx) = (Vec3::ZERO, Vec3::ZERO);
            for _ in 0..400 {
                ve = bubble_velocity_euler(ve, vf, G, kb, cd, dt);
                vx = bubble_velocity_exact(vx, vf, G, kb, cd, dt);
            }
            assert!((vx - v_inf).length() < 1e-5, "exact, c_d·dt = {cdt}: {vx}");
            // Overflow to ∞ and then NaN also counts as divergence.
            let err = (ve - v_inf).length();
            assert_eq!(
                err.is_nan() || err > 1.0,
                diverges,
                "Euler, c_d·dt = {cdt}: error {err}"
            );
        }
    }

    #[test]
    fn foam_moves_exactly_with_a_uniform_flow() {
        let vf = Vec3::new(0.25, -0.5, 0.125);
        let (mut x, mut v) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(9.0, 9.0, 9.0));
        for _ in 0..64 {
            (x, v) = foam_step(x, vf, 0.03125);
        }
        assert_eq!(v, vf);
        // Binary fractions: every step is exact.
        assert_eq!(x, Vec3::new(1.0, 2.0, 3.0) + vf * 2.0);
    }

    #[test]
    fn lifetime_is_speed_times_scale() {
        assert_eq!(initial_lifetime(Vec3::new(3.0, 4.0, 0.0), 0.5), 2.5);
        assert_eq!(initial_lifetime(Vec3::ZERO, 10.0), 0.0);
    }
}
