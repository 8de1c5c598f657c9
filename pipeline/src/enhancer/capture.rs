//! Where the depth capture and peeling of a frame run: [`CpuCapture`] or, with the `wgpu`
//! feature, [`WgpuCapture`] (see the [`crate::enhancer`] docs).

use crate::Error;
use spindrift_core::capture::CaptureParams;
use spindrift_cpu::capture::{capture_frame, CaptureScratch, CaptureTimings, LayerCapture};
#[cfg(feature = "wgpu")]
use std::time::Instant;

/// Where the depth capture and peeling of a frame run (see the module docs).
pub trait FrameCapture<B>: Send {
    /// Captures `layers` (#D) layers of the particles, peeling with λ = `lambda` between
    /// them, as `spindrift_cpu::capture::capture_frame` does; `backend` is the enhancer's.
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

/// The capture on the CPU (`spindrift_cpu::capture::capture_frame`), whatever the backend.
#[derive(Debug, Default)]
pub struct CpuCapture {
    scratch: CaptureScratch,
    active: Vec<bool>,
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
        Ok(capture_frame(
            params,
            pos,
            vel,
            layers,
            lambda,
            &mut self.scratch,
            &mut self.active,
        ))
    }
}

/// The capture on the GPU: `WgpuBackend::capture_frame` (all layers and peels in one
/// submission), then the layers read back for the analysis' upload, the files and the
/// diffuse stage. Device buffers are kept between frames while the sizes stay.
#[cfg(feature = "wgpu")]
#[derive(Debug, Default)]
pub struct WgpuCapture {
    bufs: Option<WgpuCaptureBuffers>,
}

#[cfg(feature = "wgpu")]
#[derive(Debug)]
struct WgpuCaptureBuffers {
    particles: usize,
    pixels: usize,
    positions: spindrift_wgpu::WgpuBuffer,
    velocities: spindrift_wgpu::WgpuBuffer,
    active: spindrift_wgpu::WgpuBuffer,
    depths: Vec<spindrift_wgpu::WgpuBuffer>,
    velocity: Vec<spindrift_wgpu::WgpuBuffer>,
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
        use spindrift_core::traits::Backend;
        let clock = Instant::now();
        let n = pos.len().min(vel.len());
        let npx = params.dims().len();
        let fits = self
            .bufs
            .as_ref()
            .is_some_and(|b| b.particles == n && b.pixels == npx && b.depths.len() == layers);
        if !fits {
            let alloc = |len| g.alloc(len);
            self.bufs = Some(WgpuCaptureBuffers {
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
        g.upload(&mut b.positions, bytemuck::cast_slice(&pos[..n]))?;
        g.upload(&mut b.velocities, bytemuck::cast_slice(&vel[..n]))?;
        g.fill(&mut b.active, 1.0)?;
        let peeled = g.capture_frame(
            params,
            &b.positions,
            &b.velocities,
            lambda,
            &mut b.active,
            &mut b.depths,
            &mut b.velocity,
        )?;
        let mut out = Vec::with_capacity(layers);
        let mut active = n;
        for l in 0..layers {
            let mut layer = LayerCapture {
                depth: vec![0.0; npx],
                velocity: vec![0.0; 3 * npx],
                particles: active,
            };
            g.download(&b.depths[l], &mut layer.depth)?;
            g.download(&b.velocity[l], &mut layer.velocity)?;
            // The host convention (`LayerCapture`): +∞ and zero velocity where no fluid; the
            // device writes the finite sentinel `EMPTY`.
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
            active -= peeled.get(l).copied().unwrap_or(0).min(active);
            out.push(layer);
        }
        // One submission: the peels are not timed apart from the capture.
        let t = CaptureTimings {
            capture: clock.elapsed().as_secs_f64(),
            peel: 0.0,
        };
        Ok((out, t))
    }
}
