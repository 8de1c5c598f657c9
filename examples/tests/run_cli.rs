//! `spindrift run` and `spindrift presets` end to end (docs/DESIGN.md §6), at reduced grids.

mod common;

use common::{assert_diffuse_close, ok, spindrift, stats};
use std::path::Path;

/// (vertex count, payload bytes) of a binary PLY, checking its header.
fn ply(path: &Path) -> (usize, usize) {
    let b = std::fs::read(path).unwrap();
    let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let head = std::str::from_utf8(&b[..end]).unwrap();
    assert!(head.starts_with("ply\nformat binary_little_endian 1.0\n"));
    for p in ["x", "y", "z", "vx", "vy", "vz"] {
        assert!(head.contains(&format!("property float {p}\n")), "{head}");
    }
    // The interop columns (docs/interop.md) after the others.
    let tail = if head.contains("fluid particles") {
        "property float vz\nproperty uint id\nproperty float pscale\nend_header\n"
    } else {
        "property float lifetime\nproperty uint id\nproperty float age\nproperty float pscale\nend_header\n"
    };
    assert!(head.ends_with(tail), "{head}");
    let n: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    (n, b.len() - end)
}

const SMALL: &str = "domain.cells=[24, 16, 12]";

#[test]
fn run_writes_stats_ply_and_heat_maps() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("db");
    let args = [
        "run",
        "dam-break",
        "--frames",
        "3",
        "--output",
        out.to_str().unwrap(),
        "--set",
        SMALL,
        "--set",
        "output.heatmap_every=2",
    ];
    ok(&args);
    // It says what it wrote, where, in what time and how much whitewater (rerun with --force).
    let said = spindrift(&[&args[..], &["--force"]].concat());
    assert!(said.status.success());
    let (o, e) = (
        String::from_utf8_lossy(&said.stdout),
        String::from_utf8_lossy(&said.stderr),
    );
    // stdout says it all; stderr stays empty (it is for an error's one line).
    assert!(e.is_empty(), "{e}");
    let mut lines = o.lines();
    assert_eq!(
        lines.next(),
        Some(format!("spindrift run dam-break: 3 frames into {}", out.display()).as_str()),
        "{o}"
    );
    assert!(
        lines.next().unwrap().starts_with("done: 3 frames in "),
        "{o}"
    );
    for needle in [
        "whitewater: most alive ",
        &format!("wrote {}:", out.display()),
        "fluid_*.ply: 3",
        "diffuse_*.ply: 3",
        "preview_*.png: 3",
        "depth_L0_*.png: 2",
        "stats.jsonl: 1",
    ] {
        assert!(o.contains(needle), "`{needle}` not in: {o}");
    }
    let s = stats(&out);
    assert_eq!(s.len(), 3);
    for (k, line) in s.iter().enumerate() {
        for key in [
            "frame",
            "time",
            "fluid_particles",
            "diffuse",
            "dropped_seeds",
            "max_speed",
            "front_x",
            "layers",
            "flip",
            "an",
            "dp",
            "and",
            "anl",
            "dpp",
            "diffuse_backend",
        ] {
            assert!(line.get(key).is_some(), "frame {k}: no `{key}` in {line}");
        }
        // The diffuse stage runs (dam-break has [diffuse] enabled): its PLY holds exactly
        // the particles counted in the stats, 1 uchar + 8 floats + 1 uint each.
        let diffuse: u64 = ["spray", "foam", "bubble"]
            .iter()
            .map(|c| line["diffuse"][c].as_u64().unwrap())
            .sum();
        let (nd, bytes) = ply(&out.join(format!("diffuse_{k:04}.ply")));
        assert_eq!(nd as u64, diffuse);
        assert_eq!(bytes, 41 * nd);
        assert!(line["dp"].as_f64().unwrap() > 0.0);
        assert_eq!(
            line["dp"], line["dpp"],
            "#D = 4: the diffuse stage seeds from peeled layers"
        );
        assert!(out.join(format!("preview_{k:04}.png")).is_file());
        assert_eq!(line["frame"], k as u64);
        assert_eq!(line["layers"], 4);
        // #D = 4 runs every stage of the analysis.
        for key in ["flip", "an", "and", "anl"] {
            assert!(line[key].as_f64().unwrap() > 0.0, "{key} = {}", line[key]);
        }
        assert!(line["and"].as_f64() >= line["an"].as_f64());
        let t = line["time"].as_f64().unwrap();
        assert!((t - (k + 1) as f64 / 60.0).abs() < 1e-5, "time {t}");
        let (n, bytes) = ply(&out.join(format!("fluid_{k:04}.ply")));
        assert_eq!(n as u64, line["fluid_particles"].as_u64().unwrap());
        assert_eq!(bytes, 32 * n);
        // The ids: in a closed tank without emitters, each frame holds 0..n once.
        let b = std::fs::read(out.join(format!("fluid_{k:04}.ply"))).unwrap();
        let mut ids: Vec<u32> = b[b.len() - bytes..]
            .chunks_exact(32)
            .map(|r| u32::from_le_bytes(r[24..28].try_into().unwrap()))
            .collect();
        ids.sort_unstable();
        assert!(ids.iter().enumerate().all(|(i, &id)| id == i as u32));
    }
    // 18×36 cells of column at 1/4 the resolution: 4.5 × 9 cells.
    assert!(s[0]["fluid_particles"].as_u64().unwrap() > 2000);
    for l in 0..4 {
        for f in [0, 2] {
            for kind in ["depth", "y"] {
                let p = out.join(format!("{kind}_L{l}_{f:04}.png"));
                assert!(p.is_file(), "{}", p.display());
            }
        }
        assert!(!out.join(format!("depth_L{l}_0001.png")).exists());
    }
    // No temporary file is left behind.
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "left over: {name}");
    }
}

#[test]
fn run_single_layer_presets_skip_peeling_and_level_analysis() {
    let t = tempfile::tempdir().unwrap();
    for (preset, cells) in [
        ("interaction", SMALL),
        ("waterfall", "domain.cells=[16, 16, 16]"),
    ] {
        let out = t.path().join(preset);
        ok(&[
            "run",
            preset,
            "--frames",
            "2",
            "--output",
            out.to_str().unwrap(),
            "--set",
            cells,
            "--set",
            "output.ply=false",
            "--set",
            "output.heatmap_every=0",
        ]);
        for line in stats(&out) {
            assert_eq!(line["layers"], 1, "{preset}");
            assert_eq!(line["and"], 0.0, "{preset}: {line}");
            assert_eq!(line["anl"], 0.0, "{preset}: {line}");
            assert_eq!(line["peel"], 0.0, "{preset}: {line}");
            assert!(line["an"].as_f64().unwrap() > 0.0);
            assert_eq!(line["fluid_pixels"].as_array().unwrap().len(), 1);
        }
        assert!(!out.join("fluid_0000.ply").exists());
    }
}

fn strip_timings(mut v: serde_json::Value) -> serde_json::Value {
    for k in [
        "flip",
        "an",
        "and",
        "anl",
        "dp",
        "dpp",
        "capture",
        "peel",
        "flip_stages",
    ] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

#[test]
fn run_seeded_runs_are_bit_identical() {
    let t = tempfile::tempdir().unwrap();
    let go = |name: &str, seed: &str| {
        let out = t.path().join(name);
        ok(&[
            "run",
            "pouring",
            "--frames",
            "3",
            "--seed",
            seed,
            "--output",
            out.to_str().unwrap(),
            "--set",
            "domain.cells=[24, 16, 16]",
            "--set",
            "output.heatmap_every=0",
        ]);
        out
    };
    let (a, b, c) = (go("a", "5"), go("b", "5"), go("c", "6"));
    for f in 0..3 {
        let name = format!("fluid_{f:04}.ply");
        let (pa, pb, pc) = (
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            std::fs::read(c.join(&name)).unwrap(),
        );
        assert_eq!(pa, pb, "frame {f}: same seed, different particles");
        assert_ne!(pa, pc, "frame {f}: the seed changed nothing");
    }
    let sa: Vec<_> = stats(&a).into_iter().map(strip_timings).collect();
    let sb: Vec<_> = stats(&b).into_iter().map(strip_timings).collect();
    assert_eq!(sa, sb);
    // The emitters ran.
    assert!(sa[2]["emitted"].as_u64().unwrap() > 0);
}

/// Frames of the wgpu-against-CPU run: with μ = 1 the reduced dam break seeds from frame 0
/// (`run_diffuse.rs`), so every frame has diffuse particles to compare.
const WGPU_FRAMES: usize = 6;

#[test]
fn run_backend_wgpu_matches_cpu_or_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("w");
    let frames = WGPU_FRAMES.to_string();
    let args = |dir: &Path, backend: &'static str| -> Vec<String> {
        [
            "run",
            "dam-break",
            "--frames",
            &frames,
            "--backend",
            backend,
            "--set",
            SMALL,
            "--set",
            "analysis.mu=1",
            // The backends, not the emission law, are under test: in six frames the small
            // tank's column has not hit anything, so the default law (no births before
            // the impact) makes nothing. No gate, no criterion threshold, rate 10: about
            // 50 particles (conformance checks the gate's and the ramp's WGSL).
            "--set",
            "diffuse.speed_max=0",
            "--set",
            "diffuse.y_min=0",
            "--set",
            "diffuse.rate=10",
            "--set",
            "output.preview=false",
            "--output",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([dir.to_str().unwrap().to_string()])
        .collect()
    };
    let wa = args(&out, "wgpu");
    let o = spindrift(&wa.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    if !cfg!(feature = "wgpu") {
        // Built without the backend: a clear refusal, nothing written.
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("wgpu"), "{err}");
        assert!(!out.exists());
        return;
    }
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        if std::env::var("CI").as_deref() != Ok("true") && err.contains("adapter") {
            eprintln!("SKIP: no GPU adapter ({})", err.trim());
            return;
        }
        panic!("run --backend wgpu failed: {err}");
    }
    // Capture, peeling and the diffuse stage run on the GPU: depths bit-identical to the
    // CPU's, velocities within 7e-8 (conformance `capture_*`), so the depth heat maps are
    // byte-identical and the diffuse particles close (see `assert_diffuse_close`); the
    // seeding decisions and the pool order are the CPU's, the classification velocity
    // a few roundings apart (conformance `classify_*`).
    let cpu = t.path().join("c");
    let ca = args(&cpu, "cpu");
    let o = spindrift(&ca.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert!(o.status.success());
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("depth_"))
            .collect();
        v.sort();
        v
    };
    let depths = names(&cpu);
    assert!(!depths.is_empty(), "no depth heat maps written");
    assert_eq!(depths, names(&out));
    for f in &depths {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(cpu.join(f)).unwrap(),
            "{f}"
        );
    }
    for k in 0..WGPU_FRAMES {
        let f = format!("diffuse_{k:04}.ply");
        assert_diffuse_close(&cpu.join(&f), &out.join(&f), 1e-4);
    }
    let (sw, sc) = (stats(&out), stats(&cpu));
    assert_eq!(sw.len(), WGPU_FRAMES);
    assert_eq!(sw.len(), sc.len());
    // Something to compare: particles alive at the end (the run makes about 50).
    let total = |l: &serde_json::Value| -> u64 {
        ["spray", "foam", "bubble"]
            .iter()
            .map(|c| l["diffuse"][c].as_u64().unwrap())
            .sum()
    };
    assert!(total(&sc[WGPU_FRAMES - 1]) >= 10, "{}", sc[WGPU_FRAMES - 1]);
    // Ids and ages are kept beside the pool by the same rules on both backends: where a
    // frame's pools hold the same particles, the id and age columns are equal (and at
    // least one frame must, or this checks nothing).
    let mut same = 0;
    for k in 0..WGPU_FRAMES {
        let f = format!("diffuse_{k:04}.ply");
        let tags = |d: &Path| -> Vec<(u32, u32)> {
            common::diffuse_records(&d.join(&f))
                .iter()
                .map(|v| (v.id, v.age.to_bits()))
                .collect()
        };
        let (c, w) = (tags(&cpu), tags(&out));
        for t in [&c, &w] {
            assert!(
                t.windows(2).all(|p| p[0].0 < p[1].0),
                "{f}: ids not increasing"
            );
        }
        if c.len() == w.len() && !c.is_empty() {
            assert_eq!(c, w, "{f}: ids or ages differ");
            same += 1;
        }
    }
    assert!(
        same > 0,
        "no frame with the same particle count on both backends"
    );
    for (a, b) in sw.iter().zip(&sc) {
        // The diffuse stage ran on the device, not on the CPU.
        assert_eq!(a["diffuse_backend"], "wgpu", "{a}");
        assert_eq!(b["diffuse_backend"], "cpu", "{b}");
        assert_eq!(a["fluid_particles"], b["fluid_particles"]);
        for c in ["spray", "foam", "bubble"] {
            let (x, y) = (
                a["diffuse"][c].as_u64().unwrap(),
                b["diffuse"][c].as_u64().unwrap(),
            );
            assert!(x.abs_diff(y) <= (y / 10).max(4), "{c}: {x} vs {y}");
        }
    }
}

#[test]
fn presets_list_and_show() {
    let list = ok(&["presets"]);
    for p in ["dam-break", "interaction", "pouring", "waterfall"] {
        assert!(list.lines().any(|l| l.starts_with(p)), "{list}");
        let text = ok(&["presets", "show", p]);
        let t: toml::Table = toml::from_str(&text).unwrap();
        assert!(t.contains_key("domain") && t.contains_key("time"), "{p}");
    }
    let db: toml::Table = toml::from_str(&ok(&["presets", "show", "dam-break"])).unwrap();
    assert!(db["column"].get("width").is_some() && db["column"].get("height").is_some());
    let o = spindrift(&["presets", "show", "nope"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope"));
    // --help on the subcommand.
    assert!(ok(&["run", "--help"]).contains("--seed"));
}
