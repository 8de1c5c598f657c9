//! The composite pass (CPU twin: `whitewater::composite` and the sRGB table of
//! renderer.rs): a full-screen pass that lays the whitewater over the shaded liquid and
//! writes the 8-bit sRGB bytes into an Rgba8Unorm target (not *Srgb: the shader computes
//! the CPU table's bytes itself), then the read-back into an `RgbImage` (rows copied with
//! 256-byte alignment, padding stripped).

use crate::common::{self, Target};
use crate::context::Gpu;
use crate::error::GpuRenderError;
use crate::shaders::{Shader, COMMON};
use image::RgbImage;

/// The module: common + composite.wgsl.
pub(crate) const SHADER: Shader = Shader {
    name: "composite",
    parts: &[COMMON, include_str!("../shaders/composite.wgsl")],
    params_size: None,
    fragment_entries: &["fs_main"],
};

/// The pass: pipeline, bind group, the 8-bit target and its read-back buffer.
pub(crate) struct Composite {
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
    target: Target,
    readback: wgpu::Buffer,
    size: (u32, u32),
}

impl Composite {
    /// Builds the pipeline and a `w` × `h` target over the shaded `color` and the
    /// whitewater `density`.
    pub fn new(
        gpu: &Gpu,
        (w, h): (u32, u32),
        color: &wgpu::TextureView,
        density: &wgpu::TextureView,
    ) -> Composite {
        let module = gpu.module(&SHADER);
        let frag = wgpu::ShaderStages::FRAGMENT;
        let layout = common::bind_group_layout(
            gpu,
            "composite",
            &[
                common::texture_entry(0, frag),
                common::texture_entry(1, frag),
            ],
        );
        let pl = common::pipeline_layout(gpu, "composite", &layout);
        let format = wgpu::TextureFormat::Rgba8Unorm;
        let pipeline = common::pipeline(
            gpu,
            "composite",
            &module,
            &pl,
            "fs_main",
            format,
            None,
            None,
        );
        let group = common::bind_group(
            gpu,
            "composite",
            &layout,
            &[
                wgpu::BindingResource::TextureView(color),
                wgpu::BindingResource::TextureView(density),
            ],
        );
        Composite {
            pipeline,
            group,
            target: common::target(gpu, "image", w, h, format),
            readback: common::readback_buffer(gpu, "image read-back", (w, h, 4)),
            size: (w, h),
        }
    }

    /// Records the pass and the copy of the image into the read-back buffer.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        common::fullscreen(
            encoder,
            "composite",
            &self.pipeline,
            &self.group,
            &self.target.view,
        );
        common::copy_to_buffer(
            encoder,
            &self.target.texture,
            &self.readback,
            (self.size.0, self.size.1, 4),
        );
    }

    /// Maps the read-back buffer (the copy submitted) into an 8-bit RGB image.
    pub fn read(&self, gpu: &Gpu) -> Result<RgbImage, GpuRenderError> {
        let (w, h) = self.size;
        let rgba = common::map_rows(gpu, &self.readback, (w, h, 4))?;
        let rgb: Vec<u8> = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        RgbImage::from_raw(w, h, rgb)
            .ok_or_else(|| GpuRenderError::device("read-back: short image"))
    }
}
