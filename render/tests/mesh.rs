//! Surface meshes (splashsurf_lib): a ball's mesh is closed and has the ball's radius.

mod common;

use glam::Vec3;
use spindrift_render::mesh::{open_edges, reconstruct, write_ply, MeshParams};
use spindrift_render::ply::read_vertices;

#[test]
fn a_particle_ball_meshes_watertight_at_its_radius() {
    let h = 0.02;
    let c = Vec3::new(0.3, 0.4, 0.5);
    let (pos, d_p) = common::ball(c, 0.2, h);
    let t = std::time::Instant::now();
    let mesh = reconstruct(&pos, d_p, &MeshParams::default()).unwrap();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    // The ball the particles stand for: N cells of volume h³.
    let r_vol = (3.0 * pos.len() as f32 * h * h * h / (4.0 * std::f32::consts::PI)).cbrt();
    let radii: Vec<f32> = mesh.vertices.iter().map(|v| (*v - c).length()).collect();
    let mean = radii.iter().sum::<f32>() / radii.len() as f32;
    let (lo, hi) = radii
        .iter()
        .fold((f32::MAX, 0.0f32), |(a, b), &r| (a.min(r), b.max(r)));
    let open = open_edges(&mesh);
    println!(
        "{} particles, {} triangles in {ms:.1} ms: radius mean {mean:.4} (min {lo:.4}, max {hi:.4}) vs ball {r_vol:.4}, |Δ| = {:.2} d_p; {open} open edges",
        pos.len(),
        mesh.triangles.len(),
        (mean - r_vol).abs() / d_p
    );
    assert!(mesh.triangles.len() > 1000);
    assert_eq!(open, 0, "the mesh must be watertight");
    assert!((mean - r_vol).abs() < 0.5 * d_p);
    assert!(hi - lo < 1.0 * d_p, "not round: radii {lo}..{hi}");
    // Normals point outwards.
    let out = mesh
        .vertices
        .iter()
        .zip(&mesh.normals)
        .filter(|(v, n)| (**v - c).dot(**n) > 0.0)
        .count();
    assert!(out as f32 > 0.99 * mesh.vertices.len() as f32);
    // The PLY reads back.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("surface.ply");
    write_ply(&path, &mesh).unwrap();
    let back = read_vertices(&path, &["x", "y", "z", "nx", "ny", "nz"]).unwrap();
    assert_eq!(back.count, mesh.vertices.len());
    assert!(back.present.iter().all(|&p| p));
    assert_eq!(back.values[0] as f32, mesh.vertices[0].x);
    meshio_reads(&path, &mesh, c, r_vol, d_p);
}

/// A Python with meshio (Debian's `python3-meshio`, which `.ci/run` installs): `python3`,
/// else the system's `/usr/bin/python3`.
fn python_with_meshio() -> Option<&'static str> {
    ["python3", "/usr/bin/python3"].into_iter().find(|py| {
        std::process::Command::new(py)
            .args(["-c", "import meshio, numpy"])
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

/// meshio (a third-party reader) reads the PLY: the same vertex and triangle counts, every
/// edge shared by two triangles, the mean radius within 0.5 d_p of the ball's.
fn meshio_reads(
    path: &std::path::Path,
    mesh: &spindrift_render::mesh::TriMesh,
    c: Vec3,
    r: f32,
    d_p: f32,
) {
    let Some(py) = python_with_meshio() else {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true: meshio is missing (apt-get install python3-meshio)"
        );
        eprintln!("skipped: no python3 with meshio");
        return;
    };
    let script = format!(
        "import meshio, numpy as np, sys\n\
         m = meshio.read(sys.argv[1])\n\
         t = m.cells_dict['triangle']\n\
         e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)\n\
         _, k = np.unique(e, axis=0, return_counts=True)\n\
         r = np.linalg.norm(m.points - np.array([{}, {}, {}]), axis=1).mean()\n\
         print(len(m.points), len(t), int((k != 2).sum()), r)\n",
        c.x, c.y, c.z
    );
    let o = std::process::Command::new(py)
        .args(["-c", &script])
        .arg(path)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "meshio: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let f: Vec<f64> = said
        .split_whitespace()
        .map(|w| w.parse().unwrap())
        .collect();
    println!("meshio: {said}");
    assert_eq!(f[0] as usize, mesh.vertices.len());
    assert_eq!(f[1] as usize, mesh.triangles.len());
    assert_eq!(f[2], 0.0, "edges not shared by two triangles");
    assert!(
        (f[3] as f32 - r).abs() < 0.5 * d_p,
        "meshio radius {} vs {r}",
        f[3]
    );
}

#[test]
fn empty_and_bad_input_are_handled() {
    let m = reconstruct(&[], 0.01, &MeshParams::default()).unwrap();
    assert!(m.triangles.is_empty());
    assert!(reconstruct(&[[0.0; 3]], -1.0, &MeshParams::default()).is_err());
    let nan = [[f32::NAN, 0.0, 0.0]];
    assert!(reconstruct(&nan, 0.01, &MeshParams::default())
        .unwrap()
        .triangles
        .is_empty());
}
