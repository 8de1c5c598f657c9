//! Depth capture and peeling on the GPU (twin of `core::capture`, `backend-cpu/src/capture.rs`
//! and `shaders/capture.wgsl`): an atomic splat, one invocation per particle, never a loop
//! over every particle for every pixel.
//! (Peel stays here, not in a `peel.rs`: it shares the uniforms (λ is a field of
//! [`CaptureUniforms`]), the counters buffer (its count is word 1) and the particle and pixel
//! helpers of `capture.wgsl`, and `capture_frame` chains layers and peels in one batch.)
//!
//! ## Why a splat and not rasterised impostors
//! A compute splat evaluates the core's [`sphere_depth`](spindrift_core::capture::sphere_depth)
//! at the pixel centres with the CPU's float32 operations, so the depth comes out bit for bit
//! equal to the CPU's (measured on lavapipe by `spindrift-conformance`); a rasterised
//! impostor's depth goes through the rasteriser's interpolation and the Depth32Float
//! target's conversion, neither of which WGSL pins down. The velocity pass also needs the
//! depth of the whole layer, which a compute pass reads directly.
//!
//! ## The passes of one layer (one submission, no read-back)
//! 1. `clear` (per pixel): depth keys to the key of [`EMPTY`](spindrift_core::EMPTY), the
//!    sums and the speed maximum to 0.
//! 2. `depth` (per particle): `atomicMin` of the order-preserving `u32` key of every sphere
//!    depth over the particle's footprint (the minimum is exact in any order); `atomicMax` of
//!    the particle's largest |velocity component|.
//! 3. `velocity` (per particle): over the footprint of reach `h`, the weight
//!    [`velocity_weight`](spindrift_core::capture::velocity_weight) at each fluid pixel's
//!    surface point is added, with `W·v`, to per-pixel 64-bit **fixed-point** sums
//!    (two `u32` words, carry propagated by hand).
//! 4. `resolve` (per pixel): the float depth, and `v = (Σ W·v) / (Σ W)`.
//!
//! ## The velocity's summation order, and its error
//! Integer sums are exact, so the result does not depend on the order in which the
//! particles' atomics land: the velocity is deterministic from run to run and from device to
//! device (given the same per-term floats). A float gather in the CPU's order (row bins, then
//! particle index) would need a stable sort by row on the device; float atomics do not exist
//! in WGSL. Velocities are scaled by `2^−e`, `2^e` the power of two above the layer's largest
//! |component| `v_max` (exact), and each term is rounded to `2^−40`: per term an absolute
//! error ≤ `2^−41` in `W` and ≤ `2^−41·2^e ≤ 2^−40·v_max` in `W·v`, far below the float32
//! rounding of the CPU's own sums. The resolve converts each 64-bit sum to f32 (2 roundings
//! while fewer than 2^16 particles reach a pixel, 3 beyond) and divides. Overflow needs more
//! than 2^23 particles at one pixel. Non-finite particle velocities are not supported: they
//! are left out of `v_max` and give unspecified values at their pixels (NaN on the CPU).
//!
//! ## Peeling
//! One invocation per particle: the core's [`peel_test`](spindrift_core::capture::peel_test)
//! at [`pixel_of`](spindrift_core::capture::CaptureParams::pixel_of) of its centre; the
//! number peeled is counted with an atomic and read back (4 bytes, the trait returns it).

use crate::context::Recorder;
use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::capture::{check_capture_buffers, check_frame_buffers, CaptureParams};
use spindrift_core::CoreError;

/// Uniform parameters of every `capture` kernel.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct CaptureUniforms {
    pub width: u32,
    pub height: u32,
    pub particles: u32,
    pub pixels: u32,
    pub pixel_size: f32,
    pub camera_y: f32,
    pub radius: f32,
    pub kernel_radius: f32,
    pub lambda: f32,
    pub one: f32,
    pub _pad: [u32; 2],
}
const _: () = assert!(core::mem::size_of::<CaptureUniforms>() == 48);

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "capture",
    source: include_str!("../shaders/capture.wgsl"),
    params_size: core::mem::size_of::<CaptureUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const CLEAR: KernelDesc = KernelDesc {
    entry: "clear_main",
    label: "capture::clear",
    storage: &[(4, ReadWrite), (5, ReadWrite), (6, ReadWrite)],
};
const DEPTH: KernelDesc = KernelDesc {
    entry: "depth_main",
    label: "capture::depth",
    storage: &[
        (1, Read),
        (2, Read),
        (3, Read),
        (4, ReadWrite),
        (6, ReadWrite),
    ],
};
const VELOCITY: KernelDesc = KernelDesc {
    entry: "velocity_main",
    label: "capture::velocity",
    storage: &[
        (1, Read),
        (2, Read),
        (3, Read),
        (4, ReadWrite),
        (5, ReadWrite),
        (6, ReadWrite),
    ],
};
const RESOLVE: KernelDesc = KernelDesc {
    entry: "resolve_main",
    label: "capture::resolve",
    storage: &[
        (4, ReadWrite),
        (5, ReadWrite),
        (6, ReadWrite),
        (7, ReadWrite),
        (8, ReadWrite),
    ],
};
const PEEL: KernelDesc = KernelDesc {
    entry: "peel_main",
    label: "capture::peel",
    storage: &[(1, Read), (6, ReadWrite), (7, ReadWrite), (9, ReadWrite)],
};

/// The pipelines of the capture passes and the peel.
pub(crate) struct Kernels {
    clear: Kernel,
    depth: Kernel,
    velocity: Kernel,
    resolve: Kernel,
    peel: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            clear: m.kernel(&CLEAR)?,
            depth: m.kernel(&DEPTH)?,
            velocity: m.kernel(&VELOCITY)?,
            resolve: m.kernel(&RESOLVE)?,
            peel: m.kernel(&PEEL)?,
        })
    }
}

/// The capture's scratch buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The per-pixel depth keys.
    keys: Grown,
    /// The per-pixel fixed-point sums (8 words).
    sums: Grown,
    /// The speed maximum and the peel count.
    counters: Grown,
    /// The peel count of each layer of a frame.
    peeled: Grown,
    /// A frame's particle positions and velocities, uploaded from the host.
    positions: Grown,
    velocities: Grown,
}

/// `n` as a `u32` invocation count, `what` naming it in the capacity error.
fn count(n: usize, what: &'static str) -> Result<u32, CoreError> {
    u32::try_from(n)
        .ok()
        .filter(|&k| k <= u32::MAX / 8)
        .ok_or(CoreError::Capacity {
            what,
            capacity: u32::MAX as usize / 8,
        })
}

fn uniforms(p: &CaptureParams, particles: u32, pixels: u32, lambda: f32) -> CaptureUniforms {
    CaptureUniforms {
        width: p.width,
        height: p.height,
        particles,
        pixels,
        pixel_size: p.pixel_size,
        camera_y: p.camera_y,
        radius: p.radius,
        kernel_radius: p.kernel_radius,
        lambda,
        one: 1.0,
        _pad: [0; 2],
    }
}

/// Rejects parameters the kernels cannot evaluate (the CPU's `CaptureParams::new` checks the
/// same; a hand-built struct may skip it).
fn check_params(p: &CaptureParams) -> Result<(), CoreError> {
    let pos = spindrift_core::error::check_positive;
    pos("pixel_size", p.pixel_size)?;
    pos("kernel_radius", p.kernel_radius)?;
    if !(p.radius >= 0.0 && p.radius.is_finite()) {
        return Err(CoreError::InvalidParameter {
            name: "radius",
            value: p.radius as f64,
        });
    }
    if !p.camera_y.is_finite() {
        return Err(CoreError::InvalidParameter {
            name: "camera_y",
            value: p.camera_y as f64,
        });
    }
    Ok(())
}

/// The buffers of one layer's capture, for [`record_layer`].
struct LayerBuffers<'a> {
    positions: &'a wgpu::Buffer,
    velocities: &'a wgpu::Buffer,
    active: &'a wgpu::Buffer,
    depth: &'a wgpu::Buffer,
    velocity: &'a wgpu::Buffer,
}

/// Records the four passes of one layer (module docs) into `rec`.
fn record_layer(
    rec: &mut Recorder<'_>,
    u: &CaptureUniforms,
    b: &LayerBuffers<'_>,
) -> Result<(), WgpuError> {
    let px = u.pixels as u64;
    let k = &rec.ctx().kernels.capture;
    let keys = rec.scratch(|s| &mut s.capture.keys, "capture keys", 4 * px)?;
    let sums = rec.scratch(|s| &mut s.capture.sums, "capture sums", 32 * px)?;
    let counters = rec.scratch(|s| &mut s.capture.counters, "capture counters", 16)?;
    rec.dispatch(&k.clear, u, &[&keys, &sums, &counters], u.pixels)?;
    if u.particles > 0 {
        let (pb, vb, ab) = (b.positions, b.velocities, b.active);
        rec.dispatch(
            &k.depth,
            u,
            &[pb, vb, ab, &keys, &counters],
            u.particles,
        )?;
        rec.dispatch(
            &k.velocity,
            u,
            &[pb, vb, ab, &keys, &sums, &counters],
            u.particles,
        )?;
    }
    rec.dispatch(
        &k.resolve,
        u,
        &[&keys, &sums, &counters, b.depth, b.velocity],
        u.pixels,
    )
}

/// Records one peel against `depth`; the count lands in word 1 of the counters, which are
/// cleared first.
fn record_peel(
    rec: &mut Recorder<'_>,
    u: &CaptureUniforms,
    positions: &wgpu::Buffer,
    depth: &wgpu::Buffer,
    active: &wgpu::Buffer,
) -> Result<wgpu::Buffer, WgpuError> {
    let counters = rec.scratch(|s| &mut s.capture.counters, "capture counters", 16)?;
    rec.clear(&counters, 16);
    if u.particles > 0 {
        rec.dispatch(
            &rec.ctx().kernels.capture.peel,
            u,
            &[positions, &counters, depth, active],
            u.particles,
        )?;
    }
    Ok(counters)
}

impl WgpuBackend {
    pub(crate) fn capture_layer(
        &self,
        params: &CaptureParams,
        positions: &WgpuBuffer,
        velocities: &WgpuBuffer,
        active: &WgpuBuffer,
        depth: &mut WgpuBuffer,
        velocity: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        let n = check_capture_buffers(
            params,
            positions.len,
            velocities.len,
            active.len,
            depth.len,
            velocity.len,
        )?;
        check_params(params)?;
        let px = params.dims().len();
        if px == 0 {
            return Ok(());
        }
        let np = count(px, "pixels per image")?;
        let nn = count(n, "particles per capture")?;
        let u = uniforms(params, nn, np, 0.0);
        let mut rec = self.ctx.recorder("capture_layer");
        let b = LayerBuffers {
            positions: &positions.buffer,
            velocities: &velocities.buffer,
            active: &active.buffer,
            depth: &depth.buffer,
            velocity: &velocity.buffer,
        };
        record_layer(&mut rec, &u, &b)?;
        rec.submit()
    }

    pub(crate) fn peel(
        &self,
        params: &CaptureParams,
        positions: &WgpuBuffer,
        depth: &WgpuBuffer,
        lambda: f32,
        active: &mut WgpuBuffer,
    ) -> Result<usize, WgpuError> {
        let n = active.len;
        check_capture_buffers(
            params,
            positions.len,
            positions.len,
            n,
            depth.len,
            3 * depth.len,
        )?;
        check_params(params)?;
        // A NaN λ is not an error, as on the CPU: `pd − ld ≤ NaN` is false, so only particles
        // over pixels without fluid are peeled.
        let px = params.dims().len();
        if n == 0 || px == 0 {
            return Ok(0);
        }
        let nn = count(n, "particles per capture")?;
        let u = uniforms(params, nn, count(px, "pixels per image")?, lambda);
        let mut rec = self.ctx.recorder("peel");
        let counters = record_peel(
            &mut rec,
            &u,
            &positions.buffer,
            &depth.buffer,
            &active.buffer,
        )?;
        let mut word = [0u8; 4];
        rec.submit_and_read(&counters, 4, &mut word)?;
        Ok(u32::from_ne_bytes(word) as usize)
    }

    /// Captures `depths.len()` layers (#D) of the host's particles (uploaded into the
    /// stage's own buffers, kept and grown between frames) in one submission, as the chain of
    /// [`Capture::capture_layer`](spindrift_core::capture::Capture::capture_layer) and
    /// [`Capture::peel`](spindrift_core::capture::Capture::peel) calls does (the same bits):
    /// layer 0 from `active`, layer i + 1 after peeling with λ = `lambda` against layer i.
    /// `active` is left holding the flags after the last peel (#D − 1 peels); `peeled[l]`
    /// the number peeled after layer `l` (0 for the last). One read-back at the end: the
    /// peel counts.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn capture_frame(
        &self,
        params: &CaptureParams,
        positions: &[f32],
        velocities: &[f32],
        lambda: f32,
        active: &mut WgpuBuffer,
        depths: &mut [WgpuBuffer],
        velocity: &mut [WgpuBuffer],
        peeled: &mut [usize],
    ) -> Result<(), WgpuError> {
        check_frame_buffers(depths.len(), velocity.len(), peeled.len())?;
        peeled.fill(0);
        let n = active.len;
        for (d, v) in depths.iter().zip(velocity.iter()) {
            check_capture_buffers(params, positions.len(), velocities.len(), n, d.len, v.len)?;
        }
        check_params(params)?;
        let px = params.dims().len();
        let layers = depths.len();
        if px == 0 || layers == 0 {
            return Ok(());
        }
        let nn = count(n, "particles per capture")?;
        let u = uniforms(params, nn, count(px, "pixels per image")?, lambda);
        let mut rec = self.ctx.recorder("capture_frame");
        let counts = rec.scratch(|s| &mut s.capture.peeled, "capture peeled", 4 * layers as u64)?;
        // The particles' upload: written before this submission in queue order.
        let bytes = |a: &[f32]| 4 * a.len() as u64;
        let pos = rec.scratch(|s| &mut s.capture.positions, "capture positions", bytes(positions))?;
        let vel = rec.scratch(|s| &mut s.capture.velocities, "capture velocities", bytes(velocities))?;
        for (b, a) in [(&pos, positions), (&vel, velocities)] {
            if !a.is_empty() {
                self.ctx.queue.write_buffer(b, 0, bytemuck::cast_slice(a));
            }
        }
        for l in 0..layers {
            let b = LayerBuffers {
                positions: &pos,
                velocities: &vel,
                active: &active.buffer,
                depth: &depths[l].buffer,
                velocity: &velocity[l].buffer,
            };
            record_layer(&mut rec, &u, &b)?;
            if l + 1 < layers {
                let c = record_peel(&mut rec, &u, &pos, &depths[l].buffer, &active.buffer)?;
                rec.copy(&c, 4, &counts, 4 * l as u64, 4);
            }
        }
        let mut words = vec![0u8; 4 * (layers - 1)];
        rec.submit_and_read(&counts, 0, &mut words)?;
        for (k, w) in peeled.iter_mut().zip(words.chunks_exact(4)) {
            *k = u32::from_ne_bytes([w[0], w[1], w[2], w[3]]) as usize;
        }
        Ok(())
    }
}
