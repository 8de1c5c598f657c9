//! The benchmark frame of the renderer (issue: "1280×720 with 250k fluid and 100k diffuse
//! particles"), one definition for the CPU and GPU benchmarks and the GPU-vs-CPU test.

use crate::scene::{Class, DiffusePoint, Domain};
use glam::Vec3;

/// A dam-break-like frame: a tilted slab of fluid on an 8-per-cell jittered lattice (250k
/// particles at d_p = 0.62·dx, dx = 1.5/96) and 100k diffuse particles (the three classes
/// in turn) spread above and in it, in the 1.5 × 1.0 × 0.75 m tank; seeded, so every call
/// returns the same frame.
pub fn benchmark_frame() -> (Domain, Vec<[f32; 3]>, Vec<DiffusePoint>) {
    let dx = 1.5 / 96.0f32;
    let h = 0.5 * dx;
    let mut s = 0x2545_F491u32;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s as f32 / u32::MAX as f32
    };
    let mut fluid = Vec::with_capacity(250_000);
    'fill: for i in 0..192 {
        for k in 0..96 {
            let x = (i as f32 + 0.5) * h;
            let top = 0.45 - 0.25 * x / 1.5;
            for j in 0..((top / h) as i32) {
                fluid.push([
                    x + (rnd() - 0.5) * h,
                    (j as f32 + 0.5) * h,
                    (k as f32 + 0.5) * h,
                ]);
                if fluid.len() == 250_000 {
                    break 'fill;
                }
            }
        }
    }
    let diffuse = (0..100_000)
        .map(|i| DiffusePoint {
            position: [rnd() * 1.5, rnd() * 0.6, rnd() * 0.75],
            class: [Class::Spray, Class::Foam, Class::Bubble][i % 3],
        })
        .collect();
    let d_p = (6.0 / std::f32::consts::PI * dx * dx * dx / 8.0).cbrt();
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.5, 1.0, 0.75),
        particle_diameter: d_p,
    };
    (dom, fluid, diffuse)
}
