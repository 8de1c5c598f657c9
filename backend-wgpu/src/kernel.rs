//! What a stage is made of (crate docs, "For implementors"): its kernels ([`KernelDesc`]:
//! entry point, label, storage bindings), built once from its WGSL [`Module`] into
//! [`Kernel`]s by its `Kernels::build`, and its scratch buffers ([`Grown`]) in its
//! `Scratch` struct; [`stages!`] registers a stage in one line. The context dispatches the
//! kernels (`context::Recorder`).

use crate::context::{padded, Context};
use crate::error::WgpuError;
use crate::shaders::Stage;
use std::num::NonZeroU64;

/// How a kernel accesses a storage binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Access {
    Read,
    ReadWrite,
}

/// A compute kernel: an entry point of a stage's module and its storage bindings (binding 0
/// is always the stage's uniform `Params`).
pub(crate) struct KernelDesc {
    pub entry: &'static str,
    pub label: &'static str,
    pub storage: &'static [(u32, Access)],
}

/// A kernel built for the device: its pipeline and bind-group layout.
pub(crate) struct Kernel {
    pub desc: &'static KernelDesc,
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

/// A stage's WGSL module compiled for the device, from which its kernels are built.
pub(crate) struct Module<'d> {
    device: &'d wgpu::Device,
    stage: Stage,
    module: wgpu::ShaderModule,
}

impl<'d> Module<'d> {
    /// Compiles `stage` (the prelude, then the stage's source).
    pub fn new(device: &'d wgpu::Device, stage: Stage) -> Result<Self, WgpuError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let src = stage.module_source();
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(stage.name),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(WgpuError::Shader {
                kernel: stage.name,
                message: e.to_string(),
            });
        }
        Ok(Self {
            device,
            stage,
            module,
        })
    }

    /// Builds the kernel `desc`: its bind-group layout (the uniform `Params` at binding 0,
    /// then `desc.storage`) and its pipeline; binding errors are returned here.
    pub fn kernel(&self, desc: &'static KernelDesc) -> Result<Kernel, WgpuError> {
        let device = self.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: NonZeroU64::new(self.stage.params_size as u64),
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
            module: &self.module,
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
        Ok(Kernel {
            desc,
            pipeline,
            layout,
        })
    }
}

/// A scratch buffer: grown on demand (contents undefined after growth), never shrunk,
/// reused. Stages keep theirs in their `Scratch` struct; pools and grids keep their own.
#[derive(Debug, Default)]
pub(crate) struct Grown(Option<wgpu::Buffer>);

impl Grown {
    /// The buffer, at least `bytes` long (padded).
    pub fn get(
        &mut self,
        ctx: &Context,
        label: &str,
        bytes: u64,
    ) -> Result<wgpu::Buffer, WgpuError> {
        match &self.0 {
            Some(b) if b.size() >= padded(bytes) => Ok(b.clone()),
            _ => {
                let b = ctx.storage_buffer(label, bytes)?;
                self.0 = Some(b.clone());
                Ok(b)
            }
        }
    }

    /// The buffer, if one was made.
    pub fn buffer(&self) -> Option<&wgpu::Buffer> {
        self.0.as_ref()
    }
}

/// Registers the stages, one line each (crate docs, "For implementors"): declares
/// `mod <stage>;` and gathers what each stage module defines — `Kernels` (with
/// `Kernels::build(&wgpu::Device)`) into `StageKernels`, built once by `Context::new`;
/// `Scratch` (`Default`) into `StageScratch`, behind the state lock; `SHADERS`, its WGSL
/// modules, into `SHADERS` (`shaders::STAGES`). A stage without scratch
/// buffers sets `type Scratch = ();`.
macro_rules! stages {
    ($($m:ident,)*) => {
        $(mod $m;)*

        /// Every stage's pipelines and bind-group layouts, built once at start-up.
        pub(crate) struct StageKernels {
            $(pub(crate) $m: $m::Kernels,)*
        }

        impl StageKernels {
            /// Builds every stage's kernels (in registration order).
            pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
                Ok(Self {
                    $($m: $m::Kernels::build(device)?,)*
                })
            }
        }

        /// Every stage's scratch buffers (behind the context's state lock).
        #[derive(Debug, Default)]
        // A stage without scratch buffers has `()`, never read.
        #[allow(dead_code)]
        pub(crate) struct StageScratch {
            $(pub(crate) $m: $m::Scratch,)*
        }

        /// The number of WGSL modules of all stages.
        const MODULES: usize = 0 $(+ $m::SHADERS.len())*;

        /// Every stage's WGSL modules, in registration order.
        const SHADERS: [shaders::Stage; MODULES] = {
            let mut out = [shaders::Stage {
                name: "",
                source: "",
                params_size: 0,
            }; MODULES];
            let mut i = 0;
            $(
                let s = $m::SHADERS;
                let mut j = 0;
                while j < s.len() {
                    out[i] = s[j];
                    i += 1;
                    j += 1;
                }
            )*
            out
        };
    };
}
pub(crate) use stages;
