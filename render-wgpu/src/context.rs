//! The device: the first Vulkan adapter (the pattern of `spindrift-wgpu`'s
//! `Context::new`), with `FLOAT32_BLENDABLE` (additive blending into R32Float and
//! Rgba32Float targets), error scopes around every frame and callbacks that keep errors
//! raised outside any scope (and device loss) for the next check.

use crate::error::GpuRenderError;
use crate::shaders::Shader;
use std::sync::{Arc, Mutex};

/// Adapter, device and queue.
pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Errors outside any error scope (and device loss), reported by the next check.
    stray: Arc<Mutex<Option<String>>>,
}

/// The error scopes of one batch of work (out-of-memory, then validation).
pub(crate) struct Scope {
    validation: wgpu::ErrorScopeGuard,
    oom: wgpu::ErrorScopeGuard,
}

impl Gpu {
    /// Opens the first Vulkan adapter and its device.
    pub fn new() -> Result<Gpu, GpuRenderError> {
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
        .map_err(|e| GpuRenderError::NoAdapter {
            reason: e.to_string(),
        })?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let features = wgpu::Features::FLOAT32_BLENDABLE;
        if !adapter.features().contains(features) {
            return Err(GpuRenderError::device(format!(
                "adapter `{}` lacks FLOAT32_BLENDABLE: the thickness and whitewater passes add \
                 f32 values by blending",
                info.name
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("spindrift-render-wgpu"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuRenderError::device(e.to_string()))?;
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
        Ok(Gpu {
            device,
            queue,
            info,
            limits,
            stray,
        })
    }

    /// Opens the error scopes of a batch (see [`Scope::finish`]).
    pub fn scope(&self) -> Scope {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        Scope { validation, oom }
    }

    /// The shader module of `shader` (its parts concatenated).
    pub fn module(&self, shader: &Shader) -> wgpu::ShaderModule {
        self.device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(shader.name),
                source: wgpu::ShaderSource::Wgsl(shader.source().into()),
            })
    }

    /// A command encoder.
    pub fn encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// Submits `encoder` and waits until the device has run it.
    pub fn submit_wait(&self, encoder: wgpu::CommandEncoder) -> Result<(), GpuRenderError> {
        self.queue.submit(Some(encoder.finish()));
        self.wait()
    }

    /// Waits until the device is idle.
    pub fn wait(&self) -> Result<(), GpuRenderError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuRenderError::device(e.to_string()))
    }

    fn take_stray(&self) -> Option<String> {
        self.stray.lock().ok().and_then(|mut s| s.take())
    }
}

impl Scope {
    /// Closes the scopes: the first validation, out-of-memory or stray error of the batch,
    /// if any, as [`GpuRenderError::Device`] (`what` names the batch).
    pub fn finish(self, gpu: &Gpu, what: &str) -> Result<(), GpuRenderError> {
        let mut first: Option<String> = None;
        if let Some(e) = pollster::block_on(self.validation.pop()) {
            first.get_or_insert(e.to_string());
        }
        if let Some(e) = pollster::block_on(self.oom.pop()) {
            first.get_or_insert(e.to_string());
        }
        if let Some(e) = gpu.take_stray() {
            first.get_or_insert(e);
        }
        match first {
            Some(e) => Err(GpuRenderError::device(format!("{what}: {e}"))),
            None => Ok(()),
        }
    }
}
