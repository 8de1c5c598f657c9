//! Issue 15, as a property: generated bad `.npy`, PLY and scene files all end within the
//! deadline in one `error:` line, with no panic or abort and nothing in the output folder
//! (`common::assert_refused`). 64 cases per kind keep it to seconds.

mod common;

use common::{assert_refused, npy_bytes, npy_f32, spindrift_within};
use proptest::prelude::*;
use std::path::Path;

const DEADLINE: u64 = 30;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 64,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A `.npy` file that is bad in one of several ways.
fn bad_npy() -> impl Strategy<Value = Vec<u8>> {
    let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (4, 4), }";
    prop_oneof![
        // A shape the data does not match (more or fewer bytes, up to absurd sizes).
        (1usize..1_000_000, 1usize..1_000_000, 0usize..200)
            .prop_filter("data must not match", |(h, w, n)| h * w * 4 != *n)
            .prop_map(|(h, w, n)| npy_bytes(
                &format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}"),
                &vec![0; n]
            )),
        // The dict cut short, or one character of it replaced by a stray one.
        (
            1usize..dict.len() - 1,
            prop::sample::select(vec!['(', ':', '[', 'x', '\'', '}', '-'])
        )
            .prop_filter("must stay malformed", move |(i, c)| {
                dict.as_bytes()[*i] as char != *c && !dict.as_bytes()[*i].is_ascii_whitespace()
            })
            .prop_map(move |(i, c)| {
                let mut d = dict.to_string();
                d.replace_range(i..i + 1, &c.to_string());
                npy_bytes(&d, &[0; 64])
            }),
        (1usize..dict.len() - 1).prop_map(move |i| npy_bytes(&dict[..i], &[0; 64])),
        // Another dtype, or values beyond the limit.
        prop::sample::select(vec!["<i4", "<u1", "|b1", "<c8", "S4", "<f2"]).prop_map(
            |t| npy_bytes(
                &format!("{{'descr': '{t}', 'fortran_order': False, 'shape': (4, 4), }}"),
                &[0; 64]
            )
        ),
        (1e19f32..f32::MAX, 0usize..16).prop_map(|(v, i)| {
            let mut d = vec![0.25f32; 16];
            d[i] = if i % 2 == 0 { v } else { -v };
            npy_f32(&[4, 4], &d)
        }),
        // Bytes that are no .npy at all.
        prop::collection::vec(any::<u8>(), 0..80),
    ]
}

/// A PLY file that is bad in one of several ways (the good form: `n` vertices x y z).
fn bad_ply() -> impl Strategy<Value = Vec<u8>> {
    let head = |n: u64, ty: &str| {
        format!(
            "ply\nformat ascii 1.0\nelement vertex {n}\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\nend_header\n"
        )
    };
    prop_oneof![
        // More vertices announced than given (up to 2^60).
        (1u64..(1 << 60), 0usize..5).prop_map(move |(extra, given)| {
            let mut t = head(given as u64 + extra, "float");
            for i in 0..given {
                t.push_str(&format!("{i} 0 0\n"));
            }
            t.into_bytes()
        }),
        // A value that is not a number, or not finite.
        prop::sample::select(vec!["x", "nan", "inf", "-inf", "1e999", "--1", "0x10"]).prop_map(
            move |v| format!("{}0 0 0\n0 {v} 0\n", head(2, "float")).into_bytes()
        ),
        // A header line spoilt.
        (0usize..7, prop::sample::select(vec!["", "element", "property float", "format ascii 9.0", "property blob x", "element vertex -1"]))
            .prop_map(move |(k, bad)| {
                let good = head(1, "float");
                let mut lines: Vec<&str> = good.lines().collect();
                lines[k] = bad;
                format!("{}\n0 0 0\n", lines.join("\n")).into_bytes()
            }),
        // Binary data cut short.
        (1u64..1000, 0usize..11).prop_map(|(n, cut)| {
            let mut b = format!(
                "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
            )
            .into_bytes();
            b.extend(std::iter::repeat_n(0u8, (12 * n as usize).min(cut)));
            b
        }),
        // Particles 2^20 particle diameters and more apart.
        (21u32..38).prop_map(move |e| format!("{}0 0 0\n0 1e{e} 0\n", head(2, "float")).into_bytes()),
    ]
}

/// A `--set` override that makes the reduced dam break bad in one of several ways.
fn bad_scene_set() -> impl Strategy<Value = String> {
    let exp = |lo: i32, hi: i32| lo..hi;
    prop_oneof![
        exp(6, 38).prop_map(|e| format!("diffuse.rate=1e{e}")),
        exp(9, 300).prop_map(|e| format!("time.max_dt=1e-{e}")),
        exp(7, 300).prop_map(|e| format!("time.cfl=1e-{e}")),
        exp(4, 300).prop_map(|e| format!("time.fps=1e-{e}")),
        exp(7, 300).prop_map(|e| format!("time.fps=1e{e}")),
        exp(7, 38).prop_map(|e| format!("domain.gravity=[0, -1e{e}, 0]")),
        exp(5, 38).prop_map(|e| format!("fluid.0.velocity=[1e{e}, 0, 0]")),
        (257u64..u32::MAX as u64).prop_map(|n| format!("diffuse.n_seed={n}")),
        Just("diffuse.n_seed=0".to_string()),
        (10_001u64..u32::MAX as u64).prop_map(|n| format!("analysis.max_theta_iters={n}")),
        (10_001u64..u32::MAX as u64).prop_map(|n| format!("analysis.max_y_iters={n}")),
        (65u64..u32::MAX as u64).prop_map(|n| format!("analysis.max_outer={n}")),
        prop::sample::select(vec!["../up", "/abs", "a/b", "..", ""])
            .prop_map(|n| format!("name=\"{n}\"")),
        prop::sample::select(vec![0i64, -3, 4097, 1 << 40])
            .prop_map(|n| format!("domain.cells=[{n}, 16, 12]")),
        prop::sample::select(vec!["nan", "inf", "-1.0", "0.0"])
            .prop_map(|v| format!("time.fps={v}")),
    ]
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The reduced dam break with one fluid box (so `fluid.0.*` exists).
const SCENE: &str = r#"
name = "small"
[domain]
size = [1.5, 1.0, 0.75]
cells = [24, 16, 12]
[time]
frames = 2
fps = 60
max_dt = 0.004
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.5, 0.75]
[output]
heatmap_every = 0
"#;

proptest! {
    #![proptest_config(config())]

    #[test]
    fn bad_npy_files_are_refused_by_every_reader(bytes in bad_npy(), which in 0u8..3) {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("out");
        let p = t.path().join("in.npy");
        std::fs::write(&p, &bytes).unwrap();
        let args: Vec<&str> = match which {
            0 => vec!["filter", "--input", s(&p), "--output", s(&out), "--radius", "2"],
            1 => vec!["analyze", "--depth", s(&p), "--pixel-size", "0.01",
                      "--particle-diameter", "0.01", "--output", s(&out)],
            _ => vec!["enhance", "--particles", s(&p), "--particle-diameter", "0.01",
                      "--output", s(&out)],
        };
        assert_refused(&spindrift_within(&args, DEADLINE), &out, &[]);
    }

    #[test]
    fn bad_ply_files_are_refused(bytes in bad_ply()) {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("out");
        let p = t.path().join("f_0.ply");
        std::fs::write(&p, &bytes).unwrap();
        let args = ["enhance", "--particles", s(&p), "--particle-diameter", "0.02",
                    "--output", s(&out)];
        assert_refused(&spindrift_within(&args, DEADLINE), &out, &[]);
    }

    #[test]
    fn bad_scene_values_are_refused_up_front(set in bad_scene_set()) {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("out");
        let p = t.path().join("scene.toml");
        std::fs::write(&p, SCENE).unwrap();
        let args = ["run", s(&p), "--output", s(&out), "--set", &set];
        // The key the override changes is named (for the name, `name =`).
        let key = set.split('=').next().unwrap().replace("fluid.0.", "fluid[0].");
        let key = key.rsplit('.').next().unwrap().to_string();
        let o = spindrift_within(&args, DEADLINE);
        let err = String::from_utf8_lossy(&o.0.stderr).into_owned();
        assert_refused(&o, &out, &[]);
        let named = err.contains(&key)
            || (key == "fps" && err.contains("1/fps"))
            || err.contains("FLIP substeps");
        prop_assert!(named, "{set}: {err}");
    }
}
