//! Bad input is a typed error or a valid image, never a panic; renders are deterministic.

mod common;

use glam::Vec3;
use spindrift_render::{Camera, Class, DiffusePoint, Domain, Frame, Look, RenderError, Renderer};
use spindrift_render_wgpu::{GpuRenderError, GpuRenderer};

fn cam() -> Camera {
    Camera {
        eye: Vec3::new(0.4, 0.5, 2.0),
        target: Vec3::ZERO,
        fov_deg: 35.0,
        width: 160,
        height: 90,
    }
}

fn dom(d_p: f32) -> Domain {
    Domain {
        min: Vec3::new(-0.5, -0.4, -0.5),
        max: Vec3::new(0.5, 0.6, 0.5),
        particle_diameter: d_p,
    }
}

#[test]
fn zero_sized_or_bad_cameras_and_looks_are_typed_errors() {
    let bad = [
        Camera { width: 0, ..cam() },
        Camera { height: 0, ..cam() },
        Camera {
            fov_deg: f32::NAN,
            ..cam()
        },
        Camera {
            target: cam().eye,
            ..cam()
        },
    ];
    for c in bad {
        match GpuRenderer::new(c, Look::default()) {
            Err(GpuRenderError::Render(RenderError::Camera(m))) => println!("camera: {m}"),
            Err(e) if common::skip(&e) => return,
            Err(e) => panic!("{c:?}: wrong error {e}"),
            Ok(_) => panic!("{c:?} accepted"),
        }
    }
    let look = Look {
        absorption: [f32::NAN, 1.0, 1.0],
        ..Look::default()
    };
    assert!(matches!(
        GpuRenderer::new(cam(), look),
        Err(GpuRenderError::Render(RenderError::Look(_)))
    ));
}

#[test]
fn nan_particles_an_empty_frame_and_a_bad_domain_render_or_fail_cleanly() {
    let Some(mut g) = common::gpu(cam(), Look::default()) else {
        return;
    };
    let mut c = Renderer::new(cam(), Look::default()).unwrap();
    let (mut fluid, d_p) = common::ball(Vec3::ZERO, 0.2, 0.02);
    for (i, p) in fluid.iter_mut().enumerate().step_by(7) {
        p[i % 3] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][i % 3];
    }
    let diffuse: Vec<DiffusePoint> = (0..50)
        .map(|i| DiffusePoint {
            position: if i % 5 == 0 {
                [f32::NAN; 3]
            } else {
                [0.01 * i as f32 - 0.25, 0.25, 0.0]
            },
            class: [Class::Spray, Class::Foam, Class::Bubble][i % 3],
        })
        .collect();
    let frames = [
        (
            "NaN and ±∞ positions",
            Frame {
                fluid: &fluid,
                diffuse: &diffuse,
                solids: &[],
            },
        ),
        ("empty frame", Frame::default()),
    ];
    for (what, frame) in frames {
        let got = g.render(&dom(d_p), &frame).expect(what);
        let want = c.render(&dom(d_p), &frame).unwrap();
        let (psnr, max) = common::psnr(&got, &want);
        println!("{what}: PSNR {psnr:.2} dB vs the CPU, max |Δbyte| {max}");
        assert_eq!(got.dimensions(), (160, 90));
        assert!(psnr >= 35.0, "{what}: PSNR {psnr}");
    }
    let b = g.read_buffers().unwrap();
    assert!(
        b.raw_depth.iter().all(|z| z.is_infinite()),
        "no liquid in an empty frame"
    );
    assert!(b.diffuse.iter().all(|d| *d == [0.0; 3]));
    for bad in [
        Domain {
            particle_diameter: f32::NAN,
            ..dom(d_p)
        },
        Domain {
            min: Vec3::ONE,
            ..dom(d_p)
        },
        Domain {
            particle_diameter: 0.0,
            ..dom(d_p)
        },
    ] {
        match g.render(&bad, &Frame::default()) {
            Err(GpuRenderError::Render(RenderError::Domain(m))) => println!("domain: {m}"),
            other => panic!("{bad:?}: {:?}", other.map(|_| ())),
        }
    }
    // The renderer still works after the errors.
    g.render(&dom(d_p), &Frame::default()).unwrap();
}

#[test]
fn two_renders_of_a_frame_are_identical() {
    let Some(mut g) = common::gpu(cam(), Look::default()) else {
        return;
    };
    let (fluid, d_p) = common::ball(Vec3::new(0.0, 0.1, 0.0), 0.25, 0.015);
    let mut rnd = common::rng(5);
    let diffuse: Vec<DiffusePoint> = (0..3000)
        .map(|i| DiffusePoint {
            position: [rnd() - 0.5, rnd() * 0.6 - 0.2, rnd() - 0.5],
            class: [Class::Spray, Class::Foam, Class::Bubble][i % 3],
        })
        .collect();
    let frame = Frame {
        fluid: &fluid,
        diffuse: &diffuse,
        solids: &[],
    };
    let a = g.render(&dom(d_p), &frame).unwrap();
    let t = g.timings;
    let b = g.render(&dom(d_p), &frame).unwrap();
    println!(
        "timings (ms): background {:.1}, splat {:.1}, smooth {:.1}, shade {:.1}, whitewater {:.1}, composite {:.1}",
        t.background, t.splat, t.smooth, t.shade, t.whitewater, t.composite
    );
    assert!(a.as_raw() == b.as_raw(), "two renders differ");
    assert!(g.timings.total() > 0.0);
}
