//! # spindrift-cpu
//!
//! The CPU backend of spindrift: every kernel trait of `spindrift-core` implemented with
//! rayon, each method mapping the core's per-pixel function over the pixels. One file per
//! stage, named as in the core and the WGSL shaders.
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// Kernels index several buffers with one pixel index, as the WGSL twins do.
#![allow(clippy::needless_range_loop)]

pub mod advect;
pub mod bin;
mod boxsum;
pub mod capture;
pub mod classify;
pub mod compact;
pub mod diffuse;
pub mod flip;
pub mod guided;
mod level;
mod regression;
pub mod seeding;
mod simd;
mod surface;

use spindrift_core::error::check_len;
use spindrift_core::{CoreError, Error, ErrorKind};

/// The CPU backend. Cheap to create (nothing is allocated until a stage runs); its one
/// state is the capture stage's scratch (the cells of the particles, the velocity pass's
/// per-pixel arrays), kept and regrown between frames as the GPU's stages keep their
/// buffers, so that a frame's capture allocates no fresh pages (each would fault). A clone
/// starts with empty scratch.
#[derive(Debug, Default)]
pub struct CpuBackend {
    /// The scratch of [`Capture::capture_frame`](spindrift_core::capture::Capture): taken
    /// for a frame (a call that finds it taken uses scratch of its own).
    capture: std::sync::Mutex<capture::CaptureScratch>,
}

impl Clone for CpuBackend {
    fn clone(&self) -> Self {
        Self::new()
    }
}

impl CpuBackend {
    /// A backend on rayon's global thread pool.
    pub fn new() -> Self {
        Self::default()
    }

    /// Frees the capture stage's scratch (the next capture allocates it again).
    pub fn release_scratch(&self) {
        if let Ok(mut s) = self.capture.lock() {
            *s = capture::CaptureScratch::default();
        }
    }
}

/// Errors of the CPU backend: only the core's (shapes, parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct CpuError(pub CoreError);

impl core::fmt::Display for CpuError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.0.fmt(f)
    }
}
impl std::error::Error for CpuError {}
impl Error for CpuError {
    fn kind(&self) -> ErrorKind {
        self.0.kind()
    }
}
impl From<CoreError> for CpuError {
    fn from(e: CoreError) -> Self {
        Self(e)
    }
}

impl spindrift_core::traits::Backend for CpuBackend {
    type Error = CpuError;
    type Buffer = Vec<f32>;

    fn name(&self) -> &str {
        "cpu (rayon)"
    }
    fn alloc(&self, len: usize) -> Result<Vec<f32>, CpuError> {
        Ok(vec![0.0; len])
    }
    fn len(&self, buf: &Vec<f32>) -> usize {
        buf.len()
    }
    fn upload(&self, dst: &mut Vec<f32>, src: &[f32]) -> Result<(), CpuError> {
        check_len("upload", dst.len(), src.len())?;
        copy_floats(src, dst);
        Ok(())
    }
    fn download(&self, src: &Vec<f32>, dst: &mut [f32]) -> Result<(), CpuError> {
        check_len("download", src.len(), dst.len())?;
        copy_floats(src, dst);
        Ok(())
    }
    fn copy(&self, src: &Vec<f32>, dst: &mut Vec<f32>) -> Result<(), CpuError> {
        check_len("copy", src.len(), dst.len())?;
        copy_floats(src, dst);
        Ok(())
    }
    fn fill(&self, dst: &mut Vec<f32>, value: f32) -> Result<(), CpuError> {
        dst.fill(value);
        Ok(())
    }
    fn host_buffer(&self, host: Vec<f32>) -> Result<Vec<f32>, CpuError> {
        Ok(host)
    }
    fn take_host(&self, buf: Vec<f32>) -> Result<Vec<f32>, CpuError> {
        Ok(buf)
    }
}

/// Floats per rayon task of a buffer copy; shorter buffers are copied on the caller's thread.
const COPY_BLOCK: usize = 1 << 15;

/// `dst.copy_from_slice(src)` (same lengths), in parallel blocks for buffers large enough
/// that a second thread pays for itself (a feature buffer of 288×144 pixels is 650 KB).
fn copy_floats(src: &[f32], dst: &mut [f32]) {
    use rayon::prelude::*;
    if src.len() < 2 * COPY_BLOCK {
        dst.copy_from_slice(src);
        return;
    }
    dst.par_chunks_mut(COPY_BLOCK)
        .zip(src.par_chunks(COPY_BLOCK))
        .for_each(|(d, s)| d.copy_from_slice(s));
}

use spindrift_core::level::LevelScales;
use spindrift_core::regression::{Moments, Theta, YUpdate};
use spindrift_core::surface::FeatureScales;
use spindrift_core::traits::{ImageStages, Regression};
use spindrift_core::Dims;

impl ImageStages for CpuBackend {
    fn guided_filter(
        &self,
        dims: Dims,
        input: &Vec<f32>,
        radius: u32,
        eps: f32,
        out: &mut Vec<f32>,
    ) -> Result<(), CpuError> {
        guided::guided_filter(dims, input, radius, eps as f64, out)
    }

    fn surface_features(
        &self,
        dims: Dims,
        depth: &Vec<f32>,
        q: [&Vec<f32>; 3],
        velocity: Option<(&Vec<f32>, &Vec<f32>)>,
        scales: &FeatureScales,
        out: &mut Vec<f32>,
    ) -> Result<(), CpuError> {
        surface::surface_features(
            dims,
            depth,
            [q[0], q[1], q[2]],
            velocity.map(|(v, p)| (v.as_slice(), p.as_slice())),
            scales,
            out,
        )
    }

    fn level_features(
        &self,
        dims: Dims,
        layer: usize,
        depths: &[&Vec<f32>],
        velocities: Option<&[&Vec<f32>]>,
        scales: &LevelScales,
        out: &mut Vec<f32>,
    ) -> Result<(), CpuError> {
        let d: heapless::Vec<&[f32], 8> = depths.iter().map(|b| b.as_slice()).collect();
        let v: Option<heapless::Vec<&[f32], 8>> =
            velocities.map(|vs| vs.iter().map(|b| b.as_slice()).collect());
        level::level_features(dims, layer, &d, v.as_deref(), scales, out)
    }

    fn blend(
        &self,
        dims: Dims,
        layer: usize,
        y1: &Vec<f32>,
        level: Option<(&Vec<f32>, &Vec<f32>)>,
        omega: [f32; 2],
        out: &mut Vec<f32>,
    ) -> Result<(), CpuError> {
        level::blend(
            dims,
            layer,
            y1,
            level.map(|(a, b)| (a.as_slice(), b.as_slice())),
            omega,
            out,
        )
    }
}

impl Regression for CpuBackend {
    fn logistic_moments(
        &self,
        dims: Dims,
        features: &Vec<f32>,
        y: &Vec<f32>,
        theta: &Theta<f32>,
        intercept: bool,
        hessian: bool,
    ) -> Result<Moments<f32>, CpuError> {
        regression::logistic_moments(dims, features, y, theta, intercept, hessian)
    }

    fn update_y(
        &self,
        dims: Dims,
        features: &Vec<f32>,
        y_prev: &Vec<f32>,
        theta: &Theta<f32>,
        intercept: bool,
        step: YUpdate<f32>,
        y: &mut Vec<f32>,
    ) -> Result<f32, CpuError> {
        regression::update_y(dims, features, y_prev, theta, intercept, step, y)
    }
}
