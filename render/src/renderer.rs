//! The CPU reference renderer: one [`Renderer`] owns the buffers of an image size and
//! renders frames through the passes, timing each.
//!
//! Passes: `background` (ray traced sky, floor, solids, far walls) → `splat` (fluid
//! spheres: depth and thickness) → `smooth` (narrow-range filter) → `shade` (normals,
//! Fresnel, refraction, Beer–Lambert, specular) → `whitewater` (spray, foam and bubble
//! sprites, depth-tested) → `composite` (whitewater over the liquid, sRGB).

use crate::camera::{Camera, View};
use crate::optics::SrgbTable;
use crate::raster::{project_all, Bins};
use crate::scene::{Domain, Frame, Look};
use crate::smooth::{blur_thickness, narrow_range, NarrowRange};
use crate::{background, shade, splat, whitewater, RenderError};
use glam::Vec3;
use image::RgbImage;
use rayon::prelude::*;
use std::time::Instant;

/// Milliseconds per pass of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PassTimings {
    /// Background ray tracing.
    pub background: f64,
    /// Fluid depth and thickness splats (projection and binning included).
    pub splat: f64,
    /// Narrow-range depth filter and thickness blur.
    pub smooth: f64,
    /// Normals and liquid shading.
    pub shade: f64,
    /// Whitewater sprites (projection and binning included).
    pub whitewater: f64,
    /// Compositing and conversion to 8-bit sRGB.
    pub composite: f64,
}

impl PassTimings {
    /// The whole frame.
    pub fn total(&self) -> f64 {
        self.background + self.splat + self.smooth + self.shade + self.whitewater + self.composite
    }

    /// `background B, splat S, smooth M, shade H, whitewater W, composite C` in ms with
    /// `decimals` digits, as the command line reports a render.
    pub fn split(&self, decimals: usize) -> String {
        let d = decimals;
        format!(
            "background {:.d$}, splat {:.d$}, smooth {:.d$}, shade {:.d$}, whitewater {:.d$}, composite {:.d$}",
            self.background, self.splat, self.smooth, self.shade, self.whitewater, self.composite
        )
    }
}

/// The intermediate images of the last frame, for tests and debugging.
#[derive(Clone, Debug, Default)]
pub struct Buffers {
    /// Background colour (linear).
    pub bg: Vec<Vec3>,
    /// Opaque background depth (∞: sky).
    pub bg_depth: Vec<f32>,
    /// Raw splatted liquid depth ([`splat::EMPTY`] where none).
    pub raw_depth: Vec<f32>,
    /// Smoothed liquid depth.
    pub depth: Vec<f32>,
    /// Liquid thickness.
    pub thickness: Vec<f32>,
    /// Shaded colour (linear) before whitewater.
    pub color: Vec<Vec3>,
    /// Whitewater densities (spray, foam, bubble).
    pub diffuse: Vec<[f32; 3]>,
    scratch: Vec<f32>,
}

/// What renders a frame: the CPU [`Renderer`] here, the wgpu raster renderer in
/// `spindrift-render-wgpu`. [`crate::sequence`] renders a folder through it.
pub trait FrameRenderer {
    /// Renders one frame of `domain` into an 8-bit sRGB image.
    fn render_frame(&mut self, domain: &Domain, frame: &Frame) -> Result<RgbImage, RenderError>;
    /// Pass timings of the last frame.
    fn pass_timings(&self) -> PassTimings;
    /// The camera with its basis.
    fn frame_view(&self) -> &View;
    /// The look.
    fn frame_look(&self) -> &Look;
    /// Which backend renders (`"cpu"`, or the adapter's name).
    fn backend_name(&self) -> String;
}

/// Builds the renderer of a sequence for its camera and look (the CPU's is
/// [`cpu_renderer`]).
pub type RendererFactory = fn(Camera, Look) -> Result<Box<dyn FrameRenderer>, RenderError>;

/// The CPU [`Renderer`] as a [`RendererFactory`].
pub fn cpu_renderer(camera: Camera, look: Look) -> Result<Box<dyn FrameRenderer>, RenderError> {
    Ok(Box::new(Renderer::new(camera, look)?))
}

impl FrameRenderer for Renderer {
    fn render_frame(&mut self, domain: &Domain, frame: &Frame) -> Result<RgbImage, RenderError> {
        self.render(domain, frame)
    }
    fn pass_timings(&self) -> PassTimings {
        self.timings
    }
    fn frame_view(&self) -> &View {
        &self.view
    }
    fn frame_look(&self) -> &Look {
        &self.look
    }
    fn backend_name(&self) -> String {
        "cpu".into()
    }
}

/// A CPU renderer for one camera and look.
pub struct Renderer {
    view: View,
    look: Look,
    /// The buffers of the last frame.
    pub buffers: Buffers,
    /// Pass timings of the last frame.
    pub timings: PassTimings,
    srgb: SrgbTable,
    /// The domain and solids `buffers.bg` was traced for: a sequence with static solids
    /// traces its background once (the camera and look are fixed per renderer).
    bg_for: Option<(Domain, Vec<crate::scene::Solid>)>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Renderer {
    /// A renderer for `camera` and `look` (both checked).
    pub fn new(camera: Camera, look: Look) -> Result<Renderer, RenderError> {
        let view = camera.view()?;
        look.validate()?;
        let n = camera.width as usize * camera.height as usize;
        let buffers = Buffers {
            bg: vec![Vec3::ZERO; n],
            bg_depth: vec![0.0; n],
            raw_depth: vec![0.0; n],
            depth: vec![0.0; n],
            thickness: vec![0.0; n],
            color: vec![Vec3::ZERO; n],
            diffuse: vec![[0.0; 3]; n],
            scratch: vec![0.0; n],
        };
        Ok(Renderer {
            view,
            look,
            buffers,
            timings: PassTimings::default(),
            srgb: SrgbTable::default(),
            bg_for: None,
        })
    }

    /// The camera with its basis.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// The look.
    pub fn look(&self) -> &Look {
        &self.look
    }

    /// Forgets the traced background, so the next frame traces it again (benchmarks of a
    /// single frame).
    pub fn forget_background(&mut self) {
        self.bg_for = None;
    }

    /// Renders one frame of `domain` into an 8-bit sRGB image.
    pub fn render(&mut self, domain: &Domain, frame: &Frame) -> Result<RgbImage, RenderError> {
        domain.validate()?;
        let (view, look, b) = (&self.view, &self.look, &mut self.buffers);
        let w = view.camera.width as usize;
        let d_p = domain.particle_diameter;
        let r = 0.5 * d_p;

        let t = Instant::now();
        let same = self
            .bg_for
            .as_ref()
            .is_some_and(|(d, so)| d == domain && so.as_slice() == frame.solids);
        if !same {
            background::background(view, domain, frame.solids, look, &mut b.bg, &mut b.bg_depth);
            self.bg_for = Some((*domain, frame.solids.to_vec()));
        }
        self.timings.background = ms(t);

        let t = Instant::now();
        let splats = project_all(view, frame.fluid, 0.5, |_| (r, 0));
        let bins = Bins::new(&splats, view.camera.height);
        splat::splat_fluid(
            &splats,
            &bins,
            w,
            &b.bg_depth,
            &mut b.raw_depth,
            &mut b.thickness,
        );
        drop((splats, bins));
        self.timings.splat = ms(t);

        let t = Instant::now();
        b.depth.copy_from_slice(&b.raw_depth);
        let p = NarrowRange {
            radius: look.smoothing_radius * d_p,
            range: look.smoothing_range * d_p,
            max_px: look.smoothing_max_px,
            iterations: look.smoothing_iterations,
        };
        narrow_range(view, &p, &mut b.depth, &mut b.scratch);
        let centre = view.project(0.5 * (domain.min + domain.max)).z;
        let sigma_px = look.thickness_blur * d_p * view.pixels_per_unit(centre);
        blur_thickness(w, sigma_px, &b.raw_depth, &mut b.thickness, &mut b.scratch);
        self.timings.smooth = ms(t);

        let t = Instant::now();
        shade::shade(
            view,
            look,
            d_p,
            &b.depth,
            &b.thickness,
            &b.bg,
            &b.bg_depth,
            &mut b.color,
        );
        self.timings.shade = ms(t);

        let t = Instant::now();
        let pos: Vec<[f32; 3]> = frame.diffuse.iter().map(|p| p.position).collect();
        let sizes = look.diffuse_size;
        let splats = project_all(view, &pos, 0.75, |i| {
            let c = frame.diffuse[i].class as u8;
            (0.5 * sizes[c as usize] * d_p, c)
        });
        let bins = Bins::new(&splats, view.camera.height);
        let test = whitewater::DepthTest {
            liquid: &b.depth,
            thickness: &b.thickness,
            opaque: &b.bg_depth,
            d_p,
        };
        whitewater::splat_diffuse(look, &splats, &bins, w, &test, &mut b.diffuse);
        self.timings.whitewater = ms(t);

        let t = Instant::now();
        let mut out = b.color.clone();
        whitewater::composite(&mut out, &b.diffuse);
        let mut raw = vec![0u8; 3 * out.len()];
        let lut = &self.srgb;
        raw.par_chunks_mut(3 * 4096)
            .zip(out.par_chunks(4096))
            .for_each(|(px, c)| {
                for (p, c) in px.chunks_exact_mut(3).zip(c) {
                    p.copy_from_slice(&[lut.get(c.x), lut.get(c.y), lut.get(c.z)]);
                }
            });
        let img = RgbImage::from_raw(view.camera.width, view.camera.height, raw)
            .ok_or_else(|| RenderError::Camera("image size overflows".into()))?;
        self.timings.composite = ms(t);
        Ok(img)
    }
}
