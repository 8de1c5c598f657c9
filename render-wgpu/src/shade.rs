//! The shade pass (CPU twin: `spindrift_render::shade`): a full-screen pass that takes
//! normals from the smoothed depth and shades the liquid over the background (Fresnel,
//! refraction, Beer–Lambert, deep colour, sun) into an Rgba32Float target.

use crate::common::{self, GpuView, Target};
use crate::context::Gpu;
use crate::shaders::{Shader, COMMON, OPTICS};
use bytemuck::{Pod, Zeroable};
use spindrift_render::{Look, View};

/// The module: common + optics + shade.wgsl.
pub(crate) const SHADER: Shader = Shader {
    name: "shade",
    parts: &[COMMON, OPTICS, include_str!("../shaders/shade.wgsl")],
    params_size: Some(std::mem::size_of::<Params>()),
    fragment_entries: &["fs_main"],
};

/// shade.wgsl `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct Params {
    view: GpuView,
    absorption: [f32; 3],
    d_p: f32,
    deep_color: [f32; 3],
    k_refr: f32,
}
const _: () = assert!(std::mem::size_of::<Params>() == 112);

/// The pass: pipeline, uniform, bind group and target.
pub(crate) struct Shade {
    pipeline: wgpu::RenderPipeline,
    params: wgpu::Buffer,
    group: wgpu::BindGroup,
    /// The shaded colour (linear rgb).
    pub target: Target,
}

impl Shade {
    /// Builds the pipeline and a `w` × `h` target over the smoothed `depth`, the blurred
    /// `thickness` and the `background`.
    pub fn new(
        gpu: &Gpu,
        (w, h): (u32, u32),
        depth: &wgpu::TextureView,
        thickness: &wgpu::TextureView,
        background: &wgpu::TextureView,
    ) -> Shade {
        let module = gpu.module(&SHADER);
        let frag = wgpu::ShaderStages::FRAGMENT;
        let layout = common::bind_group_layout(
            gpu,
            "shade",
            &[
                common::uniform_entry(0, frag, std::mem::size_of::<Params>()),
                common::texture_entry(1, frag),
                common::texture_entry(2, frag),
                common::texture_entry(3, frag),
            ],
        );
        let pl = common::pipeline_layout(gpu, "shade", &layout);
        let format = wgpu::TextureFormat::Rgba32Float;
        let pipeline = common::pipeline(gpu, "shade", &module, &pl, "fs_main", format, None, None);
        let params = common::uniform_buffer(gpu, "shade params", std::mem::size_of::<Params>());
        let group = common::bind_group(
            gpu,
            "shade",
            &layout,
            &[
                params.as_entire_binding(),
                wgpu::BindingResource::TextureView(depth),
                wgpu::BindingResource::TextureView(thickness),
                wgpu::BindingResource::TextureView(background),
            ],
        );
        Shade {
            pipeline,
            params,
            group,
            target: common::target(gpu, "shaded colour", w, h, format),
        }
    }

    /// Records the pass (renderer.rs: `shade::shade(view, look, d_p, …)`).
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        view: &View,
        look: &Look,
        d_p: f32,
    ) {
        let params = Params {
            view: GpuView::new(view),
            absorption: look.absorption,
            d_p,
            deep_color: look.deep_color,
            k_refr: look.refraction * view.camera.height as f32,
        };
        gpu.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        common::fullscreen(
            encoder,
            "shade",
            &self.pipeline,
            &self.group,
            &self.target.view,
        );
    }
}
