//! The splat pass (CPU twin: `spindrift_render::splat` with `raster::project_all`): the
//! fluid particles as instanced screen-aligned quads, positions pulled from a storage
//! buffer. Two render passes over the same instances:
//!
//! 1. depth: `fs_depth` writes the sphere's front depth to the R32Float `raw` target and
//!    `z · 2⁻ᵏ` to a Depth32Float buffer (compare Less), so the nearest sphere wins as in
//!    `if z < dband[k]` — exactly, since scaling by a power of two keeps every f32 and
//!    its order;
//! 2. thickness: `fs_thickness` adds the chord `2h` into the R32Float `thickness` target
//!    (additive blending, no depth test), in instance order as the CPU adds in splat order.

use crate::common::{self, GpuView, Growable, Target, EMPTY};
use crate::context::Gpu;
use crate::error::GpuRenderError;
use crate::shaders::{Shader, COMMON, RASTER};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use spindrift_render::View;

/// The module: common + raster + splat.wgsl.
pub(crate) const SHADER: Shader = Shader {
    name: "splat",
    parts: &[COMMON, RASTER, include_str!("../shaders/splat.wgsl")],
    params_size: Some(std::mem::size_of::<Params>()),
    fragment_entries: &["fs_depth", "fs_thickness"],
};

/// splat.wgsl `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct Params {
    view: GpuView,
    inv_far: f32,
    radius: f32,
    _pad: [f32; 2],
}
const _: () = assert!(std::mem::size_of::<Params>() == 96);

/// Exponent limit of the depth scale: particles farther than 2⁶⁰ are dropped (they are
/// behind the sky's `EMPTY` = 10³⁰ or sub-pixel specks).
const MAX_EXP: i32 = 60;

/// `2⁻ᵏ` for the smallest k with every finite particle's distance from the eye below
/// 2ᵏ⁻¹ (so view depths, at most that distance, map into [0, ½)).
fn inv_far(eye: Vec3, fluid: &[[f32; 3]]) -> f32 {
    let far2 = fluid
        .iter()
        .map(|p| Vec3::from_array(*p))
        .filter(|p| p.is_finite())
        .map(|p| (p - eye).length_squared())
        .fold(1.0f32, f32::max);
    let far = far2.sqrt();
    let k = if far.is_finite() {
        (far.log2().ceil() as i32 + 1).clamp(0, MAX_EXP)
    } else {
        MAX_EXP
    };
    f32::from_bits(((127 - k) as u32) << 23)
}

/// The pass: two pipelines sharing a layout, the particle buffer and the targets.
pub(crate) struct Splat {
    depth_pipeline: wgpu::RenderPipeline,
    thickness_pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    fluid: Growable,
    depth_buffer: Target,
    /// The raw splatted depth (`EMPTY` where none).
    pub raw: Target,
    /// The summed chords.
    pub thickness: Target,
}

impl Splat {
    /// Builds the pipelines and `w` × `h` targets.
    pub fn new(gpu: &Gpu, w: u32, h: u32) -> Splat {
        let module = gpu.module(&SHADER);
        let vert = wgpu::ShaderStages::VERTEX;
        let both = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let layout = common::bind_group_layout(
            gpu,
            "splat",
            &[
                common::uniform_entry(0, both, std::mem::size_of::<Params>()),
                common::storage_entry(1, vert),
                common::texture_entry(2, wgpu::ShaderStages::FRAGMENT),
            ],
        );
        let pl = common::pipeline_layout(gpu, "splat", &layout);
        let r32 = wgpu::TextureFormat::R32Float;
        let depth_state = wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        let depth_pipeline = common::pipeline(
            gpu,
            "splat depth",
            &module,
            &pl,
            "fs_depth",
            r32,
            None,
            Some(depth_state),
        );
        let thickness_pipeline = common::pipeline(
            gpu,
            "splat thickness",
            &module,
            &pl,
            "fs_thickness",
            r32,
            Some(common::ADD),
            None,
        );
        Splat {
            depth_pipeline,
            thickness_pipeline,
            layout,
            params: common::uniform_buffer(gpu, "splat params", std::mem::size_of::<Params>()),
            fluid: Growable::new(gpu, "fluid positions"),
            depth_buffer: common::target(
                gpu,
                "splat depth buffer",
                w,
                h,
                wgpu::TextureFormat::Depth32Float,
            ),
            raw: common::target(gpu, "raw depth", w, h, r32),
            thickness: common::target(gpu, "thickness", w, h, r32),
        }
    }

    /// Uploads the particles and records both passes; `background` is the background
    /// target (its alpha is the opaque depth).
    pub fn encode(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        view: &View,
        d_p: f32,
        fluid: &[[f32; 3]],
        background: &wgpu::TextureView,
    ) -> Result<(), GpuRenderError> {
        let n = u32::try_from(fluid.len())
            .ok()
            .filter(|n| n.checked_mul(6).is_some())
            .ok_or_else(|| GpuRenderError::device("too many fluid particles for one draw"))?;
        let params = Params {
            view: GpuView::new(view),
            inv_far: inv_far(view.camera.eye, fluid),
            radius: 0.5 * d_p,
            _pad: [0.0; 2],
        };
        gpu.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        self.fluid.upload(gpu, bytemuck::cast_slice(fluid))?;
        let bg = common::bind_group(
            gpu,
            "splat",
            &self.layout,
            &[
                self.params.as_entire_binding(),
                self.fluid.buffer().as_entire_binding(),
                wgpu::BindingResource::TextureView(background),
            ],
        );
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("splat depth"),
                color_attachments: &[Some(common::attachment(&self.raw.view, EMPTY as f64))],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_buffer.view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.depth_pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.draw(0..6, 0..n);
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("splat thickness"),
                color_attachments: &[Some(common::attachment(&self.thickness.view, 0.0))],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.thickness_pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.draw(0..6, 0..n);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_depth_scale_is_a_power_of_two_beyond_every_particle() {
        let eye = Vec3::new(0.0, 0.0, 2.0);
        let s = inv_far(eye, &[[0.0, 0.0, -5.0], [f32::NAN, 0.0, 0.0]]);
        assert_eq!(s.to_bits() & 0x007f_ffff, 0, "a power of two");
        assert!(7.0 * s < 0.5 && 7.0 * s > 0.125);
        assert!(inv_far(eye, &[]) <= 1.0);
        assert!(inv_far(eye, &[[1e30, 0.0, 0.0]]) > 0.0);
    }
}
