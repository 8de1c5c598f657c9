//! The device context: adapter and device, every pipeline and bind-group layout (built once),
//! the scratch and staging buffers (grown, never shrunk, reused), and [`Recorder`], the one
//! `dispatch` helper every stage uses. A new stage (depth capture, diffuse particles) adds a
//! WGSL file, its [`KernelDesc`]s to [`KERNELS`], and calls [`Recorder::dispatch`].
//!
//! Uniform parameters live in an arena buffer of 256-byte slots: each dispatch of a batch
//! takes the next slot, and the arena is written once when the batch is submitted, so one
//! command buffer may dispatch a kernel many times with different parameters. The state lock
//! is held from the first dispatch of a batch to its submission (and read-back), so batches
//! from several threads never interleave their arena writes.
//!
//! (Over 600 lines: every pipeline and bind-group layout of the backend is created in one
//! place, so a shader's bindings are checked once at start-up; splitting per stage is issue
//! 13's work.)

use crate::error::WgpuError;
use crate::shaders::{Stage, STAGES};
use bytemuck::Pod;
use spindrift_core::CoreError;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex, MutexGuard};

/// Slot size of the uniform arena (the WebGPU default `min_uniform_buffer_offset_alignment`).
const SLOT: u64 = 256;
/// Slots per arena; a batch with more dispatches is submitted in parts.
const SLOTS: u64 = 128;
/// Invocations per workgroup of every 1-D kernel (`WORKGROUP` in math.wgsl).
pub(crate) const WORKGROUP: u32 = 64;
/// Largest workgroup count per dispatch dimension.
const MAX_GROUPS: u32 = 65_535;

/// How a kernel accesses a storage binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Access {
    Read,
    ReadWrite,
}

/// A compute kernel: an entry point of a stage, its storage bindings (binding 0 is always the
/// stage's uniform `Params`).
pub(crate) struct KernelDesc {
    pub stage: &'static str,
    pub entry: &'static str,
    pub label: &'static str,
    pub storage: &'static [(u32, Access)],
}

/// The kernels of this round, in the order of [`Kernel`]'s ids.
pub(crate) const KERNELS: &[KernelDesc] = &[
    crate::buffers::FILL,
    crate::guided::RANGE,
    crate::guided::TERMS,
    crate::guided::ROWS,
    crate::guided::COEFFICIENTS,
    crate::guided::OUTPUT,
    crate::surface::FEATURES,
    crate::level::FEATURES,
    crate::level::BLEND,
    crate::regression::CHUNKS,
    crate::regression::TREE,
    crate::regression::UPDATE_Y,
    crate::capture::CLEAR,
    crate::capture::DEPTH,
    crate::capture::VELOCITY,
    crate::capture::RESOLVE,
    crate::capture::PEEL,
    crate::seeding::SEED,
    crate::particles::SCAN_UP,
    crate::particles::SCAN_DOWN,
    crate::particles::COMPACT_FLAGS,
    crate::particles::COMPACT_SCATTER,
    crate::particles::BIN_COUNT,
    crate::particles::BIN_SCATTER,
    crate::particles::BIN_ORDER,
    crate::particles::QUERY_COUNT,
    crate::particles::QUERY_SCATTER,
    crate::particles::CLASSIFY,
    crate::particles::SEED_CLASSIFY,
    crate::particles::SEED_WRITE,
    crate::particles::ADVECT,
];

/// Index of a kernel in [`KERNELS`].
#[derive(Clone, Copy, Debug)]
pub(crate) enum K {
    Fill,
    GuidedRange,
    GuidedTerms,
    GuidedRows,
    GuidedCoefficients,
    GuidedOutput,
    Surface,
    LevelFeatures,
    Blend,
    MomentChunks,
    MomentTree,
    UpdateY,
    CaptureClear,
    CaptureDepth,
    CaptureVelocity,
    CaptureResolve,
    Peel,
    SeedSlots,
    ScanUp,
    ScanDown,
    CompactFlags,
    CompactScatter,
    BinCount,
    BinScatter,
    BinOrder,
    QueryCount,
    QueryScatter,
    Classify,
    SeedClassify,
    SeedWrite,
    Advect,
}

struct Kernel {
    desc: &'static KernelDesc,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

/// Named scratch buffers, grown on demand.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Scratch {
    /// Guided filter: two Df channels per pixel (terms, then (a, b)).
    GuidedA,
    /// Guided filter: row sums.
    GuidedB,
    /// Guided filter: fluid counts per pixel.
    GuidedCount,
    /// Guided filter: row-window fluid counts.
    GuidedRowCount,
    /// Guided filter: the range atomics.
    GuidedRange,
    /// Regression: chunk sums and the tree's second half.
    Partials,
    /// Regression: max |Δy|.
    DyMax,
    /// Level features: the layers' depths packed.
    LevelDepths,
    /// Level features: the layers' velocities packed.
    LevelVelocities,
    /// A 16-byte stand-in for an optional binding a kernel does not read.
    Dummy,
    /// Capture: the per-pixel depth keys.
    CaptureKeys,
    /// Capture: the per-pixel fixed-point sums (8 words).
    CaptureSums,
    /// Capture: the speed maximum and the peel count.
    CaptureCounters,
    /// Capture: the peel count of each layer of a frame.
    CapturePeeled,
    /// Seeding: the layers' depths packed.
    SeedDepths,
    /// Seeding: the layers' criteria packed.
    SeedYs,
    /// Seeding: the layers' velocities packed.
    SeedVelocities,
    /// Seeding: candidate and saturation counts.
    SeedCounts,
    /// Diffuse particles: per-class counts, killed count, seeding totals (8 words).
    ParticleCounters,
}
const N_SCRATCH: usize = 19;

struct State {
    arena: wgpu::Buffer,
    scratch: [Option<wgpu::Buffer>; N_SCRATCH],
    staging: Option<wgpu::Buffer>,
}

/// Device, pipelines and reusable buffers.
pub(crate) struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    kernels: Vec<Kernel>,
    state: Mutex<State>,
    /// Errors outside any error scope (and device loss), reported by the next submission.
    stray: Arc<Mutex<Option<String>>>,
}

/// Rounds a byte size up to the 16-byte multiple every binding uses (vec4 arrays).
pub(crate) fn padded(bytes: u64) -> u64 {
    bytes.max(16).div_ceil(16) * 16
}

impl Context {
    /// Opens the first suitable Vulkan adapter and builds every kernel.
    pub fn new() -> Result<Self, WgpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| WgpuError::NoAdapter {
            reason: e.to_string(),
        })?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        if limits.max_storage_buffers_per_shader_stage < 8 {
            return Err(WgpuError::Device {
                reason: format!(
                    "adapter `{}` allows {} storage buffers per shader stage; spindrift needs 8",
                    info.name, limits.max_storage_buffers_per_shader_stage
                ),
            });
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("spindrift"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| WgpuError::Device {
            reason: e.to_string(),
        })?;
        let stray = Arc::new(Mutex::new(None::<String>));
        {
            let s = Arc::clone(&stray);
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut slot) = s.lock() {
                    slot.get_or_insert_with(|| e.to_string());
                }
            }));
            let s = Arc::clone(&stray);
            device.set_device_lost_callback(move |reason, message| {
                if let Ok(mut slot) = s.lock() {
                    slot.get_or_insert_with(|| format!("device lost ({reason:?}): {message}"));
                }
            });
        }
        let kernels = build_kernels(&device)?;
        let arena = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniform arena"),
            size: SLOT * SLOTS,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            device,
            queue,
            info,
            limits,
            kernels,
            state: Mutex::new(State {
                arena,
                scratch: Default::default(),
                staging: None,
            }),
            stray,
        })
    }

    /// A device buffer of `bytes` (padded), usable as storage and copy source/destination.
    pub fn storage_buffer(&self, label: &str, bytes: u64) -> Result<wgpu::Buffer, WgpuError> {
        let size = padded(bytes);
        let cap = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        if size > cap {
            return Err(CoreError::Capacity {
                what: "GPU buffer bytes",
                capacity: cap as usize,
            }
            .into());
        }
        Ok(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }))
    }

    /// Starts a batch of commands (takes the state lock until it is submitted).
    pub fn recorder(&self, what: &'static str) -> Recorder<'_> {
        let state = match self.state.lock() {
            Ok(g) => g,
            // A panic elsewhere while recording leaves nothing half-written that matters:
            // the arena is rewritten by every batch.
            Err(p) => p.into_inner(),
        };
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        Recorder {
            ctx: self,
            what,
            state,
            encoder: None,
            uniforms: Vec::new(),
            validation: Some(validation),
            oom: Some(oom),
        }
    }

    fn new_encoder(&self) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("spindrift"),
            })
    }

    fn take_stray(&self) -> Option<String> {
        self.stray.lock().ok().and_then(|mut s| s.take())
    }
}

fn build_kernels(device: &wgpu::Device) -> Result<Vec<Kernel>, WgpuError> {
    let mut modules: Vec<(&'static str, wgpu::ShaderModule)> = Vec::new();
    let mut kernels = Vec::with_capacity(KERNELS.len());
    for desc in KERNELS {
        let stage: &Stage =
            STAGES
                .iter()
                .find(|s| s.name == desc.stage)
                .ok_or(WgpuError::Shader {
                    kernel: desc.label,
                    message: format!("no shader stage `{}`", desc.stage),
                })?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        if !modules.iter().any(|(n, _)| *n == stage.name) {
            let src = stage.module_source();
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(stage.name),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            modules.push((stage.name, module));
        }
        let module = &modules
            .iter()
            .find(|(n, _)| *n == stage.name)
            .ok_or(WgpuError::Shader {
                kernel: desc.label,
                message: "module missing".into(),
            })?
            .1;
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: NonZeroU64::new(stage.params_size as u64),
            },
            count: None,
        }];
        for &(binding, access) in desc.storage {
            entries.push(wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage {
                        read_only: access == Access::Read,
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            });
        }
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(desc.label),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(desc.label),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(desc.label),
            layout: Some(&pipeline_layout),
            module,
            entry_point: Some(desc.entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(WgpuError::Shader {
                kernel: desc.label,
                message: e.to_string(),
            });
        }
        kernels.push(Kernel {
            desc,
            pipeline,
            layout,
        });
    }
    Ok(kernels)
}

/// Workgroup counts `[x, y, 1]` for `invocations` of a 1-D kernel (y folds the excess).
fn groups(invocations: u32) -> Result<[u32; 3], WgpuError> {
    let g = invocations.div_ceil(WORKGROUP).max(1);
    let x = g.min(MAX_GROUPS);
    let y = g.div_ceil(x);
    if y > MAX_GROUPS {
        return Err(CoreError::Capacity {
            what: "invocations per dispatch",
            capacity: (MAX_GROUPS as usize) * (MAX_GROUPS as usize) * WORKGROUP as usize,
        }
        .into());
    }
    Ok([x, y, 1])
}

/// A batch of GPU commands under the state lock; see the module docs.
pub(crate) struct Recorder<'a> {
    ctx: &'a Context,
    what: &'static str,
    state: MutexGuard<'a, State>,
    encoder: Option<wgpu::CommandEncoder>,
    uniforms: Vec<u8>,
    // Popped in reverse order of pushing: validation, then out-of-memory.
    validation: Option<wgpu::ErrorScopeGuard>,
    oom: Option<wgpu::ErrorScopeGuard>,
}

impl Recorder<'_> {
    /// The scratch buffer `which`, at least `bytes` long (grown if needed; contents are
    /// undefined after growth).
    pub fn scratch(&mut self, which: Scratch, bytes: u64) -> Result<wgpu::Buffer, WgpuError> {
        let need = padded(bytes);
        let slot = &mut self.state.scratch[which as usize];
        match slot {
            Some(b) if b.size() >= need => Ok(b.clone()),
            _ => {
                let b = self
                    .ctx
                    .storage_buffer(&format!("scratch {which:?}"), need)?;
                *slot = Some(b.clone());
                Ok(b)
            }
        }
    }

    fn encoder(&mut self) -> &mut wgpu::CommandEncoder {
        self.encoder.get_or_insert_with(|| self.ctx.new_encoder())
    }

    /// Runs kernel `k` over `invocations` (one per pixel, chunk or line segment; the kernel
    /// bounds-checks its index against the count in `params`). `buffers` follow the kernel's
    /// storage bindings in order.
    pub fn dispatch<P: Pod>(
        &mut self,
        k: K,
        params: &P,
        buffers: &[&wgpu::Buffer],
        invocations: u32,
    ) -> Result<(), WgpuError> {
        self.dispatch_groups(k, params, buffers, groups(invocations)?)
    }

    /// Like [`Self::dispatch`] with explicit workgroup counts.
    pub fn dispatch_groups<P: Pod>(
        &mut self,
        k: K,
        params: &P,
        buffers: &[&wgpu::Buffer],
        groups: [u32; 3],
    ) -> Result<(), WgpuError> {
        let kernel = &self.ctx.kernels[k as usize];
        if buffers.len() != kernel.desc.storage.len() {
            return Err(WgpuError::Command {
                what: self.what,
                message: format!(
                    "kernel `{}` binds {} buffers, {} given",
                    kernel.desc.label,
                    kernel.desc.storage.len(),
                    buffers.len()
                ),
            });
        }
        let bytes = bytemuck::bytes_of(params);
        if bytes.len() as u64 > SLOT {
            return Err(WgpuError::Command {
                what: self.what,
                message: format!("parameters of `{}` exceed a slot", kernel.desc.label),
            });
        }
        if self.uniforms.len() as u64 >= SLOT * SLOTS {
            self.flush()?;
        }
        let offset = self.uniforms.len() as u64;
        self.uniforms.extend_from_slice(bytes);
        self.uniforms.resize((offset + SLOT) as usize, 0);
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.state.arena,
                offset,
                size: NonZeroU64::new(bytes.len() as u64),
            }),
        }];
        for (&(binding, _), buf) in kernel.desc.storage.iter().zip(buffers) {
            entries.push(wgpu::BindGroupEntry {
                binding,
                resource: buf.as_entire_binding(),
            });
        }
        let bind_group = self
            .ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(kernel.desc.label),
                layout: &kernel.layout,
                entries: &entries,
            });
        let pipeline = kernel.pipeline.clone();
        let label = kernel.desc.label;
        let enc = self.encoder();
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(label),
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        Ok(())
    }

    /// Copies `bytes` from `src` at `src_offset` to `dst` at `dst_offset`.
    pub fn copy(
        &mut self,
        src: &wgpu::Buffer,
        src_offset: u64,
        dst: &wgpu::Buffer,
        dst_offset: u64,
        bytes: u64,
    ) {
        if bytes > 0 {
            self.encoder()
                .copy_buffer_to_buffer(src, src_offset, dst, dst_offset, bytes);
        }
    }

    /// Zeroes the first `bytes` of `dst` (a multiple of 4).
    pub fn clear(&mut self, dst: &wgpu::Buffer, bytes: u64) {
        self.encoder().clear_buffer(dst, 0, Some(bytes));
    }

    /// Writes the arena and submits what is recorded so far.
    fn flush(&mut self) -> Result<(), WgpuError> {
        if !self.uniforms.is_empty() {
            self.ctx
                .queue
                .write_buffer(&self.state.arena, 0, &self.uniforms);
            self.uniforms.clear();
        }
        if let Some(enc) = self.encoder.take() {
            self.ctx.queue.submit(Some(enc.finish()));
        }
        Ok(())
    }

    /// Submits the batch and reports any validation or memory error it caused.
    pub fn submit(mut self) -> Result<(), WgpuError> {
        self.flush()?;
        self.check()
    }

    fn check(&mut self) -> Result<(), WgpuError> {
        let what = self.what;
        let mut first: Option<String> = None;
        if let Some(v) = self.validation.take() {
            if let Some(e) = pollster::block_on(v.pop()) {
                first.get_or_insert(e.to_string());
            }
        }
        if let Some(o) = self.oom.take() {
            if let Some(e) = pollster::block_on(o.pop()) {
                first.get_or_insert(e.to_string());
            }
        }
        if let Some(e) = self.ctx.take_stray() {
            first.get_or_insert(e);
        }
        match first {
            Some(message) => Err(WgpuError::Command { what, message }),
            None => Ok(()),
        }
    }

    /// Submits the batch after copying `dst.len()` bytes of `src` (from `offset`) into the
    /// staging buffer, waits for the device and copies those bytes to `dst`.
    pub fn submit_and_read(
        mut self,
        src: &wgpu::Buffer,
        offset: u64,
        dst: &mut [u8],
    ) -> Result<(), WgpuError> {
        let bytes = dst.len() as u64;
        if bytes == 0 {
            return self.submit();
        }
        let need = bytes.div_ceil(wgpu::COPY_BUFFER_ALIGNMENT) * wgpu::COPY_BUFFER_ALIGNMENT;
        let staging = match &self.state.staging {
            Some(b) if b.size() >= need => b.clone(),
            _ => {
                let b = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("staging (read-back)"),
                    size: need.max(256),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                self.state.staging = Some(b.clone());
                b
            }
        };
        self.copy(src, offset, &staging, 0, need);
        self.flush()?;
        self.check()?;
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, 0..need, move |r| {
            let _ = tx.send(r);
        });
        self.ctx
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| WgpuError::Device {
                reason: e.to_string(),
            })?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                return Err(WgpuError::Map {
                    reason: e.to_string(),
                })
            }
            Err(_) => {
                return Err(WgpuError::Map {
                    reason: "the map callback never ran".into(),
                })
            }
        }
        let copied = match staging.get_mapped_range(0..need) {
            Ok(view) => {
                dst.copy_from_slice(&view[..dst.len()]);
                Ok(())
            }
            Err(e) => Err(WgpuError::Map {
                reason: e.to_string(),
            }),
        };
        staging.unmap();
        copied
    }
}
