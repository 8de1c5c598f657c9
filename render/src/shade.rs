//! Normals from the smoothed depth and the shading of the liquid (Van der Laan et al.
//! 2009, §4): Fresnel (Schlick) mix of the reflected sky and the refracted background,
//! Beer–Lambert absorption by the splatted thickness, in-scattered deep colour, and the
//! sun's specular highlight.

use crate::camera::View;
use crate::optics::{beer_lambert, fresnel_schlick, reflect, sky, sun_specular, WATER_F0};
use crate::scene::Look;
use crate::splat::EMPTY;
use glam::Vec3;
use rayon::prelude::*;

/// The world-space normal of pixel `(x, y)` of the smoothed `depth` (unit, facing the
/// eye): central differences of the unprojected positions, one-sided next to a
/// discontinuity (a depth step over `max_step`, or no liquid) so silhouettes do not bend
/// the normal. (Taking the smaller one-sided step everywhere, as often done, tilts every
/// sloped surface towards the eye.) `None` where a direction has no usable neighbour.
pub fn normal_at(view: &View, depth: &[f32], x: usize, y: usize, max_step: f32) -> Option<Vec3> {
    let w = view.camera.width as usize;
    let h = view.camera.height as usize;
    let z = depth[y * w + x];
    if z == EMPTY {
        return None;
    }
    let p = |xx: usize, yy: usize, zz: f32| view.unproject(xx as f32 + 0.5, yy as f32 + 0.5, zz);
    let c = p(x, y, z);
    let side = |dx: isize, dy: isize| -> Option<(f32, Vec3)> {
        let (xx, yy) = (x as isize + dx, y as isize + dy);
        if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
            return None;
        }
        let zq = depth[yy as usize * w + xx as usize];
        let step = (zq - z).abs();
        (zq != EMPTY && step <= max_step).then(|| {
            (
                step,
                (p(xx as usize, yy as usize, zq) - c) * (dx + dy) as f32,
            )
        })
    };
    let pick = |a: Option<(f32, Vec3)>, b: Option<(f32, Vec3)>| match (a, b) {
        (Some(a), Some(b)) => Some(0.5 * (a.1 + b.1)),
        (Some(a), None) | (None, Some(a)) => Some(a.1),
        (None, None) => None,
    };
    let ddx = pick(side(1, 0), side(-1, 0))?;
    let ddy = pick(side(0, 1), side(0, -1))?;
    let n = ddy.cross(ddx).normalize_or_zero();
    let v = view.ray(x as f32 + 0.5, y as f32 + 0.5);
    if n == Vec3::ZERO {
        return None;
    }
    Some(if n.dot(v) > 0.0 { -n } else { n })
}

/// Bilinear lookup of `img` at pixel coordinates (clamped to the image).
fn sample(img: &[Vec3], w: usize, h: usize, x: f32, y: f32) -> Vec3 {
    let fx = (x - 0.5).clamp(0.0, (w - 1) as f32);
    let fy = (y - 0.5).clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (fx as usize, fy as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (u, v) = (fx - x0 as f32, fy - y0 as f32);
    let a = img[y0 * w + x0].lerp(img[y0 * w + x1], u);
    let b = img[y1 * w + x0].lerp(img[y1 * w + x1], u);
    a.lerp(b, v)
}

/// The shading inputs of one liquid pixel.
pub struct Surface {
    /// View ray (unit, from the eye).
    pub view_dir: Vec3,
    /// Normal (unit, facing the eye).
    pub normal: Vec3,
    /// Liquid thickness along the ray.
    pub thickness: f32,
    /// The (refracted) background behind the liquid.
    pub background: Vec3,
}

/// The colour of a liquid pixel.
pub fn shade_liquid(look: &Look, s: &Surface) -> Vec3 {
    let cos = (-s.view_dir.dot(s.normal)).clamp(0.0, 1.0);
    let f = fresnel_schlick(WATER_F0, cos);
    let t = beer_lambert(Vec3::from_array(look.absorption), s.thickness);
    let refracted = s.background * t + Vec3::from_array(look.deep_color) * (Vec3::ONE - t);
    let reflected = sky(reflect(s.view_dir, s.normal));
    let spec = 4.0 * sun_specular(s.view_dir, s.normal, 600.0);
    (1.0 - f) * refracted + f * reflected + Vec3::splat(spec)
}

/// Shades every liquid pixel of `depth` over the background `bg` into `out`; pixels
/// without liquid (or behind the opaque background) copy the background.
#[allow(clippy::too_many_arguments)] // the buffers of the pass, in binding order
pub fn shade(
    view: &View,
    look: &Look,
    d_p: f32,
    depth: &[f32],
    thickness: &[f32],
    bg: &[Vec3],
    bg_depth: &[f32],
    out: &mut [Vec3],
) {
    let w = view.camera.width as usize;
    let h = view.camera.height as usize;
    let k_refr = look.refraction * h as f32;
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let z = depth[i];
            if z == EMPTY || z >= bg_depth[i] + d_p {
                *o = bg[i];
                continue;
            }
            let v = view.ray(x as f32 + 0.5, y as f32 + 0.5);
            let n = normal_at(view, depth, x, y, 2.0 * d_p).unwrap_or(-v);
            let t = thickness[i];
            // Screen-space refraction: the background seen through, displaced along the
            // normal's screen projection in proportion to the thickness.
            let off = k_refr * t.min(0.5);
            let background = sample(
                bg,
                w,
                h,
                x as f32 + 0.5 - off * n.dot(view.right),
                y as f32 + 0.5 + off * n.dot(view.up),
            );
            *o = shade_liquid(
                look,
                &Surface {
                    view_dir: v,
                    normal: n,
                    thickness: t,
                    background,
                },
            );
        }
    });
}
