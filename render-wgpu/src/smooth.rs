//! The smooth pass (CPU twin: `spindrift_render::smooth`): the narrow-range depth filter
//! as `iterations` × (horizontal, vertical) full-screen passes ping-ponging between two
//! R32Float targets (raw → a → b → a → … → b), then the separable thickness blur
//! (thickness → tmp → out, the vertical pass masked by the raw depth). The Gaussian
//! weights are computed here exactly as the CPU computes them and read from storage
//! buffers.

use crate::common::{self, GpuView, Target};
use crate::context::Gpu;
use crate::shaders::{Shader, COMMON};
use bytemuck::{Pod, Zeroable};
use spindrift_render::smooth::NarrowRange;
use spindrift_render::View;

/// The module: common + smooth.wgsl.
pub(crate) const SHADER: Shader = Shader {
    name: "smooth",
    parts: &[COMMON, include_str!("../shaders/smooth.wgsl")],
    params_size: Some(std::mem::size_of::<Params>()),
    fragment_entries: &["fs_narrow_range", "fs_blur"],
};

/// smooth.wgsl `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct Params {
    view: GpuView,
    radius: f32,
    range: f32,
    max_px: u32,
    horizontal: u32,
    blur_r: u32,
    _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<Params>() == 112);

/// Largest `max_px` (`Look::validate`) and blur half-width (`blur_thickness`'s clamp).
const MAX_R: usize = 64;

/// smooth.rs `pass`'s `weights_by_r`, flattened: row r (r + 1 weights) from r(r+1)/2.
fn narrow_range_weights(max_px: u32) -> Vec<f32> {
    let mut out = Vec::new();
    for r in 0..=max_px as usize {
        let sigma = (r as f32 * 0.5).max(0.5);
        out.extend((0..=r).map(|i| (-((i * i) as f32) / (2.0 * sigma * sigma)).exp()));
    }
    out
}

/// smooth.rs `blur_thickness`'s half-width and normalised weights for σ = `sigma_px`.
fn blur_weights(sigma_px: f32) -> (u32, Vec<f32>) {
    let r = (2.0 * sigma_px).ceil().clamp(0.0, MAX_R as f32) as usize;
    if r == 0 {
        // The CPU returns the thickness as it is: one weight of 1.
        return (0, vec![1.0]);
    }
    let wts: Vec<f32> = (0..=r)
        .map(|i| (-((i * i) as f32) / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let norm = wts[0] + 2.0 * wts[1..].iter().sum::<f32>();
    (r as u32, wts.iter().map(|w| w / norm).collect())
}

/// The pass: two pipelines sharing a layout, uniforms per direction, the weights, the
/// ping-pong targets and every bind group (the textures never change).
pub(crate) struct Smooth {
    narrow: wgpu::RenderPipeline,
    blur: wgpu::RenderPipeline,
    params_h: wgpu::Buffer,
    params_v: wgpu::Buffer,
    blur_weights: wgpu::Buffer,
    iterations: u32,
    a: Target,
    b: Target,
    tmp: Target,
    /// The blurred thickness.
    pub thickness: Target,
    /// Bind groups: narrow range from raw (h), from a (v), from b (h); blur from the
    /// splatted thickness (h), from tmp (v).
    groups: [wgpu::BindGroup; 5],
    /// The smoothed depth: `b`, or the raw depth without iterations.
    pub depth: wgpu::TextureView,
}

impl Smooth {
    /// Builds the pipelines, `w` × `h` targets and bind groups over the splat pass's
    /// `raw` depth and `thickness`; `max_px` and `iterations` are the look's.
    pub fn new(
        gpu: &Gpu,
        (w, h): (u32, u32),
        raw: &wgpu::TextureView,
        thickness: &wgpu::TextureView,
        max_px: u32,
        iterations: u32,
    ) -> Smooth {
        let module = gpu.module(&SHADER);
        let frag = wgpu::ShaderStages::FRAGMENT;
        let layout = common::bind_group_layout(
            gpu,
            "smooth",
            &[
                common::uniform_entry(0, frag, std::mem::size_of::<Params>()),
                common::texture_entry(1, frag),
                common::storage_entry(2, frag),
                common::texture_entry(3, frag),
            ],
        );
        let pl = common::pipeline_layout(gpu, "smooth", &layout);
        let r32 = wgpu::TextureFormat::R32Float;
        let narrow = common::pipeline(
            gpu,
            "narrow range",
            &module,
            &pl,
            "fs_narrow_range",
            r32,
            None,
            None,
        );
        let blur = common::pipeline(
            gpu,
            "thickness blur",
            &module,
            &pl,
            "fs_blur",
            r32,
            None,
            None,
        );
        let size = std::mem::size_of::<Params>();
        let params_h = common::uniform_buffer(gpu, "smooth params (h)", size);
        let params_v = common::uniform_buffer(gpu, "smooth params (v)", size);
        let weights = narrow_range_weights(max_px.min(MAX_R as u32));
        let storage = |label: &str, bytes: u64| {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(16),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let nr_weights = storage("narrow-range weights", 4 * weights.len() as u64);
        gpu.queue
            .write_buffer(&nr_weights, 0, bytemuck::cast_slice(&weights));
        let blur_weights = storage("blur weights", 4 * (MAX_R as u64 + 1));
        let a = common::target(gpu, "smoothed depth a", w, h, r32);
        let b = common::target(gpu, "smoothed depth b", w, h, r32);
        let tmp = common::target(gpu, "thickness blur tmp", w, h, r32);
        let out = common::target(gpu, "blurred thickness", w, h, r32);
        let group = |params: &wgpu::Buffer, src: &wgpu::TextureView, wts: &wgpu::Buffer| {
            common::bind_group(
                gpu,
                "smooth",
                &layout,
                &[
                    params.as_entire_binding(),
                    wgpu::BindingResource::TextureView(src),
                    wts.as_entire_binding(),
                    wgpu::BindingResource::TextureView(raw),
                ],
            )
        };
        let groups = [
            group(&params_h, raw, &nr_weights),
            group(&params_v, &a.view, &nr_weights),
            group(&params_h, &b.view, &nr_weights),
            group(&params_h, thickness, &blur_weights),
            group(&params_v, &tmp.view, &blur_weights),
        ];
        let depth = if iterations > 0 {
            b.view.clone()
        } else {
            raw.clone()
        };
        Smooth {
            narrow,
            blur,
            params_h,
            params_v,
            blur_weights,
            iterations,
            a,
            b,
            tmp,
            thickness: out,
            groups,
            depth,
        }
    }

    /// The texture of [`Smooth::depth`] when there are iterations (`b`; `None`: the raw
    /// depth's).
    pub fn depth_texture(&self) -> Option<&wgpu::Texture> {
        (self.iterations > 0).then_some(&self.b.texture)
    }

    /// Records the filter (renderer.rs: `narrow_range` with `p`, then `blur_thickness` with
    /// σ = `sigma_px`).
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        view: &View,
        p: &NarrowRange,
        sigma_px: f32,
    ) {
        let (blur_r, wts) = blur_weights(sigma_px);
        let params = |horizontal| Params {
            view: GpuView::new(view),
            radius: p.radius,
            range: p.range,
            max_px: p.max_px.min(MAX_R as u32),
            horizontal,
            blur_r,
            _pad: [0; 3],
        };
        gpu.queue
            .write_buffer(&self.params_h, 0, bytemuck::bytes_of(&params(1)));
        gpu.queue
            .write_buffer(&self.params_v, 0, bytemuck::bytes_of(&params(0)));
        gpu.queue
            .write_buffer(&self.blur_weights, 0, bytemuck::cast_slice(&wts));
        for i in 0..self.iterations {
            let h = if i == 0 {
                &self.groups[0]
            } else {
                &self.groups[2]
            };
            common::fullscreen(encoder, "narrow range (h)", &self.narrow, h, &self.a.view);
            common::fullscreen(
                encoder,
                "narrow range (v)",
                &self.narrow,
                &self.groups[1],
                &self.b.view,
            );
        }
        common::fullscreen(
            encoder,
            "thickness blur (h)",
            &self.blur,
            &self.groups[3],
            &self.tmp.view,
        );
        common::fullscreen(
            encoder,
            "thickness blur (v)",
            &self.blur,
            &self.groups[4],
            &self.thickness.view,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_have_the_cpu_layout() {
        let w = narrow_range_weights(3);
        assert_eq!(w.len(), 1 + 2 + 3 + 4);
        assert_eq!(w[0], 1.0);
        assert_eq!(w[3 * 4 / 2], 1.0); // row 3 starts at 6
        let (r, b) = blur_weights(1.2);
        assert_eq!(r, 3);
        let total = b[0] + 2.0 * b[1..].iter().sum::<f32>();
        assert!((total - 1.0).abs() < 1e-6);
        assert_eq!(blur_weights(0.0), (0, vec![1.0]));
    }
}
