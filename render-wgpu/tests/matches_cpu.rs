//! The GPU image against the CPU reference renderer's: PSNR ≥ 35 dB over the RGB bytes on
//! three scenes, and the intermediate buffers (the liquid coverage masks identical but for
//! ≤ 0.5 % of the pixels, at silhouettes).

mod common;

use glam::Vec3;
use spindrift_render::{Camera, Class, DiffusePoint, Domain, Frame, Look, Renderer, Solid};

/// Renders `frame` on both renderers, prints and checks the comparison.
fn compare(name: &str, cam: Camera, look: Look, dom: &Domain, frame: &Frame) {
    let Some(mut g) = common::gpu(cam, look.clone()) else {
        return;
    };
    let mut c = Renderer::new(cam, look).unwrap();
    let t = std::time::Instant::now();
    let want = c.render(dom, frame).unwrap();
    let cpu_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = std::time::Instant::now();
    let got = g.render(dom, frame).unwrap();
    let gpu_ms = t.elapsed().as_secs_f64() * 1e3;
    let (psnr, max) = common::psnr(&got, &want);
    if let Ok(dir) = std::env::var("SPINDRIFT_RENDER_DUMP") {
        let file = name.replace([' ', '+', ','], "_");
        got.save(format!("{dir}/{file}_gpu.png")).unwrap();
        want.save(format!("{dir}/{file}_cpu.png")).unwrap();
    }
    let b = g.read_buffers().unwrap();
    let cb = &c.buffers;
    let n = b.depth.len();
    let mask_diff = b
        .raw_depth
        .iter()
        .zip(&cb.raw_depth)
        .filter(|(a, b)| a.is_finite() != b.is_finite())
        .count();
    let liquid = cb.raw_depth.iter().filter(|z| z.is_finite()).count();
    let rel = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max)
    };
    let bg_mask = b
        .bg_depth
        .iter()
        .zip(&cb.bg_depth)
        .filter(|(a, b)| a.is_finite() != b.is_finite())
        .count();
    let dens_max = b
        .diffuse
        .iter()
        .zip(&cb.diffuse)
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max))
        .fold(0.0f32, f32::max);
    let rgb_max = |a: &[[f32; 3]], b: &[glam::Vec3]| {
        a.iter()
            .zip(b)
            .map(|(a, b)| (Vec3::from_array(*a) - *b).abs().max_element())
            .fold(0.0f32, f32::max)
    };
    let (bg_max, color_max) = (rgb_max(&b.bg, &cb.bg), rgb_max(&b.color, &cb.color));
    let diffs = got
        .as_raw()
        .iter()
        .zip(want.as_raw())
        .filter(|(a, b)| a != b)
        .count();
    println!(
        "{name}: {}×{}, adapter {}: PSNR {psnr:.2} dB, max |Δbyte| {max}, {diffs} of {} bytes differ; \
         liquid {liquid} px, coverage differs at {mask_diff} px ({:.3} %); background sky mask differs at {bg_mask} px; \
         max |Δ| raw depth {:.2e}, smoothed depth {:.2e}, thickness {:.2e}, bg depth {:.2e}, densities {dens_max:.2e}, \
         background colour {bg_max:.2e}, shaded colour {color_max:.2e}; \
         CPU {cpu_ms:.0} ms, GPU {gpu_ms:.0} ms",
        cam.width,
        cam.height,
        g.adapter_name(),
        3 * n,
        100.0 * mask_diff as f64 / n as f64,
        rel(&b.raw_depth, &cb.raw_depth),
        rel(&b.depth, &cb.depth),
        rel(&b.thickness, &cb.thickness),
        rel(&b.bg_depth, &cb.bg_depth),
    );
    assert!(psnr >= 35.0, "{name}: PSNR {psnr:.2} dB < 35");
    assert!(
        mask_diff as f64 <= 0.005 * n as f64,
        "{name}: liquid coverage differs at {mask_diff} of {n} pixels"
    );
}

#[test]
fn matches_cpu_ball() {
    let (fluid, d_p) = common::ball(Vec3::ZERO, 0.3, 0.01);
    let cam = Camera {
        eye: Vec3::new(0.3, 0.4, 2.0),
        target: Vec3::ZERO,
        fov_deg: 30.0,
        width: 240,
        height: 160,
    };
    let dom = Domain {
        min: Vec3::new(-1.0, -0.4, -1.0),
        max: Vec3::new(1.0, 1.0, 1.0),
        particle_diameter: d_p,
    };
    let frame = Frame {
        fluid: &fluid,
        ..Frame::default()
    };
    compare("ball", cam, Look::default(), &dom, &frame);
    // The look's edge cases: no smoothing, no thickness blur, no walls, a plain floor, a
    // one-pixel filter.
    let plain = Look {
        smoothing_iterations: 0,
        thickness_blur: 0.0,
        wall_alpha: 0.0,
        checker: false,
        ..Look::default()
    };
    compare("ball, unsmoothed", cam, plain, &dom, &frame);
    let tight = Look {
        smoothing_max_px: 1,
        smoothing_iterations: 16,
        refraction: 0.3,
        ..Look::default()
    };
    compare("ball, one-pixel filter", cam, tight, &dom, &frame);
}

/// Foam on the surface of `fluid`'s slab (top at `top`), spray above, bubbles inside.
fn whitewater(n: usize, lo: Vec3, hi: Vec3, top: f32, seed: u32) -> Vec<DiffusePoint> {
    let mut rnd = common::rng(seed);
    (0..n)
        .map(|i| {
            let (x, z) = (lo.x + rnd() * (hi.x - lo.x), lo.z + rnd() * (hi.z - lo.z));
            let (y, class) = match i % 3 {
                0 => (top + 0.02 + 0.3 * rnd(), Class::Spray),
                1 => (top + 0.01 * (rnd() - 0.5), Class::Foam),
                _ => (lo.y + rnd() * (top - lo.y), Class::Bubble),
            };
            DiffusePoint {
                position: [x, y, z],
                class,
            }
        })
        .collect()
}

#[test]
fn matches_cpu_tank_at_rest_with_whitewater() {
    let (fluid, d_p) = common::slab(Vec3::ZERO, Vec3::new(1.0, 0.2, 0.5), 0.015, 0.3);
    assert!(fluid.len() <= 30_000);
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.0, 0.6, 0.5),
        particle_diameter: d_p,
    };
    let diffuse = whitewater(6000, dom.min, Vec3::new(1.0, 0.2, 0.5), 0.2, 7);
    let cam = Camera::three_quarter(dom.min, dom.max, 320, 180);
    let frame = Frame {
        fluid: &fluid,
        diffuse: &diffuse,
        solids: &[],
    };
    compare(
        "tank at rest + whitewater",
        cam,
        Look::default(),
        &dom,
        &frame,
    );
}

/// A dam-break-like frame: a slab whose top falls from 0.45 to 0.2 across x, on the
/// jittered lattice of `render/benches/render.rs` (coarser).
fn dam_break(h: f32, seed: u32) -> Vec<[f32; 3]> {
    let mut rnd = common::rng(seed);
    let mut fluid = Vec::new();
    for i in 0..(1.5 / h) as i32 {
        for k in 0..(0.75 / h) as i32 {
            let x = (i as f32 + 0.5) * h;
            let top = 0.45 - 0.25 * x / 1.5;
            for j in 0..((top / h) as i32) {
                fluid.push([
                    x + (rnd() - 0.5) * h,
                    (j as f32 + 0.5) * h,
                    (k as f32 + 0.5) * h,
                ]);
            }
        }
    }
    fluid
}

#[test]
fn matches_cpu_dam_break_with_solids() {
    let h = 0.03;
    let fluid = dam_break(h, 11);
    assert!(fluid.len() <= 30_000, "{}", fluid.len());
    let d_p = (6.0 / std::f32::consts::PI * h * h * h).cbrt();
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.5, 1.0, 0.75),
        particle_diameter: d_p,
    };
    let (nx, nz) = (24, 13);
    let heights: Vec<Vec<f32>> = (0..nz)
        .map(|k| {
            (0..nx)
                .map(|i| {
                    let (x, z) = (i as f32 / (nx - 1) as f32, k as f32 / (nz - 1) as f32);
                    0.01 + 0.3 * x * x * x * (0.6 + 0.4 * (z * 6.0).cos())
                })
                .collect()
        })
        .collect();
    let solids = [
        Solid::Terrain { heights },
        Solid::Sphere {
            center: Vec3::new(1.1, 0.3, 0.35),
            radius: 0.14,
        },
        Solid::Box {
            min: Vec3::new(0.3, 0.0, 0.5),
            max: Vec3::new(0.5, 0.55, 0.7),
        },
    ];
    let mut diffuse = whitewater(3000, dom.min, Vec3::new(1.5, 0.3, 0.75), 0.3, 23);
    diffuse.retain(|p| p.position[1] < 0.45 - 0.25 * p.position[0] / 1.5 + 0.35);
    let cam = Camera {
        eye: Vec3::new(2.0, 0.9, 1.7),
        target: Vec3::new(0.75, 0.15, 0.35),
        fov_deg: 45.0,
        width: 320,
        height: 180,
    };
    let frame = Frame {
        fluid: &fluid,
        diffuse: &diffuse,
        solids: &solids,
    };
    compare("dam break + solids", cam, Look::default(), &dom, &frame);
}

/// The benchmark's scene at full size (1280×720, 250k fluid + 100k diffuse; see
/// benches/render.rs). Ignored by default: about 10 s on lavapipe with two cores.
#[test]
#[ignore]
fn matches_cpu_benchmark_scene_1280x720() {
    let (dom, fluid, diffuse) = spindrift_render::synthetic::benchmark_frame();
    let cam = Camera::three_quarter(dom.min, dom.max, 1280, 720);
    let frame = Frame {
        fluid: &fluid,
        diffuse: &diffuse,
        solids: &[],
    };
    compare("benchmark scene", cam, Look::default(), &dom, &frame);
}
