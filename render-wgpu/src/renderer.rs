//! [`GpuRenderer`]: the wgpu raster twin of `spindrift_render::Renderer`. It owns the
//! device, every pass (pipelines, layouts and targets of one image size, built once) and
//! renders frames through them, timing each.

use crate::background::Background;
use crate::common::{self, EMPTY};
use crate::composite::Composite;
use crate::context::Gpu;
use crate::error::GpuRenderError;
use crate::shade::Shade;
use crate::smooth::Smooth;
use crate::splat::Splat;
use crate::whitewater::Whitewater;
use image::RgbImage;
use spindrift_render::smooth::NarrowRange;
use spindrift_render::{Camera, Domain, Frame, Look, PassTimings, View};
use std::time::Instant;

/// The intermediate images of the last frame, read back from the GPU (the fields of
/// `spindrift_render::renderer::Buffers`; depths use +∞ for "none", as the CPU does).
#[derive(Clone, Debug, Default)]
pub struct GpuBuffers {
    /// Background colour (linear).
    pub bg: Vec<[f32; 3]>,
    /// Opaque background depth (∞: sky).
    pub bg_depth: Vec<f32>,
    /// Raw splatted liquid depth (∞ where none).
    pub raw_depth: Vec<f32>,
    /// Smoothed liquid depth.
    pub depth: Vec<f32>,
    /// Liquid thickness (blurred).
    pub thickness: Vec<f32>,
    /// Shaded colour (linear) before whitewater.
    pub color: Vec<[f32; 3]>,
    /// Whitewater densities (spray, foam, bubble).
    pub diffuse: Vec<[f32; 3]>,
}

/// A GPU renderer for one camera and look.
pub struct GpuRenderer {
    gpu: Gpu,
    view: View,
    look: Look,
    background: Background,
    splat: Splat,
    smooth: Smooth,
    shade: Shade,
    whitewater: Whitewater,
    composite: Composite,
    /// Milliseconds per pass of the last frame: wall-clock time around each pass's
    /// upload, encoding, submission and wait for the device (so the sum is the frame's
    /// time bar the final read-back, which is counted in `composite`).
    pub timings: PassTimings,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl GpuRenderer {
    /// A renderer for `camera` and `look` (both checked as `Renderer::new` checks them) on
    /// the first Vulkan adapter, with every pipeline built.
    pub fn new(camera: Camera, look: Look) -> Result<GpuRenderer, GpuRenderError> {
        let view = camera.view()?;
        look.validate()?;
        let gpu = Gpu::new()?;
        let (w, h) = (camera.width, camera.height);
        let max = gpu.limits.max_texture_dimension_2d;
        if w > max || h > max {
            return Err(GpuRenderError::device(format!(
                "{w}×{h} exceeds the adapter's largest texture ({max} pixels a side)"
            )));
        }
        let scope = gpu.scope();
        let background = Background::new(&gpu, w, h);
        let splat = Splat::new(&gpu, w, h);
        let smooth = Smooth::new(
            &gpu,
            (w, h),
            &splat.raw.view,
            &splat.thickness.view,
            look.smoothing_max_px,
            look.smoothing_iterations,
        );
        let shade = Shade::new(
            &gpu,
            (w, h),
            &smooth.depth,
            &smooth.thickness.view,
            &background.target.view,
        );
        let whitewater = Whitewater::new(&gpu, w, h);
        let composite = Composite::new(&gpu, (w, h), &shade.target.view, &whitewater.target.view);
        scope.finish(&gpu, "building the pipelines")?;
        Ok(GpuRenderer {
            gpu,
            view,
            look,
            background,
            splat,
            smooth,
            shade,
            whitewater,
            composite,
            timings: PassTimings::default(),
        })
    }

    /// The adapter's name (e.g. `llvmpipe (LLVM 15.0.7, 256 bits)` for Mesa lavapipe).
    pub fn adapter_name(&self) -> &str {
        &self.gpu.info.name
    }

    /// The adapter's description.
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.gpu.info
    }

    /// The camera with its basis.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// The look.
    pub fn look(&self) -> &Look {
        &self.look
    }

    /// Renders one frame of `domain` into an 8-bit sRGB image (the CPU renderer's passes,
    /// one submission each).
    pub fn render(&mut self, domain: &Domain, frame: &Frame) -> Result<RgbImage, GpuRenderError> {
        domain.validate()?;
        let scope = self.gpu.scope();
        let res = self.passes(domain, frame);
        // A validation error explains a failure better than its consequence.
        scope.finish(&self.gpu, "render")?;
        res?;
        let t = Instant::now();
        let img = self.composite.read(&self.gpu)?;
        self.timings.composite += ms(t);
        Ok(img)
    }

    fn passes(&mut self, domain: &Domain, frame: &Frame) -> Result<(), GpuRenderError> {
        let (gpu, view, look) = (&self.gpu, &self.view, &self.look);
        let d_p = domain.particle_diameter;

        let t = Instant::now();
        let mut enc = gpu.encoder("background");
        self.background
            .encode(gpu, &mut enc, view, domain, frame.solids, look)?;
        gpu.submit_wait(enc)?;
        self.timings.background = ms(t);

        let t = Instant::now();
        let mut enc = gpu.encoder("splat");
        self.splat.encode(
            gpu,
            &mut enc,
            view,
            d_p,
            frame.fluid,
            &self.background.target.view,
        )?;
        gpu.submit_wait(enc)?;
        self.timings.splat = ms(t);

        let t = Instant::now();
        let mut enc = gpu.encoder("smooth");
        let p = NarrowRange {
            radius: look.smoothing_radius * d_p,
            range: look.smoothing_range * d_p,
            max_px: look.smoothing_max_px,
            iterations: look.smoothing_iterations,
        };
        let centre = view.project(0.5 * (domain.min + domain.max)).z;
        let sigma_px = look.thickness_blur * d_p * view.pixels_per_unit(centre);
        self.smooth.encode(gpu, &mut enc, view, &p, sigma_px);
        gpu.submit_wait(enc)?;
        self.timings.smooth = ms(t);

        let t = Instant::now();
        let mut enc = gpu.encoder("shade");
        self.shade.encode(gpu, &mut enc, view, look, d_p);
        gpu.submit_wait(enc)?;
        self.timings.shade = ms(t);

        let t = Instant::now();
        let mut enc = gpu.encoder("whitewater");
        let textures = (
            &self.background.target.view,
            &self.smooth.depth,
            &self.smooth.thickness.view,
        );
        self.whitewater
            .encode(gpu, &mut enc, view, look, d_p, frame.diffuse, textures)?;
        gpu.submit_wait(enc)?;
        self.timings.whitewater = ms(t);

        let t = Instant::now();
        let mut enc = gpu.encoder("composite");
        self.composite.encode(&mut enc);
        gpu.submit_wait(enc)?;
        self.timings.composite = ms(t);
        Ok(())
    }

    /// Reads back the intermediate images of the last frame (for tests and debugging; not
    /// timed).
    pub fn read_buffers(&self) -> Result<GpuBuffers, GpuRenderError> {
        let bg = self.read_f32(&self.background.target.texture, 4)?;
        let color = self.read_f32(&self.shade.target.texture, 4)?;
        let diffuse = self.read_f32(&self.whitewater.target.texture, 4)?;
        let rgb = |v: &[f32]| -> Vec<[f32; 3]> {
            v.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect()
        };
        let inf = |v: f32| if v >= EMPTY { f32::INFINITY } else { v };
        let depth_tex = self
            .smooth
            .depth_texture()
            .unwrap_or(&self.splat.raw.texture);
        Ok(GpuBuffers {
            bg: rgb(&bg),
            bg_depth: bg.chunks_exact(4).map(|p| inf(p[3])).collect(),
            raw_depth: self
                .read_f32(&self.splat.raw.texture, 1)?
                .into_iter()
                .map(inf)
                .collect(),
            depth: self.read_f32(depth_tex, 1)?.into_iter().map(inf).collect(),
            thickness: self.read_f32(&self.smooth.thickness.texture, 1)?,
            color: rgb(&color),
            diffuse: rgb(&diffuse),
        })
    }

    /// Reads a float texture of `channels` f32 per pixel.
    fn read_f32(&self, texture: &wgpu::Texture, channels: u32) -> Result<Vec<f32>, GpuRenderError> {
        let size = (
            self.view.camera.width,
            self.view.camera.height,
            4 * channels,
        );
        let buffer = common::readback_buffer(&self.gpu, "read-back", size);
        let scope = self.gpu.scope();
        let mut enc = self.gpu.encoder("read-back");
        common::copy_to_buffer(&mut enc, texture, &buffer, size);
        self.gpu.queue.submit(Some(enc.finish()));
        scope.finish(&self.gpu, "read-back")?;
        let bytes = common::map_rows(&self.gpu, &buffer, size)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }
}

impl spindrift_render::FrameRenderer for GpuRenderer {
    fn render_frame(
        &mut self,
        domain: &Domain,
        frame: &Frame,
    ) -> Result<RgbImage, spindrift_render::RenderError> {
        Ok(self.render(domain, frame)?)
    }
    fn pass_timings(&self) -> PassTimings {
        self.timings
    }
    fn frame_view(&self) -> &View {
        self.view()
    }
    fn frame_look(&self) -> &Look {
        self.look()
    }
    fn backend_name(&self) -> String {
        format!("wgpu ({})", self.adapter_name())
    }
}

/// The wgpu renderer as a [`spindrift_render::RendererFactory`] (for
/// `spindrift_render::sequence`: `FolderOptions::renderer`, `FrameWriter::with_renderer`).
pub fn gpu_renderer(
    camera: Camera,
    look: Look,
) -> Result<Box<dyn spindrift_render::FrameRenderer>, spindrift_render::RenderError> {
    Ok(Box::new(GpuRenderer::new(camera, look)?))
}
