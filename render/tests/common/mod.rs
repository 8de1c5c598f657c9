//! Particle sets shared by the tests.
#![allow(dead_code)]

use glam::Vec3;

/// Particles on a cubic lattice of spacing `h` inside the ball `|p − c| ≤ r0`, and their
/// volume-equivalent diameter `(6/π·h³)^⅓`.
pub fn ball(c: Vec3, r0: f32, h: f32) -> (Vec<[f32; 3]>, f32) {
    let n = (r0 / h).ceil() as i32;
    let mut v = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let p = Vec3::new(i as f32, j as f32, k as f32) * h;
                if p.length() <= r0 {
                    v.push((c + p).to_array());
                }
            }
        }
    }
    (v, (6.0 / std::f32::consts::PI * h * h * h).cbrt())
}

/// A box of particles `[lo, hi]` at spacing `h` (cell centres), with a deterministic
/// jitter of ±`jitter`·h.
pub fn slab(lo: Vec3, hi: Vec3, h: f32, jitter: f32) -> (Vec<[f32; 3]>, f32) {
    let n = ((hi - lo) / h).floor();
    let mut v = Vec::new();
    let mut s = 0x9E37_79B9u32;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        (s as f32 / u32::MAX as f32) * 2.0 - 1.0
    };
    for i in 0..n.x as i32 {
        for j in 0..n.y as i32 {
            for k in 0..n.z as i32 {
                let p = lo + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * h;
                let d = Vec3::new(rnd(), rnd(), rnd()) * jitter * h;
                v.push((p + d).to_array());
            }
        }
    }
    (v, (6.0 / std::f32::consts::PI * h * h * h).cbrt())
}

/// Boundary pixels of `mask`: inside, with a 4-neighbour outside.
pub fn boundary(mask: &[bool], w: usize, h: usize) -> Vec<(usize, usize)> {
    let mut b = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            if mask[y * w + x]
                && (!mask[y * w + x - 1]
                    || !mask[y * w + x + 1]
                    || !mask[(y - 1) * w + x]
                    || !mask[(y + 1) * w + x])
            {
                b.push((x, y));
            }
        }
    }
    b
}
