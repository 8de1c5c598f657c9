//! The input matching of `enhance`: natural order, differences, matchability, the
//! reordering test, `--domain` and the bulk-count estimate.

use super::input::{
    check_velocity_sources, differences, estimate_bulk_count, index_mismatch, natural_key,
    parse_domain, FrameInfo, REORDER_THRESHOLD,
};
use crate::ply::ParticleFrame;
use glam::Vec3;
use std::path::PathBuf;

#[test]
fn natural_order_compares_numbers_by_value() {
    let mut v = vec!["f_10.ply", "f_2.ply", "f_1.ply", "g_0.ply", "f_02.ply"];
    v.sort_by_cached_key(|s| (natural_key(s), s.to_string()));
    assert_eq!(v, ["f_1.ply", "f_02.ply", "f_2.ply", "f_10.ply", "g_0.ply"]);
}

fn frame(x: &[f32], ids: Option<Vec<i64>>) -> ParticleFrame {
    ParticleFrame {
        positions: x.iter().map(|&x| [x, 0.0, 0.0]).collect(),
        velocities: None,
        ids,
    }
}

#[test]
fn differences_central_one_sided_by_id_and_by_index() {
    // Index matching: x = t² at t = 0, 1, 2 (fps 1): central 2 at t = 1, ends one-sided.
    let (a, b, c) = (
        frame(&[0.0], None),
        frame(&[1.0], None),
        frame(&[4.0], None),
    );
    assert_eq!(differences(&b, Some(&a), Some(&c), 1.0).0[0][0], 2.0);
    assert_eq!(differences(&a, None, Some(&b), 1.0).0[0][0], 1.0);
    assert_eq!(differences(&c, Some(&b), None, 2.0).0[0][0], 6.0);
    // Id matching through a reordering, a newcomer (forward), a particle in neither.
    let prev = frame(&[0.0, 10.0], Some(vec![7, 8]));
    let cur = frame(&[20.0, 1.0, 5.0, 50.0], Some(vec![9, 7, 8, 3]));
    let next = frame(&[2.0, 24.0, 6.0], Some(vec![7, 9, 8]));
    let (v, unmatched) = differences(&cur, Some(&prev), Some(&next), 1.0);
    let vx: Vec<f32> = v.iter().map(|v| v[0]).collect();
    assert_eq!(vx, [4.0, 1.0, -2.0, 0.0]);
    assert_eq!(unmatched, 1);
    // Counts differ and no ids: that neighbour is unusable.
    let (v, unmatched) = differences(&b, Some(&frame(&[0.0, 1.0], None)), None, 1.0);
    assert_eq!((v[0], unmatched), ([0.0; 3], 1));
}

#[test]
fn frames_without_a_matchable_neighbour_are_refused() {
    let i = |count, has_id| FrameInfo {
        count,
        has_vel: false,
        has_id,
        mismatch_prev: None,
    };
    let paths: Vec<PathBuf> = (0..4).map(|k| PathBuf::from(format!("f{k}"))).collect();
    assert!(check_velocity_sources(&paths[..1], &[i(5, true)]).is_err());
    // One-sided where only one neighbour has the same count.
    let ok = [i(5, false), i(5, false), i(6, false), i(6, false)];
    assert!(check_velocity_sources(&paths, &ok).is_ok());
    let e = check_velocity_sources(&paths[..3], &[i(5, false), i(6, false), i(7, false)])
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("f0: no velocities"), "{e}");
    let ids = [i(5, true), i(6, true), i(7, true)];
    assert!(check_velocity_sources(&paths[..3], &ids).is_ok());
    let with_vel = FrameInfo {
        has_vel: true,
        ..i(1, false)
    };
    assert!(check_velocity_sources(&paths[..1], &[with_vel]).is_ok());
    let shuffled = FrameInfo {
        mismatch_prev: Some(1.0),
        ..i(5, false)
    };
    let e = check_velocity_sources(&paths[..2], &[i(5, false), shuffled])
        .unwrap_err()
        .to_string();
    assert!(e.contains("not in the same order"), "{e}");
}

#[test]
fn reordered_particles_are_told_from_a_fast_smooth_flow() {
    // A jittered lattice (spacing 0.6 d_p) turning by 0.2 rad and moving by 4 d_p.
    let dp = 0.01;
    let mut a = ParticleFrame::default();
    for i in 0..20 {
        for j in 0..20 {
            for k in 0..10 {
                let r = spindrift_core::rng::uniform(spindrift_core::rng::Counter {
                    seed: 1,
                    frame: 0,
                    node: i * 400 + j * 20 + k,
                    index: 0,
                });
                let p = [
                    i as f32 * 0.6 * dp + 0.2 * r * dp,
                    j as f32 * 0.6 * dp,
                    k as f32 * 0.6 * dp,
                ];
                a.positions.push(p);
            }
        }
    }
    let (c, s) = (0.2f32.cos(), 0.2f32.sin());
    let moved = ParticleFrame {
        positions: a
            .positions
            .iter()
            .map(|p| [c * p[0] - s * p[1] + 4.0 * dp, s * p[0] + c * p[1], p[2]])
            .collect(),
        ..ParticleFrame::default()
    };
    let m = index_mismatch(&a, &moved, dp);
    // Neighbours 0.6 d_p apart separate by 0.2 rad · 0.6 d_p = 0.12 d_p.
    assert!((0.1..0.15).contains(&m), "smooth flow: {m}");
    // The same frame sorted by a coarse cell (as FLIP does) is a different order.
    let mut sorted = moved.clone();
    sorted.positions.sort_by_key(|p| {
        let c = |v: f32| (v / (1.6 * dp)).floor() as i64;
        (c(p[1]), c(p[2]), c(p[0]))
    });
    let m = index_mismatch(&a, &sorted, dp);
    assert!(
        m > REORDER_THRESHOLD,
        "re-sorted particles read as matched: {m}"
    );
}

#[test]
fn domain_parsing() {
    let d = parse_domain("-1,0,0.5, 2,3,4").unwrap();
    assert_eq!(
        (d.min, d.max),
        (Vec3::new(-1.0, 0.0, 0.5), Vec3::new(2.0, 3.0, 4.0))
    );
    for bad in ["1,2,3", "0,0,0,1,1,x", "0,0,0,1,0,1", "0,0,0,1,1,inf"] {
        assert!(parse_domain(bad).is_err(), "{bad}");
    }
}

#[test]
fn bulk_count_estimate_matches_a_lattice() {
    // A jitter-free lattice (spacing h), 40 points on a side: more than half the points
    // are farther than r = 3.5h from every face, so the 95th percentile is the count of
    // lattice points strictly inside a ball of radius 3.5h.
    let h = 0.01;
    let mut positions = Vec::new();
    for i in 0..40 {
        for j in 0..40 {
            for k in 0..40 {
                positions.push([i as f32 * h, j as f32 * h, k as f32 * h]);
            }
        }
    }
    let f = ParticleFrame {
        positions,
        ..ParticleFrame::default()
    };
    let b = estimate_bulk_count(&f, 3.5 * h).unwrap();
    let mut inside = 0;
    for i in -4i32..=4 {
        for j in -4i32..=4 {
            for k in -4i32..=4 {
                inside += (i * i + j * j + k * k <= 12) as u32;
            }
        }
    }
    assert_eq!(b, inside as f32);
}
