//! `spindrift filter` and `spindrift analyze` as a user runs them (docs/DESIGN.md §6.1).

use ndarray::{Array2, Array3, ArrayD};
use ndarray_npy::{read_npy, write_npy};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spindrift"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("spawn spindrift")
}

/// A failed run: non-zero exit and exactly one line on stderr.
fn assert_clean_failure(o: &Output, needle: &str) {
    assert!(!o.status.success(), "expected failure");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "stderr must be one line: {err}"
    );
    assert!(
        err.contains(needle),
        "stderr `{err}` should mention `{needle}`"
    );
}

fn files_in(dir: &Path) -> Vec<String> {
    match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect(),
        Err(_) => vec![],
    }
}

fn depth_image(h: usize, w: usize, k: usize) -> Array2<f32> {
    Array2::from_shape_fn((h, w), |(z, x)| {
        let bump = if (x as f32 - w as f32 / 2.0).hypot(z as f32 - h as f32 / 2.0) < 5.0 && k > 0 {
            -0.02 * ((x + k) as f32 * 2.0).sin()
        } else {
            0.0
        };
        0.5 + 0.0001 * ((x * 7 + z * 13) % 5) as f32 + bump
    })
}

#[test]
fn filter_writes_float32_and_float64() {
    let t = tempfile::tempdir().unwrap();
    let inp = t.path().join("in.npy");
    let img = depth_image(37, 53, 1);
    write_npy(&inp, &img).unwrap();
    let out = t.path().join("out.npy");
    let o = run(&[
        "filter",
        "--input",
        inp.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--radius",
        "5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let q: Array2<f32> = read_npy(&out).unwrap();
    assert_eq!(q.shape(), img.shape());
    // Against the float64 reference.
    let p: Vec<f64> = img.iter().map(|&v| v as f64).collect();
    let r =
        spindrift_core::reference::guided_filter(spindrift_core::Dims::new(53, 37), &p, 5, 0.01);
    for (a, b) in q.iter().zip(&r) {
        assert!((*a as f64 - b).abs() <= 1e-6);
    }
    // float64 in → float64 out.
    let inp64 = t.path().join("in64.npy");
    write_npy(&inp64, &img.mapv(|v| v as f64)).unwrap();
    let out64 = t.path().join("out64.npy");
    let o = run(&[
        "filter",
        "--input",
        inp64.to_str().unwrap(),
        "--output",
        out64.to_str().unwrap(),
        "--radius",
        "2",
        "--eps",
        "0.001",
    ]);
    assert!(o.status.success());
    let q64: Array2<f64> = read_npy(&out64).unwrap();
    let r =
        spindrift_core::reference::guided_filter(spindrift_core::Dims::new(53, 37), &p, 2, 0.001);
    // float64 path: one-pass variance from sliding float64 sums; measured ~1e-12 here.
    for (a, b) in q64.iter().zip(&r) {
        assert!((a - b).abs() <= 1e-10, "{a} vs {b}: {:e}", (a - b).abs());
    }
}

#[test]
fn filter_rejects_bad_input_and_writes_nothing() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out.npy");
    let o_s = out.to_str().unwrap();
    // Wrong shape.
    let p3 = t.path().join("3d.npy");
    write_npy(&p3, &Array3::<f32>::zeros((2, 3, 4))).unwrap();
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            p3.to_str().unwrap(),
            "--output",
            o_s,
            "--radius",
            "2",
        ]),
        "2-D",
    );
    // A value at or beyond 1e19 (NaN and ±inf are pixels without data, as in analyze).
    let pn = t.path().join("big.npy");
    let mut a = depth_image(8, 8, 0);
    a[[3, 4]] = 1e30;
    write_npy(&pn, &a).unwrap();
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            pn.to_str().unwrap(),
            "--output",
            o_s,
            "--radius",
            "2",
        ]),
        "row 3, column 4",
    );
    // Truncated file.
    let pt = t.path().join("trunc.npy");
    write_npy(&pt, &depth_image(16, 16, 0)).unwrap();
    let bytes = std::fs::read(&pt).unwrap();
    std::fs::write(&pt, &bytes[..bytes.len() / 2]).unwrap();
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            pt.to_str().unwrap(),
            "--output",
            o_s,
            "--radius",
            "2",
        ]),
        "trunc.npy",
    );
    // Missing file, integer dtype, bad radius and eps.
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            "/nonexistent/x.npy",
            "--output",
            o_s,
            "--radius",
            "2",
        ]),
        "cannot open",
    );
    let pi = t.path().join("int.npy");
    write_npy(&pi, &ArrayD::<i32>::zeros(ndarray::IxDyn(&[4, 4]))).unwrap();
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            pi.to_str().unwrap(),
            "--output",
            o_s,
            "--radius",
            "2",
        ]),
        "float32 or float64",
    );
    let pg = t.path().join("good.npy");
    write_npy(&pg, &depth_image(8, 8, 0)).unwrap();
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            pg.to_str().unwrap(),
            "--output",
            o_s,
            "--radius",
            "0",
        ]),
        "radius",
    );
    assert_clean_failure(
        &run(&[
            "filter",
            "--input",
            pg.to_str().unwrap(),
            "--output",
            o_s,
            "--radius",
            "2",
            "--eps=-1",
        ]),
        "eps",
    );
    assert!(!out.exists(), "no output may be written on failure");
    assert!(
        files_in(t.path())
            .iter()
            .all(|f| !f.starts_with(".out.npy")),
        "no temporary left behind"
    );
}

/// Writes a 6-frame splash sequence; returns the folder.
fn sequence(dir: &Path, with_velocity: bool) -> PathBuf {
    let d = dir.join("seq");
    std::fs::create_dir_all(&d).unwrap();
    for k in 0..6 {
        let mut img = depth_image(24, 48, k);
        img[[0, 0]] = f32::NAN; // no fluid there
        write_npy(d.join(format!("depth_{k:03}.npy")), &img).unwrap();
        if with_velocity {
            let v = Array3::from_shape_fn((24, 48, 3), |(z, x, c)| {
                if c == 0 && k > 2 && (x + z) % 2 == 0 {
                    1.0f32
                } else {
                    0.0
                }
            });
            write_npy(d.join(format!("vel_{k:03}.npy")), &v).unwrap();
        }
    }
    d
}

#[test]
fn analyze_writes_y_maps_and_heat_maps() {
    let t = tempfile::tempdir().unwrap();
    let seq = sequence(t.path(), true);
    let out = t.path().join("out");
    let dg = format!("{}/depth_*.npy", seq.display());
    let vg = format!("{}/vel_*.npy", seq.display());
    let o = run(&[
        "analyze",
        "--depth",
        &dg,
        "--velocity",
        &vg,
        "--pixel-size",
        "0.01",
        "--particle-diameter",
        "0.01",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..6 {
        let y: Array2<f32> = read_npy(out.join(format!("y_{k:04}.npy"))).unwrap();
        assert_eq!(y.shape(), &[24, 48]);
        assert!(y.iter().all(|v| (0.0..=1.0).contains(v)));
        assert_eq!(y[[0, 0]], 0.0, "no-fluid pixel must be 0");
        for name in ["depth", "x1", "x2", "x3", "y"] {
            assert!(
                out.join(format!("{name}_{k:04}.png")).exists(),
                "{name} png"
            );
        }
    }
    assert!(out.join("analysis.jsonl").exists());
    assert!(
        files_in(&out).iter().all(|f| !f.starts_with('.')),
        "staging folder removed"
    );
    // --set with the paper's names and the literal schedule.
    let out2 = t.path().join("out2");
    let o = run(&[
        "analyze",
        "--depth",
        &dg,
        "--pixel-size",
        "0.01",
        "--particle-diameter",
        "0.01",
        "--output",
        out2.to_str().unwrap(),
        "--set",
        "solver=paper",
        "--set",
        "mu=2",
        "--set",
        "eps=0.001",
        "--no-images",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out2.join("y_0005.npy").exists());
    assert!(!out2.join("y_0005.png").exists());
}

#[test]
fn analyze_rejects_bad_sequences_and_writes_nothing() {
    let t = tempfile::tempdir().unwrap();
    let seq = sequence(t.path(), true);
    let out = t.path().join("out");
    let o_s = out.to_str().unwrap();
    let dg = format!("{}/depth_*.npy", seq.display());
    let vg = format!("{}/vel_*.npy", seq.display());
    let base = |extra: &[&str]| {
        let mut a = vec![
            "analyze",
            "--pixel-size",
            "0.01",
            "--particle-diameter",
            "0.01",
            "--output",
            o_s,
        ];
        a.extend_from_slice(extra);
        run(&a)
    };
    let none = format!("{}/nothing_*.npy", seq.display());
    assert_clean_failure(&base(&["--depth", &none]), "no depth files");
    assert_clean_failure(
        &base(&["--depth", &dg, "--set", "bogus=1"]),
        "unknown key `bogus`",
    );
    assert_clean_failure(&base(&["--depth", &dg, "--set", "mu=-3"]), "mu");
    // A velocity frame of the wrong shape.
    write_npy(seq.join("vel_003.npy"), &Array3::<f32>::zeros((24, 48, 2))).unwrap();
    assert_clean_failure(&base(&["--depth", &dg, "--velocity", &vg]), "vel_003.npy");
    // Fewer velocity frames than depth frames.
    std::fs::remove_file(seq.join("vel_003.npy")).unwrap();
    assert_clean_failure(
        &base(&["--depth", &dg, "--velocity", &vg]),
        "6 depth frames but 5 velocity frames",
    );
    // A depth frame of a different size, then a truncated one.
    write_npy(seq.join("depth_004.npy"), &depth_image(10, 10, 0)).unwrap();
    assert_clean_failure(&base(&["--depth", &dg]), "depth_004.npy");
    write_npy(seq.join("depth_004.npy"), &depth_image(24, 48, 0)).unwrap();
    let bytes = std::fs::read(seq.join("depth_005.npy")).unwrap();
    std::fs::write(seq.join("depth_005.npy"), &bytes[..100]).unwrap();
    assert_clean_failure(&base(&["--depth", &dg]), "depth_005.npy");
    let o = run(&[
        "analyze",
        "--pixel-size",
        "0",
        "--particle-diameter",
        "0.01",
        "--output",
        o_s,
        "--depth",
        &dg,
    ]);
    assert_clean_failure(&o, "pixel-size");
    // A clap usage error is one line too.
    assert_clean_failure(&run(&["analyze", "--depth", &dg]), "required");
    let written: Vec<String> = files_in(&out)
        .into_iter()
        .filter(|f| f.ends_with(".npy") || f.ends_with(".png"))
        .collect();
    assert!(
        written.is_empty(),
        "nothing may be written on failure: {written:?}"
    );
}

#[test]
fn every_subcommand_has_help() {
    for sub in ["filter", "analyze", "run", "bench", "presets"] {
        let o = run(&[sub, "--help"]);
        assert!(o.status.success(), "{sub} --help");
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage"));
    }
}

#[test]
fn bench_filter_prints_median_last() {
    let o = run(&[
        "bench", "filter", "--width", "64", "--height", "32", "--radius", "2", "--repeat", "3",
    ]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    let last = s.trim_end().lines().last().unwrap();
    let v: f64 = last
        .strip_prefix("median_us=")
        .expect("median_us= line")
        .parse()
        .unwrap();
    assert!(v > 0.0);
}
