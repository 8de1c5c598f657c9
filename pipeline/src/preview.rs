//! Images of a frame: the preview, an orthographic front view (looking along −z) of the
//! fluid particles, shaded by how many fall into each pixel, with the diffuse particles
//! drawn on top coloured by class as in the paper's figure 4 (red spray, blue foam, green
//! bubbles); and the heat maps of depth and y per layer (viridis).

use crate::io::write_atomic;
use crate::scene::OutputDef;
use crate::Error;
use spindrift_core::capture::CaptureParams;
use spindrift_core::diffuse::Class;
use spindrift_cpu::capture::LayerCapture;
use spindrift_cpu::diffuse::DiffuseParticle;
use std::path::Path;

/// Width of a preview image in pixels (its height follows the domain's aspect).
pub const PREVIEW_WIDTH: u32 = 640;

/// Renders and writes one preview PNG. `size` is the domain (Lx, Ly, Lz).
pub fn write_preview(
    path: &Path,
    size: [f32; 3],
    fluid: &[[f32; 3]],
    diffuse: impl Iterator<Item = ([f32; 3], Class)>,
) -> Result<(), Error> {
    let w = PREVIEW_WIDTH;
    let h = ((w as f32 * size[1] / size[0]).round() as u32).clamp(16, 4 * w);
    let sx = w as f32 / size[0];
    let sy = h as f32 / size[1];
    let px = |p: [f32; 3]| -> Option<(u32, u32)> {
        let x = p[0] * sx;
        let y = h as f32 - p[1] * sy;
        (x.is_finite() && y.is_finite() && x >= 0.0 && y >= 0.0 && x < w as f32 && y < h as f32)
            .then_some((x as u32, y as u32))
    };
    let mut count = vec![0u32; (w * h) as usize];
    for &p in fluid {
        if let Some((x, y)) = px(p) {
            count[(y * w + x) as usize] += 1;
        }
    }
    let full = fluid.len() as f32 / (w * h) as f32 * 8.0;
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([250, 250, 252]));
    for (i, &c) in count.iter().enumerate() {
        if c > 0 {
            let t = (c as f32 / full.max(1.0)).min(1.0);
            let v = |lo: f32, hi: f32| (lo + (hi - lo) * t) as u8;
            img.put_pixel(
                i as u32 % w,
                i as u32 / w,
                image::Rgb([v(170.0, 40.0), v(185.0, 60.0), v(200.0, 90.0)]),
            );
        }
    }
    for (p, class) in diffuse {
        let colour = match class {
            Class::Spray => image::Rgb([220, 30, 30]),
            Class::Foam => image::Rgb([30, 80, 240]),
            Class::Bubble => image::Rgb([20, 170, 40]),
        };
        if let Some((x, y)) = px(p) {
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                if x + dx < w && y + dy < h {
                    img.put_pixel(x + dx, y + dy, colour);
                }
            }
        }
    }
    write_atomic(path, |f| {
        let mut b = std::io::BufWriter::new(f);
        img.write_to(&mut b, image::ImageFormat::Png)?;
        Ok(())
    })
}

/// Writes `preview_NNNN.png`: the fluid and the diffuse particles `sys` in a domain of
/// `size` (capture frame).
pub fn write_frame_preview(
    path: &Path,
    size: [f32; 3],
    fluid: &[[f32; 3]],
    sys: &[DiffuseParticle],
) -> Result<(), Error> {
    write_preview(
        path,
        size,
        fluid,
        sys.iter().map(|p| (p.position, p.class())),
    )
}

/// Writes the heat maps of depth and y per layer (`depth_L{l}_NNNN.png`,
/// `y_L{l}_NNNN.png`) when `output` selects frame `f`.
pub fn write_heat_maps(
    dir: &Path,
    output: &OutputDef,
    capture: &CaptureParams,
    f: u32,
    layers: &[LayerCapture],
    y: &[Vec<f32>],
) -> Result<(), Error> {
    if !output.heatmaps_at(f) {
        return Ok(());
    }
    let dims = capture.dims();
    let (w, h) = (dims.width as usize, dims.height as usize);
    for (l, layer) in layers.iter().enumerate() {
        let mask = |i: usize| layer.depth[i].is_finite();
        let (lo, hi) = finite_range(&layer.depth, &mask);
        heat_map_png(
            &dir.join(format!("depth_L{l}_{f:04}.png")),
            w,
            h,
            &layer.depth,
            &mask,
            lo,
            hi,
        )?;
        heat_map_png(
            &dir.join(format!("y_L{l}_{f:04}.png")),
            w,
            h,
            &y[l],
            &mask,
            0.0,
            1.0,
        )?;
    }
    Ok(())
}

/// A heat map of `values` (w×h, row-major) with the perceptual "viridis" map from `lo`
/// to `hi`; pixels where `mask` is false are drawn dark grey.
pub fn heat_map_png(
    path: &Path,
    w: usize,
    h: usize,
    values: &[f32],
    mask: &dyn Fn(usize) -> bool,
    lo: f32,
    hi: f32,
) -> Result<(), Error> {
    let mut img = image::RgbImage::new(w as u32, h as u32);
    let span = if hi > lo { hi - lo } else { 1.0 };
    for (i, px) in img.pixels_mut().enumerate() {
        if !mask(i) || !values[i].is_finite() {
            *px = image::Rgb([40, 40, 40]);
            continue;
        }
        let t = ((values[i] - lo) / span).clamp(0.0, 1.0) as f64;
        let c = colorous::VIRIDIS.eval_continuous(t);
        *px = image::Rgb([c.r, c.g, c.b]);
    }
    write_atomic(path, |f| {
        let mut w = std::io::BufWriter::new(f);
        img.write_to(&mut w, image::ImageFormat::Png)?;
        Ok(())
    })
}

/// The range of the finite, masked values (for heat-map scaling); (0, 1) when empty.
pub fn finite_range(values: &[f32], mask: &dyn Fn(usize) -> bool) -> (f32, f32) {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for (i, &v) in values.iter().enumerate() {
        if mask(i) && v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}
