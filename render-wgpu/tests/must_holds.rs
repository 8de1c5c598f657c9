//! The must-holds on the GPU image (the CPU tests' approach, render/tests/render.rs):
//! a ball renders as its projected disc within one pixel, a tank at rest shows an upward,
//! uniformly shaded surface.

mod common;

use glam::Vec3;
use spindrift_render::{Camera, Domain, Frame, Look};

#[test]
fn a_ball_renders_as_its_projected_disc_within_one_pixel() {
    let (fluid, d_p) = common::ball(Vec3::ZERO, 0.3, 0.01);
    let cam = Camera {
        eye: Vec3::new(0.0, 0.0, 2.0),
        target: Vec3::ZERO,
        fov_deg: 30.0,
        width: 120,
        height: 120,
    };
    let dom = Domain {
        min: Vec3::new(-1.0, -1.0, -1.0),
        max: Vec3::new(1.0, 1.0, 1.0),
        particle_diameter: d_p,
    };
    let Some(mut r) = common::gpu(cam, Look::default()) else {
        return;
    };
    let empty = r.render(&dom, &Frame::default()).unwrap();
    let img = r
        .render(
            &dom,
            &Frame {
                fluid: &fluid,
                ..Frame::default()
            },
        )
        .unwrap();
    let depth = r.read_buffers().unwrap().depth;
    // The ball the particle spheres make: the outermost lattice point plus d_p/2.
    let r_ball = fluid
        .iter()
        .map(|p| Vec3::from_array(*p).length())
        .fold(0.0f32, f32::max)
        + 0.5 * d_p;
    let rho = r.view().focal * r_ball / (4.0 - r_ball * r_ball).sqrt();
    // Two masks: the liquid depth, and the image itself (pixels that differ from the
    // frame without fluid).
    let by_depth: Vec<bool> = depth.iter().map(|z| z.is_finite()).collect();
    let by_image: Vec<bool> = img
        .pixels()
        .zip(empty.pixels())
        .map(|(a, b)| a != b)
        .collect();
    for (what, mask) in [("depth", &by_depth), ("image", &by_image)] {
        let (mut worst, mut n) = (0.0f32, 0);
        for (x, y) in common::boundary(mask, 120, 120) {
            let d = ((x as f32 + 0.5 - 60.0).powi(2) + (y as f32 + 0.5 - 60.0).powi(2)).sqrt();
            // The edge lies between this centre and the outside neighbour's: d + ½.
            worst = worst.max((d + 0.5 - rho).abs());
            n += 1;
        }
        let area = mask.iter().filter(|&&m| m).count() as f32;
        let want = std::f32::consts::PI * rho * rho;
        println!(
            "{what} mask: disc radius {rho:.2} px: {n} silhouette pixels, worst |r − ρ| = {worst:.2} px, area {area} vs {want:.0}"
        );
        assert!(n > 100);
        assert!(
            worst <= 1.0,
            "{what}: silhouette off its projection by {worst} px"
        );
        assert!(
            (area - want).abs() / want < 0.04,
            "{what}: holes or overflow: area {area} vs {want}"
        );
    }
}

#[test]
fn a_tank_at_rest_shows_an_upward_uniformly_shaded_surface() {
    let (fluid, d_p) = common::slab(Vec3::ZERO, Vec3::new(1.0, 0.2, 0.5), 0.0125, 0.3);
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.0, 0.6, 0.5),
        particle_diameter: d_p,
    };
    let cam = Camera::three_quarter(dom.min, dom.max, 320, 200);
    let look = Look {
        checker: false,
        ..Look::default()
    };
    let Some(mut r) = common::gpu(cam, look) else {
        return;
    };
    let img = r
        .render(
            &dom,
            &Frame {
                fluid: &fluid,
                ..Frame::default()
            },
        )
        .unwrap();
    let v = *r.view();
    let (w, h) = (320usize, 200usize);
    let depth = r.read_buffers().unwrap().depth;
    let (mut ups, mut lum) = (Vec::new(), Vec::new());
    let mut nsum = Vec3::ZERO;
    // Top-surface pixels farther from any silhouette than the filter's half-width.
    let m = (r.look().smoothing_radius
        * d_p
        * v.pixels_per_unit(v.project(Vec3::new(0.5, 0.2, 0.25)).z))
    .ceil() as usize
        + 1;
    let top = |x: usize, y: usize| {
        let z = depth[y * w + x];
        z.is_finite() && v.unproject(x as f32 + 0.5, y as f32 + 0.5, z).y > 0.2 - 2.0 * d_p
    };
    for y in m..h - m {
        for x in m..w - m {
            // ... and from the crease with the tank's side faces.
            let near_edge = (0..=2 * m).any(|k| (0..=2 * m).any(|l| !top(x + l - m, y + k - m)));
            if near_edge || !top(x, y) {
                continue;
            }
            if let Some(n) = spindrift_render::shade::normal_at(&v, &depth, x, y, 2.0 * d_p) {
                ups.push(n.y.clamp(-1.0, 1.0).acos().to_degrees());
                nsum += n;
                let p = img.get_pixel(x as u32, y as u32).0;
                lum.push(0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32);
            }
        }
    }
    let nm = nsum.normalize();
    ups.sort_by(f32::total_cmp);
    let mean = ups.iter().sum::<f32>() / ups.len() as f32;
    let p95 = ups[ups.len() * 95 / 100];
    let lm = lum.iter().sum::<f32>() / lum.len() as f32;
    let sd = (lum.iter().map(|l| (l - lm).powi(2)).sum::<f32>() / lum.len() as f32).sqrt();
    println!(
        "{} top pixels: mean normal {nm}, off vertical mean {mean:.2}°, 95th pct {p95:.2}°; luminance {lm:.1} ± {sd:.2} (8-bit)",
        ups.len()
    );
    assert!(ups.len() > 1000);
    assert!(
        nm.y > 0.999 && mean < 2.0 && p95 < 5.0,
        "surface normal not up: mean {mean}°, p95 {p95}°"
    );
    assert!(sd < 0.05 * lm, "shading not uniform: {lm} ± {sd}");
}
