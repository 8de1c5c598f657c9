//! The whitewater pass (CPU twin: `spindrift_render::whitewater::splat_diffuse`): spray,
//! foam and bubbles as instanced screen-aligned quads pulled from a storage buffer,
//! depth-tested per fragment against the opaque and smoothed liquid depths, each class's
//! density added (additive blending) into its channel of an Rgba32Float target.

use crate::common::{self, GpuView, Growable, Target};
use crate::context::Gpu;
use crate::error::GpuRenderError;
use crate::shaders::{Shader, COMMON, OPTICS, RASTER};
use bytemuck::{Pod, Zeroable};
use spindrift_render::{DiffusePoint, Look, View};

/// The module: common + raster + optics + whitewater.wgsl.
pub(crate) const SHADER: Shader = Shader {
    name: "whitewater",
    parts: &[
        COMMON,
        RASTER,
        OPTICS,
        include_str!("../shaders/whitewater.wgsl"),
    ],
    params_size: Some(std::mem::size_of::<Params>()),
    fragment_entries: &["fs_main"],
};

/// whitewater.wgsl `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct Params {
    view: GpuView,
    sizes: [f32; 3],
    d_p: f32,
    strength: [f32; 3],
    _pad0: f32,
    absorption: [f32; 3],
    _pad1: f32,
}
const _: () = assert!(std::mem::size_of::<Params>() == 128);

/// whitewater.wgsl `Diffuse`: a `DiffusePoint` with its class code.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct GpuDiffuse {
    position: [f32; 3],
    class: u32,
}
const _: () = assert!(std::mem::size_of::<GpuDiffuse>() == 16);

/// The pass: pipeline, layout, uniform, particle buffer and the density target.
pub(crate) struct Whitewater {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    diffuse: Growable,
    packed: Vec<GpuDiffuse>,
    /// Densities: r spray, g foam, b bubble.
    pub target: Target,
}

impl Whitewater {
    /// Builds the pipeline and a `w` × `h` target.
    pub fn new(gpu: &Gpu, w: u32, h: u32) -> Whitewater {
        let module = gpu.module(&SHADER);
        let frag = wgpu::ShaderStages::FRAGMENT;
        let layout = common::bind_group_layout(
            gpu,
            "whitewater",
            &[
                common::uniform_entry(
                    0,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    std::mem::size_of::<Params>(),
                ),
                common::storage_entry(1, wgpu::ShaderStages::VERTEX),
                common::texture_entry(2, frag),
                common::texture_entry(3, frag),
                common::texture_entry(4, frag),
            ],
        );
        let pl = common::pipeline_layout(gpu, "whitewater", &layout);
        let format = wgpu::TextureFormat::Rgba32Float;
        let pipeline = common::pipeline(
            gpu,
            "whitewater",
            &module,
            &pl,
            "fs_main",
            format,
            Some(common::ADD),
            None,
        );
        Whitewater {
            pipeline,
            layout,
            params: common::uniform_buffer(gpu, "whitewater params", std::mem::size_of::<Params>()),
            diffuse: Growable::new(gpu, "diffuse particles"),
            packed: Vec::new(),
            target: common::target(gpu, "whitewater densities", w, h, format),
        }
    }

    /// Uploads the diffuse particles and records the pass; the textures are the depth
    /// test's (`DepthTest`: opaque in the background's alpha, liquid, thickness).
    #[allow(clippy::too_many_arguments)] // the pass's inputs, in binding order
    pub fn encode(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        view: &View,
        look: &Look,
        d_p: f32,
        diffuse: &[DiffusePoint],
        (background, liquid, thickness): (
            &wgpu::TextureView,
            &wgpu::TextureView,
            &wgpu::TextureView,
        ),
    ) -> Result<(), GpuRenderError> {
        let n = u32::try_from(diffuse.len())
            .ok()
            .filter(|n| n.checked_mul(6).is_some())
            .ok_or_else(|| GpuRenderError::device("too many diffuse particles for one draw"))?;
        self.packed.clear();
        self.packed.extend(diffuse.iter().map(|p| GpuDiffuse {
            position: p.position,
            class: p.class as u32,
        }));
        let params = Params {
            view: GpuView::new(view),
            sizes: look.diffuse_size,
            d_p,
            strength: look.diffuse_strength,
            _pad0: 0.0,
            absorption: look.absorption,
            _pad1: 0.0,
        };
        gpu.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        self.diffuse
            .upload(gpu, bytemuck::cast_slice(&self.packed))?;
        let group = common::bind_group(
            gpu,
            "whitewater",
            &self.layout,
            &[
                self.params.as_entire_binding(),
                self.diffuse.buffer().as_entire_binding(),
                wgpu::BindingResource::TextureView(background),
                wgpu::BindingResource::TextureView(liquid),
                wgpu::BindingResource::TextureView(thickness),
            ],
        );
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("whitewater"),
            color_attachments: &[Some(common::attachment(&self.target.view, 0.0))],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.draw(0..6, 0..n);
        Ok(())
    }
}
