//! Shared scene builders of the diffuse tests (included by each `diffuse_*.rs`).
#![allow(dead_code)]

use glam::Vec3;
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::Dims;
use spindrift_cpu::diffuse::*;

/// Particle diameter of the unit scene: 1/64 (a binary fraction, so scaled scenes are
/// exact multiples).
pub const DP: f32 = 1.0 / 64.0;

/// A uniform in [0, 1) from the core's counter rng.
pub fn rnd(seed: u32, i: u32, k: u32) -> f32 {
    uniform(Counter {
        seed,
        frame: 99,
        node: i,
        index: k,
    })
}

/// The unit scene scaled by `s`: a `w × h` projected grid of pixels of side d_p over the
/// domain [0, w·d_p]×[0, 0.5]×[0, h·d_p], camera at the top.
pub fn geometry(s: f32, w: u32, h: u32) -> SceneGeometry {
    SceneGeometry {
        domain: Aabb::new(Vec3::ZERO, Vec3::new(w as f32 * DP, 0.5, h as f32 * DP) * s),
        grid: ProjectedGrid {
            dims: Dims::new(w, h),
            origin_x: 0.0,
            origin_z: 0.0,
            pixel_size: DP * s,
            camera_y: 0.5 * s,
        },
        particle_diameter: DP * s,
        open: [false; 6],
    }
}

/// A lattice of fluid particles of spacing 1.5·d_p (8 per FLIP cell of side 3·d_p) filling
/// `[lo, hi]`, with velocity `v`.
pub fn lattice(lo: Vec3, hi: Vec3, v: Vec3) -> (Vec<Vec3>, Vec<Vec3>) {
    let s = 1.5 * DP;
    let n = ((hi - lo) / s).floor();
    let mut xs = Vec::new();
    for k in 0..n.z as u32 {
        for j in 0..n.y as u32 {
            for i in 0..n.x as u32 {
                xs.push(lo + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s);
            }
        }
    }
    let vs = vec![v; xs.len()];
    (xs, vs)
}

/// One layer of `n` pixels: constant depth, per-pixel criterion `y(i)`, velocity `v(i)`.
pub struct Layer {
    pub depth: Vec<f32>,
    pub vel: Vec<f32>,
    pub y: Vec<f32>,
}

impl Layer {
    pub fn new(n: usize, depth: f32, y: impl Fn(usize) -> f32, v: impl Fn(usize) -> Vec3) -> Self {
        Self {
            depth: vec![depth; n],
            vel: (0..n).flat_map(|i| v(i).to_array()).collect(),
            y: (0..n).map(y).collect(),
        }
    }
    pub fn view(&self) -> LayerView<'_> {
        LayerView {
            depth_world: &self.depth,
            velocity: &self.vel,
            y: &self.y,
        }
    }
    /// Lengths ×`s`, velocities ×`sv`.
    pub fn scaled(&self, s: f32, sv: f32) -> Self {
        Self {
            depth: self.depth.iter().map(|d| d * s).collect(),
            vel: self.vel.iter().map(|v| v * sv).collect(),
            y: self.y.clone(),
        }
    }
}

/// Every byte of every particle, for bit-exact comparisons.
pub fn words(sys: &DiffuseSystem) -> Vec<[u32; 8]> {
    sys.particles().iter().map(|p| p.to_words()).collect()
}

/// One step without solids.
pub fn step(
    sys: &mut DiffuseSystem,
    xs: &[Vec3],
    vs: &[Vec3],
    layers: &[LayerView<'_>],
    dt: f32,
) -> StepStats {
    sys.step(&StepInput {
        fluid_positions: xs,
        fluid_velocities: vs,
        layers,
        dt,
        collider: &NoSolids,
    })
    .expect("step")
}
