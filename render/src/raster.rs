//! Screen binning of splats: every splat (a screen disc) is listed in each band of
//! [`BAND`] rows it touches, so that the bands are rasterised in parallel, each owning its
//! rows of every buffer (no atomics, and a result independent of the thread count).

use crate::camera::View;
use glam::Vec3;

/// Rows per band.
pub const BAND: usize = 8;

/// A projected sphere: centre in pixels, radius in pixels, view depth of the centre,
/// world radius, and a tag (the particle's class for diffuse splats).
#[derive(Clone, Copy, Debug, Default)]
pub struct Splat {
    /// Centre, pixels.
    pub x: f32,
    /// Centre, pixels.
    pub y: f32,
    /// Radius, pixels.
    pub r_px: f32,
    /// View depth of the centre.
    pub z: f32,
    /// World radius.
    pub r: f32,
    /// Caller's tag.
    pub tag: u8,
    /// `(true radius / r_px)²` ≤ 1: the area lost when the radius was floored.
    pub weight: f32,
}

/// Projects spheres of world radius `radius(i)` at `pos[i]`; spheres behind the eye (or
/// closer than their radius) or off screen are dropped; `min_px` floors the pixel radius.
pub fn project_all<F>(view: &View, pos: &[[f32; 3]], min_px: f32, radius: F) -> Vec<Splat>
where
    F: Fn(usize) -> (f32, u8) + Sync,
{
    use rayon::prelude::*;
    let (w, h) = (view.camera.width as f32, view.camera.height as f32);
    pos.par_iter()
        .enumerate()
        .with_min_len(4096)
        .filter_map(|(i, p)| {
            let p = Vec3::from_array(*p);
            if !p.is_finite() {
                return None;
            }
            let (r, tag) = radius(i);
            let q = view.project(p);
            if q.z <= r.max(1e-6) {
                return None;
            }
            let true_px = view.focal * r / q.z;
            let r_px = true_px.max(min_px);
            if q.x + r_px < 0.0 || q.y + r_px < 0.0 || q.x - r_px > w || q.y - r_px > h {
                return None;
            }
            Some(Splat {
                x: q.x,
                y: q.y,
                r_px,
                z: q.z,
                r,
                tag,
                weight: (true_px / r_px).powi(2),
            })
        })
        .collect()
}

/// Splat indices per band: `offsets[b]..offsets[b + 1]` index into `items`.
pub struct Bins {
    /// Start of each band's list (one more entry than bands).
    pub offsets: Vec<usize>,
    /// Splat indices, band by band.
    pub items: Vec<u32>,
}

impl Bins {
    /// Bins `splats` into the bands of an image `height` rows high.
    pub fn new(splats: &[Splat], height: u32) -> Bins {
        let bands = (height as usize).div_ceil(BAND);
        let range = |s: &Splat| {
            let y0 = ((s.y - s.r_px).floor().max(0.0) as usize) / BAND;
            let y1 = ((s.y + s.r_px).ceil().max(0.0) as usize / BAND).min(bands - 1);
            (y0.min(bands), y1)
        };
        let mut counts = vec![0usize; bands + 1];
        for s in splats {
            let (a, b) = range(s);
            for c in &mut counts[a..=b.max(a).min(bands - 1)] {
                *c += 1;
            }
        }
        let mut offsets = vec![0usize; bands + 1];
        for b in 0..bands {
            offsets[b + 1] = offsets[b] + counts[b];
        }
        let mut fill = offsets.clone();
        let mut items = vec![0u32; offsets[bands]];
        for (i, s) in splats.iter().enumerate() {
            let (a, b) = range(s);
            for f in &mut fill[a..=b.max(a).min(bands - 1)] {
                items[*f] = i as u32;
                *f += 1;
            }
        }
        Bins { offsets, items }
    }

    /// The splat indices of band `b`.
    pub fn band(&self, b: usize) -> &[u32] {
        &self.items[self.offsets[b]..self.offsets[b + 1]]
    }
}

/// Calls `f(x, y, q)` for each pixel `(x, y)` of rows `y0..y1` whose centre lies inside
/// the disc of `s`, with `q = (distance / r_px)²` in [0, 1).
#[inline]
pub fn for_disc_pixels(
    s: &Splat,
    width: usize,
    y0: usize,
    y1: usize,
    mut f: impl FnMut(usize, usize, f32),
) {
    let ya = ((s.y - s.r_px - 0.5).ceil().max(y0 as f32)) as usize;
    let yb = ((s.y + s.r_px - 0.5).floor() + 1.0).clamp(0.0, y1 as f32) as usize;
    let xa = ((s.x - s.r_px - 0.5).ceil().max(0.0)) as usize;
    let xb = ((s.x + s.r_px - 0.5).floor() + 1.0).clamp(0.0, width as f32) as usize;
    let inv = 1.0 / (s.r_px * s.r_px);
    for y in ya..yb {
        let dy = y as f32 + 0.5 - s.y;
        let dy2 = dy * dy;
        for x in xa..xb {
            let dx = x as f32 + 0.5 - s.x;
            let q = (dx * dx + dy2) * inv;
            if q < 1.0 {
                f(x, y, q);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pixel_of_a_disc_is_visited_once_in_its_bands() {
        let s = Splat {
            x: 20.3,
            y: 17.9,
            r_px: 9.6,
            z: 1.0,
            r: 0.1,
            tag: 0,
            weight: 1.0,
        };
        let bins = Bins::new(&[s], 40);
        let mut hits = vec![0u32; 40 * 40];
        for b in 0..40usize.div_ceil(BAND) {
            for _ in bins.band(b) {
                for_disc_pixels(&s, 40, b * BAND, ((b + 1) * BAND).min(40), |x, y, _| {
                    hits[y * 40 + x] += 1
                });
            }
        }
        for y in 0..40 {
            for x in 0..40 {
                let d = ((x as f32 + 0.5 - s.x).powi(2) + (y as f32 + 0.5 - s.y).powi(2)).sqrt();
                let want = u32::from(d < s.r_px);
                assert_eq!(hits[y * 40 + x], want, "pixel {x},{y} at distance {d}");
            }
        }
    }
}
