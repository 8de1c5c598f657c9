//! Shared by the device tests: the particle sets of `render/tests/common` (copied), the
//! GPU renderer or a skip, and the image comparison.
#![allow(dead_code)]

use glam::Vec3;
use image::RgbImage;
use spindrift_render::{Camera, Look};
use spindrift_render_wgpu::{GpuRenderError, GpuRenderer};

/// The GPU renderer, or `None` (with a note) where there is no adapter outside CI; under
/// `CI=true` a missing adapter fails the test.
pub fn gpu(cam: Camera, look: Look) -> Option<GpuRenderer> {
    match GpuRenderer::new(cam, look) {
        Ok(r) => Some(r),
        Err(e) if e.is_no_adapter() && std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("GPU renderer: {e}"),
    }
}

/// Whether `e` is a missing adapter to skip on (outside CI).
pub fn skip(e: &GpuRenderError) -> bool {
    e.is_no_adapter() && std::env::var("CI").as_deref() != Ok("true")
}

/// PSNR (dB, over the RGB bytes) and the largest absolute byte difference.
pub fn psnr(a: &RgbImage, b: &RgbImage) -> (f64, u8) {
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut se, mut max) = (0.0f64, 0u8);
    for (x, y) in a.as_raw().iter().zip(b.as_raw()) {
        let d = x.abs_diff(*y);
        max = max.max(d);
        se += (d as f64).powi(2);
    }
    let mse = se / a.as_raw().len() as f64;
    let p = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    (p, max)
}

/// Particles on a cubic lattice of spacing `h` inside the ball `|p − c| ≤ r0`, and their
/// volume-equivalent diameter `(6/π·h³)^⅓`.
pub fn ball(c: Vec3, r0: f32, h: f32) -> (Vec<[f32; 3]>, f32) {
    let n = (r0 / h).ceil() as i32;
    let mut v = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let p = Vec3::new(i as f32, j as f32, k as f32) * h;
                if p.length() <= r0 {
                    v.push((c + p).to_array());
                }
            }
        }
    }
    (v, (6.0 / std::f32::consts::PI * h * h * h).cbrt())
}

/// A box of particles `[lo, hi]` at spacing `h` (cell centres), with a deterministic
/// jitter of ±`jitter`·h.
pub fn slab(lo: Vec3, hi: Vec3, h: f32, jitter: f32) -> (Vec<[f32; 3]>, f32) {
    let n = ((hi - lo) / h).floor();
    let mut v = Vec::new();
    let mut s = 0x9E37_79B9u32;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        (s as f32 / u32::MAX as f32) * 2.0 - 1.0
    };
    for i in 0..n.x as i32 {
        for j in 0..n.y as i32 {
            for k in 0..n.z as i32 {
                let p = lo + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * h;
                let d = Vec3::new(rnd(), rnd(), rnd()) * jitter * h;
                v.push((p + d).to_array());
            }
        }
    }
    (v, (6.0 / std::f32::consts::PI * h * h * h).cbrt())
}

/// A deterministic pseudo-random sequence in [0, 1] (the benchmarks' xorshift).
pub fn rng(seed: u32) -> impl FnMut() -> f32 {
    let mut s = seed.max(1);
    move || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s as f32 / u32::MAX as f32
    }
}

/// Boundary pixels of `mask`: inside, with a 4-neighbour outside.
pub fn boundary(mask: &[bool], w: usize, h: usize) -> Vec<(usize, usize)> {
    let mut b = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            if mask[y * w + x]
                && (!mask[y * w + x - 1]
                    || !mask[y * w + x + 1]
                    || !mask[(y - 1) * w + x]
                    || !mask[(y + 1) * w + x])
            {
                b.push((x, y));
            }
        }
    }
    b
}
