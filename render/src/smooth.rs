//! Depth smoothing: a separable narrow-range filter after Truong & Yuksel 2018 (*A
//! Narrow-Range Filter for Screen-Space Fluid Rendering*, I3D).
//!
//! Why this filter and not curvature flow (Van der Laan et al. 2009): curvature flow needs
//! tens of iterations to flatten sphere bumps at 1280×720 (too slow for the 150 ms CPU
//! budget), it bleeds across silhouettes unless they are masked, and its result depends on
//! the iteration count rather than on a world-space size. The narrow-range filter is a
//! fixed, small number of separable passes whose width is a world-space size projected at
//! each pixel, and its depth range gives a hard bound: every output is a weighted mean of
//! values within ±μ of the pixel's own depth, so one pass moves a pixel by at most μ, the
//! whole filter by at most `2·iterations·μ`, and a pixel without liquid stays without
//! liquid (the silhouette in the image does not move at all; tests measure both).
//!
//! Per pass, for a liquid pixel p with depth z_p and each sample q of the 1-D window
//! (Gaussian weights, half-width `radius·d_p` projected at z_p, σ = half-width / 2), as in
//! the paper's eq. 2–3 but measured from the tangent line `z_p + g·s` (g the local slope
//! along the pass, so grazing surfaces are not biased — our stand-in for the paper's bias
//! correction): a residual below −μ (a surface in front) → ignored; above +μ (a surface
//! behind, or no liquid) → taken as +μ, which flattens sphere bumps from their tops and
//! rounds silhouettes off slightly instead of letting the background in. The output is
//! `z_p` plus the weighted mean residual. The paper's dynamic range adjustment is left out.

use crate::camera::View;
use crate::splat::EMPTY;
use rayon::prelude::*;

/// Parameters of the filter, in world units and pixels.
#[derive(Clone, Copy, Debug)]
pub struct NarrowRange {
    /// Window half-width, world units.
    pub radius: f32,
    /// Depth range μ, world units.
    pub range: f32,
    /// Largest half-width in pixels.
    pub max_px: u32,
    /// Iterations (each a horizontal then a vertical pass).
    pub iterations: u32,
}

/// One 1-D pass: `src` → `dst` along rows (`horizontal`) or columns.
fn pass(view: &View, p: &NarrowRange, src: &[f32], dst: &mut [f32], horizontal: bool) {
    let w = view.camera.width as usize;
    let h = view.camera.height as usize;
    let mut weights_by_r: Vec<Vec<f32>> = Vec::with_capacity(p.max_px as usize + 1);
    for r in 0..=p.max_px as usize {
        let sigma = (r as f32 * 0.5).max(0.5);
        weights_by_r.push(
            (0..=r)
                .map(|i| (-((i * i) as f32) / (2.0 * sigma * sigma)).exp())
                .collect(),
        );
    }
    dst.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let zp = src[y * w + x];
            if zp == EMPTY {
                *out = EMPTY;
                continue;
            }
            let r = ((p.radius * view.pixels_per_unit(zp)).round() as usize).min(p.max_px as usize);
            if r == 0 {
                *out = zp;
                continue;
            }
            let wts = &weights_by_r[r];
            let at = |s: isize| -> Option<f32> {
                let (xx, yy) = if horizontal {
                    (x as isize + s, y as isize)
                } else {
                    (x as isize, y as isize + s)
                };
                if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
                    return None;
                }
                let z = src[yy as usize * w + xx as usize];
                (z != EMPTY).then_some(z)
            };
            // The local slope along the pass (a central difference over ±2 pixels, one-sided
            // next to a discontinuity): the range is tested against the tangent line, so a
            // surface seen at a grazing angle is not biased (the paper's bias correction).
            let near = |z: Option<f32>| z.filter(|z| (z - zp).abs() < 2.0 * p.range);
            let g = match (near(at(2)), near(at(-2))) {
                (Some(a), Some(b)) => (a - b) / 4.0,
                (Some(a), None) => (a - zp) / 2.0,
                (None, Some(b)) => (zp - b) / 2.0,
                (None, None) => 0.0,
            };
            let (mut sw, mut sr) = (wts[0], 0.0f32);
            for (i, &wt) in wts.iter().enumerate().skip(1) {
                for s in [-(i as isize), i as isize] {
                    let res = match at(s) {
                        Some(zq) => zq - (zp + g * s as f32),
                        None if at_edge(s, x, y, w, h, horizontal) => continue,
                        None => p.range, // no liquid: as a surface behind
                    };
                    if res < -p.range {
                        continue; // a surface in front
                    }
                    sw += wt;
                    sr += wt * res.min(p.range);
                }
            }
            *out = zp + sr / sw;
        }
    });
}

/// Whether offset `s` from (x, y) leaves the image.
fn at_edge(s: isize, x: usize, y: usize, w: usize, h: usize, horizontal: bool) -> bool {
    let (c, n) = if horizontal {
        (x as isize, w)
    } else {
        (y as isize, h)
    };
    c + s < 0 || c + s >= n as isize
}

/// Smooths `depth` in place (`scratch` is a buffer of the same size).
pub fn narrow_range(view: &View, p: &NarrowRange, depth: &mut [f32], scratch: &mut [f32]) {
    for _ in 0..p.iterations {
        pass(view, p, depth, scratch, true);
        pass(view, p, scratch, depth, false);
    }
}

/// Separable Gaussian blur of the thickness (σ = `sigma_px` pixels, window ±2σ), kept
/// only where there is liquid: the sum of sphere chords is noisy at the particle scale,
/// and that noise would show as blotches of absorption and refraction. The blur keeps the
/// total (the liquid's volume) up to what spreads past the silhouette.
pub fn blur_thickness(
    width: usize,
    sigma_px: f32,
    depth: &[f32],
    thickness: &mut [f32],
    scratch: &mut [f32],
) {
    let r = (2.0 * sigma_px).ceil().clamp(0.0, 64.0) as usize;
    if r == 0 || width == 0 {
        return;
    }
    let height = thickness.len() / width;
    let wts: Vec<f32> = (0..=r)
        .map(|i| (-((i * i) as f32) / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let norm = wts[0] + 2.0 * wts[1..].iter().sum::<f32>();
    let wts: Vec<f32> = wts.iter().map(|w| w / norm).collect();
    scratch
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            let src = &thickness[y * width..(y + 1) * width];
            for (x, o) in row.iter_mut().enumerate() {
                let mut s = wts[0] * src[x];
                for (i, wt) in wts.iter().enumerate().skip(1) {
                    if x >= i {
                        s += wt * src[x - i];
                    }
                    if x + i < width {
                        s += wt * src[x + i];
                    }
                }
                *o = s;
            }
        });
    thickness
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                if depth[y * width + x] == EMPTY {
                    *o = 0.0;
                    continue;
                }
                let mut s = wts[0] * scratch[y * width + x];
                for (i, wt) in wts.iter().enumerate().skip(1) {
                    if y >= i {
                        s += wt * scratch[(y - i) * width + x];
                    }
                    if y + i < height {
                        s += wt * scratch[(y + i) * width + x];
                    }
                }
                *o = s;
            }
        });
}
