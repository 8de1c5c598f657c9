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

/// The (position, class) of every vertex of a `diffuse_NNNN.ply` (binary, x y z vx vy vz
/// as floats, then the class as a uchar and the lifetime as a float: 29 bytes).
pub fn diffuse_vertices(path: &Path) -> Vec<([f32; 3], u8)> {
    let b = std::fs::read(path).unwrap();
    let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let f = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    b[end..]
        .chunks_exact(29)
        .enumerate()
        .map(|(i, _)| {
            let o = end + 29 * i;
            ([f(o), f(o + 4), f(o + 8)], b[o + 24])
        })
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
