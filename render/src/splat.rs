//! Sphere splats of the fluid particles (Van der Laan et al. 2009, §3): each particle is a
//! sphere of diameter d_p; a pixel inside its screen disc takes the depth of the sphere's
//! front, `z_c − r·√(1 − q)` (q the squared distance to the disc centre over r_px²), and
//! the nearest wins; the thickness adds the chord `2r·√(1 − q)` of every sphere in front of
//! the opaque background (d_p is the volume-equivalent diameter, so the chords add up to
//! the liquid's thickness).

use crate::raster::{for_disc_pixels, Bins, Splat, BAND};
use rayon::prelude::*;

/// The depth value of a pixel without liquid.
pub const EMPTY: f32 = f32::INFINITY;

/// Splats `splats` (binned by `bins`) into `depth` (min) and `thickness` (sum), both
/// `width` per row; `bg_depth` hides what lies behind the opaque background.
pub fn splat_fluid(
    splats: &[Splat],
    bins: &Bins,
    width: usize,
    bg_depth: &[f32],
    depth: &mut [f32],
    thickness: &mut [f32],
) {
    let height = depth.len() / width.max(1);
    depth
        .par_chunks_mut(width * BAND)
        .zip(thickness.par_chunks_mut(width * BAND))
        .zip(bg_depth.par_chunks(width * BAND))
        .enumerate()
        .for_each(|(b, ((dband, tband), bgband))| {
            dband.fill(EMPTY);
            tband.fill(0.0);
            let y0 = b * BAND;
            let y1 = (y0 + BAND).min(height);
            for &i in bins.band(b) {
                let s = &splats[i as usize];
                for_disc_pixels(s, width, y0, y1, |x, y, q| {
                    let k = (y - y0) * width + x;
                    let h = s.r * (1.0 - q).sqrt();
                    let z = s.z - h;
                    if z < bgband[k] {
                        if z < dband[k] {
                            dband[k] = z;
                        }
                        tband[k] += 2.0 * h;
                    }
                });
            }
        });
}
