//! Level analysis across peeled layers (paper §4.5, eq. 13–14), the final ω-blend and the
//! linear interpolation of the criterion between layers.
//!
//! Layers are indexed from 0 (the surface). Level features exist for layers `l ≥ 1` at
//! pixels where layers `l` and `l−1` both hold fluid:
//! * `x1 = |(d_l − d_{l−1}) − λ| / d_p` — the gap between successive peels beyond the peel
//!   thickness λ (a compact liquid gives ≈ 0, trapped air or a plunging sheet a large gap;
//!   measuring from λ keeps a calm multi-layer tank at zero);
//! * `x2 = |d_{l+1} − 2d_l + d_{l−1}| / d_p` (eq. 13); at the last layer, or where layer
//!   `l+1` has no fluid, the backward form `d_l − 2d_{l−1} + d_{l−2}` (0 when `l = 1`);
//! * `x3 = |v_{l+1} − v_{l−1}| / (2·v_ref)` (eq. 14); at the last layer the backward
//!   difference `|v_l − v_{l−1}| / v_ref`.
//!
//! All depths are world lengths here (normalised depth × depth scale).

use crate::image::is_fluid;
use crate::surface::clamp_feature;

/// Largest number of layers (#D) the fixed-size structures hold.
pub const MAX_LAYERS: usize = 8;

/// Scales for the level features.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelScales {
    /// World length of one unit of normalised depth.
    pub depth_scale: f32,
    /// d_p.
    pub particle_diameter: f32,
    /// λ, world units.
    pub lambda: f32,
    /// 1 / v_ref.
    pub inv_v_ref: f32,
}

/// Level features `[x1, x2, x3, valid]` of layer `l ≥ 1` at one pixel, given that pixel's
/// normalised depth in every layer (`depth[k]`, [`crate::EMPTY`] without fluid) and its
/// 4-channel velocity in every layer (`vel[k]`, `w = 0` without velocity).
pub fn level_features_at(l: usize, depth: &[f32], vel: &[[f32; 4]], s: &LevelScales) -> [f32; 4] {
    let n = depth.len();
    if l == 0 || l >= n || !is_fluid(depth[l]) || !is_fluid(depth[l - 1]) {
        return [0.0; 4];
    }
    let w = |k: usize| depth[k] * s.depth_scale;
    let inv_dp = 1.0 / s.particle_diameter;
    let x1 = clamp_feature(((w(l) - w(l - 1)) - s.lambda).abs() * inv_dp);
    let has_next = l + 1 < n && is_fluid(depth[l + 1]);
    let g2d = if has_next {
        // eq. 13, differences first so large absolute depths cancel exactly.
        (w(l + 1) - w(l)) - (w(l) - w(l - 1))
    } else if l >= 2 && is_fluid(depth[l - 2]) {
        (w(l) - w(l - 1)) - (w(l - 1) - w(l - 2))
    } else {
        0.0
    };
    let x2 = clamp_feature(g2d.abs() * inv_dp);
    let diff = |a: [f32; 4], b: [f32; 4], half: bool| {
        if a[3] > 0.0 && b[3] > 0.0 {
            let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
            let m = libm::sqrtf(dx * dx + dy * dy + dz * dz);
            if half {
                0.5 * m
            } else {
                m
            }
        } else {
            0.0
        }
    };
    let gv = if has_next && l + 1 < vel.len() {
        diff(vel[l + 1], vel[l - 1], true) // eq. 14
    } else if l < vel.len() {
        diff(vel[l], vel[l - 1], false)
    } else {
        0.0
    };
    let x3 = clamp_feature(gv * s.inv_v_ref);
    [x1, x2, x3, 1.0]
}

/// Checks the arguments of a level-features kernel (every backend's, before it
/// dispatches): `1 ≤ layer < depths.len() ≤ MAX_LAYERS`, each depth buffer `n` long, the
/// velocities (if any) one 4-channel buffer per layer, the output 4 channels. `len` reads a
/// buffer's length, so any backend's buffer type works.
pub fn check_level_args<T>(
    n: usize,
    layer: usize,
    depths: &[T],
    velocities: Option<&[T]>,
    out_len: usize,
    len: impl Fn(&T) -> usize,
) -> Result<(), crate::error::CoreError> {
    use crate::error::{check_len, CoreError};
    let nl = depths.len();
    if nl > MAX_LAYERS || layer == 0 || layer >= nl {
        return Err(CoreError::InvalidParameter {
            name: "layer",
            value: layer as f64,
        });
    }
    for d in depths {
        check_len("layer depth", n, len(d))?;
    }
    if let Some(v) = velocities {
        check_len("layer velocities", nl, v.len())?;
        for vi in v {
            check_len("layer velocity", 4 * n, len(vi))?;
        }
    }
    check_len("level features", 4 * n, out_len)
}

/// The final criterion of layer l: `y = ω1·y1 + ω2·y2`, and `y = y1` on the surface layer
/// or where the level term is undefined (`level_valid` false). Clamped to [0, 1].
#[inline]
pub fn blend(l: usize, y1: f32, y2: f32, level_valid: bool, omega1: f32, omega2: f32) -> f32 {
    let y = if l == 0 || !level_valid {
        y1
    } else {
        omega1 * y1 + omega2 * y2
    };
    crate::math::clamp01(y)
}

/// `y_All` at normalised depth `d` along one pixel's column: linear interpolation between
/// the layers that hold fluid there (`depths` increasing with the layer index), the
/// surface value above the first layer and the deepest value below the last. 0 where no
/// layer holds fluid.
pub fn interpolate_column(d: f32, depths: &[f32], ys: &[f32]) -> f32 {
    let mut prev: Option<(f32, f32)> = None;
    for (&dl, &yl) in depths.iter().zip(ys) {
        if !is_fluid(dl) {
            break;
        }
        match prev {
            None if d <= dl => return yl,
            Some((dp, yp)) if d <= dl => {
                let span = dl - dp;
                let t = if span > 0.0 { (d - dp) / span } else { 1.0 };
                return yp + (yl - yp) * t.clamp(0.0, 1.0);
            }
            _ => {}
        }
        prev = Some((dl, yl));
    }
    prev.map(|(_, y)| y).unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EMPTY;

    fn scales() -> LevelScales {
        LevelScales {
            depth_scale: 1.0,
            particle_diameter: 0.01,
            lambda: 0.03,
            inv_v_ref: 10.0,
        }
    }

    #[test]
    fn calm_evenly_peeled_column_has_zero_level_features() {
        let d = [0.10, 0.13, 0.16, 0.19];
        let v = [[0.0, 0.0, 0.0, 1.0]; 4];
        for l in 1..4 {
            let f = level_features_at(l, &d, &v, &scales());
            assert!(
                f[0] < 1e-3 && f[1] < 1e-3 && f[2] == 0.0 && f[3] == 1.0,
                "{l} {f:?}"
            );
        }
    }

    #[test]
    fn second_difference_and_one_sided_ends() {
        let d = [0.10, 0.13, 0.20, 0.21];
        let v = [
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 1.0],
            [2.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let s = scales();
        let f1 = level_features_at(1, &d, &v, &s);
        assert!((f1[1] - 4.0).abs() < 1e-3, "{f1:?}"); // (0.20 − 0.13) − 0.03 = 0.04 → 4 d_p
        assert!((f1[2] - 10.0).abs() < 1e-4); // |v2 − v0|/2 = 1 → ×10
        let f3 = level_features_at(3, &d, &v, &s);
        assert!((f3[1] - 6.0).abs() < 1e-3, "{f3:?}"); // backward: 0.01 − 0.07 = −0.06
        assert!((f3[2] - 20.0).abs() < 1e-4); // backward |v3 − v2| = 2
        assert_eq!(level_features_at(0, &d, &v, &s), [0.0; 4]);
        let holes = [0.1, EMPTY, EMPTY, EMPTY];
        assert_eq!(level_features_at(1, &holes, &v, &s), [0.0; 4]);
    }

    #[test]
    fn interpolation_between_layers() {
        let d = [0.1, 0.2, EMPTY];
        let y = [1.0, 0.0, 0.5];
        assert_eq!(interpolate_column(0.05, &d, &y), 1.0);
        assert!((interpolate_column(0.15, &d, &y) - 0.5).abs() < 1e-6);
        assert_eq!(interpolate_column(0.5, &d, &y), 0.0);
        assert_eq!(interpolate_column(0.5, &[EMPTY], &[0.3]), 0.0);
    }

    #[test]
    fn blend_uses_y1_on_surface() {
        assert_eq!(blend(0, 0.4, 1.0, true, 0.7, 0.3), 0.4);
        assert!((blend(1, 0.4, 1.0, true, 0.7, 0.3) - 0.58).abs() < 1e-6);
        assert_eq!(blend(2, 0.4, 1.0, false, 0.7, 0.3), 0.4);
    }
}
