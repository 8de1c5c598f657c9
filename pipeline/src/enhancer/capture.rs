//! Where the depth capture and peeling of a frame run: one driver, [`BackendCapture`], over
//! the [`Capture`] trait of a backend — [`CpuCapture`] (the CPU backend, whatever the
//! enhancer's) or, with the `wgpu` feature, [`WgpuCapture`] (see the [`crate::enhancer`]
//! docs). The backends differ in their `Capture::capture_frame`, not in this loop.

use crate::Error;
use spindrift_core::capture::{Capture, CaptureParams};
use spindrift_cpu::capture::{CaptureTimings, LayerCapture};
use spindrift_cpu::CpuBackend;
use std::time::Instant;

/// Where the depth capture and peeling of a frame run (see the module docs).
pub trait FrameCapture<B>: Send {
    /// Captures `layers` (#D) layers of the particles, peeling with λ = `lambda` between
    /// them (`Capture::capture_frame`); `backend` is the enhancer's.
    fn capture_frame(
        &mut self,
        backend: &B,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings), Error>;
}

/// The capture of a frame on a backend `C`: the particles uploaded, one
/// `Capture::capture_frame` (every layer and peel), the layers read back in the host
/// convention of [`LayerCapture`] (+∞ depth and zero velocity where no fluid; the trait's
/// buffers hold the finite sentinel `EMPTY`). The device buffers are kept between frames
/// while the sizes stay; `keep_buffers(false)` frees them after each frame instead (the
/// CPU's default: there a buffer is host memory, and an upload a copy).
pub struct BackendCapture<C: Capture> {
    bufs: Option<Buffers<C>>,
    keep: bool,
}

struct Buffers<C: Capture> {
    particles: usize,
    pixels: usize,
    positions: C::Buffer,
    velocities: C::Buffer,
    active: C::Buffer,
    depths: Vec<C::Buffer>,
    velocity: Vec<C::Buffer>,
}

impl<C: Capture> std::fmt::Debug for BackendCapture<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sizes = self
            .bufs
            .as_ref()
            .map(|b| (b.particles, b.pixels, b.depths.len()));
        f.debug_struct("BackendCapture")
            .field("buffers (particles, pixels, layers)", &sizes)
            .field("keep", &self.keep)
            .finish()
    }
}

impl<C: Capture> BackendCapture<C>
where
    C::Error: std::error::Error + Send + Sync + 'static,
{
    /// A capture that keeps its buffers between frames when `keep`.
    pub fn new(keep: bool) -> Self {
        Self { bufs: None, keep }
    }

    /// Keeps the device buffers between frames (`true`) or frees them after each.
    pub fn keep_buffers(mut self, keep: bool) -> Self {
        self.keep = keep;
        self
    }

    /// One frame on `c` (see the type's docs); the timings hold the whole call in
    /// `capture` (the peels are inside the one trait call).
    pub fn run(
        &mut self,
        c: &C,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings), Error> {
        let clock = Instant::now();
        let n = pos.len().min(vel.len());
        let npx = params.dims().len();
        let fits = self
            .bufs
            .as_ref()
            .is_some_and(|b| b.particles == n && b.pixels == npx && b.depths.len() == layers);
        if !fits {
            self.bufs = None;
            let alloc = |len| c.alloc(len).map_err(Error::backend);
            self.bufs = Some(Buffers {
                particles: n,
                pixels: npx,
                positions: alloc(3 * n)?,
                velocities: alloc(3 * n)?,
                active: alloc(n)?,
                depths: (0..layers).map(|_| alloc(npx)).collect::<Result<_, _>>()?,
                velocity: (0..layers)
                    .map(|_| alloc(3 * npx))
                    .collect::<Result<_, _>>()?,
            });
        }
        let b = self
            .bufs
            .as_mut()
            .ok_or_else(|| Error::Usage("capture buffers missing".into()))?;
        let e = Error::backend;
        c.upload(&mut b.positions, bytemuck::cast_slice(&pos[..n]))
            .map_err(e)?;
        c.upload(&mut b.velocities, bytemuck::cast_slice(&vel[..n]))
            .map_err(e)?;
        c.fill(&mut b.active, 1.0).map_err(e)?;
        let mut peeled = vec![0usize; layers];
        c.capture_frame(
            params,
            &b.positions,
            &b.velocities,
            lambda,
            &mut b.active,
            &mut b.depths,
            &mut b.velocity,
            &mut peeled,
        )
        .map_err(e)?;
        if !self.keep {
            // The particles' copies go before the layers are read back: a lower peak.
            b.positions = c.alloc(0).map_err(e)?;
            b.velocities = c.alloc(0).map_err(e)?;
            b.active = c.alloc(0).map_err(e)?;
        }
        // Kept buffers are read back; the others are handed over (no copy where they are
        // host memory).
        let (depths, velocity) = if self.keep {
            let down = |x: &C::Buffer| {
                let mut h = vec![0.0; c.len(x)];
                c.download(x, &mut h).map(|_| h)
            };
            let d = b.depths.iter().map(down).collect::<Result<Vec<_>, _>>();
            let v = b.velocity.iter().map(down).collect::<Result<Vec<_>, _>>();
            (d.map_err(e)?, v.map_err(e)?)
        } else {
            let into = |x: C::Buffer| c.take_host(x);
            let d = std::mem::take(&mut b.depths).into_iter().map(into);
            let v = std::mem::take(&mut b.velocity).into_iter().map(into);
            (
                d.collect::<Result<Vec<_>, _>>().map_err(e)?,
                v.collect::<Result<Vec<_>, _>>().map_err(e)?,
            )
        };
        let mut out = Vec::with_capacity(layers);
        let mut active = n;
        for ((depth, velocity), k) in depths.into_iter().zip(velocity).zip(&peeled) {
            let mut layer = LayerCapture {
                depth,
                velocity,
                particles: active,
            };
            for (d, v) in layer
                .depth
                .iter_mut()
                .zip(layer.velocity.chunks_exact_mut(3))
            {
                if !spindrift_core::is_fluid(*d) {
                    *d = f32::INFINITY;
                    v.fill(0.0);
                }
            }
            active -= (*k).min(active);
            out.push(layer);
        }
        if !self.keep {
            self.bufs = None;
        }
        let t = CaptureTimings {
            capture: clock.elapsed().as_secs_f64(),
            peel: 0.0,
        };
        Ok((out, t))
    }
}

/// The capture on the CPU backend, whatever the enhancer's backend (buffers freed after
/// each frame).
pub type CpuCapture = BackendCapture<CpuBackend>;

impl Default for CpuCapture {
    fn default() -> Self {
        Self::new(false)
    }
}

impl<B> FrameCapture<B> for CpuCapture {
    fn capture_frame(
        &mut self,
        _backend: &B,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings), Error> {
        self.run(&CpuBackend::new(), params, pos, vel, layers, lambda)
    }
}

/// The capture on the GPU (all layers and peels in one submission, one read-back of the
/// peel counts, then the layers read back for the analysis' upload, the files and the
/// diffuse stage); buffers kept between frames.
#[cfg(feature = "wgpu")]
pub type WgpuCapture = BackendCapture<spindrift_wgpu::WgpuBackend>;

#[cfg(feature = "wgpu")]
impl Default for WgpuCapture {
    fn default() -> Self {
        Self::new(true)
    }
}

#[cfg(feature = "wgpu")]
impl FrameCapture<spindrift_wgpu::WgpuBackend> for WgpuCapture {
    fn capture_frame(
        &mut self,
        g: &spindrift_wgpu::WgpuBackend,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings), Error> {
        self.run(g, params, pos, vel, layers, lambda)
    }
}
