//! The float64 oracle of the capture and peeling suite (see the parent module's docs, "The
//! oracle"): the brute force of every active particle against every pixel.

use super::CaptureCase;
use crate::U32;
use spindrift_core::capture::sphere_depth;
use spindrift_core::image::is_fluid;

/// Float64 brute-force depth of a case with `active` flags, and each pixel's conditioning
/// (see the module docs). NaN depth where no fluid.
pub fn reference_depth(c: &CaptureCase, active: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let p = &c.params;
    let (w, h) = (p.width as usize, p.height as usize);
    let mut depth = vec![f64::NAN; w * h];
    let mut cond = vec![1.0f64; w * h];
    let r = p.radius as f64;
    for z in 0..h {
        for x in 0..w {
            let (px, pz) = p.pixel_centre(x as u32, z as u32);
            let (mut best64, mut cond64) = (f64::INFINITY, 0.0);
            let (mut best32, mut cond32) = (f32::INFINITY, 0.0);
            for (i, &a) in active.iter().enumerate() {
                if a <= 0.5 {
                    continue;
                }
                let cp = [
                    c.positions[3 * i],
                    c.positions[3 * i + 1],
                    c.positions[3 * i + 2],
                ];
                let Some(d32) = sphere_depth(p.camera_y, px, pz, cp, p.radius) else {
                    continue;
                };
                let (dx, dz) = (px as f64 - cp[0] as f64, pz as f64 - cp[2] as f64);
                let arg = (r * r - (dx * dx + dz * dz)).max(0.0);
                let top = p.camera_y as f64 - cp[1] as f64;
                let d = top - arg.sqrt();
                let k = top.abs() + r + r * r / arg.max(U32 * r * r).sqrt();
                if d < best64 {
                    (best64, cond64) = (d, k);
                }
                if d32 < best32 {
                    (best32, cond32) = (d32, k);
                }
            }
            if best64.is_finite() {
                depth[z * w + x] = best64;
                cond[z * w + x] = f64::max(cond64, cond32);
            }
        }
    }
    (depth, cond)
}

/// Float64 brute-force velocity at the surface points of `depth` (f32, the backend's), and
/// each element's error scale (see the module docs).
pub fn reference_velocity(c: &CaptureCase, active: &[f32], depth: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let p = &c.params;
    let (w, h) = (p.width as usize, p.height as usize);
    let hk = p.kernel_radius as f64;
    let vmax = active
        .iter()
        .enumerate()
        .filter(|(_, &a)| a > 0.5)
        .flat_map(|(i, _)| c.velocities[3 * i..3 * i + 3].iter())
        .fold(0.0f64, |m, &v| m.max((v as f64).abs()));
    let mut out = vec![0.0f64; 3 * w * h];
    let mut scale = vec![1.0f64; 3 * w * h];
    for z in 0..h {
        for x in 0..w {
            let pix = z * w + x;
            let d = depth[pix];
            if !is_fluid(d) {
                continue;
            }
            let (px, pz) = p.pixel_centre(x as u32, z as u32);
            let s = [px as f64, p.camera_y as f64 - d as f64, pz as f64];
            let (mut ws, mut wv, mut sz, mut k) = (0.0f64, [0.0f64; 3], 0.0f64, 0.0f64);
            for (i, &a) in active.iter().enumerate() {
                if a <= 0.5 {
                    continue;
                }
                let cp = &c.positions[3 * i..3 * i + 3];
                let d2: f64 = (0..3).map(|a| (cp[a] as f64 - s[a]).powi(2)).sum();
                let q = 1.0 - d2 / (hk * hk);
                if q <= 0.0 {
                    continue;
                }
                let wt = q * q * q;
                let v = &c.velocities[3 * i..3 * i + 3];
                let vn = v.iter().fold(0.0f64, |m, &x| m.max((x as f64).abs()));
                ws += wt;
                for a in 0..3 {
                    wv[a] += wt * v[a] as f64;
                }
                sz += (wt + 1.0) * vn;
                k += 1.0;
            }
            if ws > 0.0 {
                for a in 0..3 {
                    out[3 * pix + a] = wv[a] / ws;
                    scale[3 * pix + a] = (sz + k * vmax / 32768.0) / ws;
                }
            }
        }
    }
    (out, scale)
}

/// The float64 peel decision of particle `i` against `depth` (at the float64 pixel of its
/// centre), and whether it is ambiguous: within rounding of the threshold, or the centre
/// within rounding of a pixel edge.
pub fn reference_peel(c: &CaptureCase, depth: &[f32], i: usize) -> (bool, bool) {
    let p = &c.params;
    let (x, y, z) = (
        c.positions[3 * i] as f64,
        c.positions[3 * i + 1] as f64,
        c.positions[3 * i + 2] as f64,
    );
    let s = p.pixel_size as f64;
    let mut ambiguous = false;
    let mut axis = |v: f64, n: u32| -> u32 {
        let g = v / s;
        let f = g.floor();
        let inside = f >= 0.0 && f < (n - 1) as f64;
        if inside && (g - f).min(f + 1.0 - g) <= 4.0 * U32 * g.abs().max(1.0) {
            ambiguous = true;
        }
        f.clamp(0.0, (n - 1) as f64) as u32
    };
    let (px, pz) = (axis(x, p.width), axis(z, p.height));
    let ld = depth[(pz * p.width + px) as usize];
    if !is_fluid(ld) {
        return (true, ambiguous);
    }
    let pd = (p.camera_y as f64 - y) - p.radius as f64;
    let gap = pd - ld as f64 - c.lambda as f64;
    let size = (p.camera_y as f64).abs()
        + y.abs()
        + p.radius as f64
        + (ld as f64).abs()
        // λ = ∞ decides surely (gap = −∞): it adds no rounding.
        + if c.lambda.is_finite() { (c.lambda as f64).abs() } else { 0.0 };
    (gap <= 0.0, ambiguous || gap.abs() <= 4.0 * U32 * size)
}
