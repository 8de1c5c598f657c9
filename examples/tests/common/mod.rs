//! Helpers shared by the CLI test files (`mod common;` in each).
#![allow(dead_code)] // each test file uses a part

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `spindrift` binary of this build.
pub fn spindrift(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spindrift"))
        .args(args)
        .output()
        .expect("spawn spindrift")
}

/// Runs `spindrift` and asserts success; returns its stdout.
pub fn ok(args: &[&str]) -> String {
    let o = spindrift(args);
    assert!(
        o.status.success(),
        "spindrift {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The lines of `DIR/stats.jsonl`.
pub fn stats(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Bytes of a `diffuse_NNNN.ply` vertex: x y z vx vy vz as floats, the class as a uchar,
/// the lifetime as a float, then the id (uint), the age and the pscale (floats).
pub const DIFFUSE_VERTEX: usize = 41;

/// One vertex of a `diffuse_NNNN.ply`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffuseVertex {
    pub position: [f32; 3],
    pub velocity: [f32; 3],
    pub class: u8,
    pub lifetime: f32,
    pub id: u32,
    pub age: f32,
    pub pscale: f32,
}

/// Every vertex of a `diffuse_NNNN.ply` (binary, [`DIFFUSE_VERTEX`] bytes each).
pub fn diffuse_records(path: &Path) -> Vec<DiffuseVertex> {
    let b = std::fs::read(path).unwrap();
    let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!((b.len() - end) % DIFFUSE_VERTEX, 0, "{path:?}");
    b[end..]
        .chunks_exact(DIFFUSE_VERTEX)
        .map(|r| {
            let f = |o: usize| f32::from_le_bytes(r[o..o + 4].try_into().unwrap());
            DiffuseVertex {
                position: [f(0), f(4), f(8)],
                velocity: [f(12), f(16), f(20)],
                class: r[24],
                lifetime: f(25),
                id: u32::from_le_bytes(r[29..33].try_into().unwrap()),
                age: f(33),
                pscale: f(37),
            }
        })
        .collect()
}

/// The (position, class) of every vertex of a `diffuse_NNNN.ply`.
pub fn diffuse_vertices(path: &Path) -> Vec<([f32; 3], u8)> {
    diffuse_records(path)
        .into_iter()
        .map(|v| (v.position, v.class))
        .collect()
}

/// The wgpu run against the CPU's where the capture's velocities differ by ≤ 7e-8
/// (fixed-point sums against float32 sums; depths are bit-identical): the criterion moves
/// in its last bits, a seeding decision within rounding of its threshold may flip, and
/// the particles seeded from the same slot carry velocities a few 1e-8 apart. Per frame:
/// the counts within max(4, 10%), and at least 90% of the particles of the smaller file
/// matched by one of the same class within `tol` (world units) in the other.
pub fn assert_diffuse_close(cpu: &Path, gpu: &Path, tol: f32) {
    let (a, b) = (diffuse_vertices(cpu), diffuse_vertices(gpu));
    let (n, m) = (a.len(), b.len());
    assert!(
        n.abs_diff(m) <= (n / 10).max(4),
        "{cpu:?}: {n} vs {m} particles"
    );
    let (small, large) = if n <= m { (&a, &b) } else { (&b, &a) };
    let matched = small
        .iter()
        .filter(|(p, c)| {
            large
                .iter()
                .any(|(q, d)| c == d && (0..3).all(|k| (p[k] - q[k]).abs() <= tol))
        })
        .count();
    assert!(
        matched * 10 >= small.len() * 9,
        "{cpu:?}: {matched} of {} particles matched within {tol}",
        small.len()
    );
}

/// Runs `spindrift` and kills it after `secs` seconds (a hang fails the test instead of
/// blocking the suite); returns its output and whether it was killed.
pub fn spindrift_within(args: &[&str], secs: u64) -> (Output, bool) {
    spindrift_cmd_within(
        Command::new(env!("CARGO_BIN_EXE_spindrift")).args(args),
        secs,
    )
}

/// [`spindrift_within`] for a prepared command.
pub fn spindrift_cmd_within(cmd: &mut Command, secs: u64) -> (Output, bool) {
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn spindrift");
    let start = std::time::Instant::now();
    let mut killed = false;
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed().as_secs() >= secs {
            let _ = child.kill();
            killed = true;
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    (child.wait_with_output().expect("output"), killed)
}

/// A bad input's contract: a non-zero exit within `secs` seconds, exactly one line on
/// stderr that starts with `error:` and holds every needle (the bad value and its limit),
/// no panic or abort, and nothing left in `out` (absent or empty).
pub fn assert_refused(o: &(Output, bool), out: &Path, needles: &[&str]) {
    let (o, killed) = o;
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!killed, "still running at the deadline: {err}");
    assert!(!o.status.success(), "accepted; stderr: {err}");
    assert_eq!(
        o.status.code(),
        Some(1),
        "not an error exit (abort or signal?): {err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
    let left: Vec<_> = match std::fs::read_dir(out) {
        Ok(rd) => rd.filter_map(|e| e.ok()).map(|e| e.file_name()).collect(),
        Err(_) => Vec::new(),
    };
    assert!(left.is_empty(), "left in {out:?}: {left:?} ({err})");
}

/// A `.npy` file with the header dict `dict` (padded as numpy pads it) and `data`.
pub fn npy_bytes(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut h = dict.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b.extend_from_slice(data);
    b
}

/// A float32 little-endian `.npy` of the given shape and values.
pub fn npy_f32(shape: &[usize], v: &[f32]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    npy_bytes(
        &format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}"),
        &data,
    )
}

/// The dam break at half the preset's resolution (48×32×24 cells, default analysis and
/// seeding) for `frames` frames, writing only `stats.jsonl` (no previews, PLY or heat
/// maps), with `extra` arguments; its stats lines. (At 24×16×12 the wave makes a handful
/// of diffuse particles: too few to compare amounts.)
pub fn half_dam_break(out: &Path, frames: u32, extra: &[&str]) -> Vec<serde_json::Value> {
    let frames = frames.to_string();
    let mut a = vec![
        "run",
        "dam-break",
        "--output",
        out.to_str().unwrap(),
        "--frames",
        &frames,
        "--set",
        "domain.cells=[48, 32, 24]",
        "--set",
        "output.preview=false",
        "--set",
        "output.ply=false",
        "--set",
        "output.heatmap_every=0",
    ];
    a.extend_from_slice(extra);
    ok(&a);
    stats(out)
}
