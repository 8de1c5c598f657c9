//! `spindrift enhance` end to end (issue 7): the self-consistency with `spindrift run`,
//! velocities by finite differences, every input format, and bad input.
//!
//! The particle-file fixtures (PLY in every encoding, `.npy`, synthetic frames) and the
//! one-line-error check are in `enhance_cli/fixtures.rs`.

mod common;
#[path = "enhance_cli/fixtures.rs"]
mod fixtures;

use fixtures::{
    assert_one_line_error, line_frame, read_run_ply, shuffle, synthetic, write_ascii, write_binary,
    write_npy,
};

use common::{assert_diffuse_close, diffuse_vertices, ok, spindrift, stats};
use std::path::{Path, PathBuf};

const CLASSES: [&str; 3] = ["spray", "foam", "bubble"];

fn class_counts(line: &serde_json::Value) -> [u64; 3] {
    CLASSES.map(|c| line["diffuse"][c].as_u64().unwrap())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The reduced dam break of `run_diffuse.rs` (48×32×24 cells, default analysis), 45
/// frames (the wave hits the far wall at frame 27), writing fluid PLY.
const RUN: [&str; 10] = [
    "--frames",
    "45",
    "--set",
    "domain.cells=[48, 32, 24]",
    "--set",
    "output.preview=false",
    "--set",
    "output.heatmap_every=0",
    "--seed",
    "1",
];

/// d_p and the pixel of that scene: dx = 1.5/48, d_p = (6/π·dx³/8)^⅓, pixel dx/3.
fn scene_scales() -> (String, String) {
    let dx = 1.5f64 / 48.0;
    let dp = (6.0 / std::f64::consts::PI * dx * dx * dx / 8.0).cbrt();
    (format!("{dp:.17}"), format!("{:.17}", dx / 3.0))
}

fn files(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(prefix))
        .collect();
    v.sort();
    v
}

#[test]
fn enhance_reproduces_run_from_its_fluid_files() {
    let t = tempfile::tempdir().unwrap();
    let run = t.path().join("run");
    let mut a = vec!["run", "dam-break", "--output", s(&run)];
    a.extend_from_slice(&RUN);
    ok(&a);
    let (dp, px) = scene_scales();
    let pattern = format!("{}/fluid_*.ply", s(&run));
    let common = [
        "--particles",
        &pattern,
        "--particle-diameter",
        &dp,
        "--pixel-size",
        &px,
        "--set",
        "analysis.layers=4",
        "--set",
        "output.preview=false",
        "--set",
        "output.heatmap_every=0",
    ];
    // 1. The run's own settings (its domain and open top; its bulk count (4/3)π(3 d_p)³·8/dx³ = 216):
    // the same capture, analysis, random numbers and fluid, so the same particles.
    let same = t.path().join("same");
    let mut b = vec![
        "enhance",
        "--output",
        s(&same),
        "--domain",
        "0,0,0,1.5,1,0.75",
    ];
    b.extend_from_slice(&common);
    // …and its open top (the preset's `domain.open`).
    b.extend_from_slice(&[
        "--set",
        "diffuse.bulk_count=216",
        "--set",
        "domain.open=[\"y+\"]",
    ]);
    ok(&b);
    let (sr, se) = (stats(&run), stats(&same));
    assert_eq!(sr.len(), 45);
    assert_eq!(se.len(), 45);
    let mut total = 0;
    for (r, e) in sr.iter().zip(&se) {
        assert_eq!(class_counts(r), class_counts(e), "frame {}", r["frame"]);
        assert_eq!(r["fluid_pixels"], e["fluid_pixels"]);
        assert_eq!(e["velocity"], "file");
        total += class_counts(r).iter().sum::<u64>();
    }
    assert!(
        total > 500,
        "the dam break must make whitewater to compare: {total}"
    );
    let (dr, de) = (files(&run, "diffuse_"), files(&same, "diffuse_"));
    assert_eq!(dr.len(), 45);
    for (a, b) in dr.iter().zip(&de) {
        assert_eq!(
            std::fs::read(a).unwrap(),
            std::fs::read(b).unwrap(),
            "{a:?}"
        );
    }
    // 2. Defaults (issue 11): no pixel size, layers, domain or bulk count given, so one
    // pixel per d_p (the run's is 0.54 d_p), four layers, the domain from the particles'
    // bounding box (camera lower than the run's, so another depth scale) and the bulk count
    // estimated. Documented bounds: the most diffuse particles alive within 0.7–1.43× of
    // the run's, the share of the foam in the far half of the tank within ±0.15 of the
    // run's on every frame from the impact on, and every class present in both where the
    // run has at least 20 of it.
    let dflt = t.path().join("default");
    ok(&[
        "enhance",
        "--output",
        s(&dflt),
        "--particles",
        &pattern,
        "--particle-diameter",
        &dp,
        "--set",
        "output.heatmap_every=0",
        "--set",
        "output.preview=false",
    ]);
    let sd = stats(&dflt);
    let sum = |v: &[serde_json::Value], k: usize| v.iter().map(|l| class_counts(l)[k]).sum::<u64>();
    let peak = |v: &[serde_json::Value]| {
        v.iter()
            .map(|l| class_counts(l).iter().sum::<u64>())
            .max()
            .unwrap()
    };
    let (pr, pd) = (peak(&sr), peak(&sd));
    eprintln!(
        "enhance defaults vs run, 45 frames: most alive {pd} vs {pr} ({:.3}×); summed per class run {:?} default {:?}",
        pd as f64 / pr as f64,
        (0..3).map(|k| sum(&sr, k)).collect::<Vec<_>>(),
        (0..3).map(|k| sum(&sd, k)).collect::<Vec<_>>()
    );
    assert!(
        (0.7..=1.43).contains(&(pd as f64 / pr as f64)),
        "defaults: most alive {pd} vs run {pr}"
    );
    for (k, class) in CLASSES.iter().enumerate() {
        if sum(&sr, k) >= 20 {
            assert!(sum(&sd, k) > 0, "class {class} vanished");
        }
    }
    let far_foam = |dir: &Path, frame: usize| {
        let v = diffuse_vertices(&dir.join(format!("diffuse_{frame:04}.ply")));
        let foam: Vec<f32> = v
            .iter()
            .filter(|(_, c)| *c == 1)
            .map(|(p, _)| p[0])
            .collect();
        (
            foam.len(),
            foam.iter().filter(|&&x| x > 0.75).count() as f64 / foam.len().max(1) as f64,
        )
    };
    for frame in 30..45 {
        let ((nr, fr), (nd, fd)) = (far_foam(&run, frame), far_foam(&dflt, frame));
        if nr >= 20 && nd >= 20 {
            assert!(
                (fr - fd).abs() <= 0.15,
                "frame {frame}: far-half foam {fd:.2} vs run {fr:.2}"
            );
        }
    }
    let bulk = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(dflt.join("enhance.json")).unwrap(),
    )
    .unwrap()["bulk_count"]
        .as_f64()
        .unwrap();
    assert!(
        (bulk - 216.0).abs() / 216.0 < 0.1,
        "bulk count estimate {bulk}"
    );
    // 3. Without velocities, the run's files cannot be differenced: FLIP re-sorts its
    // particles by cell every step and the files carry no id.
    let xyz = t.path().join("xyz");
    std::fs::create_dir(&xyz).unwrap();
    for f in files(&run, "fluid_").iter().take(3) {
        let (p, _) = read_run_ply(f);
        write_ascii(&xyz.join(f.file_name().unwrap()), &p, None, None);
    }
    let out = t.path().join("nope");
    let o = spindrift(&[
        "enhance",
        "--particles",
        &format!("{}/*.ply", s(&xyz)),
        "--particle-diameter",
        &dp,
        "--output",
        s(&out),
    ]);
    assert_one_line_error(&o, "not in the same order");
    assert!(!out.exists());
}

#[test]
fn finite_differences_and_every_format_agree_with_exact_velocities() {
    let t = tempfile::tempdir().unwrap();
    let dirs = ["exact_ply", "exact_npy", "ids_ascii", "ids_be", "index_npy"].map(|d| {
        let p = t.path().join(d);
        std::fs::create_dir(&p).unwrap();
        p
    });
    const FRAMES: u32 = 20;
    for k in 0..FRAMES {
        let (p, v) = synthetic(k);
        let name = |d: &Path, ext: &str| d.join(format!("f_{k}.{ext}")); // unpadded: natural order
        let ids: Vec<i64> = (0..p.len() as i64).map(|i| 3 * i + 100).collect();
        write_binary(&name(&dirs[0], "ply"), false, &p, Some(&v), &ids);
        write_npy(&name(&dirs[1], "npy"), &p, Some(&v));
        // The same particles in a new order every frame, matched by id.
        let perm = shuffle(p.len(), k);
        let ps: Vec<[f32; 3]> = perm.iter().map(|&i| p[i]).collect();
        let is: Vec<i64> = perm.iter().map(|&i| ids[i]).collect();
        write_ascii(&name(&dirs[2], "ply"), &ps, None, Some(&is));
        write_binary(&name(&dirs[3], "ply"), true, &ps, None, &is);
        write_npy(&name(&dirs[4], "npy"), &p, None);
    }
    let outs: Vec<PathBuf> = dirs.iter().map(|d| d.with_extension("out")).collect();
    for (d, o) in dirs.iter().zip(&outs) {
        let ext = if d.ends_with("exact_npy") || d.ends_with("index_npy") {
            "npy"
        } else {
            "ply"
        };
        ok(&[
            "enhance",
            "--particles",
            &format!("{}/f_*.{ext}", s(d)),
            "--particle-diameter",
            "0.0124",
            "--output",
            s(o),
            "--set",
            "analysis.mu=1",
            "--set",
            "output.heatmap_every=0",
        ]);
    }
    let st: Vec<Vec<serde_json::Value>> = outs.iter().map(|o| stats(o)).collect();
    let same_bytes = |a: &Path, b: &Path| {
        let (fa, fb) = (files(a, "diffuse_"), files(b, "diffuse_"));
        assert_eq!(fa.len(), FRAMES as usize);
        for (x, y) in fa.iter().zip(&fb) {
            assert_eq!(
                std::fs::read(x).unwrap(),
                std::fs::read(y).unwrap(),
                "{x:?} vs {y:?}"
            );
        }
    };
    // Exact velocities from PLY and from N×6 .npy: the same input, the same output.
    same_bytes(&outs[0], &outs[1]);
    // The frames are taken in natural order (f_2 before f_10).
    assert!(st[0][10]["file"].as_str().unwrap().ends_with("f_10.ply"));
    // ASCII and big-endian double PLY with ids: the same positions, the same output.
    same_bytes(&outs[2], &outs[3]);
    let total = |v: &[serde_json::Value]| -> u64 {
        v.iter().map(|l| class_counts(l).iter().sum::<u64>()).sum()
    };
    let exact = total(&st[0]);
    assert!(
        exact > 200,
        "the jet must make whitewater to compare: {exact}"
    );
    // Differences (by id through a shuffle, and by index): differences of straight flights
    // are exact, central or one-sided, so only the wave's O(dt²) (< 0.1% of its speed) and
    // float rounding differ. Documented bound: totals within 5%. (A splash that starts
    // inside the sequence is not differenced exactly at its first frame: there the central
    // difference halves the jump, and this scene's whitewater fell by 20%.)
    for (i, name) in [(2, "ids"), (4, "index")] {
        assert!(st[i].iter().all(|l| l["velocity"] == "differences"));
        assert!(st[i].iter().all(|l| l["velocity_unmatched"] == 0));
        let fd = total(&st[i]);
        let rel = (fd as f64 - exact as f64).abs() / exact as f64;
        eprintln!("differences by {name}: {fd} diffuse particle-frames vs {exact} with exact velocities ({:+.1}%)", 100.0 * (fd as f64 / exact as f64 - 1.0));
        assert!(rel <= 0.05, "{name}: {fd} vs {exact}");
    }
    // Previews are written as by `run`.
    assert_eq!(files(&outs[0], "preview_").len(), FRAMES as usize);
}

#[test]
fn bad_input_is_a_one_line_error_and_writes_nothing() {
    let t = tempfile::tempdir().unwrap();
    let mut case = 0;
    let mut check = |write: &dyn Fn(&Path), pattern: &str, extra: &[&str], needle: &str| {
        case += 1;
        let dir = t.path().join(format!("in{case}"));
        std::fs::create_dir(&dir).unwrap();
        write(&dir);
        let out = t.path().join(format!("out{case}"));
        let pat = format!("{}/{pattern}", s(&dir));
        let mut a = vec![
            "enhance",
            "--particles",
            &pat,
            "--particle-diameter",
            "0.01",
            "--output",
            s(&out),
        ];
        a.extend_from_slice(extra);
        let o = spindrift(&a);
        assert_one_line_error(&o, needle);
        assert!(!out.exists(), "case {case} ({needle}) wrote {out:?}");
    };
    let xyz = |d: &Path, k: usize, n: usize| {
        let (p, _) = line_frame(n);
        write_ascii(&d.join(format!("f{k}.ply")), &p, None, None);
    };
    // Missing velocities and ids, and the count changes: nothing to match.
    check(
        &|d| {
            for (k, n) in [5, 6, 7].into_iter().enumerate() {
                xyz(d, k, n);
            }
        },
        "*.ply",
        &[],
        "cannot be matched to a neighbouring frame: counts 5, 6",
    );
    // One frame without velocities.
    check(
        &|d| xyz(d, 0, 4),
        "*.ply",
        &[],
        "no other frame to take differences with",
    );
    // NaN position (ASCII `nan`), Inf velocity.
    check(
        &|d| {
            std::fs::write(
                d.join("a.ply"),
                "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 nan 0\n",
            )
            .unwrap()
        },
        "*.ply",
        &[],
        "particle 1 has a non-finite position",
    );
    check(
        &|d| {
            let (p, mut v) = line_frame(3);
            v[2][1] = f32::INFINITY;
            write_npy(&d.join("a.npy"), &p, Some(&v));
        },
        "*.npy",
        &[],
        "particle 2 has a non-finite velocity",
    );
    // Every frame empty and no --domain.
    check(
        &|d| {
            for k in 0..2 {
                write_ascii(&d.join(format!("f{k}.ply")), &[], Some(&[]), None);
            }
        },
        "*.ply",
        &[],
        "no frame has any particle: give the domain with --domain",
    );
    // Truncated binary PLY (the second of two frames).
    check(
        &|d| {
            let (p, v) = line_frame(10);
            let ids: Vec<i64> = (0..10).collect();
            write_binary(&d.join("f0.ply"), false, &p, Some(&v), &ids);
            write_binary(&d.join("f1.ply"), false, &p, Some(&v), &ids);
            let b = std::fs::read(d.join("f1.ply")).unwrap();
            std::fs::write(d.join("f1.ply"), &b[..b.len() - 7]).unwrap();
        },
        "*.ply",
        &[],
        "f1.ply: truncated: element `vertex` declares 10 records, the data ends in record 9",
    );
    // Duplicate ids.
    check(
        &|d| {
            let (p, v) = line_frame(4);
            write_binary(&d.join("f0.ply"), true, &p, Some(&v), &[1, 2, 3, 2]);
        },
        "*.ply",
        &[],
        "particles 1 and 3 have the same id 2",
    );
    // Malformed header; a file that is not PLY at all; an unknown format; a bad shape.
    check(
        &|d| {
            std::fs::write(
                d.join("a.ply"),
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty floaty y\nend_header\n",
            )
            .unwrap()
        },
        "*.ply",
        &[],
        "header line 5: unknown property type `floaty`",
    );
    check(
        &|d| std::fs::write(d.join("a.ply"), b"\x89PNG\r\n\x1a\n").unwrap(),
        "*.ply",
        &[],
        "not a PLY file",
    );
    check(
        &|d| std::fs::write(d.join("a.xyz"), "0 0 0\n").unwrap(),
        "*",
        &[],
        "unknown particle format (expected .ply or .npy)",
    );
    check(
        &|d| {
            use ndarray_npy::WriteNpyExt;
            let a = ndarray::Array2::<f32>::zeros((4, 4));
            a.write_npy(std::fs::File::create(d.join("a.npy")).unwrap())
                .unwrap();
        },
        "*.npy",
        &[],
        "shape N×3 or N×6",
    );
    // Nothing matches; bad arguments.
    check(&|_| {}, "*.ply", &[], "no particle files match");
    let valid = |d: &Path| {
        let (p, v) = line_frame(3);
        write_npy(&d.join("a.npy"), &p, Some(&v));
    };
    check(
        &valid,
        "*.npy",
        &["--domain", "0,0,0,1,1"],
        "expected six numbers",
    );
    check(
        &valid,
        "*.npy",
        &["--fps", "0"],
        "--fps 0: must be positive",
    );
    check(
        &valid,
        "*.npy",
        &["--set", "analysis.nope=1"],
        "analysis.nope: unknown key",
    );
    check(&valid, "*.npy", &["--set", "diffuse.rate=-1"], "diffuse: ");
}

#[test]
fn empty_frames_and_particles_outside_the_domain_are_handled() {
    // Frame 1 of 3 is empty (the liquid may be absent): it is processed with no fluid.
    // With --domain, particles outside it are left out and counted.
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("in");
    std::fs::create_dir(&d).unwrap();
    let (p, v) = line_frame(8);
    write_ascii(&d.join("f0.ply"), &p, Some(&v), None);
    write_ascii(&d.join("f1.ply"), &[], Some(&[]), None);
    let mut p2 = p.clone();
    p2[0] = [5.0, 0.05, 0.02];
    write_ascii(&d.join("f2.ply"), &p2, Some(&v), None);
    let out = t.path().join("out");
    ok(&[
        "enhance",
        "--particles",
        &format!("{}/f*.ply", s(&d)),
        "--particle-diameter",
        "0.01",
        "--domain",
        "0,0,0,0.1,0.1,0.05",
        "--output",
        s(&out),
    ]);
    let st = stats(&out);
    let n: Vec<u64> = st
        .iter()
        .map(|l| l["fluid_particles"].as_u64().unwrap())
        .collect();
    assert_eq!(n, [8, 0, 7]);
    assert_eq!(st[1]["fluid_pixels"][0], 0);
    assert_eq!(st[2]["outside_domain"], 1);
    assert_eq!(files(&out, "diffuse_").len(), 3);
}

#[test]
fn enhance_backend_wgpu_matches_cpu_or_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("in");
    std::fs::create_dir(&d).unwrap();
    for k in 0..4 {
        let (p, v) = synthetic(k);
        write_npy(&d.join(format!("f_{k}.npy")), &p, Some(&v));
    }
    let pattern = format!("{}/f_*.npy", s(&d));
    let args = |out: &Path, backend: &'static str| -> Vec<String> {
        [
            "enhance",
            "--particles",
            &pattern,
            "--particle-diameter",
            "0.0124",
            "--set",
            "analysis.mu=1",
            "--set",
            "output.preview=false",
            "--backend",
            backend,
            "--output",
            s(out),
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    let gpu = t.path().join("gpu");
    let o = spindrift(
        &args(&gpu, "wgpu")
            .iter()
            .map(|a| a.as_str())
            .collect::<Vec<_>>(),
    );
    if !cfg!(feature = "wgpu") {
        assert_one_line_error(&o, "wgpu");
        assert!(!gpu.exists());
        return;
    }
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        if std::env::var("CI").as_deref() != Ok("true") && err.contains("adapter") {
            eprintln!("SKIP: no GPU adapter ({})", err.trim());
            return;
        }
        panic!("enhance --backend wgpu failed: {err}");
    }
    // Capture, peeling, the analysis and the diffuse stage on the GPU: depths
    // bit-identical, velocities within 7e-8 (conformance `capture_*`), the seeding decisions
    // and the pool order the CPU's, the classification velocity a few roundings apart
    // (conformance `classify_*`), so the diffuse particles are close, not identical
    // (`assert_diffuse_close`).
    let cpu = t.path().join("cpu");
    ok(&args(&cpu, "cpu")
        .iter()
        .map(|a| a.as_str())
        .collect::<Vec<_>>());
    let (fc, fg) = (files(&cpu, "diffuse_"), files(&gpu, "diffuse_"));
    assert_eq!(fc.len(), 4);
    assert_eq!(fg.len(), 4);
    for (a, b) in fc.iter().zip(&fg) {
        assert_diffuse_close(a, b, 1e-4);
    }
    let (sg, sc) = (stats(&gpu), stats(&cpu));
    assert_eq!(sg.len(), 4);
    assert_eq!(sg.len(), sc.len());
    // Something to compare: the splash makes particles.
    assert!(
        sc.iter().any(|l| class_counts(l).iter().sum::<u64>() > 0),
        "no diffuse particles"
    );
    for (a, b) in sg.iter().zip(&sc) {
        // The diffuse stage ran on the device, not on the CPU.
        assert_eq!(a["diffuse_backend"], "wgpu", "{a}");
        assert_eq!(b["diffuse_backend"], "cpu", "{b}");
        for (x, y) in class_counts(a).iter().zip(class_counts(b)) {
            assert!(x.abs_diff(y) <= (y / 10).max(4), "{x} vs {y}");
        }
    }
}
