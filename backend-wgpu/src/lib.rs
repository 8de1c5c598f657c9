//! # spindrift-wgpu
//!
//! The wgpu backend of spindrift: every analysis kernel of `spindrift-core` as a WGSL compute
//! shader, one file per stage with the name of its core and CPU twins
//! (`shaders/guided.wgsl` ↔ `src/guided.rs` ↔ `core/src/guided.rs`), each reading line for
//! line like the core function it mirrors.
//!
//! ## For users
//! ```no_run
//! use spindrift_core::traits::{Backend, ImageStages};
//! let gpu = spindrift_wgpu::WgpuBackend::new()?;
//! let dims = spindrift_core::Dims::new(4, 2);
//! let mut input = gpu.alloc(8)?;
//! gpu.upload(&mut input, &[0.5; 8])?;
//! let mut q = gpu.alloc(8)?;
//! gpu.guided_filter(dims, &input, 2, 0.01, &mut q)?;
//! let mut host = vec![0.0; 8];
//! gpu.download(&q, &mut host)?;
//! # Ok::<(), spindrift_wgpu::WgpuError>(())
//! ```
//! [`WgpuBackend::new`] opens the first Vulkan adapter; without one it returns
//! [`WgpuError::NoAdapter`], whose message names the fix (`mesa-vulkan-drivers`). On a
//! machine without a GPU, Mesa's lavapipe (a software Vulkan driver) runs everything.
//!
//! ## Precision
//! * Per-pixel kernels evaluate the core's float32 functions in the core's order; `exp`
//!   and `ln_1p` are ports of the libm polynomials the CPU calls (constants bit for bit).
//! * The guided filter, whose CPU twin sums in float64, sums in two-float arithmetic
//!   (~48 bits) in a shifted, power-of-two-scaled frame (`shaders/guided.wgsl`): its
//!   output is the correctly rounded float32 of the filter to within an ULP.
//! * Reductions follow `core::reduce` exactly (chunks of 64 left to right, then the
//!   pairwise tree in one workgroup).
//! * Error-free transformations are shielded from the driver's compiler (`opaque` in
//!   `shaders/math.wgsl`): Mesa reassociates `(a + b) − a` and fuses products into adds on
//!   operations WGSL cannot mark exact.
//!
//! On lavapipe (Mesa's software Vulkan) every stage is bit-identical to the CPU backend
//! (measured by `spindrift-conformance`). Hardware drivers may round divisions, square roots
//! and contracted products differently (a few ULPs); the conformance tolerances are stated
//! against the float64 reference so that such a device still has to pass them.
//!
//! ## For implementors
//! Each stage file owns its pipelines, layouts and scratch (`src/kernel.rs` has the parts):
//! `src/<stage>.rs` declares its kernels (`KernelDesc`: entry point, label, storage
//! bindings) and its WGSL modules (`SHADERS`: `shaders::Stage`s of `shaders/<stage>.wgsl`,
//! compiled after `math.wgsl`, or after a shared file with `shaders::after!`), and defines
//! * `Kernels`, its pipelines and bind-group layouts, made by `Kernels::build(&device)` from
//!   its `Module`s once, when the context starts (every shader's bindings are checked
//!   there);
//! * `Scratch`, its scratch buffers (`Grown`: grown, never shrunk, reused; `()` for none),
//!   kept behind the context's state lock, so batches from several threads never share one.
//!
//! It records its work on the context's `Recorder`: `dispatch(&self.ctx.kernels.<stage>.<k>,
//! ..)`, `scratch(|s| &mut s.<stage>.<buffer>, ..)`. Adding a stage touches its file, its
//! shader and one line: its name in the `stages!` list below, which declares the module and
//! gathers its `Kernels`, `Scratch` and `SHADERS` (the latter into `shaders::STAGES`, which
//! the naga test validates). The context keeps only the device, the uniform arena, the
//! staging buffer and the error scopes. Every kernel bounds-checks its invocation index.
//!
//! Each trait call is one submission; only `download`, `logistic_moments` (33 floats),
//! `update_y` (one float), `peel` (the count, one word) and the particle stages (their
//! counts; `advect` with solids reads the pool back, see `src/particles.rs`) read back.
//!
//! ## Depth capture
//! [`Capture`] is an atomic splat per particle (depth by `atomicMin` of an order-preserving
//! key, bit-identical to the CPU on lavapipe; velocity by exact fixed-point sums, order-free
//! and deterministic): see `src/capture.rs` for the passes and the error bound.
//! Its [`Capture::capture_frame`] chains the #D layers and peels of a frame in one
//! submission with one read-back (the peel counts).
//!
//! ## Seeding
//! [`WgpuBackend::seed_slots`] evaluates the seeding decision of every (node, slot) with the
//! core's counter-based draws.
//!
//! ## Diffuse particles
//! `spindrift_core::particles::ParticleStages` is implemented for [`WgpuBackend`]
//! ([`WgpuPool`], [`WgpuFluidGrid`]; `src/particles.rs` calls one file per stage: `bin.rs`,
//! `seeding.rs`, `classify.rs`, `advect.rs`, `compact.rs`): the fluid hash by a counting sort
//! on the device, seeding (the CPU's seeds bit for bit), classification (neighbour counts
//! and classes equal to the CPU's; the kernel-weighted velocity summed in another fixed
//! order, a few roundings apart), advection (bit-identical given the same samples; solids
//! on the host, or none with [`WgpuBackend::advect_without_solids`]) and the stable
//! compaction by a prefix sum. [`diffuse::GpuDiffuse`] chains them into the CPU's
//! `DiffuseSystem::step` with the pool kept on the device (`src/diffuse.rs`).
#![warn(missing_docs)]

mod context;
pub mod diffuse;
mod error;
mod kernel;
mod particles;
pub mod shaders;

// The stages, one line each: `mod <stage>;` and its kernels, scratch and shaders gathered
// (see "For implementors" above, and `kernel::stages!`).
kernel::stages! {
    buffers,
    guided,
    surface,
    level,
    regression,
    capture,
    scan,
    bin,
    seeding,
    classify,
    advect,
    compact,
}

pub use bin::WgpuFluidGrid;
pub use error::{WgpuError, DRIVER_HINT};
pub use guided::segment_len;
pub use particles::WgpuPool;
pub use seeding::{SlotDecision, SLOT_FLOATS};

use spindrift_core::capture::{Capture, CaptureParams};
use spindrift_core::level::LevelScales;
use spindrift_core::regression::{Moments, Theta, YUpdate};
use spindrift_core::surface::FeatureScales;
use spindrift_core::traits::{Backend, ImageStages, Regression};
use spindrift_core::Dims;

/// The wgpu backend: one device, its pipelines and reusable buffers. `Send + Sync`; calls
/// from several threads are serialised per batch.
pub struct WgpuBackend {
    ctx: context::Context,
}

/// A device buffer of `f32`.
#[derive(Debug)]
pub struct WgpuBuffer {
    buffer: wgpu::Buffer,
    len: usize,
}

impl WgpuBuffer {
    /// The underlying wgpu buffer (at least `4·len` bytes, padded to 16).
    pub fn raw(&self) -> &wgpu::Buffer {
        &self.buffer
    }
}

impl std::fmt::Debug for WgpuBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WgpuBackend")
            .field("adapter", &self.ctx.info.name)
            .field("backend", &self.ctx.info.backend)
            .finish()
    }
}

impl WgpuBackend {
    /// Opens the first Vulkan adapter (high-performance preferred) and builds every pipeline.
    /// Shader or pipeline failures are returned as [`WgpuError::Shader`], never panics.
    pub fn new() -> Result<WgpuBackend, WgpuError> {
        Ok(Self {
            ctx: context::Context::new()?,
        })
    }

    /// The adapter in use (name, driver, device type).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.ctx.info
    }

    /// The wgpu device, for stages that record their own work.
    pub fn device(&self) -> &wgpu::Device {
        &self.ctx.device
    }

    /// Blocks until all submitted work has finished (stages return once their work is
    /// submitted; read-backs wait by themselves). For timing.
    pub fn wait(&self) -> Result<(), WgpuError> {
        self.ctx
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| WgpuError::Device {
                reason: e.to_string(),
            })
    }
}

impl Backend for WgpuBackend {
    type Error = WgpuError;
    type Buffer = WgpuBuffer;

    fn name(&self) -> &str {
        &self.ctx.info.name
    }
    fn alloc(&self, len: usize) -> Result<WgpuBuffer, WgpuError> {
        self.alloc_buffer(len)
    }
    fn len(&self, buf: &WgpuBuffer) -> usize {
        buf.len
    }
    fn upload(&self, dst: &mut WgpuBuffer, src: &[f32]) -> Result<(), WgpuError> {
        self.upload_buffer(dst, src)
    }
    fn download(&self, src: &WgpuBuffer, dst: &mut [f32]) -> Result<(), WgpuError> {
        self.download_buffer(src, dst)
    }
    fn copy(&self, src: &WgpuBuffer, dst: &mut WgpuBuffer) -> Result<(), WgpuError> {
        self.copy_buffer(src, dst)
    }
    fn fill(&self, dst: &mut WgpuBuffer, value: f32) -> Result<(), WgpuError> {
        self.fill_buffer(dst, value)
    }
}

// The trait impls below call the stage files' methods of the same names
// (`WgpuBackend::guided_filter` in guided.rs, …): a path to an inherent method is
// resolved before the trait's, so these are calls into the stage files, not recursion.
impl ImageStages for WgpuBackend {
    fn guided_filter(
        &self,
        dims: Dims,
        input: &WgpuBuffer,
        radius: u32,
        eps: f32,
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        WgpuBackend::guided_filter(self, dims, input, radius, eps, out)
    }

    fn surface_features(
        &self,
        dims: Dims,
        depth: &WgpuBuffer,
        q: [&WgpuBuffer; 3],
        velocity: Option<(&WgpuBuffer, &WgpuBuffer)>,
        scales: &FeatureScales,
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        WgpuBackend::surface_features(self, dims, depth, q, velocity, scales, out)
    }

    fn level_features(
        &self,
        dims: Dims,
        layer: usize,
        depths: &[&WgpuBuffer],
        velocities: Option<&[&WgpuBuffer]>,
        scales: &LevelScales,
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        WgpuBackend::level_features(self, dims, layer, depths, velocities, scales, out)
    }

    fn blend(
        &self,
        dims: Dims,
        layer: usize,
        y1: &WgpuBuffer,
        level: Option<(&WgpuBuffer, &WgpuBuffer)>,
        omega: [f32; 2],
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        WgpuBackend::blend(self, dims, layer, y1, level, omega, out)
    }
}

impl Regression for WgpuBackend {
    fn logistic_moments(
        &self,
        dims: Dims,
        features: &WgpuBuffer,
        y: &WgpuBuffer,
        theta: &Theta<f32>,
        intercept: bool,
        hessian: bool,
    ) -> Result<Moments<f32>, WgpuError> {
        WgpuBackend::logistic_moments(self, dims, features, y, theta, intercept, hessian)
    }

    fn update_y(
        &self,
        dims: Dims,
        features: &WgpuBuffer,
        y_prev: &WgpuBuffer,
        theta: &Theta<f32>,
        intercept: bool,
        step: YUpdate<f32>,
        y: &mut WgpuBuffer,
    ) -> Result<f32, WgpuError> {
        WgpuBackend::update_y(self, dims, features, y_prev, theta, intercept, step, y)
    }
}

impl Capture for WgpuBackend {
    fn capture_layer(
        &self,
        params: &CaptureParams,
        positions: &WgpuBuffer,
        velocities: &WgpuBuffer,
        active: &WgpuBuffer,
        depth: &mut WgpuBuffer,
        velocity: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        WgpuBackend::capture_layer(self, params, positions, velocities, active, depth, velocity)
    }

    fn peel(
        &self,
        params: &CaptureParams,
        positions: &WgpuBuffer,
        depth: &WgpuBuffer,
        lambda: f32,
        active: &mut WgpuBuffer,
    ) -> Result<usize, WgpuError> {
        WgpuBackend::peel(self, params, positions, depth, lambda, active)
    }

    fn capture_frame(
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
        WgpuBackend::capture_frame(
            self, params, positions, velocities, lambda, active, depths, velocity, peeled,
        )
    }
}
