//! Diffuse materials inside `spindrift run` (issue 4, "Must hold"), at reduced sizes.

mod common;

use common::{half_dam_break, ok as run, stats};
use std::path::Path;

fn diffuse_total(line: &serde_json::Value) -> u64 {
    ["spray", "foam", "bubble"]
        .iter()
        .map(|c| line["diffuse"][c].as_u64().unwrap())
        .sum()
}

#[test]
fn still_water_emits_no_diffuse_particles() {
    // A half-full tank at rest for 2 s (120 frames at 60 fps), four layers.
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("tank");
    run(&[
        "run",
        "dam-break",
        "--output",
        out.to_str().unwrap(),
        "--frames",
        "120",
        "--set",
        "domain.cells=[24, 16, 12]",
        "--set",
        "column.width=1.5",
        "--set",
        "column.height=0.5",
        "--set",
        "output.ply=false",
        "--set",
        "output.preview=false",
        "--set",
        "output.heatmap_every=0",
    ]);
    let s = stats(&out);
    assert_eq!(s.len(), 120);
    for line in &s {
        assert_eq!(diffuse_total(line), 0, "still water emitted: {line}");
        assert_eq!(line["dropped_seeds"], 0);
    }
}

/// The reduced dam break of the diffuse tests: 48×32×24 cells, 70 frames.
fn reduced_run(out: &Path, extra: &[&str]) -> Vec<serde_json::Value> {
    half_dam_break(out, 70, extra)
}

#[test]
fn a_pool_of_one_steps_seeds_counts_its_drops() {
    // The reduced dam break with a pool of one step's seeds over its first impact (the
    // front reaches the far wall near frame 25 at this size): drops are counted, never
    // written. (That the default pool makes whitewater and drops none is whitewater.rs's.)
    let t = tempfile::tempdir().unwrap();
    let s2 = half_dam_break(
        &t.path().join("tiny"),
        40,
        &[
            "--set",
            "diffuse.n_max=0",
            "--set",
            "diffuse.n_seed=1",
            "--set",
            "diffuse.rate=100",
        ],
    );
    let dropped: u64 = s2
        .iter()
        .map(|l| l["dropped_seeds"].as_u64().unwrap())
        .sum();
    let nodes = 3 * 48 * 3 * 24; // the depth buffer: 3 pixels per cell in x and z
    for l in &s2 {
        assert!(
            diffuse_total(l) <= nodes as u64,
            "pool capacity n_seed·n_node exceeded: {l}"
        );
    }
    assert!(dropped > 0, "a pool of one step's seeds must overflow");
}

#[test]
fn whitewater_is_invariant_to_scene_size_and_step() {
    // 1×: the preset's 1.5 m tank at 60 fps (CFL 5, at most half a frame). 4×: a 6 m tank with
    // the same cell count at half the frame rate and twice max_dt (every time ×2: Froude
    // scaling), so frame k is at the same dimensionless time t·√(g/L). Quarter step: the
    // 1× scene with max_dt / 4 at CFL 1.
    let t = tempfile::tempdir().unwrap();
    let a = reduced_run(&t.path().join("x1"), &[]);
    let b = reduced_run(
        &t.path().join("x4"),
        &[
            "--set",
            "domain.size=[6.0, 4.0, 3.0]",
            "--set",
            "column.width=1.125",
            "--set",
            "column.height=2.25",
            "--set",
            "time.fps=30",
            "--set",
            "time.max_dt=0.0166668",
        ],
    );
    let lx = 1.5;
    let reach = a
        .iter()
        .position(|l| l["front_x"].as_f64().is_some_and(|x| x > 0.95 * lx))
        .expect("the front must reach the far wall");
    // From the frame the 1× run holds 50 diffuse particles on (births wait for the impact).
    let hit = (reach..a.len())
        .find(|&k| diffuse_total(&a[k]) >= 50)
        .expect("the impact must make whitewater");
    let mut worst = 0.0f64;
    for k in hit..a.len() {
        let (na, nb) = (diffuse_total(&a[k]), diffuse_total(&b[k]));
        let rb = (nb as f64 - na as f64).abs() / na as f64;
        worst = worst.max(rb);
        assert!(rb <= 0.25, "frame {k}: 4× size {nb} vs 1× {na}");
    }
    // A quarter of the step changes the FLIP flow itself (the late waves break
    // differently), so the step is compared over the first impact: the whitewater summed
    // over its 15 frames.
    // The quarter-step run stops after those frames (it costs four times the steps).
    let c = half_dam_break(
        &t.path().join("dt4"),
        (hit + 15) as u32,
        &["--set", "time.max_dt=0.0020834", "--set", "time.cfl=1"],
    );
    let sum = |s: &[serde_json::Value]| s[hit..hit + 15].iter().map(diffuse_total).sum::<u64>();
    let (sa, sc) = (sum(&a), sum(&c));
    let rc = (sc as f64 - sa as f64).abs() / sa as f64;
    eprintln!(
        "from the impact on (frame {hit}): worst relative difference 4× size {worst:.3}; quarter step over the impact {sc} vs {sa} ({rc:.3})"
    );
    assert!(rc <= 0.25, "max_dt/4: {sc} vs {sa}");
}
