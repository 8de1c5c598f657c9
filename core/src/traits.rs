//! The kernel traits: small, one per domain, joined by [`Backend`] and its associated buffer
//! type so that a GPU backend chains stages without reading back.
//!
//! ## Conventions every implementation follows
//! * A buffer is a flat array of `f32`. Images are row-major ([`Dims`]); multi-channel
//!   images interleave their channels (velocity and features: 4 per pixel).
//! * Depth buffers hold normalised depth, [`crate::EMPTY`] where there is no fluid.
//! * Each method maps the per-pixel function of the core named in its docs over the
//!   pixels; reductions use the order of [`crate::reduce`].
//! * No method panics on data: wrong lengths give an error of kind
//!   [`crate::ErrorKind::Shape`], bad parameters [`crate::ErrorKind::InvalidParameter`].
//!
//! ## For implementors
//! The CPU backend (`spindrift-cpu`) is the reference implementation of each method; the
//! conformance crate compares any other backend with it and with [`crate::reference`].

use crate::error::{CoreError, Error};
use crate::image::Dims;
use crate::level::LevelScales;
use crate::params::AnalysisParams;
use crate::regression::{
    solve, Moments, RegressionKernels, RegressionState, SolveReport, Theta, YUpdate,
};
use crate::surface::FeatureScales;

/// Buffers: allocation and transfers. Every other trait builds on this one.
pub trait Backend {
    /// The backend's error type.
    type Error: Error + From<CoreError>;
    /// A device buffer of `f32`.
    type Buffer;
    /// A human-readable name (the adapter's name for a GPU).
    fn name(&self) -> &str;
    /// A zero-filled buffer of `len` floats.
    fn alloc(&self, len: usize) -> Result<Self::Buffer, Self::Error>;
    /// Number of floats in a buffer.
    fn len(&self, buf: &Self::Buffer) -> usize;
    /// Copies host data into a buffer of the same length.
    fn upload(&self, dst: &mut Self::Buffer, src: &[f32]) -> Result<(), Self::Error>;
    /// Copies a buffer into host memory of the same length (waits for pending work).
    fn download(&self, src: &Self::Buffer, dst: &mut [f32]) -> Result<(), Self::Error>;
    /// Copies one buffer into another of the same length.
    fn copy(&self, src: &Self::Buffer, dst: &mut Self::Buffer) -> Result<(), Self::Error>;
    /// Sets every element to `value`.
    fn fill(&self, dst: &mut Self::Buffer, value: f32) -> Result<(), Self::Error>;
    /// A buffer holding `host`, the vector consumed: an allocation and an upload by
    /// default; a backend whose buffers are host vectors takes the vector itself (no copy).
    #[cfg(feature = "alloc")]
    fn host_buffer(&self, host: alloc::vec::Vec<f32>) -> Result<Self::Buffer, Self::Error> {
        let mut b = self.alloc(host.len())?;
        self.upload(&mut b, &host)?;
        Ok(b)
    }
    /// The buffer's contents in host memory, the buffer consumed: a download into a new
    /// vector by default; a backend whose buffers are host vectors returns the buffer
    /// itself (no copy).
    #[cfg(feature = "alloc")]
    fn take_host(&self, buf: Self::Buffer) -> Result<alloc::vec::Vec<f32>, Self::Error> {
        let mut v = alloc::vec![0.0; self.len(&buf)];
        self.download(&buf, &mut v)?;
        Ok(v)
    }
}

/// Per-pixel image stages of the space and level analyses.
pub trait ImageStages: Backend {
    /// Guided filter with guidance = input (eq. 4–8, [`crate::guided`]): `out` = q,
    /// [`crate::EMPTY`] where `input` has no fluid. Box sums: cost independent of `radius`.
    fn guided_filter(
        &self,
        dims: Dims,
        input: &Self::Buffer,
        radius: u32,
        eps: f32,
        out: &mut Self::Buffer,
    ) -> Result<(), Self::Error>;

    /// Surface features ([`crate::surface::surface_features_at`]) into a 4-channel buffer.
    /// `velocity` is `(current, previous)` 4-channel velocity buffers, or `None` to skip x3.
    #[allow(clippy::too_many_arguments)]
    fn surface_features(
        &self,
        dims: Dims,
        depth: &Self::Buffer,
        q: [&Self::Buffer; 3],
        velocity: Option<(&Self::Buffer, &Self::Buffer)>,
        scales: &FeatureScales,
        out: &mut Self::Buffer,
    ) -> Result<(), Self::Error>;

    /// Level features of layer `layer ≥ 1` ([`crate::level::level_features_at`]) from all
    /// layers' depth and (optionally) velocity buffers, into a 4-channel buffer.
    fn level_features(
        &self,
        dims: Dims,
        layer: usize,
        depths: &[&Self::Buffer],
        velocities: Option<&[&Self::Buffer]>,
        scales: &LevelScales,
        out: &mut Self::Buffer,
    ) -> Result<(), Self::Error>;

    /// The final criterion of a layer ([`crate::level::blend`]); `level` is `(y2, level
    /// features)` or `None` for the surface layer.
    fn blend(
        &self,
        dims: Dims,
        layer: usize,
        y1: &Self::Buffer,
        level: Option<(&Self::Buffer, &Self::Buffer)>,
        omega: [f32; 2],
        out: &mut Self::Buffer,
    ) -> Result<(), Self::Error>;
}

/// The two kernels of the logistic regression, and the schedule over them.
pub trait Regression: Backend {
    /// Class-split moments ([`crate::regression::moment_term`]) summed in the fixed order.
    fn logistic_moments(
        &self,
        dims: Dims,
        features: &Self::Buffer,
        y: &Self::Buffer,
        theta: &Theta<f32>,
        intercept: bool,
        hessian: bool,
    ) -> Result<Moments<f32>, Self::Error>;

    /// Updates `y` in place ([`crate::regression::update_y_pixel`]) and returns the largest
    /// |Δy| (a max-reduction: exact in any order).
    #[allow(clippy::too_many_arguments)]
    fn update_y(
        &self,
        dims: Dims,
        features: &Self::Buffer,
        y_prev: &Self::Buffer,
        theta: &Theta<f32>,
        intercept: bool,
        step: YUpdate<f32>,
        y: &mut Self::Buffer,
    ) -> Result<f32, Self::Error>;

    /// One frame's solve: y starts from `y_prev` (the previous frame), θ from `state`.
    /// The default runs [`crate::regression::solve`] on the host over the two kernels; a GPU
    /// backend may override it with an on-device loop that gives the same result.
    fn regress(
        &self,
        dims: Dims,
        features: &Self::Buffer,
        y_prev: &Self::Buffer,
        y: &mut Self::Buffer,
        state: &mut RegressionState,
        params: &AnalysisParams,
    ) -> Result<SolveReport, Self::Error>
    where
        Self: Sized,
    {
        self.copy(y_prev, y)?;
        let mut k = BoundKernels::new(self, dims, features, y_prev, y, params.solver.intercept);
        solve(&mut k, state, params)
    }
}

/// A full analysis backend.
pub trait AnalysisBackend: ImageStages + Regression {}
impl<T: ImageStages + Regression> AnalysisBackend for T {}

/// The regression kernels of a backend bound to one layer's buffers: what
/// [`crate::regression::solve`] and [`crate::regression::fit_theta`] drive.
pub struct BoundKernels<'a, B: Backend> {
    b: &'a B,
    dims: Dims,
    features: &'a B::Buffer,
    y_prev: &'a B::Buffer,
    y: &'a mut B::Buffer,
    intercept: bool,
}

impl<'a, B: Backend> BoundKernels<'a, B> {
    /// Binds features, the previous frame's y and the iterate y.
    pub fn new(
        b: &'a B,
        dims: Dims,
        features: &'a B::Buffer,
        y_prev: &'a B::Buffer,
        y: &'a mut B::Buffer,
        intercept: bool,
    ) -> Self {
        Self {
            b,
            dims,
            features,
            y_prev,
            y,
            intercept,
        }
    }
}

fn theta32(t: &[f64; 4]) -> Theta<f32> {
    [t[0] as f32, t[1] as f32, t[2] as f32, t[3] as f32]
}

impl<B: Regression> RegressionKernels for BoundKernels<'_, B> {
    type Error = B::Error;
    fn moments(&mut self, theta: &[f64; 4], hessian: bool) -> Result<Moments<f64>, B::Error> {
        let m = self.b.logistic_moments(
            self.dims,
            self.features,
            self.y,
            &theta32(theta),
            self.intercept,
            hessian,
        )?;
        Ok(m.to_f64())
    }
    fn update_y(&mut self, theta: &[f64; 4], step: YUpdate<f64>) -> Result<f64, B::Error> {
        let step = step.to_f32();
        let d = self.b.update_y(
            self.dims,
            self.features,
            self.y_prev,
            &theta32(theta),
            self.intercept,
            step,
            self.y,
        )?;
        Ok(d as f64)
    }
}
