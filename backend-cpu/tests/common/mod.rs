//! Synthetic depth sequences shared by the analysis tests.
#![allow(dead_code)]

use spindrift_core::rng::{uniform, Counter};
use spindrift_core::Dims;

/// d_p of the synthetic scenes (m).
pub const DP: f32 = 0.01;
/// Mean water depth below the camera (m).
pub const DEPTH: f32 = 0.5;

/// Uniform noise in [-1, 1).
pub fn noise(seed: u32, frame: u32, node: u32, index: u32) -> f32 {
    2.0 * uniform(Counter {
        seed,
        frame,
        node,
        index,
    }) - 1.0
}

/// A tank at rest: flat depth plus noise at `rel`·d_p, velocity noise at `rel`·v_ref.
pub fn calm_frame(dims: Dims, frame: u32, rel: f32) -> (Vec<f32>, Vec<f32>) {
    let n = dims.len();
    let vref = (9.81 * DP).sqrt();
    let d = (0..n)
        .map(|i| DEPTH + rel * DP * noise(1, frame, i as u32, 0))
        .collect();
    let v = (0..3 * n)
        .map(|i| rel * vref * noise(2, frame, i as u32, 0))
        .collect();
    (d, v)
}

/// True inside the splash disc.
pub fn in_splash(dims: Dims, i: usize) -> bool {
    let (x, z) = (
        (i % dims.width as usize) as f32,
        (i / dims.width as usize) as f32,
    );
    let (cx, cz) = (dims.width as f32 * 0.5, dims.height as f32 * 0.5);
    let r = dims.height as f32 * 0.2;
    (x - cx).powi(2) + (z - cz).powi(2) < r * r
}

/// A calm frame with a breaking bump: inside the disc the surface rises by up to 5 d_p,
/// with ripples of amplitude 1.5 d_p at a 3-pixel wavelength, and the velocity jumps to a
/// new random vector of about 2 m/s (≈ 6 v_ref) every frame.
pub fn splash_frame(dims: Dims, frame: u32) -> (Vec<f32>, Vec<f32>) {
    let (mut d, mut v) = calm_frame(dims, frame, 0.01);
    let w = dims.width as usize;
    for i in 0..dims.len() {
        if !in_splash(dims, i) {
            continue;
        }
        let (x, z) = ((i % w) as f32, (i / w) as f32);
        let ripple = 1.5 * DP * ((x * 2.1 + frame as f32).sin() * (z * 2.1).cos());
        d[i] -= 5.0 * DP * 0.5 + ripple;
        for c in 0..3 {
            v[3 * i + c] = 2.0 * noise(3, frame, i as u32, c as u32);
        }
    }
    (d, v)
}
