//! The files for Blender and Houdini (docs/interop.md): stable ids and ages across frames,
//! `pscale`, `--up z`, whitewater-only output and its refusal of `--render`.

mod common;

use common::{diffuse_records, ok, spindrift, DiffuseVertex};
use std::collections::HashMap;
use std::path::Path;

const FRAMES: usize = 6;
const DT: f32 = 1.0 / 60.0;

/// The reduced dam break with whitewater from frame 0 (as `run_cli`'s wgpu test: no gate,
/// no criterion threshold, rate 10), plus `extra`.
fn run(out: &Path, extra: &[&str]) {
    let frames = FRAMES.to_string();
    let mut args = vec![
        "run",
        "dam-break",
        "--frames",
        &frames,
        "--output",
        out.to_str().unwrap(),
    ];
    for s in [
        "domain.cells=[24, 16, 12]",
        "analysis.mu=1",
        "diffuse.speed_max=0",
        "diffuse.y_min=0",
        "diffuse.rate=10",
        "output.preview=false",
        "output.heatmap_every=0",
    ] {
        args.extend(["--set", s]);
    }
    args.extend(extra);
    ok(&args);
}

/// (x y z vx vy vz, id, pscale) per vertex of a `fluid_NNNN.ply`.
fn fluid_records(path: &Path) -> Vec<([f32; 6], u32, f32)> {
    let b = std::fs::read(path).unwrap();
    let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!((b.len() - end) % 32, 0);
    b[end..]
        .chunks_exact(32)
        .map(|r| {
            let f = |o: usize| f32::from_le_bytes(r[o..o + 4].try_into().unwrap());
            (
                [f(0), f(4), f(8), f(12), f(16), f(20)],
                u32::from_le_bytes(r[24..28].try_into().unwrap()),
                f(28),
            )
        })
        .collect()
}

/// The z-up mapping of `--up z`: (x, y, z) → (x, −z, y).
fn up_z(v: [f32; 3]) -> [f32; 3] {
    [v[0], -v[2], v[1]]
}

/// Asserts that frame `k`'s `diffuse_NNNN.ply` in `z` is the one in `y` with positions and
/// velocities mapped by [`up_z`] and every other column equal; returns its record count.
fn assert_diffuse_mapped(y: &Path, z: &Path, k: usize) -> usize {
    let f = format!("diffuse_{k:04}.ply");
    let (a, b) = (diffuse_records(&y.join(&f)), diffuse_records(&z.join(&f)));
    assert_eq!(a.len(), b.len(), "{f}");
    for (p, q) in a.iter().zip(&b) {
        let want = DiffuseVertex {
            position: up_z(p.position),
            velocity: up_z(p.velocity),
            ..*p
        };
        assert_eq!(*q, want, "{f}");
    }
    a.len()
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

#[test]
fn diffuse_ids_ages_and_pscale_follow_the_particles() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("y");
    run(&out, &[]);
    let d_p = 2.0 * fluid_records(&out.join("fluid_0000.ply"))[0].2;
    assert!(d_p > 0.0);
    // pscale: half the renderer's sprite diameter per class (0.55, 1.6, 0.6 d_p).
    let want = [0.55, 1.6, 0.6].map(|s: f32| 0.5 * s * d_p);
    let (mut survivors, mut births) = (0, 0);
    let mut prev: Option<HashMap<u32, DiffuseVertex>> = None;
    for k in 0..FRAMES {
        let now = diffuse_records(&out.join(format!("diffuse_{k:04}.ply")));
        // Pool order is birth order: the ids increase along the file, so they are unique.
        assert!(now.windows(2).all(|w| w[0].id < w[1].id), "frame {k}");
        for v in &now {
            assert_eq!(v.pscale, want[v.class as usize], "frame {k}: {v:?}");
            assert!(v.age > 0.0 && v.age <= (k + 1) as f32 * DT + 1e-5, "{v:?}");
        }
        if let Some(prev) = &prev {
            let last = prev.keys().max().copied();
            for v in &now {
                match prev.get(&v.id) {
                    Some(p) => {
                        survivors += 1;
                        assert!((v.age - p.age - DT).abs() < 1e-5, "{p:?} → {v:?}");
                        let reach = 2.0 * norm(p.velocity).max(norm(v.velocity)) * DT + d_p;
                        let d = dist(p.position, v.position);
                        assert!(d <= reach, "id {} jumped {d} (reach {reach})", v.id);
                    }
                    None => {
                        // A birth: an id never seen before, younger than a frame.
                        births += 1;
                        assert!(last.is_none_or(|l| v.id > l), "id {} reused", v.id);
                        assert!(v.age <= DT + 1e-6, "{v:?}");
                    }
                }
            }
        }
        prev = Some(now.into_iter().map(|v| (v.id, v)).collect());
    }
    assert!(
        survivors > 0 && births > 0,
        "{survivors} survivors, {births} births"
    );
    // The fluid: ids 0..n (a closed tank), pscale the particle radius.
    for k in 0..FRAMES {
        let f = fluid_records(&out.join(format!("fluid_{k:04}.ply")));
        let mut ids: Vec<u32> = f.iter().map(|r| r.1).collect();
        ids.sort_unstable();
        assert!(ids.iter().enumerate().all(|(i, &id)| id == i as u32));
        assert!(f.iter().all(|r| r.2 == 0.5 * d_p));
    }
}

#[test]
fn emitted_fluid_particles_get_fresh_ids() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("p");
    ok(&[
        "run",
        "pouring",
        "--frames",
        "4",
        "--output",
        out.to_str().unwrap(),
        "--set",
        "domain.cells=[24, 16, 16]",
        "--set",
        "output.heatmap_every=0",
        "--set",
        "output.preview=false",
        "--set",
        "diffuse.enabled=false",
    ]);
    let mut seen_max: Option<u32> = None;
    let mut prev: Option<HashMap<u32, [f32; 6]>> = None;
    let mut fresh = 0;
    for k in 0..4 {
        let f = fluid_records(&out.join(format!("fluid_{k:04}.ply")));
        let now: HashMap<u32, [f32; 6]> = f.iter().map(|r| (r.1, r.0)).collect();
        assert_eq!(now.len(), f.len(), "frame {k}: an id twice");
        if let Some(prev) = &prev {
            for (id, x) in &now {
                match prev.get(id) {
                    Some(p) => {
                        let v = norm([p[3], p[4], p[5]]).max(norm([x[3], x[4], x[5]]));
                        let d = dist([p[0], p[1], p[2]], [x[0], x[1], x[2]]);
                        assert!(d <= 1.5 * v * DT + 0.1, "id {id} jumped {d}");
                    }
                    None => {
                        fresh += 1;
                        assert!(*id > seen_max.unwrap(), "id {id} reused");
                    }
                }
            }
        }
        seen_max = now.keys().copied().chain(seen_max).max();
        prev = Some(now);
    }
    assert!(fresh > 0, "the emitters added nothing");
}

#[test]
fn up_z_maps_y_up_to_z_up_and_changes_nothing_else() {
    let t = tempfile::tempdir().unwrap();
    let (y, z) = (t.path().join("y"), t.path().join("z"));
    run(&y, &[]);
    run(&z, &["--up", "z"]);
    let map = up_z;
    let mut n = 0;
    for k in 0..FRAMES {
        n += assert_diffuse_mapped(&y, &z, k);
        let (a, b) = (
            fluid_records(&y.join(format!("fluid_{k:04}.ply"))),
            fluid_records(&z.join(format!("fluid_{k:04}.ply"))),
        );
        assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(&b) {
            let (x, v) = (map([p.0[0], p.0[1], p.0[2]]), map([p.0[3], p.0[4], p.0[5]]));
            assert_eq!(q.0, [x[0], x[1], x[2], v[0], v[1], v[2]]);
            assert_eq!((q.1, q.2), (p.1, p.2));
        }
    }
    assert!(n > 0, "no diffuse particle to compare");
    // The same key in a scene's [output]; the stats are the same run's.
    let s = common::stats(&z);
    assert_eq!(s.len(), FRAMES);
}

#[test]
fn whitewater_only_writes_no_fluid_and_refuses_render() {
    let t = tempfile::tempdir().unwrap();
    let (all, ww) = (t.path().join("all"), t.path().join("ww"));
    run(&all, &[]);
    run(&ww, &["--set", "output.fluid_ply=false"]);
    for k in 0..FRAMES {
        assert!(!ww.join(format!("fluid_{k:04}.ply")).exists(), "frame {k}");
        let f = format!("diffuse_{k:04}.ply");
        assert_eq!(
            std::fs::read(all.join(&f)).unwrap(),
            std::fs::read(ww.join(&f)).unwrap(),
            "{f}"
        );
    }
    // The renderer needs the fluid files (and y-up ones): a one-line refusal, nothing
    // written.
    for (extra, needle) in [
        (&["--set", "output.fluid_ply=false"][..], "output.fluid_ply"),
        (&["--up", "z"][..], "output.up"),
    ] {
        let out = t.path().join("refused");
        let dir = out.to_str().unwrap();
        let args = [
            &["run", "dam-break", "--render", "--output", dir][..],
            extra,
        ]
        .concat();
        let o = spindrift(&args);
        assert!(!o.status.success(), "{args:?} ran");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn enhance_up_z_maps_its_diffuse_files_and_refuses_render() {
    let t = tempfile::tempdir().unwrap();
    let src = t.path().join("src");
    run(&src, &["--set", "diffuse.enabled=false"]);
    let pattern = format!("{}/fluid_*.ply", src.to_str().unwrap());
    // The reduced grid's d_p: 0.62·dx at 8 per cell, dx = 1.5/24.
    let dp = format!(
        "{}",
        (6.0 / std::f64::consts::PI * (1.5f64 / 24.0).powi(3) / 8.0).cbrt()
    );
    let enhance = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "enhance",
            "--particles",
            &pattern,
            "--particle-diameter",
            &dp,
            "--output",
            out.to_str().unwrap(),
        ];
        for s in [
            "analysis.mu=1",
            "diffuse.speed_max=0",
            "diffuse.y_min=0",
            "diffuse.rate=10",
            "output.preview=false",
            "output.heatmap_every=0",
        ] {
            a.extend(["--set", s]);
        }
        a.extend(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let (y, z) = (t.path().join("y"), t.path().join("z"));
    let args = enhance(&y, &[]);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let args = enhance(&z, &["--up", "z"]);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let n: usize = (0..FRAMES).map(|k| assert_diffuse_mapped(&y, &z, k)).sum();
    assert!(n > 0, "enhance made no diffuse particle to compare");
    // Rendering needs y-up files: one line, nothing written.
    let out = t.path().join("refused");
    let args = enhance(&out, &["--up", "z", "--render"]);
    let o = spindrift(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("output.up"), "{err}");
    assert!(!out.exists());
}
