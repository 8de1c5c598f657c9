//! Whitewater sprites, depth-tested against the liquid and the opaque background: spray as
//! small bright droplets, foam as white soft sprites whose density accumulates, bubbles as
//! faint translucent points. A sprite behind the opaque background is hidden; one behind
//! the liquid's front surface (by more than ½ d_p; bubbles always) is seen through the
//! liquid, attenuated by Beer–Lambert over the liquid between (at most the thickness).
//! Each class accumulates a density D per pixel; its opacity is `1 − exp(−D)`.

use crate::optics::beer_lambert;
use crate::raster::{for_disc_pixels, Bins, Splat, BAND};
use crate::scene::{Class, Look};
use crate::splat::EMPTY;
use glam::Vec3;
use rayon::prelude::*;

/// Per-pixel inputs of the depth test.
pub struct DepthTest<'a> {
    /// Smoothed liquid depth.
    pub liquid: &'a [f32],
    /// Liquid thickness.
    pub thickness: &'a [f32],
    /// Opaque background depth.
    pub opaque: &'a [f32],
    /// d_p.
    pub d_p: f32,
}

/// Accumulates the densities of spray, foam and bubbles into `dens` (one `[f32; 3]` per
/// pixel); `s.tag` is the class code.
pub fn splat_diffuse(
    look: &Look,
    splats: &[Splat],
    bins: &Bins,
    width: usize,
    t: &DepthTest,
    dens: &mut [[f32; 3]],
) {
    let sigma = Vec3::from_array(look.absorption);
    let height = dens.len() / width.max(1);
    dens.par_chunks_mut(width * BAND)
        .enumerate()
        .for_each(|(b, band)| {
            band.fill([0.0; 3]);
            let y0 = b * BAND;
            let y1 = (y0 + BAND).min(height);
            for &i in bins.band(b) {
                let s = &splats[i as usize];
                let c = s.tag as usize;
                // Sub-pixel sprites are drawn at the minimum size with their weight scaled by
                // the area ratio, so small particles keep their share of light.
                let area = s.weight * look.diffuse_strength[c];
                for_disc_pixels(s, width, y0, y1, |x, y, q| {
                    let k = y * width + x;
                    let z = s.z;
                    if z > t.opaque[k] {
                        return;
                    }
                    let zl = t.liquid[k];
                    let tol = if c == Class::Bubble as usize {
                        0.0
                    } else {
                        0.5 * t.d_p
                    };
                    let vis = if zl != EMPTY && z > zl + tol {
                        let through = (z - zl).min(t.thickness[k]).max(0.0);
                        beer_lambert(sigma, through).dot(Vec3::splat(1.0 / 3.0))
                    } else {
                        1.0
                    };
                    band[(y - y0) * width + x][c] +=
                        area * crate::optics::sprite_profile(s.tag, q) * vis;
                });
            }
        });
}

/// Colours of the classes (linear RGB).
pub const COLORS: [[f32; 3]; 3] = [[1.1, 1.1, 1.1], [0.9, 0.93, 0.95], [0.8, 0.9, 1.0]];

/// Composites the whitewater densities over `color`: bubbles, then foam, then spray.
pub fn composite(color: &mut [Vec3], dens: &[[f32; 3]]) {
    color
        .par_iter_mut()
        .zip(dens.par_iter())
        .for_each(|(c, d)| {
            for k in [2usize, 1, 0] {
                let a = crate::optics::density_opacity(d[k]);
                *c = c.lerp(Vec3::from_array(COLORS[k]), a);
            }
        });
}
