//! Shared by the device tests: the particle sets of `render/tests/common` (included), the
//! GPU renderer or a skip, and the image comparison.
#![allow(dead_code)]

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

// The CPU tests' particle sets (`ball`, `slab`), one definition for both crates.
#[path = "../../../render/tests/common/mod.rs"]
mod cpu_sets;
#[allow(unused_imports)] // each test file uses a part
pub use cpu_sets::{ball, boundary, slab};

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
