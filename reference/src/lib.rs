//! # spindrift-reference
//!
//! Float64 references that `spindrift_core::reference` does not have: level features, the
//! blend and the whole per-frame analysis ([`Analysis`]), written plainly from the formulas
//! in `core::level` and `core::analysis` (no code shared with the backends beyond the core's
//! generic per-pixel functions and `core::reference`). NaN marks a pixel without fluid.
//!
//! Two users, neither depending on the other: `spindrift report error-vs-time` (the
//! product) measures each solver setting against [`Analysis`], and the conformance suite
//! (`spindrift-conformance`, which re-exports this crate as `spindrift_conformance::reference`)
//! compares every backend with it. The product never depends on its test suite.
//!
//! ```
//! use spindrift_core::{AnalysisParams, Dims, SceneScales};
//! use spindrift_reference::Analysis;
//!
//! let dims = Dims::new(8, 6);
//! let scales = SceneScales::new(0.01, 0.01, 1.0);
//! let mut an = Analysis::new(dims, 1, AnalysisParams::default(), scales);
//! let ys = an.frame(&[(vec![0.5f32; dims.len()], None)]);
//! assert_eq!(ys[0].len(), dims.len());
//! ```
#![warn(missing_docs)]

use spindrift_core::image::{normalise_depth, Dims};
use spindrift_core::level::LevelScales;
use spindrift_core::params::{AnalysisParams, SceneScales};
use spindrift_core::reference::{fluid, guided_filter, regress, surface_features};
use spindrift_core::regression::RegressionState;
use spindrift_core::surface::FeatureScales;

fn clamp_feature(v: f64) -> f64 {
    spindrift_core::surface::clamp_feature(v)
}

/// Level features of layer `l ≥ 1` of one pixel: `depth[k]` normalised, `vel[k]` 4-channel.
/// The world depths are formed as the core forms them, `d·depth_scale` rounded to f32 (the
/// rounding of a product of two inputs belongs to the spec's float32 function, not to a
/// backend); every difference after that is float64.
pub fn level_features_at(l: usize, depth: &[f64], vel: &[[f64; 4]], s: &LevelScales) -> [f64; 4] {
    let n = depth.len();
    if l == 0 || l >= n || !fluid(depth[l]) || !fluid(depth[l - 1]) {
        return [0.0; 4];
    }
    let dp = s.particle_diameter as f64;
    let w = |k: usize| (depth[k] as f32 * s.depth_scale) as f64;
    let x1 = clamp_feature(((w(l) - w(l - 1)) - s.lambda as f64).abs() / dp);
    let has_next = l + 1 < n && fluid(depth[l + 1]);
    let g2d = if has_next {
        w(l + 1) - 2.0 * w(l) + w(l - 1) // eq. 13
    } else if l >= 2 && fluid(depth[l - 2]) {
        w(l) - 2.0 * w(l - 1) + w(l - 2) // backward form at the last layer
    } else {
        0.0
    };
    let x2 = clamp_feature(g2d.abs() / dp);
    let speed = |a: [f64; 4], b: [f64; 4]| {
        if a[3] > 0.0 && b[3] > 0.0 {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        } else {
            0.0
        }
    };
    let gv = if has_next && l + 1 < vel.len() {
        speed(vel[l + 1], vel[l - 1]) / 2.0 // eq. 14
    } else if l < vel.len() {
        speed(vel[l], vel[l - 1])
    } else {
        0.0
    };
    let x3 = clamp_feature(gv * s.inv_v_ref as f64);
    [x1, x2, x3, 1.0]
}

/// Level features of layer `l` for every pixel (4 floats per pixel).
pub fn level_features(
    dims: Dims,
    l: usize,
    depths: &[Vec<f64>],
    velocities: Option<&[Vec<f64>]>,
    s: &LevelScales,
) -> Vec<f64> {
    let n = dims.len();
    let mut out = vec![0.0; 4 * n];
    for i in 0..n {
        let d: Vec<f64> = depths.iter().map(|layer| layer[i]).collect();
        let v: Vec<[f64; 4]> = velocities
            .map(|vs| {
                vs.iter()
                    .map(|layer| {
                        [
                            layer[4 * i],
                            layer[4 * i + 1],
                            layer[4 * i + 2],
                            layer[4 * i + 3],
                        ]
                    })
                    .collect()
            })
            .unwrap_or_default();
        out[4 * i..4 * i + 4].copy_from_slice(&level_features_at(l, &d, &v, s));
    }
    out
}

/// Per element of a surface-feature buffer, the scale its float32 rounding error is
/// proportional to (at least 1): for x2, the size of the mean curvature's terms
/// `((1 + h_z²)|h_xx| + 2|h_x h_z h_xz| + (1 + h_x²)|h_zz|) / (2 g^{3/2})·d_p`, which cancel
/// on a rough surface; 1 for x1, x3 and the valid flag (no cancellation beyond the inputs').
/// `depth` is the field the curvature is taken of (q_2, as in `core::surface`).
pub fn surface_feature_scales(dims: Dims, depth: &[f64], s: &FeatureScales) -> Vec<f64> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let mut out = vec![1.0; 4 * w * h];
    let ds = s.depth_scale as f64;
    let px = s.pixel_size as f64;
    for z in 0..h {
        for x in 0..w {
            let c = depth[z * w + x];
            if !fluid(c) {
                continue;
            }
            let at = |dx: i64, dz: i64| -> f64 {
                let (xx, zz) = (x as i64 + dx, z as i64 + dz);
                let mut d = c;
                if xx >= 0 && zz >= 0 && (xx as usize) < w && (zz as usize) < h {
                    let nd = depth[zz as usize * w + xx as usize];
                    if fluid(nd) {
                        d = nd;
                    }
                }
                -(d - c) * ds
            };
            let hx = (at(1, 0) - at(-1, 0)) / (2.0 * px);
            let hz = (at(0, 1) - at(0, -1)) / (2.0 * px);
            let hxx = (at(1, 0).abs() + at(-1, 0).abs()) / (px * px);
            let hzz = (at(0, 1).abs() + at(0, -1).abs()) / (px * px);
            let hxz = (at(1, 1).abs() + at(-1, 1).abs() + at(1, -1).abs() + at(-1, -1).abs())
                / (4.0 * px * px);
            let g2 = 1.0 + hx * hx + hz * hz;
            let terms = (1.0 + hz * hz) * hxx + 2.0 * (hx * hz).abs() * hxz + (1.0 + hx * hx) * hzz;
            let scale = terms / (2.0 * g2 * g2.sqrt()) * s.particle_diameter as f64;
            out[4 * (z * w + x) + 1] = scale.max(1.0);
        }
    }
    out
}

/// The final criterion of layer l at one pixel (core::level::blend).
pub fn blend(l: usize, y1: f64, y2: f64, level_valid: bool, omega: [f64; 2]) -> f64 {
    let y = if l == 0 || !level_valid {
        y1
    } else {
        omega[0] * y1 + omega[1] * y2
    };
    y.clamp(0.0, 1.0)
}

/// The per-layer state of the float64 analysis.
struct Layer {
    y1_prev: Vec<f64>,
    y2_prev: Vec<f64>,
    prev_vel: Option<Vec<f64>>,
    s1: RegressionState,
    s2: RegressionState,
}

/// The analysis of a frame sequence in float64, mirroring `core::analysis::Analyzer`:
/// returns y per frame per layer. Depths are normalised in f32 first, as the analyzer does
/// before anything reaches a backend.
pub struct Analysis {
    dims: Dims,
    params: AnalysisParams,
    scales: SceneScales,
    layers: Vec<Layer>,
}

impl Analysis {
    /// A fresh analysis of `n_layers` layers.
    pub fn new(dims: Dims, n_layers: usize, params: AnalysisParams, scales: SceneScales) -> Self {
        let n = dims.len();
        Self {
            dims,
            params,
            scales,
            layers: (0..n_layers)
                .map(|_| Layer {
                    y1_prev: vec![0.0; n],
                    y2_prev: vec![0.0; n],
                    prev_vel: None,
                    s1: RegressionState::new(&params.solver),
                    s2: RegressionState::new(&params.solver),
                })
                .collect(),
        }
    }

    /// One frame: per layer (world depth, optional 3-channel velocity). Returns y per layer.
    pub fn frame(&mut self, layers: &[(Vec<f32>, Option<Vec<f32>>)]) -> Vec<Vec<f64>> {
        let n = self.dims.len();
        let p = self.params;
        let nl = self.layers.len();
        let mut depths = Vec::with_capacity(nl);
        let mut vels = Vec::with_capacity(nl);
        for (world, v) in layers {
            let mut norm = vec![0.0f32; n];
            normalise_depth(world, self.scales.depth_scale, &mut norm);
            depths.push(norm.iter().map(|&d| d as f64).collect::<Vec<f64>>());
            vels.push(v.as_ref().map(|v| {
                let mut o = vec![0.0f64; 4 * n];
                for i in 0..n {
                    let ok =
                        world[i].is_finite() && v[3 * i..3 * i + 3].iter().all(|c| c.is_finite());
                    if ok {
                        for c in 0..3 {
                            o[4 * i + c] = v[3 * i + c] as f64;
                        }
                        o[4 * i + 3] = 1.0;
                    }
                }
                o
            }));
        }
        let fs = FeatureScales::from(&self.scales);
        let mut y1s = Vec::with_capacity(nl);
        // q_2 of every layer: what the level analysis differentiates (core::analysis).
        let mut smooth = Vec::with_capacity(nl);
        for l in 0..nl {
            // The backends' q is float32: round the reference's q the same way.
            let q: Vec<Vec<f64>> = p
                .radii
                .iter()
                .map(|&r| {
                    guided_filter(self.dims, &depths[l], r as usize, p.eps as f64)
                        .iter()
                        .map(|&v| if v.is_nan() { v } else { v as f32 as f64 })
                        .collect()
                })
                .collect();
            let layer = &mut self.layers[l];
            let velocity = match (&vels[l], &layer.prev_vel) {
                (Some(v), Some(pv)) => Some((v.as_slice(), pv.as_slice())),
                _ => None,
            };
            let f = surface_features(self.dims, &depths[l], [&q[0], &q[1], &q[2]], velocity, &fs);
            let (y1, _) = regress(&f, &layer.y1_prev, &mut layer.s1, &p);
            y1s.push(y1);
            smooth.push(q[0].clone());
        }
        let mut ys: Vec<Vec<f64>> = y1s
            .iter()
            .map(|y| y.iter().map(|v| v.clamp(0.0, 1.0)).collect())
            .collect();
        if nl > 1 {
            let ls = LevelScales {
                depth_scale: self.scales.depth_scale,
                particle_diameter: self.scales.particle_diameter,
                lambda: self.scales.lambda,
                inv_v_ref: 1.0 / self.scales.v_ref,
            };
            let all_vel: Option<Vec<Vec<f64>>> = vels.iter().cloned().collect();
            for l in 1..nl {
                let f = level_features(self.dims, l, &smooth, all_vel.as_deref(), &ls);
                let layer = &mut self.layers[l];
                let (y2, _) = regress(&f, &layer.y2_prev, &mut layer.s2, &p);
                for i in 0..n {
                    ys[l][i] = blend(
                        l,
                        y1s[l][i],
                        y2[i],
                        f[4 * i + 3] > 0.0,
                        [p.omega1 as f64, p.omega2 as f64],
                    );
                }
                layer.y2_prev = y2;
            }
        }
        for (l, layer) in self.layers.iter_mut().enumerate() {
            layer.y1_prev = y1s[l].clone();
            layer.prev_vel = vels[l].clone();
        }
        ys
    }
}
