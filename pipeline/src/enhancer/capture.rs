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

/// The capture of a frame on a backend `C`: one `Capture::capture_frame` over the frame's
/// particles as host slices (every layer and peel; the CPU reads them in place, a device
/// uploads them into buffers its capture stage keeps), the layers read back in the host
/// convention of [`LayerCapture`] (+∞ depth and zero velocity where no fluid; the trait's
/// buffers hold the finite sentinel `EMPTY`). The active flags (one float a particle) are
/// kept between frames while the count stays. One policy ([`Self::new`]): the layer buffers
/// are kept and read back (a device's) or handed over as the frame's host layers (a host
/// backend's: no copy, new buffers next frame).
pub struct BackendCapture<C: Capture> {
    active: Option<C::Buffer>,
    layers: Vec<(C::Buffer, C::Buffer)>,
    keep_layers: bool,
}

impl<C: Capture> std::fmt::Debug for BackendCapture<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BackendCapture")
            .field("layers", &self.layers.len())
            .field("keep_layers", &self.keep_layers)
            .finish()
    }
}

impl<C: Capture> BackendCapture<C>
where
    C::Error: std::error::Error + Send + Sync + 'static,
{
    /// A capture with the layer-buffer policy (see the type's docs).
    pub fn new(keep_layers: bool) -> Self {
        Self {
            active: None,
            layers: Vec::new(),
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
        let mut ab = match self.active.take() {
            Some(mut a) if c.len(&a) == n => {
                c.fill(&mut a, 1.0).map_err(e)?;
                a
            }
            _ => c.host_buffer(vec![1.0; n]).map_err(e)?,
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
        c.capture_frame(params, x, v, lambda, &mut ab, &mut ds, &mut vs, &mut peeled)
            .map_err(e)?;
        self.active = Some(ab);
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

/// The capture on the CPU backend, whatever the enhancer's backend: the particles read in
/// place, the layer buffers handed over as the frame's host layers, the backend of its own
/// keeping the capture's cells between frames (`CpuBackend::release_scratch` frees them).
#[derive(Debug)]
pub struct CpuCapture {
    backend: CpuBackend,
    driver: BackendCapture<CpuBackend>,
}

impl Default for CpuCapture {
    fn default() -> Self {
        Self {
            backend: CpuBackend::new(),
            driver: BackendCapture::new(false),
        }
    }
}

impl CpuCapture {
    /// The backend the capture runs on (its scratch kept between frames).
    pub fn backend(&self) -> &CpuBackend {
        &self.backend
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
        self.driver
            .run(&self.backend, params, pos, vel, layers, lambda)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A jittered slab of water with droplets above it (so that the layers below the first
    /// have fluid), `n` particles at most, from a fixed seed.
    fn cloud(n: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut r = move || {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        };
        let (mut pos, mut vel) = (Vec::new(), Vec::new());
        for i in 0..n {
            let (x, z) = (0.3 * r(), 0.2 * r());
            let y = if i % 10 == 0 {
                0.15 + 0.1 * r()
            } else {
                0.1 * r()
            };
            pos.push([x, y, z]);
            vel.push([r() - 0.5, 2.0 * r() - 1.0, r() - 0.5]);
        }
        (pos, vel)
    }

    fn bits(layers: &[LayerCapture]) -> Vec<(Vec<u32>, Vec<u32>, usize)> {
        let b = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect();
        layers
            .iter()
            .map(|l| (b(&l.depth), b(&l.velocity), l.particles))
            .collect()
    }

    /// One capture driven over frames of changing counts (its flags buffer refilled or
    /// made anew each frame) gives every frame the bits of a fresh capture and of the CPU's
    /// host twin over the same slices; the peels leave fewer particles in each layer.
    #[test]
    fn cpu_capture_over_frames_of_changing_counts_is_a_fresh_capture_each_frame() {
        let p = CaptureParams::new(0.3, 0.2, 0.3, 0.01, 0.01, 0.02).unwrap();
        let (layers, lambda) = (4, 0.02);
        let (pos, vel) = cloud(6000);
        let mut kept = CpuCapture::default();
        for n in [6000, 6000, 5993, 6000] {
            let (x, v) = (&pos[..n], &vel[..n]);
            let (got, _) =
                FrameCapture::<()>::capture_frame(&mut kept, &(), &p, x, v, layers, lambda)
                    .unwrap();
            let (fresh, _) = FrameCapture::<()>::capture_frame(
                &mut CpuCapture::default(),
                &(),
                &p,
                x,
                v,
                layers,
                lambda,
            )
            .unwrap();
            let mut scratch = spindrift_cpu::capture::CaptureScratch::default();
            let (twin, _) = spindrift_cpu::capture::capture_frame(
                &p,
                x,
                v,
                layers,
                lambda,
                &mut scratch,
                &mut Vec::new(),
            );
            assert_eq!(bits(&got), bits(&fresh), "{n} particles");
            assert_eq!(bits(&got), bits(&twin), "{n} particles");
            let counts: Vec<usize> = got.iter().map(|l| l.particles).collect();
            assert_eq!(counts[0], n);
            assert!(counts.windows(2).all(|w| w[1] < w[0]), "{counts:?}");
            assert!(got[layers - 1].fluid_pixels() > 0, "{counts:?}");
        }
    }
}
