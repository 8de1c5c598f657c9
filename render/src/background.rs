//! The opaque background, ray traced per pixel: the sky, the floor (a checkerboard inside
//! the tank, plain outside), solids (spheres, boxes, height-field terrain) and the far
//! walls of the tank, faint (the near walls are cut away so the liquid is seen). Writes the
//! colour and the view depth of the opaque hit (∞ for the sky).

use crate::camera::View;
use crate::optics::{sky, sun_direction};
use crate::scene::{Domain, Look, Solid};
use glam::Vec3;
use rayon::prelude::*;

/// Ray–box slab test: the entry and exit distances and the axis of the exit face.
fn slab(o: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32, usize, usize)> {
    let (mut t0, mut t1, mut a0, mut a1) = (f32::NEG_INFINITY, f32::INFINITY, 0, 0);
    for a in 0..3 {
        let inv = 1.0 / d[a];
        let (mut n, mut f) = ((lo[a] - o[a]) * inv, (hi[a] - o[a]) * inv);
        if n > f {
            std::mem::swap(&mut n, &mut f);
        }
        if n > t0 {
            t0 = n;
            a0 = a;
        }
        if f < t1 {
            t1 = f;
            a1 = a;
        }
    }
    (t0 <= t1 && t1 > 0.0).then_some((t0, t1, a0, a1))
}

/// The nearest hit of the ray with a solid: distance and normal.
fn hit_solid(o: Vec3, d: Vec3, s: &Solid, dom: &Domain) -> Option<(f32, Vec3)> {
    match s {
        Solid::Sphere { center, radius } => {
            let oc = o - *center;
            let b = oc.dot(d);
            let disc = b * b - (oc.length_squared() - radius * radius);
            if disc < 0.0 {
                return None;
            }
            let t = -b - disc.sqrt();
            (t > 0.0).then(|| (t, (o + d * t - *center) / *radius))
        }
        Solid::Box { min, max } => {
            let (t0, _, a0, _) = slab(o, d, *min, *max)?;
            if t0 <= 0.0 {
                return None;
            }
            let mut n = Vec3::ZERO;
            n[a0] = -d[a0].signum();
            Some((t0, n))
        }
        Solid::Terrain { heights } => hit_terrain(o, d, heights, dom),
    }
}

/// Bilinear height of the terrain at (x, z), and its grid steps.
fn terrain_height(heights: &[Vec<f32>], dom: &Domain, x: f32, z: f32) -> Option<f32> {
    let nz = heights.len();
    let nx = heights.first()?.len();
    if nx < 2 || nz < 2 || heights.iter().any(|r| r.len() != nx) {
        return None;
    }
    let fx =
        ((x - dom.min.x) / (dom.max.x - dom.min.x) * (nx - 1) as f32).clamp(0.0, (nx - 1) as f32);
    let fz =
        ((z - dom.min.z) / (dom.max.z - dom.min.z) * (nz - 1) as f32).clamp(0.0, (nz - 1) as f32);
    let (i, k) = ((fx as usize).min(nx - 2), (fz as usize).min(nz - 2));
    let (u, v) = (fx - i as f32, fz - k as f32);
    let a = heights[k][i] * (1.0 - u) + heights[k][i + 1] * u;
    let b = heights[k + 1][i] * (1.0 - u) + heights[k + 1][i + 1] * u;
    Some(a * (1.0 - v) + b * v)
}

/// Ray marching of the terrain inside the domain's footprint (steps of ¼ d_p, refined by
/// bisection).
fn hit_terrain(o: Vec3, d: Vec3, heights: &[Vec<f32>], dom: &Domain) -> Option<(f32, Vec3)> {
    let top = heights.iter().flatten().fold(dom.min.y, |m, &h| m.max(h));
    let (t0, t1, _, _) = slab(o, d, dom.min, Vec3::new(dom.max.x, top, dom.max.z))?;
    let step = 0.25 * dom.particle_diameter;
    let above = |t: f32| {
        let p = o + d * t;
        terrain_height(heights, dom, p.x, p.z).map(|h| p.y - h)
    };
    let mut t = t0.max(0.0);
    let mut prev = above(t)?;
    let n_steps = (((t1 - t) / step).ceil() as usize).min(100_000);
    for _ in 0..n_steps {
        let tn = t + step;
        let cur = above(tn)?;
        if cur <= 0.0 && prev > 0.0 {
            let (mut a, mut b) = (t, tn);
            for _ in 0..12 {
                let m = 0.5 * (a + b);
                if above(m)? > 0.0 {
                    a = m
                } else {
                    b = m
                }
            }
            let p = o + d * b;
            let e = 0.5 * dom.particle_diameter;
            let hx = terrain_height(heights, dom, p.x + e, p.z)?
                - terrain_height(heights, dom, p.x - e, p.z)?;
            let hz = terrain_height(heights, dom, p.x, p.z + e)?
                - terrain_height(heights, dom, p.x, p.z - e)?;
            return Some((b, Vec3::new(-hx, 2.0 * e, -hz).normalize()));
        }
        prev = cur;
        t = tn;
    }
    None
}

/// Lambert shading under the sky and the sun.
fn diffuse_shade(albedo: Vec3, n: Vec3) -> Vec3 {
    let sun = n.dot(sun_direction()).max(0.0);
    albedo * (0.35 + 0.15 * n.y + 0.75 * sun)
}

/// Colour and view depth of one pixel's ray `d` from the eye.
pub fn trace(view: &View, dom: &Domain, solids: &[Solid], look: &Look, d: Vec3) -> (Vec3, f32) {
    let o = view.camera.eye;
    let mut best = f32::INFINITY;
    let mut color = sky(d);
    // The floor plane.
    if d.y < 0.0 {
        let t = (dom.min.y - o.y) / d.y;
        if t > 0.0 {
            let p = o + d * t;
            let size = dom.max - dom.min;
            let inside =
                p.x >= dom.min.x && p.x <= dom.max.x && p.z >= dom.min.z && p.z <= dom.max.z;
            let albedo = if inside {
                let tile = size.x.max(size.z) / 12.0;
                let c = ((p.x - dom.min.x) / tile).floor() as i64
                    + ((p.z - dom.min.z) / tile).floor() as i64;
                if look.checker && c.rem_euclid(2) == 0 {
                    Vec3::new(0.78, 0.76, 0.70)
                } else {
                    Vec3::new(0.55, 0.53, 0.50)
                }
            } else {
                Vec3::new(0.2, 0.21, 0.23)
            };
            best = t;
            // Fade the ground into the sky with distance (no hard horizon).
            let fog = (-(t / (8.0 * size.length())).powi(2)).exp();
            color = diffuse_shade(albedo, Vec3::Y).lerp(sky(d), 1.0 - fog);
        }
    }
    for s in solids {
        if let Some((t, n)) = hit_solid(o, d, s, dom) {
            if t < best {
                best = t;
                let albedo = match s {
                    Solid::Terrain { .. } => Vec3::new(0.55, 0.47, 0.36),
                    _ => Vec3::new(0.8, 0.42, 0.22),
                };
                color = diffuse_shade(albedo, n);
            }
        }
    }
    // The far walls: faint glass where the ray leaves the tank through a side.
    if look.wall_alpha > 0.0 {
        if let Some((_, t1, _, a1)) = slab(o, d, dom.min, dom.max) {
            if a1 != 1 && t1 < best {
                let p = o + d * t1;
                // Lines along the wall's edges, ~1.5 pixels wide.
                let px = 1.5 * t1 / view.focal;
                let others = [(a1 + 1) % 3, (a1 + 2) % 3];
                let edge = others
                    .iter()
                    .any(|&a| (p[a] - dom.min[a]).abs() < px || (dom.max[a] - p[a]).abs() < px);
                let a = if edge {
                    4.0 * look.wall_alpha
                } else {
                    look.wall_alpha
                }
                .min(1.0);
                color = color.lerp(Vec3::new(0.55, 0.65, 0.72), a);
            }
        }
    }
    // View depth (along the axis), not distance along the ray.
    (color, best * d.dot(view.forward))
}

/// Fills `color` and `depth` (row-major, `width` per row) for every pixel.
pub fn background(
    view: &View,
    dom: &Domain,
    solids: &[Solid],
    look: &Look,
    color: &mut [Vec3],
    depth: &mut [f32],
) {
    let w = view.camera.width as usize;
    color
        .par_chunks_mut(w)
        .zip(depth.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (crow, drow))| {
            for (x, (c, z)) in crow.iter_mut().zip(drow.iter_mut()).enumerate() {
                let d = view.ray(x as f32 + 0.5, y as f32 + 0.5);
                (*c, *z) = trace(view, dom, solids, look, d);
            }
        });
}
