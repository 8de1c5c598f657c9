//! The device context: adapter, device and queue, the uniform arena, the staging buffer
//! (grown, never shrunk, reused), the error scopes, and [`Recorder`], the one `dispatch`
//! helper every stage uses.
//!
//! The context keeps no table of kernels or scratch buffers: each stage file owns them
//! (`kernel.rs`: a stage's kernels, built once from its WGSL module, and its scratch
//! buffers). The `stages!` line in lib.rs gathers every stage: their `Kernels` are built by
//! [`Context::new`] (so every shader's bindings are checked once, at start-up), their
//! `Scratch` lives behind the state lock and is reached with [`Recorder::scratch`], and
//! their WGSL modules make up `shaders::STAGES`.
//!
//! Uniform parameters live in an arena buffer of 256-byte slots: each dispatch of a batch
//! takes the next slot, and the arena is written once when the batch is submitted, so one
//! command buffer may dispatch a kernel many times with different parameters. The state lock
//! is held from the first dispatch of a batch to its submission (and read-back), so batches
//! from several threads never interleave their arena writes or share a scratch buffer.

use crate::error::WgpuError;
use crate::kernel::{Grown, Kernel};
use crate::{StageKernels, StageScratch};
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

struct State {
    arena: wgpu::Buffer,
    scratch: StageScratch,
    staging: Option<wgpu::Buffer>,
}

/// Device, pipelines and reusable buffers.
pub(crate) struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Every stage's kernels (`stages!` in lib.rs).
    pub kernels: StageKernels,
    state: Mutex<State>,
    /// Errors outside any error scope (and device loss), reported by the next submission.
    stray: Arc<Mutex<Option<String>>>,
}

/// Rounds a byte size up to the 16-byte multiple every binding uses (vec4 arrays).
pub(crate) fn padded(bytes: u64) -> u64 {
    bytes.max(16).div_ceil(16) * 16
}

impl Context {
    /// Opens the first suitable Vulkan adapter and builds every stage's kernels.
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
        let kernels = StageKernels::build(&device)?;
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
                scratch: StageScratch::default(),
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

impl<'a> Recorder<'a> {
    /// The context the batch records on (its kernels, limits and device).
    pub fn ctx(&self) -> &'a Context {
        self.ctx
    }

    /// The scratch buffer `which` picks from the stages' scratch (`|s| &mut s.stage.buffer`),
    /// at least `bytes` long (grown if needed, as a new buffer named `label`; contents are
    /// undefined after growth).
    pub fn scratch(
        &mut self,
        which: impl FnOnce(&mut StageScratch) -> &mut Grown,
        label: &str,
        bytes: u64,
    ) -> Result<wgpu::Buffer, WgpuError> {
        let ctx = self.ctx;
        which(&mut self.state.scratch).get(ctx, label, bytes)
    }

    fn encoder(&mut self) -> &mut wgpu::CommandEncoder {
        self.encoder.get_or_insert_with(|| self.ctx.new_encoder())
    }

    /// Runs `kernel` over `invocations` (one per pixel, chunk or line segment; the kernel
    /// bounds-checks its index against the count in `params`). `buffers` follow the kernel's
    /// storage bindings in order.
    pub fn dispatch<P: Pod>(
        &mut self,
        kernel: &Kernel,
        params: &P,
        buffers: &[&wgpu::Buffer],
        invocations: u32,
    ) -> Result<(), WgpuError> {
        self.dispatch_groups(kernel, params, buffers, groups(invocations)?)
    }

    /// Like [`Self::dispatch`] with explicit workgroup counts.
    pub fn dispatch_groups<P: Pod>(
        &mut self,
        kernel: &Kernel,
        params: &P,
        buffers: &[&wgpu::Buffer],
        groups: [u32; 3],
    ) -> Result<(), WgpuError> {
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
