//! Issue 15: every bad input of `filter`, `analyze`, `enhance` and `run` ends within
//! seconds in one clear line naming the value and the limit, with no panic or abort and
//! nothing left in the output folder (`common::assert_refused`).

mod common;

use common::{assert_refused, npy_bytes, npy_f32, ok, spindrift_cmd_within, spindrift_within};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Seconds any bad input may take.
const DEADLINE: u64 = 30;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The reduced dam break: 24×16×12 cells.
const SMALL: &str = "domain.cells=[24, 16, 12]";

fn run_dam_break(out: &Path, sets: &[&str]) -> (std::process::Output, bool) {
    let mut a = vec!["run", "dam-break", "--frames", "2", "--output", s(out)];
    a.extend(["--set", SMALL]);
    for x in sets {
        a.extend(["--set", x]);
    }
    spindrift_within(&a, DEADLINE)
}

/// A tank with a nozzle shooting along x at `v` m/s.
fn emitter_scene(dir: &Path, cells: [u32; 3], v: f64) -> PathBuf {
    let p = dir.join(format!("emitter_{v}.toml"));
    let dx = 1.5 / cells[0] as f64;
    std::fs::write(
        &p,
        format!(
            "name = \"emitter\"\n[domain]\nsize = [1.5, 1.0, 0.75]\ncells = {cells:?}\n[time]\nframes = 30\nfps = 60\nmax_dt = 0.004\n[[emitter]]\nmin = [0.0, 0.5, 0.0]\nmax = [{}, 0.75, 0.75]\nvelocity = [{v}, 0.0, 0.0]\n[output]\npreview = false\nheatmap_every = 0\n",
            2.0 * dx
        ),
    )
    .unwrap();
    p
}

/// Two frames of an 8×8 depth image with `patch` written at rows 2–3, columns 2–4.
fn depth_frames(dir: &Path, patch: f32) -> String {
    for k in 0..2 {
        let mut v: Vec<f32> = (0..64).map(|i| 0.5 + 0.001 * (i + k) as f32).collect();
        for r in 2..4 {
            for c in 2..5 {
                v[r * 8 + c] = patch;
            }
        }
        std::fs::write(dir.join(format!("d_{k}.npy")), npy_f32(&[8, 8], &v)).unwrap();
    }
    s(&dir.join("d_*.npy")).to_string()
}

fn analyze(depth: &str, out: &Path, sets: &[&str]) -> (std::process::Output, bool) {
    let mut a = vec![
        "analyze",
        "--depth",
        depth,
        "--pixel-size",
        "0.01",
        "--particle-diameter",
        "0.01",
        "--output",
        s(out),
        "--no-images",
    ];
    for x in sets {
        a.extend(["--set", x]);
    }
    spindrift_within(&a, DEADLINE)
}

fn filter(input: &Path, out: &Path) -> (std::process::Output, bool) {
    spindrift_within(
        &[
            "filter",
            "--input",
            s(input),
            "--output",
            s(out),
            "--radius",
            "2",
        ],
        DEADLINE,
    )
}

fn enhance(particles: &str, out: &Path, extra: &[&str]) -> (std::process::Output, bool) {
    let mut a = vec![
        "enhance",
        "--particles",
        particles,
        "--particle-diameter",
        "0.02",
        "--output",
        s(out),
    ];
    a.extend_from_slice(extra);
    spindrift_within(&a, DEADLINE)
}

/// Two ASCII PLY frames with the given particles (x y z vx vy vz).
fn ply_frames(dir: &Path, rows: &[[f32; 6]]) -> String {
    let mut t = format!("ply\nformat ascii 1.0\nelement vertex {}\n", rows.len());
    for p in ["x", "y", "z", "vx", "vy", "vz"] {
        t.push_str(&format!("property float {p}\n"));
    }
    t.push_str("end_header\n");
    for r in rows {
        let r: Vec<String> = r.iter().map(|v| format!("{v:e}")).collect();
        t.push_str(&r.join(" "));
        t.push('\n');
    }
    for k in 0..2 {
        std::fs::write(dir.join(format!("f_{k}.ply")), &t).unwrap();
    }
    s(&dir.join("f_*.ply")).to_string()
}

/// Item 1 and 2: `.npy` headers claiming more than the file holds, and malformed ones.
#[test]
fn npy_headers_are_checked_before_allocating_by_every_reader() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let huge = npy_bytes(
        "{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000), }",
        &[0; 64],
    );
    let bad_dict = npy_bytes(
        "{'descr': '<f4', 'fortran_order': False, 'shape': (4, 4), 'x':",
        &[0; 64],
    );
    let seven_gb = npy_bytes(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (30000, 30000), }",
        &[0; 64],
    );
    for (name, bytes, needles) in [
        ("huge", &huge, &["40000000000 bytes", "holds 64"][..]),
        ("dict", &bad_dict, &["malformed .npy header"][..]),
        ("seven", &seven_gb, &["7200000000 bytes"][..]),
    ] {
        let p = t.path().join(format!("{name}.npy"));
        std::fs::write(&p, bytes).unwrap();
        assert_refused(&filter(&p, &out.join("f.npy")), &out, needles);
        assert_refused(&analyze(s(&p), &out, &[]), &out, needles);
        // enhance reads .npy particle frames (N×3) through the same reader.
        let frames = t.path().join(format!("p_{name}"));
        std::fs::create_dir(&frames).unwrap();
        std::fs::write(frames.join("f_0.npy"), bytes).unwrap();
        let glob = s(&frames.join("*.npy")).to_string();
        assert_refused(&enhance(&glob, &out, &[]), &out, needles);
    }
}

/// Item 3: a particle at 1e19 once panicked in the neighbour grid.
#[test]
fn enhance_far_particles_are_refused_not_a_panic() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let glob = ply_frames(t.path(), &[[0.0; 6], [0.0, 1e19, 0.0, 0.0, 0.0, 0.0]]);
    for extra in [&[][..], &["--set", "diffuse.bulk_count=10"][..]] {
        assert_refused(
            &enhance(&glob, &out, extra),
            &out,
            &["e19", "2^20 particle diameters"],
        );
    }
}

/// Item 4: every value that made the substeps or the iterations run without end.
#[test]
fn substep_and_iteration_counts_are_capped_up_front() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    for (set, needles) in [
        ("diffuse.n_seed=0", &["diffuse.n_seed = 0", "1 to 256"][..]),
        ("diffuse.rate=1e6", &["rate = 1e6", "substeps", "1000"][..]),
        ("diffuse.rate=1e30", &["rate = 1e30", "1000"][..]),
        // The neighbour grid's cells come from the radius: a tiny one is refused up front.
        (
            "diffuse.classify_radius=0.001",
            &["diffuse.classify_radius = 0.001", "0.5 to 10"][..],
        ),
        (
            "diffuse.classify_radius=nan",
            &["classify_radius = NaN"][..],
        ),
        (
            "diffuse.emission=[1e30, 1, 1]",
            &["emission = [1e30", "1000"][..],
        ),
        (
            "time.max_dt=1e-9",
            &["time.max_dt = 1e-9", "FLIP substeps", "1000"][..],
        ),
        ("time.max_dt=5e-324", &["max_dt"][..]),
        ("time.cfl=1e-9", &["time.cfl", "1e-9", "1000"][..]),
        ("time.fps=1e-6", &["1/fps = 1.0000e6 s", "1000"][..]),
        ("time.fps=1e30", &["time.fps = 1e30", "1e6"][..]),
        (
            "domain.gravity=[0, 1e30, 0]",
            &["domain.gravity", "1000"][..],
        ),
        (
            "analysis.max_theta_iters=4294967295",
            &["max_theta_iters = 4294967295", "10000"][..],
        ),
    ] {
        assert_refused(&run_dam_break(&out, &[set]), &out, needles);
    }
    let nozzle = emitter_scene(t.path(), [24, 16, 12], 1e4);
    let o = spindrift_within(&["run", s(&nozzle), "--output", s(&out)], DEADLINE);
    assert_refused(&o, &out, &["emitter[0].velocity = [10000.0", "1000"]);
    // enhance: the diffuse substeps of a frame of 1/fps.
    let glob = ply_frames(t.path(), &[[0.1, 0.1, 0.1, 0.0, 0.0, 0.0]]);
    for extra in [
        &["--fps", "1e-30"][..],
        &["--fps", "1e-300"][..],
        &["--set", "diffuse.n_seed=0"][..],
        &["--set", "diffuse.rate=1e30"][..],
    ] {
        let mut e = extra.to_vec();
        e.extend(["--domain", "0,0,0,1,1,1"]);
        assert_refused(&enhance(&glob, &out, &e), &out, &["diffuse"]);
    }
    let e = [
        "--domain",
        "0,0,0,1,1,1",
        "--set",
        "domain.gravity=[0, 1e30, 0]",
    ];
    assert_refused(&enhance(&glob, &out, &e), &out, &["domain.gravity"]);
    // analyze: the solver's iteration caps.
    let depth = depth_frames(t.path(), 0.6);
    for (key, max) in [
        ("max_theta_iters", "10000"),
        ("max_y_iters", "10000"),
        ("max_outer", "64"),
    ] {
        let sets = [
            "solver=balanced".to_string(),
            format!("{key}=4294967295"),
            "tol_grad=0".into(),
        ];
        let sets: Vec<&str> = sets.iter().map(|x| x.as_str()).collect();
        assert_refused(
            &analyze(&depth, &out, &sets),
            &out,
            &[&format!("{key} = 4294967295"), max],
        );
    }
}

/// Item 5: grids whose memory the machine (or --max-memory) does not have.
#[test]
fn grids_beyond_the_memory_budget_are_refused_before_allocating() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    for (size, cells) in [
        ("[40.96, 2.56, 2.56]", "[4096, 256, 256]"),
        ("[6.4, 6.4, 6.4]", "[640, 640, 640]"),
        ("[5.12, 5.12, 5.12]", "[512, 512, 512]"),
    ] {
        let (sz, cl) = (
            format!("domain.size={size}"),
            format!("domain.cells={cells}"),
        );
        let a = [
            "run",
            "dam-break",
            "--frames",
            "1",
            "--output",
            s(&out),
            "--set",
            &sz,
            "--set",
            &cl,
            "--max-memory",
            "2G",
        ];
        assert_refused(
            &spindrift_within(&a, DEADLINE),
            &out,
            &[cells, "needs about", "2.0 GiB available (--max-memory)"],
        );
    }
    // Under a 4 GB address-space limit (the campaign's), from what the machine allows.
    if cfg!(target_os = "linux") {
        let mut cmd = Command::new("sh");
        cmd.args([
            "-c",
            "ulimit -v 4000000 && exec \"$0\" \"$@\"",
            env!("CARGO_BIN_EXE_spindrift"),
            "run",
            "dam-break",
            "--output",
            s(&out),
            "--set",
            "domain.size=[5.12, 5.12, 5.12]",
            "--set",
            "domain.cells=[512, 512, 512]",
        ]);
        assert_refused(
            &spindrift_cmd_within(&mut cmd, DEADLINE),
            &out,
            &["needs about"],
        );
    }
    let a = [
        "run",
        "dam-break",
        "--output",
        s(&out),
        "--max-memory",
        "1.5x",
    ];
    assert_refused(
        &spindrift_within(&a, DEADLINE),
        &out,
        &["--max-memory 1.5x"],
    );
}

/// Item 6: a run that fails at a later frame removes what it wrote and says which
/// frames had completed; an interrupted run removes its output too.
#[test]
fn a_run_that_fails_or_is_interrupted_leaves_nothing() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    // 300 m/s into a closed tank passes the estimate (about 40 substeps a frame at
    // 12×8×6), then the pressure blows the speeds up: the CFL step collapses.
    let nozzle = emitter_scene(t.path(), [12, 8, 6], 300.0);
    let o = spindrift_within(&["run", s(&nozzle), "--output", s(&out)], DEADLINE);
    assert_refused(
        &o,
        &out,
        &["FLIP", "substeps", "had completed", "were removed"],
    );
    assert!(!out.exists());
    // SIGTERM in the middle of a run.
    if cfg!(unix) {
        let mut child = Command::new(env!("CARGO_BIN_EXE_spindrift"))
            .args(["run", "dam-break", "--frames", "500", "--output", s(&out)])
            .args(["--set", SMALL])
            .spawn()
            .unwrap();
        let start = std::time::Instant::now();
        while !out.join("stats.jsonl").exists() && start.elapsed().as_secs() < DEADLINE {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        assert!(
            out.join("stats.jsonl").exists(),
            "no frame within the deadline"
        );
        let pid = child.id().to_string();
        assert!(Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success());
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(128 + 15), "{status:?}");
        let left: Vec<_> = std::fs::read_dir(&out)
            .map(|d| d.map(|e| e.unwrap().file_name()).collect())
            .unwrap_or_default();
        assert!(!out.exists(), "left: {left:?}");
    }
}

/// Item 7: one rule for `filter` and `analyze`: |value| ≥ 1e19 is refused, NaN and ±∞ are
/// pixels without fluid.
#[test]
fn filter_and_analyze_share_one_sentinel_rule() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    for patch in [1e38f32, 3e38, 1e30, -1e30, 2e19] {
        let dir = t.path().join(format!("p{patch:e}"));
        std::fs::create_dir(&dir).unwrap();
        let depth = depth_frames(&dir, patch);
        let needles = ["row 2, column 2", "below 1e19"];
        assert_refused(&analyze(&depth, &out, &[]), &out, &needles);
        let o = filter(&dir.join("d_0.npy"), &out.join("f.npy"));
        assert_refused(&o, &out, &needles);
    }
    for patch in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let dir = t.path().join(format!("n{patch}"));
        std::fs::create_dir(&dir).unwrap();
        let depth = depth_frames(&dir, patch);
        let a = analyze(&depth, &dir.join("a"), &[]);
        assert!(
            a.0.status.success(),
            "{}",
            String::from_utf8_lossy(&a.0.stderr)
        );
        let f = filter(&dir.join("d_0.npy"), &dir.join("f.npy"));
        assert!(
            f.0.status.success(),
            "{}",
            String::from_utf8_lossy(&f.0.stderr)
        );
        // The no-data pixels come back as NaN, the others finite.
        let b = std::fs::read(dir.join("f.npy")).unwrap();
        let v: Vec<f32> = b[b.len() - 256..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        assert!(v[2 * 8 + 2].is_nan() && v[0].is_finite(), "{v:?}");
    }
}

/// Item 8: names that escape the output folder, planted symlinks, non-empty folders.
#[test]
fn output_paths_do_not_escape_and_are_not_mixed() {
    let t = tempfile::tempdir().unwrap();
    let cwd = t.path().join("cwd");
    std::fs::create_dir(&cwd).unwrap();
    let abs = t.path().join("abs");
    for (name, escaped) in [("../x", t.path().join("x")), (s(&abs), abs.clone())] {
        let scene = cwd.join("scene.toml");
        let text = spindrift_within(&["presets", "show", "dam-break"], DEADLINE)
            .0
            .stdout;
        let text = String::from_utf8(text)
            .unwrap()
            .replace("name = \"dam-break\"", &format!("name = \"{name}\""));
        std::fs::write(&scene, text).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_spindrift"));
        cmd.current_dir(&cwd)
            .args(["run", "scene.toml", "--frames", "1", "--set", SMALL]);
        let o = spindrift_cmd_within(&mut cmd, DEADLINE);
        assert_refused(
            &o,
            &cwd.join("out"),
            &[&format!("name = \"{name}\""), "plain folder name"],
        );
        assert!(!escaped.exists(), "{name} wrote {escaped:?}");
    }
    // A symlink planted at filter's output is replaced, never written through.
    let victim = t.path().join("victim.txt");
    std::fs::write(&victim, "keep me").unwrap();
    let link = t.path().join("filtered.npy");
    #[cfg(unix)]
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let input = t.path().join("in.npy");
    std::fs::write(&input, npy_f32(&[4, 4], &[0.5; 16])).unwrap();
    ok(&[
        "filter",
        "--input",
        s(&input),
        "--output",
        s(&link),
        "--radius",
        "1",
    ]);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    assert!(!link.symlink_metadata().unwrap().file_type().is_symlink());
    // A non-empty --output is refused; --force replaces spindrift's earlier outputs only.
    let out = t.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = run_dam_break(&out, &[]);
    assert!(!o.0.status.success());
    let err = String::from_utf8_lossy(&o.0.stderr);
    assert!(
        err.contains("not empty") && err.contains("--force"),
        "{err}"
    );
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&out), ["notes.txt"]);
    std::fs::write(out.join("fluid_0099.ply"), "stale").unwrap();
    let mut a = vec![
        "run",
        "dam-break",
        "--frames",
        "2",
        "--output",
        s(&out),
        "--force",
    ];
    a.extend(["--set", SMALL, "--set", "output.heatmap_every=0"]);
    ok(&a);
    let n = names(&out);
    assert!(n.contains(&"notes.txt".to_string()) && n.contains(&"fluid_0001.ply".into()));
    assert!(
        !n.contains(&"fluid_0099.ply".into()),
        "stale frame kept: {n:?}"
    );
    assert!(!n.iter().any(|f| f.starts_with(".spindrift")), "{n:?}");
}
