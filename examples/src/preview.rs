//! Preview images of a frame: an orthographic front view (looking along −z) of the fluid
//! particles, shaded by how many fall into each pixel, with the diffuse particles drawn on
//! top coloured by class as in the paper's figure 4 (red spray, blue foam, green bubbles).

use crate::io::write_atomic;
use anyhow::Result;
use spindrift_core::diffuse::Class;
use std::path::Path;

/// Width of a preview image in pixels (its height follows the domain's aspect).
pub const PREVIEW_WIDTH: u32 = 640;

/// Renders and writes one preview PNG. `size` is the domain (Lx, Ly, Lz).
pub fn write_preview(
    path: &Path,
    size: [f32; 3],
    fluid: &[[f32; 3]],
    diffuse: impl Iterator<Item = ([f32; 3], Class)>,
) -> Result<()> {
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
