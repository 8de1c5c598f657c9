//! Where and when whitewater is born (issue "Whitewater where it belongs…"): no births from
//! resting water however it is sampled, none before the dam-break wave hits the far wall,
//! births that follow the late plunging waves, and one amount knob (`diffuse.rate`).

mod common;

use common::{half_dam_break, ok, stats};
use std::io::Write;
use std::path::Path;

fn born(line: &serde_json::Value) -> u64 {
    ["spray", "foam", "bubble"]
        .iter()
        .map(|c| line["born"][c].as_u64().unwrap())
        .sum()
}

fn alive(line: &serde_json::Value) -> u64 {
    ["spray", "foam", "bubble"]
        .iter()
        .map(|c| line["diffuse"][c].as_u64().unwrap())
        .sum()
}

/// A tiny counter-based uniform in [0, 1).
fn rnd(seed: u32, i: u32) -> f32 {
    let mut h = seed.wrapping_mul(0x9e37_79b9) ^ i.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^= h >> 16;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

/// A resting tank 0.8 × 0.3 × 0.4 m sampled three ways at spacing `s`: a regular
/// (unjittered) lattice, the same lattice jittered by ±s/4, and dart-throwing Poisson-disk
/// samples of radius 0.9·s.
fn resting_tank(kind: usize, s: f32) -> Vec<[f32; 3]> {
    let (lx, ly, lz) = (0.8f32, 0.3f32, 0.4f32);
    let n = |l: f32| (l / s) as usize;
    let mut p = Vec::new();
    if kind < 2 {
        for i in 0..n(lx) {
            for j in 0..n(ly) {
                for k in 0..n(lz) {
                    let id = (p.len() as u32) * 3;
                    let j4 = |c: u32| {
                        if kind == 1 {
                            (rnd(5, id + c) - 0.5) * 0.5 * s
                        } else {
                            0.0
                        }
                    };
                    p.push([
                        (i as f32 + 0.5) * s + j4(0),
                        (j as f32 + 0.5) * s + j4(1),
                        (k as f32 + 0.5) * s + j4(2),
                    ]);
                }
            }
        }
        return p;
    }
    // Poisson disk by dart throwing on a background grid of cell r/√3.
    let r = 0.9 * s;
    let c = r / 3f32.sqrt();
    let (gx, gy, gz) = (
        (lx / c) as usize + 1,
        (ly / c) as usize + 1,
        (lz / c) as usize + 1,
    );
    let mut grid = vec![u32::MAX; gx * gy * gz];
    let cell = |q: [f32; 3]| {
        (
            ((q[0] / c) as usize).min(gx - 1),
            ((q[1] / c) as usize).min(gy - 1),
            ((q[2] / c) as usize).min(gz - 1),
        )
    };
    for t in 0..40 * (lx * ly * lz / (s * s * s)) as u32 {
        let q = [
            rnd(7, 3 * t) * lx,
            rnd(7, 3 * t + 1) * ly,
            rnd(7, 3 * t + 2) * lz,
        ];
        let (a, b, d) = cell(q);
        let mut free = true;
        'near: for x in a.saturating_sub(2)..(a + 3).min(gx) {
            for y in b.saturating_sub(2)..(b + 3).min(gy) {
                for z in d.saturating_sub(2)..(d + 3).min(gz) {
                    let o = grid[(x * gy + y) * gz + z];
                    if o != u32::MAX {
                        let o = p[o as usize];
                        let d2 = (0..3).map(|k| (o[k] - q[k]).powi(2)).sum::<f32>();
                        if d2 < r * r {
                            free = false;
                            break 'near;
                        }
                    }
                }
            }
        }
        if free {
            grid[(a * gy + b) * gz + d] = p.len() as u32;
            p.push(q);
        }
    }
    p
}

fn write_ply(path: &Path, p: &[[f32; 3]]) {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nend_header\n",
        p.len()
    )
    .into_bytes();
    for q in p {
        for c in q.iter().chain(&[0.0f32; 3]) {
            b.write_all(&c.to_le_bytes()).unwrap();
        }
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn resting_water_makes_no_whitewater_however_it_is_sampled() {
    // The sphere-cap pattern of the particles (regular gaps that see deep into the tank,
    // jitter, Poisson-disk noise) reads as detail to the image features; the kinetic gate
    // of the seeding (no emission below 2·√(g·d_p)) keeps resting water silent.
    let s = 0.02f32;
    for (kind, name) in ["regular", "jittered", "poisson"].iter().enumerate() {
        let t = tempfile::tempdir().unwrap();
        let inp = t.path().join("in");
        std::fs::create_dir(&inp).unwrap();
        let p = resting_tank(kind, s);
        assert!(p.len() > 5000, "{name}: {} particles", p.len());
        for f in 0..6 {
            write_ply(&inp.join(format!("frame_{f:04}.ply")), &p);
        }
        let out = t.path().join("out");
        let pattern = format!("{}/frame_*.ply", inp.display());
        ok(&[
            "enhance",
            "--particles",
            &pattern,
            "--particle-diameter",
            &format!("{}", 1.24 * s),
            "--output",
            out.to_str().unwrap(),
            "--set",
            "output.preview=false",
            "--set",
            "output.heatmap_every=0",
        ]);
        for line in stats(&out) {
            assert_eq!(born(&line), 0, "{name}: resting water seeded: {line}");
        }
    }
}

/// The dam break at half the preset's resolution (48×32×24 cells), 90 frames.
fn dam(out: &Path, extra: &[&str]) -> Vec<serde_json::Value> {
    half_dam_break(out, 90, extra)
}

#[test]
fn dam_break_births_wait_for_the_impact_follow_the_late_waves_and_scale_with_rate() {
    let t = tempfile::tempdir().unwrap();
    let a = dam(&t.path().join("rate3"), &[]);
    let b = dam(&t.path().join("rate6"), &["--set", "diffuse.rate=6"]);
    let lx = 1.5;
    let births: Vec<u64> = a.iter().map(born).collect();
    let total: u64 = births.iter().sum();
    assert!(total > 500, "a breaking dam must make whitewater: {total}");
    // Alive counts are what was born minus what died: never more than the births so far.
    let mut so_far = 0;
    for (l, &n) in a.iter().zip(&births) {
        so_far += n;
        assert!(alive(l) <= so_far, "{l}");
    }
    // Nothing while the column is (nearly) at rest.
    for l in a.iter().filter(|l| l["time"].as_f64().unwrap() < 0.05) {
        assert_eq!(born(l), 0, "births at rest: {l}");
    }
    // Before the front has run 90% of the tank: at most 5% of the run's births.
    let reach = |f: f64| {
        a.iter()
            .position(|l| l["front_x"].as_f64().is_some_and(|x| x >= f * lx))
            .expect("the front reaches the far wall")
    };
    let early: u64 = births[..reach(0.9)].iter().sum();
    assert!(
        early as f64 <= 0.05 * total as f64,
        "{early} of {total} births before the wave hit anything"
    );
    // The late, reflected and plunging waves keep seeding: births per frame in the second
    // half ≥ 20% of those in the ten frames of the first impact.
    let hit = reach(0.99);
    let impact = births[hit..hit + 10].iter().sum::<u64>() as f64 / 10.0;
    let half = a.len() / 2;
    let late = births[half..].iter().sum::<u64>() as f64 / (a.len() - half) as f64;
    eprintln!("births: total {total}, before 90% {early}, impact {impact:.1}/frame, second half {late:.1}/frame");
    assert!(impact > 0.0 && late >= 0.2 * impact, "{late} vs {impact}");
    // One amount knob: twice the rate, twice the births (±15%), the same frames.
    let total_b: u64 = b.iter().map(born).sum();
    let ratio = total_b as f64 / total as f64;
    eprintln!("rate 6 vs 3: births {total_b} vs {total} (ratio {ratio:.3})");
    assert!((ratio - 2.0).abs() <= 0.3, "{ratio}");
    // …and the births stay where they were: their centroid over the run moves by at most
    // 2 d_p (d_p = 1.5/96 m at 48 cells), and the births start in the same frames.
    let centroid = |s: &[serde_json::Value]| {
        let (mut c, mut n) = ([0.0f64; 3], 0.0);
        for l in s.iter().filter(|l| born(l) > 0) {
            let w = born(l) as f64;
            let p = &l["born_centroid"];
            for (a, ci) in c.iter_mut().enumerate() {
                *ci += w * p[a].as_f64().expect("born_centroid of a CPU run");
            }
            n += w;
        }
        c.map(|x| x / n)
    };
    let (ca, cb) = (centroid(&a), centroid(&b));
    let shift =
        ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2) + (ca[2] - cb[2]).powi(2)).sqrt();
    let dp = 1.5 / 96.0;
    eprintln!(
        "births' centroid {ca:.3?} vs {cb:.3?}: shift {:.2} d_p",
        shift / dp
    );
    assert!(shift <= 2.0 * dp, "{ca:?} vs {cb:?}");
    // The births start in the same frames: the frame by which 1% of the run's births have
    // come (not the very first birth, a rare event whose frame a doubled rate can move).
    let onset = |s: &[serde_json::Value]| {
        let total: u64 = s.iter().map(born).sum();
        let mut so_far = 0;
        s.iter()
            .position(|l| {
                so_far += born(l);
                so_far as f64 >= 0.01 * total as f64
            })
            .unwrap()
    };
    assert!(
        onset(&a).abs_diff(onset(&b)) <= 2,
        "{} vs {}",
        onset(&a),
        onset(&b)
    );
}

#[test]
fn a_tank_at_rest_whose_surface_falls_inside_a_cell_stays_silent() {
    // The surface 0.53 m high cuts a cell (dx = 1/16 and 1/32 m): the sampling of the top
    // cell sloshes a little at first, and that made bubbles at frame 0 before the gate.
    for cells in ["[24, 16, 12]", "[48, 32, 24]"] {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("tank");
        ok(&[
            "run",
            "dam-break",
            "--output",
            out.to_str().unwrap(),
            "--frames",
            "30",
            "--set",
            &format!("domain.cells={cells}"),
            "--set",
            "column.width=1.5",
            "--set",
            "column.height=0.53",
            "--set",
            "output.ply=false",
            "--set",
            "output.preview=false",
            "--set",
            "output.heatmap_every=0",
        ]);
        for line in stats(&out) {
            assert_eq!(born(&line), 0, "{cells}: still water seeded: {line}");
        }
    }
}

#[test]
fn whitewater_per_fluid_particle_does_not_depend_on_the_resolution() {
    // The same tank at 48×32×24 and 72×48×36 cells, 60 frames (the impact and the wall
    // jet): the most diffuse particles alive per fluid particle agree within 25%. Each
    // node's emission is weighted by its share of the fluid (`node_weight`, ∝ cells across
    // at a fixed pixel-to-particle ratio); without it the finer grid had 3.4× the fluid
    // particles but only 2.25× the nodes, and the ratio was 1.5.
    let t = tempfile::tempdir().unwrap();
    let per_fluid = |name: &str, cells: &str| {
        let set = format!("domain.cells={cells}");
        let s = half_dam_break(&t.path().join(name), 60, &["--set", &set]);
        let most = s.iter().map(alive).max().unwrap();
        let fluid = s[0]["fluid_particles"].as_u64().unwrap();
        assert!(most > 200, "{cells}: {most} alive at most");
        most as f64 / fluid as f64
    };
    let coarse = per_fluid("48", "[48, 32, 24]");
    let fine = per_fluid("72", "[72, 48, 36]");
    eprintln!(
        "most alive per fluid particle: 48 cells {coarse:.4}, 72 cells {fine:.4} ({:.3}×)",
        fine / coarse
    );
    assert!((fine / coarse - 1.0).abs() <= 0.25, "{fine} vs {coarse}");
}
