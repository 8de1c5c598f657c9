//! Files: a folder of run outputs renders to frames and a movie; a POV-Ray scene renders
//! in POV-Ray (when it is installed; under CI=true it must be).

mod common;

use glam::Vec3;
use spindrift_render::mesh::{reconstruct, MeshParams};
use spindrift_render::movie::MovieFormat;
use spindrift_render::pov::{write_pov, PovFrame};
use spindrift_render::sequence::{render_folder, FolderOptions, Outputs};
use spindrift_render::{Camera, Class, DiffusePoint, Domain, Solid};
use std::io::Write;
use std::path::Path;

fn write_fluid(path: &Path, pos: &[[f32; 3]]) {
    let mut f = std::fs::File::create(path).unwrap();
    write!(f, "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nend_header\n", pos.len()).unwrap();
    for p in pos {
        for c in p.iter().chain(&[0.0f32; 3]) {
            f.write_all(&c.to_le_bytes()).unwrap();
        }
    }
}

fn write_diffuse(path: &Path, pts: &[([f32; 3], u8)]) {
    let mut f = std::fs::File::create(path).unwrap();
    write!(f, "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nproperty uchar class\nproperty float lifetime\nend_header\n", pts.len()).unwrap();
    for (p, c) in pts {
        for v in p.iter().chain(&[0.0f32; 3]) {
            f.write_all(&v.to_le_bytes()).unwrap();
        }
        f.write_all(&[*c]).unwrap();
        f.write_all(&1.0f32.to_le_bytes()).unwrap();
    }
}

#[test]
fn a_folder_renders_to_frames_and_a_gif_with_derived_domain_and_diameter() {
    let dir = tempfile::tempdir().unwrap();
    let h = 0.02;
    for n in 0..3u32 {
        let (pos, _) = common::slab(
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.4 + 0.1 * n as f32, 0.2, 0.3),
            h,
            0.3,
        );
        write_fluid(&dir.path().join(format!("fluid_{n:04}.ply")), &pos);
        write_diffuse(
            &dir.path().join(format!("diffuse_{n:04}.ply")),
            &[
                ([0.2, 0.3, 0.15], 0),
                ([0.3, 0.2, 0.15], 1),
                ([0.2, 0.1, 0.15], 2),
            ],
        );
    }
    let out = dir.path().join("out");
    let opts = FolderOptions {
        fluid: Default::default(),
        size: [96, 64],
        eye: None,
        target: None,
        fov: None,
        domain: None,
        particle_diameter: None,
        solids: vec![spindrift_render::SolidTrack::fixed(Solid::Sphere {
            center: Vec3::new(0.5, 0.1, 0.15),
            radius: 0.05,
        })],
        look: Default::default(),
        outputs: Outputs {
            dir: out.clone(),
            mesh: true,
            pov: true,
            movie: MovieFormat::Gif,
            fps: 0.0,
            mesh_params: MeshParams::default(),
        },
        every: 1,
        renderer: None,
    };
    let rep = render_folder(dir.path(), &opts).unwrap();
    let d = rep.domain.unwrap();
    let want = (6.0 / std::f32::consts::PI * h * h * h).cbrt();
    println!(
        "d_p estimated {} (true {want}), domain {:?}",
        d.particle_diameter, d
    );
    assert_eq!(rep.frames, 3);
    assert!((d.particle_diameter - want).abs() < 0.1 * want);
    assert!(d.min.y < 0.0 && d.max.x > 0.6);
    for n in 0..3 {
        let png = image::open(out.join(format!("render_{n:04}.png")))
            .unwrap()
            .to_rgb8();
        assert_eq!(png.dimensions(), (96, 64));
        assert!(out.join(format!("surface_{n:04}.ply")).is_file());
        assert!(out.join(format!("scene_{n:04}.pov")).is_file());
    }
    assert_eq!(rep.movie.as_deref(), Some(out.join("movie.gif").as_path()));
    assert!(std::fs::metadata(out.join("movie.gif")).unwrap().len() > 100);
    // No fluid files: an error, and nothing written.
    let empty = tempfile::tempdir().unwrap();
    assert!(render_folder(empty.path(), &opts).is_err());
}

#[test]
fn povray_renders_an_exported_scene() {
    let have = std::process::Command::new("povray")
        .arg("--version")
        .output()
        .is_ok();
    if !have {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI must install povray"
        );
        println!("povray not installed: skipped");
        return;
    }
    let (pos, d_p) = common::ball(Vec3::new(0.5, 0.25, 0.25), 0.15, 0.02);
    let mesh = reconstruct(&pos, d_p, &MeshParams::default()).unwrap();
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.0, 0.6, 0.5),
        particle_diameter: d_p,
    };
    let cam = Camera::three_quarter(dom.min, dom.max, 80, 60);
    let diffuse = [
        DiffusePoint {
            position: [0.5, 0.5, 0.25],
            class: Class::Spray,
        },
        DiffusePoint {
            position: [0.6, 0.4, 0.25],
            class: Class::Foam,
        },
        DiffusePoint {
            position: [0.5, 0.25, 0.25],
            class: Class::Bubble,
        },
    ];
    let dir = tempfile::tempdir().unwrap();
    let pov = dir.path().join("scene.pov");
    write_pov(
        &pov,
        &PovFrame {
            camera: &cam,
            domain: &dom,
            surface: &mesh,
            diffuse: &diffuse,
            solids: &[Solid::Box {
                min: Vec3::new(0.1, 0.0, 0.1),
                max: Vec3::new(0.2, 0.1, 0.2),
            }],
            diffuse_diameter: [0.01, 0.02, 0.01],
        },
    )
    .unwrap();
    let png = dir.path().join("scene.png");
    let st = std::process::Command::new("povray")
        .arg(format!("+I{}", pov.display()))
        .arg(format!("+O{}", png.display()))
        .args(["+W80", "+H60", "-D", "-GA", "+FN", "-V"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "povray failed: {}",
        String::from_utf8_lossy(&st.stderr)
    );
    let img = image::open(&png).unwrap().to_rgb8();
    let first = img.get_pixel(0, 0).0;
    let differing = img.pixels().filter(|p| p.0 != first).count();
    println!(
        "povray image {}×{}: {differing} pixels differ from the corner",
        img.width(),
        img.height()
    );
    assert!(differing > img.pixels().count() / 10, "blank image");
}
