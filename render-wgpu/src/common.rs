//! What every pass shares: the camera uniform ([`GpuView`], the twin of `View` in
//! common.wgsl), the empty-depth sentinel, and small builders for textures, bindings,
//! full-screen pipelines, grown storage buffers and texture read-back.

use crate::context::Gpu;
use crate::error::GpuRenderError;
use bytemuck::{Pod, Zeroable};
use spindrift_render::View;
use std::num::NonZeroU64;

/// `EMPTY` of common.wgsl: the depth of a pixel without liquid (and the opaque depth of the
/// sky) in a texture, standing for `splat::EMPTY` = +∞ (read-backs turn it back into ∞).
pub(crate) const EMPTY: f32 = 1.0e30;

/// camera.rs `View` as the WGSL `View` (80 bytes, 16-byte aligned fields).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct GpuView {
    pub eye: [f32; 3],
    pub focal: f32,
    pub right: [f32; 3],
    pub width: f32,
    pub up: [f32; 3],
    pub height: f32,
    pub forward: [f32; 3],
    pub _pad0: f32,
    pub centre: [f32; 2],
    pub _pad1: [f32; 2],
}
const _: () = assert!(std::mem::size_of::<GpuView>() == 80);

impl GpuView {
    /// The uniform of `view`.
    pub fn new(view: &View) -> GpuView {
        GpuView {
            eye: view.camera.eye.to_array(),
            focal: view.focal,
            right: view.right.to_array(),
            width: view.camera.width as f32,
            up: view.up.to_array(),
            height: view.camera.height as f32,
            forward: view.forward.to_array(),
            _pad0: 0.0,
            centre: view.centre,
            _pad1: [0.0; 2],
        }
    }
}

/// A texture and its full view.
pub(crate) struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

/// A `width` × `height` render target of `format` that later passes sample (and tests
/// read back).
pub(crate) fn target(
    gpu: &Gpu,
    label: &str,
    w: u32,
    h: u32,
    format: wgpu::TextureFormat,
) -> Target {
    let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    Target { texture, view }
}

/// A uniform buffer of `size` bytes.
pub(crate) fn uniform_buffer(gpu: &Gpu, label: &str, size: usize) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// A layout entry: the uniform `Params` of `size` bytes.
pub(crate) fn uniform_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    size: usize,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: NonZeroU64::new(size as u64),
        },
        count: None,
    }
}

/// A layout entry: a read-only storage buffer.
pub(crate) fn storage_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A layout entry: a float texture read with `textureLoad` (not filtered).
pub(crate) fn texture_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// A bind-group layout of `entries`.
pub(crate) fn bind_group_layout(
    gpu: &Gpu,
    label: &str,
    entries: &[wgpu::BindGroupLayoutEntry],
) -> wgpu::BindGroupLayout {
    gpu.device
        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(label),
            entries,
        })
}

/// A bind group whose binding `i` is `resources[i]`.
pub(crate) fn bind_group(
    gpu: &Gpu,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    resources: &[wgpu::BindingResource<'_>],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = resources
        .iter()
        .enumerate()
        .map(|(i, r)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: r.clone(),
        })
        .collect();
    gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// The pipeline layout of one bind group.
pub(crate) fn pipeline_layout(
    gpu: &Gpu,
    label: &str,
    layout: &wgpu::BindGroupLayout,
) -> wgpu::PipelineLayout {
    gpu.device
        .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(layout)],
            immediate_size: 0,
        })
}

/// Additive blending (`dst + src`) of every channel.
pub(crate) const ADD: wgpu::BlendState = wgpu::BlendState {
    color: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    },
    alpha: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    },
};

/// A render pipeline: vertex entry `vs_main` of `module` (no vertex buffers: positions are
/// pulled or generated), fragment entry `fs`, one colour target of `format`.
#[allow(clippy::too_many_arguments)] // the parts of a pipeline descriptor
pub(crate) fn pipeline(
    gpu: &Gpu,
    label: &str,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    fs: &str,
    format: wgpu::TextureFormat,
    blend: Option<wgpu::BlendState>,
    depth: Option<wgpu::DepthStencilState>,
) -> wgpu::RenderPipeline {
    gpu.device
        .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: depth,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module,
                entry_point: Some(fs),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
}

/// A colour attachment cleared to `clear`.
pub(crate) fn attachment(
    view: &wgpu::TextureView,
    clear: f64,
) -> wgpu::RenderPassColorAttachment<'_> {
    wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: wgpu::LoadOp::Clear(wgpu::Color {
                r: clear,
                g: clear,
                b: clear,
                a: clear,
            }),
            store: wgpu::StoreOp::Store,
        },
    }
}

/// Records a full-screen pass: `pipeline` with `bind_group` over every pixel of `target`.
pub(crate) fn fullscreen(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::RenderPipeline,
    bind_group: &wgpu::BindGroup,
    target: &wgpu::TextureView,
) {
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(attachment(target, 0.0))],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind_group, &[]);
    pass.draw(0..3, 0..1);
}

/// A storage buffer that grows (to the next power of two, never shrinking) to hold what
/// is uploaded into it.
pub(crate) struct Growable {
    label: &'static str,
    buffer: wgpu::Buffer,
}

impl Growable {
    /// An empty one (16 bytes: a binding is never empty).
    pub fn new(gpu: &Gpu, label: &'static str) -> Growable {
        Growable {
            label,
            buffer: Self::create(gpu, label, 64),
        }
    }

    fn create(gpu: &Gpu, label: &str, size: u64) -> wgpu::Buffer {
        gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Uploads `bytes` (a multiple of 4), growing the buffer if needed; errors when it
    /// exceeds the device's storage binding size.
    pub fn upload(&mut self, gpu: &Gpu, bytes: &[u8]) -> Result<&wgpu::Buffer, GpuRenderError> {
        let need = (bytes.len() as u64).max(16);
        let cap = gpu
            .limits
            .max_storage_buffer_binding_size
            .min(gpu.limits.max_buffer_size);
        if need > cap {
            return Err(GpuRenderError::device(format!(
                "{}: {} bytes exceed the device's storage binding size of {cap} bytes",
                self.label,
                bytes.len()
            )));
        }
        if self.buffer.size() < need {
            let size = need.next_power_of_two().min(cap.max(need));
            self.buffer = Self::create(gpu, self.label, size.div_ceil(4) * 4);
        }
        if !bytes.is_empty() {
            gpu.queue.write_buffer(&self.buffer, 0, bytes);
        }
        Ok(&self.buffer)
    }

    /// The buffer.
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }
}

/// Bytes per row of a texture copy: `row` rounded up to 256.
pub(crate) fn padded_row(row: u32) -> u32 {
    row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// Copies `texture` (`w` × `h`, `bpp` bytes per pixel) into `buffer` (MAP_READ, at least
/// `padded_row(w·bpp)·h` bytes).
pub(crate) fn copy_to_buffer(
    encoder: &mut wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    buffer: &wgpu::Buffer,
    (w, h, bpp): (u32, u32, u32),
) {
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row(w * bpp)),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
}

/// A read-back buffer for a `w` × `h` texture of `bpp` bytes per pixel.
pub(crate) fn readback_buffer(
    gpu: &Gpu,
    label: &str,
    (w, h, bpp): (u32, u32, u32),
) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: padded_row(w * bpp) as u64 * h as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// Maps `buffer` (filled by [`copy_to_buffer`], the copy submitted) and returns its rows
/// without their padding: `w·bpp` bytes per row, `h` rows.
pub(crate) fn map_rows(
    gpu: &Gpu,
    buffer: &wgpu::Buffer,
    (w, h, bpp): (u32, u32, u32),
) -> Result<Vec<u8>, GpuRenderError> {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    gpu.wait()?;
    match rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(GpuRenderError::device(format!("read-back: {e}"))),
        Err(_) => {
            return Err(GpuRenderError::device(
                "read-back: the map callback never ran",
            ))
        }
    }
    let row = (w * bpp) as usize;
    let stride = padded_row(w * bpp) as usize;
    let out = match buffer.get_mapped_range(..) {
        Ok(view) => {
            let mut out = Vec::with_capacity(row * h as usize);
            for r in view.chunks(stride).take(h as usize) {
                out.extend_from_slice(&r[..row.min(r.len())]);
            }
            Ok(out)
        }
        Err(e) => Err(GpuRenderError::device(format!("read-back: {e}"))),
    };
    buffer.unmap();
    out
}
