//! The renderer's must-holds: a ball renders as its projected disc, smoothing keeps the
//! silhouette, a tank at rest shows an upward, uniformly shaded surface.

mod common;

use glam::Vec3;
use spindrift_render::splat::EMPTY;
use spindrift_render::{Camera, Domain, Frame, Look, Renderer};

fn ball_render(look: Look) -> (Renderer, f32, f32) {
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
    let mut r = Renderer::new(cam, look).unwrap();
    r.render(
        &dom,
        &Frame {
            fluid: &fluid,
            ..Frame::default()
        },
    )
    .unwrap();
    // The ball the particle spheres make: the outermost lattice point plus d_p/2.
    let r_ball = fluid
        .iter()
        .map(|p| Vec3::from_array(*p).length())
        .fold(0.0f32, f32::max)
        + 0.5 * d_p;
    let rho = r.view().focal * r_ball / (4.0 - r_ball * r_ball).sqrt();
    (r, rho, d_p)
}

#[test]
fn a_ball_renders_as_its_projected_disc_within_one_pixel() {
    let (r, rho, _) = ball_render(Look::default());
    let mask: Vec<bool> = r.buffers.depth.iter().map(|&z| z != EMPTY).collect();
    let (mut worst, mut n) = (0.0f32, 0);
    for (x, y) in common::boundary(&mask, 120, 120) {
        let d = ((x as f32 + 0.5 - 60.0).powi(2) + (y as f32 + 0.5 - 60.0).powi(2)).sqrt();
        // The edge lies between this centre and the outside neighbour's: d + ½.
        worst = worst.max((d + 0.5 - rho).abs());
        n += 1;
    }
    let area = mask.iter().filter(|&&m| m).count() as f32;
    let want = std::f32::consts::PI * rho * rho;
    println!("disc radius {rho:.2} px: {n} silhouette pixels, worst |r − ρ| = {worst:.2} px, area {area} vs {want:.0}");
    assert!(n > 100);
    assert!(worst <= 1.0, "silhouette off its projection by {worst} px");
    assert!(
        (area - want).abs() / want < 0.04,
        "holes or overflow: area {area} vs {want}"
    );
}

#[test]
fn smoothing_keeps_the_silhouette_and_stays_within_its_bound() {
    let look = Look::default();
    let (r, _, d_p) = ball_render(look.clone());
    let b = &r.buffers;
    let raw: Vec<bool> = b.raw_depth.iter().map(|&z| z != EMPTY).collect();
    let smooth: Vec<bool> = b.depth.iter().map(|&z| z != EMPTY).collect();
    assert_eq!(
        raw, smooth,
        "the filter must not add or remove liquid pixels"
    );
    let mut worst_edge = 0.0f32;
    let mut worst = 0.0f32;
    let edge = common::boundary(&raw, 120, 120);
    for (i, (&a, &s)) in b.raw_depth.iter().zip(&b.depth).enumerate() {
        if a != EMPTY {
            worst = worst.max((a - s).abs() / d_p);
        }
        if edge.contains(&(i % 120, i / 120)) {
            worst_edge = worst_edge.max((a - s).abs() / d_p);
        }
    }
    println!("silhouette moved 0 px in the image; depth change: silhouette ≤ {worst_edge:.2} d_p, anywhere ≤ {worst:.2} d_p, bound {} d_p", look.smoothing_bound());
    assert!(worst <= look.smoothing_bound() + 1e-3);
    // With a filter range of one d_p per pass the whole filter stays within 1 d_p.
    let tight = Look {
        smoothing_iterations: 1,
        smoothing_range: 0.5,
        ..Look::default()
    };
    let (r, _, d_p) = ball_render(tight);
    let moved = r
        .buffers
        .raw_depth
        .iter()
        .zip(&r.buffers.depth)
        .filter(|(a, _)| **a != EMPTY)
        .map(|(a, s)| (a - s).abs())
        .fold(0.0f32, f32::max);
    assert!(moved <= d_p * 1.0001, "moved {} d_p", moved / d_p);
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
    let mut r = Renderer::new(cam, look).unwrap();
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
    let depth = &r.buffers.depth;
    let (mut ups, mut lum) = (Vec::new(), Vec::new());
    let mut nsum = Vec3::ZERO;
    // Top-surface pixels farther from any silhouette than the filter's half-width (the
    // filter rounds silhouettes off within it).
    let m = (r.look().smoothing_radius
        * d_p
        * v.pixels_per_unit(v.project(Vec3::new(0.5, 0.2, 0.25)).z))
    .ceil() as usize
        + 1;
    for y in m..h - m {
        for x in m..w - m {
            // ... and from the crease with the tank's side faces.
            let top = |x: usize, y: usize| {
                let z = depth[y * w + x];
                z != EMPTY && v.unproject(x as f32 + 0.5, y as f32 + 0.5, z).y > 0.2 - 2.0 * d_p
            };
            let near_edge = (0..=2 * m).any(|k| (0..=2 * m).any(|l| !top(x + l - m, y + k - m)));
            let z = depth[y * w + x];
            if near_edge
                || z == EMPTY
                || v.unproject(x as f32 + 0.5, y as f32 + 0.5, z).y < 0.2 - 2.0 * d_p
            {
                continue;
            }
            if let Some(n) = spindrift_render::shade::normal_at(&v, depth, x, y, 2.0 * d_p) {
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
    println!("{} top pixels: mean normal {nm}, off vertical mean {mean:.2}°, 95th pct {p95:.2}°; luminance {lm:.1} ± {sd:.2} (8-bit)", ups.len());
    assert!(ups.len() > 1000);
    assert!(
        nm.y > 0.999 && mean < 2.0 && p95 < 5.0,
        "surface normal not up: mean {mean}°, p95 {p95}°"
    );
    assert!(sd < 0.05 * lm, "shading not uniform: {lm} ± {sd}");
}

#[test]
fn whitewater_is_drawn_in_front_and_dimmed_behind_the_surface() {
    use spindrift_render::{Class, DiffusePoint};
    let (fluid, d_p) = common::slab(Vec3::ZERO, Vec3::new(1.0, 0.2, 0.5), 0.0125, 0.3);
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.0, 0.6, 0.5),
        particle_diameter: d_p,
    };
    let cam = Camera {
        eye: Vec3::new(0.5, 1.5, 0.25),
        target: Vec3::new(0.5, 0.0, 0.2501),
        fov_deg: 40.0,
        width: 64,
        height: 64,
    };
    let mut r = Renderer::new(cam, Look::default()).unwrap();
    let dens = |r: &mut Renderer, y: f32, class: Class| {
        let d = [DiffusePoint {
            position: [0.5, y, 0.25],
            class,
        }];
        r.render(
            &dom,
            &Frame {
                fluid: &fluid,
                diffuse: &d,
                solids: &[],
            },
        )
        .unwrap();
        r.buffers
            .diffuse
            .iter()
            .map(|p| p[class as usize])
            .sum::<f32>()
    };
    let above = dens(&mut r, 0.3, Class::Foam);
    let below = dens(&mut r, 0.05, Class::Foam);
    let bubble = dens(&mut r, 0.05, Class::Bubble);
    let under_floor = dens(&mut r, -0.1, Class::Spray);
    println!("foam above {above:.3}, 0.15 m under the surface {below:.3}; bubble {bubble:.3}; spray under the floor {under_floor}");
    assert!(above > 0.0 && below < 0.5 * above && below > 0.0 && bubble > 0.0);
    assert_eq!(under_floor, 0.0);
}

/// A sequence traces its background once while the solids stand still and again when they
/// move: every frame is the image a fresh renderer makes of it.
#[test]
fn the_background_is_reused_only_while_the_solids_stand_still() {
    use spindrift_render::Solid;
    let (fluid, d_p) = common::ball(Vec3::new(0.5, 0.3, 0.5), 0.1, 0.02);
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::ONE,
        particle_diameter: d_p,
    };
    let cam = Camera::three_quarter(dom.min, dom.max, 96, 64);
    let sphere = |x: f32| Solid::Sphere {
        center: Vec3::new(x, 0.2, 0.3),
        radius: 0.1,
    };
    let frames = [sphere(0.2), sphere(0.2), sphere(0.6), sphere(0.6)];
    let mut seq = Renderer::new(cam, Look::default()).unwrap();
    let mut images = Vec::new();
    for (k, s) in frames.iter().enumerate() {
        let solids = [s.clone()];
        let f = Frame {
            fluid: &fluid,
            diffuse: &[],
            solids: &solids,
        };
        let got = seq.render(&dom, &f).unwrap();
        let want = Renderer::new(cam, Look::default())
            .unwrap()
            .render(&dom, &f)
            .unwrap();
        assert_eq!(got, want, "frame {k}");
        images.push(got);
    }
    assert_ne!(images[1], images[2], "the moved sphere must show");
}
