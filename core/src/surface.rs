//! Surface features of one depth layer (docs/DESIGN.md §3.3), per pixel.
//!
//! Buffers: depth is normalised (see [`crate::image`]); a velocity buffer holds 4 floats per
//! pixel `(vx, vy, vz, w)` where `w > 0` marks a pixel that has a velocity; a feature buffer
//! holds 4 floats per pixel `(x1, x2, x3, valid)` with `valid` 1 for fluid and 0 elsewhere
//! (all features 0 there). Every feature is made dimensionless with fixed scene scales and
//! clamped to `[0, FEATURE_MAX]` so that θ·x stays finite for any input.

use crate::image::{is_fluid, Dims};
use crate::math::Real;
use crate::params::SceneScales;

/// Upper clamp of every feature.
pub const FEATURE_MAX: f32 = 1.0e3;

/// Channels of a feature buffer.
pub const FEATURE_CHANNELS: usize = 4;
/// Channels of a velocity buffer.
pub const VELOCITY_CHANNELS: usize = 4;

/// The scale factors of the three surface features, derived once from the scene scales.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureScales {
    /// World length of one unit of normalised depth.
    pub depth_scale: f32,
    /// Pixel side, world units.
    pub pixel_size: f32,
    /// d_p, world units.
    pub particle_diameter: f32,
    /// 1 / v_ref.
    pub inv_v_ref: f32,
}

impl From<&SceneScales> for FeatureScales {
    fn from(s: &SceneScales) -> Self {
        Self {
            depth_scale: s.depth_scale,
            pixel_size: s.pixel_size,
            particle_diameter: s.particle_diameter,
            inv_v_ref: 1.0 / s.v_ref,
        }
    }
}

/// Clamp of a feature to `[0, FEATURE_MAX]`, NaN to 0.
#[inline]
pub fn clamp_feature<T: Real>(v: T) -> T {
    v.clamp01_to(T::ZERO, T::from_f64(FEATURE_MAX as f64))
}

/// x1: the multi-scale detail `mean_r |d − q_r|` in particle diameters.
#[inline]
pub fn x1_detail<T: Real>(detail_normalised: T, depth_scale: T, particle_diameter: T) -> T {
    clamp_feature(detail_normalised * (depth_scale / particle_diameter))
}

/// The mean curvature of the height field `h = −d` from its 3×3 neighbourhood (world
/// units; `n[1][1]` is the centre, `n[z][x]`), by central differences with pixel side `s`.
#[inline]
pub fn mean_curvature<T: Real>(n: &[[T; 3]; 3], s: T) -> T {
    let two = T::from_f64(2.0);
    let c = n[1][1];
    let hx = (n[1][2] - n[1][0]) / (two * s);
    let hz = (n[2][1] - n[0][1]) / (two * s);
    let hxx = (n[1][2] - two * c + n[1][0]) / (s * s);
    let hzz = (n[2][1] - two * c + n[0][1]) / (s * s);
    let hxz = (n[2][2] - n[2][0] - n[0][2] + n[0][0]) / (T::from_f64(4.0) * s * s);
    let g2 = T::ONE + hx * hx + hz * hz;
    let num = (T::ONE + hz * hz) * hxx - two * hx * hz * hxz + (T::ONE + hx * hx) * hzz;
    num / (two * g2 * g2.sqrt())
}

/// The 3×3 neighbourhood of heights (world units, `h = −d·depth_scale`) around (x, z), where
/// a neighbour outside the image or without fluid takes the centre's value (zero gradient
/// across a fluid edge).
#[inline]
pub fn height_neighbourhood(
    dims: Dims,
    depth: &[f32],
    x: u32,
    z: u32,
    depth_scale: f32,
) -> [[f32; 3]; 3] {
    let i = dims.index(x, z);
    let c = depth[i];
    let mut n = [[0.0f32; 3]; 3];
    let w = dims.width as usize;
    if x > 0 && z > 0 && x + 1 < dims.width && z + 1 < dims.height {
        // Interior: three contiguous triples, no bounds logic per neighbour.
        let base = i - w - 1;
        for (dz, row) in n.iter_mut().enumerate() {
            let src = &depth[base + dz * w..base + dz * w + 3];
            for (v, &nd) in row.iter_mut().zip(src) {
                let d = if is_fluid(nd) { nd } else { c };
                // Relative to the centre: curvature only needs differences, and this
                // keeps depths of 1e6 world units from swamping the rounding.
                *v = -(d - c) * depth_scale;
            }
        }
        return n;
    }
    for (dz, row) in n.iter_mut().enumerate() {
        for (dx, v) in row.iter_mut().enumerate() {
            let xx = x as i64 + dx as i64 - 1;
            let zz = z as i64 + dz as i64 - 1;
            let mut d = c;
            if xx >= 0 && zz >= 0 && (xx as u32) < dims.width && (zz as u32) < dims.height {
                let nd = depth[dims.index(xx as u32, zz as u32)];
                if is_fluid(nd) {
                    d = nd;
                }
            }
            *v = -(d - c) * depth_scale;
        }
    }
    n
}

/// x2: |mean curvature| in units of 1/d_p.
#[inline]
pub fn x2_curvature<T: Real>(n: &[[T; 3]; 3], pixel_size: T, particle_diameter: T) -> T {
    clamp_feature(mean_curvature(n, pixel_size).abs() * particle_diameter)
}

/// x3: `|v − v_prev| / v_ref` where both frames have a velocity, else 0.
#[inline]
pub fn x3_velocity_change<T: Real>(v: [T; 4], prev: [T; 4], inv_v_ref: T) -> T {
    if !(v[3] > T::ZERO && prev[3] > T::ZERO) {
        return T::ZERO;
    }
    let dx = v[0] - prev[0];
    let dy = v[1] - prev[1];
    let dz = v[2] - prev[2];
    clamp_feature((dx * dx + dy * dy + dz * dz).sqrt() * inv_v_ref)
}

/// All surface features of pixel (x, z): `[x1, x2, x3, valid]`. `q` are the guided-filter
/// outputs at the three radii; `vel`/`prev_vel` are 4-channel velocity buffers or `None`
/// (then x3 = 0: the velocity stage is not run).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn surface_features_at(
    dims: Dims,
    x: u32,
    z: u32,
    depth: &[f32],
    q: [&[f32]; 3],
    vel: Option<&[f32]>,
    prev_vel: Option<&[f32]>,
    s: &FeatureScales,
) -> [f32; 4] {
    let i = dims.index(x, z);
    let d = depth[i];
    if !is_fluid(d) {
        return [0.0; 4];
    }
    let detail = crate::guided::multiscale_detail(d, [q[0][i], q[1][i], q[2][i]]);
    let x1 = x1_detail(detail, s.depth_scale, s.particle_diameter);
    // The curvature is taken on the finest guided-filter output q_2 rather than on the raw
    // depth: at one pixel per d_p or finer, the raw buffer's sphere caps and sampling
    // gaps have curvatures of order 1/d_p everywhere, even on still water; q_2 keeps the
    // edges (a = σ²/(σ²+ε) ≈ 1 across them) and removes that noise.
    let n = height_neighbourhood(dims, q[0], x, z, s.depth_scale);
    let x2 = x2_curvature(&n, s.pixel_size, s.particle_diameter);
    let x3 = match (vel, prev_vel) {
        (Some(v), Some(p)) => {
            let j = 4 * i;
            x3_velocity_change(
                [v[j], v[j + 1], v[j + 2], v[j + 3]],
                [p[j], p[j + 1], p[j + 2], p[j + 3]],
                s.inv_v_ref,
            )
        }
        _ => 0.0,
    };
    [x1, x2, x3, 1.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_and_planar_surfaces_have_zero_curvature() {
        let flat = [[0.0f64; 3]; 3];
        assert_eq!(mean_curvature(&flat, 0.1), 0.0);
        // A tilted plane h = 2x + 3z.
        let mut p = [[0.0f64; 3]; 3];
        for (z, row) in p.iter_mut().enumerate() {
            for (x, v) in row.iter_mut().enumerate() {
                *v = 2.0 * x as f64 + 3.0 * z as f64;
            }
        }
        assert!(mean_curvature(&p, 1.0).abs() < 1e-12);
    }

    #[test]
    fn sphere_cap_has_curvature_one_over_radius() {
        // h = sqrt(R² − x² − z²) sampled finely near the top: mean curvature −1/R.
        let r = 2.0f64;
        let s = 1e-3;
        let mut n = [[0.0; 3]; 3];
        for (z, row) in n.iter_mut().enumerate() {
            for (x, v) in row.iter_mut().enumerate() {
                let (px, pz) = ((x as f64 - 1.0) * s, (z as f64 - 1.0) * s);
                *v = (r * r - px * px - pz * pz).sqrt();
            }
        }
        let k = mean_curvature(&n, s);
        assert!((k + 1.0 / r).abs() < 1e-5, "{k}");
    }

    #[test]
    fn velocity_change_needs_both_frames() {
        let a = [1.0f32, 0.0, 0.0, 1.0];
        let b = [0.0f32, 0.0, 0.0, 1.0];
        assert_eq!(x3_velocity_change(a, b, 2.0), 2.0);
        assert_eq!(x3_velocity_change(a, [0.0; 4], 2.0), 0.0);
        let huge = [1e30f32, 0.0, 0.0, 1.0];
        assert_eq!(x3_velocity_change(huge, b, 1.0), FEATURE_MAX);
    }
}
