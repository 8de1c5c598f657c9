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
/// buffers hold the finite sentinel `EMPTY`). Two policies ([`Self::new`]): the particle
/// buffers are kept between frames while the count stays (or freed after each frame), and
/// the layer buffers are kept and read back (a device's) or handed over as the frame's
/// host layers (a host backend's: no copy, new buffers next frame).
pub struct BackendCapture<C: Capture> {
    particles: Option<(usize, [C::Buffer; 3])>,
    layers: Vec<(C::Buffer, C::Buffer)>,
    keep_particles: bool,
    keep_layers: bool,
}

impl<C: Capture> std::fmt::Debug for BackendCapture<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BackendCapture")
            .field("particles", &self.particles.as_ref().map(|p| p.0))
            .field("layers", &self.layers.len())
            .field("keep_particles", &self.keep_particles)
            .field("keep_layers", &self.keep_layers)
            .finish()
    }
}

impl<C: Capture> BackendCapture<C>
where
    C::Error: std::error::Error + Send + Sync + 'static,
{
    /// A capture with the two buffer policies (see the type's docs).
    pub fn new(keep_particles: bool, keep_layers: bool) -> Self {
        Self {
            particles: None,
            layers: Vec::new(),
            keep_particles,
            keep_layers,
        }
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
        let e = Error::backend;
        let n = pos.len().min(vel.len());
        let npx = params.dims().len();
        let (x, v): (&[f32], &[f32]) = (
            bytemuck::cast_slice(&pos[..n]),
            bytemuck::cast_slice(&vel[..n]),
        );
        let [xb, vb, mut ab] = match self.particles.take() {
            Some((k, mut bufs)) if k == n => {
                c.upload(&mut bufs[0], x).map_err(e)?;
                c.upload(&mut bufs[1], v).map_err(e)?;
                c.fill(&mut bufs[2], 1.0).map_err(e)?;
                bufs
            }
            // New buffers from host vectors: one pass each (no zeroing, then a copy).
            _ => [
                c.host_buffer(x.to_vec()).map_err(e)?,
                c.host_buffer(v.to_vec()).map_err(e)?,
                c.host_buffer(vec![1.0; n]).map_err(e)?,
            ],
        };
        if self.layers.len() != layers || self.layers.first().is_some_and(|l| c.len(&l.0) != npx) {
            self.layers = (0..layers)
                .map(|_| Ok((c.alloc(npx)?, c.alloc(3 * npx)?)))
                .collect::<Result<_, C::Error>>()
                .map_err(e)?;
        }
        let (mut ds, mut vs): (Vec<_>, Vec<_>) =
            std::mem::take(&mut self.layers).into_iter().unzip();
        let mut peeled = vec![0usize; layers];
        c.capture_frame(
            params,
            &xb,
            &vb,
            lambda,
            &mut ab,
            &mut ds,
            &mut vs,
            &mut peeled,
        )
        .map_err(e)?;
        if self.keep_particles {
            self.particles = Some((n, [xb, vb, ab]));
        } else {
            // The particles' copies go before the layers are read back: a lower peak.
            drop((xb, vb, ab));
        }
        // Kept layer buffers are read back; the others are handed over (no copy where
        // they are host memory).
        let mut host = Vec::with_capacity(layers);
        if self.keep_layers {
            for (d, w) in ds.iter().zip(&vs) {
                let (mut hd, mut hv) = (vec![0.0; c.len(d)], vec![0.0; c.len(w)]);
                c.download(d, &mut hd).map_err(e)?;
                c.download(w, &mut hv).map_err(e)?;
                host.push((hd, hv));
            }
            self.layers = ds.into_iter().zip(vs).collect();
        } else {
            for (d, w) in ds.into_iter().zip(vs) {
                host.push((c.take_host(d).map_err(e)?, c.take_host(w).map_err(e)?));
            }
        }
        let mut out = Vec::with_capacity(layers);
        let mut active = n;
        for ((depth, velocity), k) in host.into_iter().zip(&peeled) {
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
        let t = CaptureTimings {
            capture: clock.elapsed().as_secs_f64(),
            ..CaptureTimings::default()
        };
        Ok((out, t))
    }
}

/// The capture on the CPU backend, whatever the enhancer's backend: the particle buffers
/// kept (no allocation a frame), the layer buffers handed over as the frame's host layers.
pub type CpuCapture = BackendCapture<CpuBackend>;

impl Default for CpuCapture {
    fn default() -> Self {
        Self::new(true, false)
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
        Self::new(true, true)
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
