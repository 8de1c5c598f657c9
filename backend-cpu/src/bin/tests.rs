//! Unit tests of the bin stage: the counting sort and the fluid grid against brute force.

use super::grid::fitted_spec;
use super::*;
use glam::Vec3;
use spindrift_core::particles::Aabb;
use spindrift_core::rng::{uniform, Counter};

fn rnd(i: u32, k: u32) -> f32 {
    uniform(Counter {
        seed: 11,
        frame: 0,
        node: i,
        index: k,
    })
}

fn points(n: u32) -> Vec<Vec3> {
    // Some points outside the domain too: they clamp into border cells.
    (0..n)
        .map(|i| {
            Vec3::new(
                rnd(i, 0) * 1.2 - 0.1,
                rnd(i, 1) * 0.6 - 0.05,
                rnd(i, 2) * 0.8 - 0.05,
            )
        })
        .collect()
}

#[test]
fn counts_match_brute_force_and_cells_keep_input_order() {
    let dom = Aabb::new(Vec3::ZERO, Vec3::new(1.0, 0.5, 0.7));
    let _ = dom;
    // Grids built for the query radius and larger ones.
    for radius in [0.1, 0.13, 0.3] {
        let mut g = FluidGrid::new(radius).unwrap();
        let pts = points(40_000);
        g.build(pts.len(), |i| pts[i], |i| pts[i]).unwrap();
        let spec = *g.spec();
        for q in 0..300 {
            let p = Vec3::new(
                rnd(q, 5) * 1.4 - 0.2,
                rnd(q, 6) * 0.7 - 0.1,
                rnd(q, 7) * 1.0 - 0.15,
            );
            let brute = pts
                .iter()
                .filter(|x| (**x - p).length_squared() < 0.01)
                .count();
            assert_eq!(
                g.count(p, 0.1) as usize,
                brute,
                "grid radius {radius} at {p}"
            );
            assert_eq!(g.sample(p, 0.1).0 as usize, brute);
        }
        for c in 0..spec.len() {
            let cell = g.cell_members(c);
            assert!(cell.windows(2).all(|w| w[0] < w[1]));
            assert!(cell.iter().all(|&i| g.cell_of(pts[i as usize]) == c));
        }
        assert_eq!(g.start[spec.len()] as usize, pts.len());
    }
}

#[test]
fn kernel_sums_match_brute_force() {
    use spindrift_core::particles::kernel_weight;
    let pts = points(20_000);
    let vel: Vec<Vec3> = (0..pts.len() as u32)
        .map(|i| Vec3::new(rnd(i, 3), rnd(i, 4), rnd(i, 5)) - 0.5)
        .collect();
    let mut g = FluidGrid::new(0.1).unwrap();
    g.build(pts.len(), |i| pts[i], |i| vel[i]).unwrap();
    for q in 0..200 {
        let p = Vec3::new(rnd(q, 5), rnd(q, 6) * 0.5, rnd(q, 7) * 0.7);
        let (mut w, mut wv) = (0.0f64, [0.0f64; 3]);
        for (x, v) in pts.iter().zip(&vel) {
            let d = *x - p;
            let k = kernel_weight(d.x * d.x + d.y * d.y + d.z * d.z, 0.01) as f64;
            w += k;
            for a in 0..3 {
                wv[a] += k * v[a] as f64;
            }
        }
        let (_, gwv, gw) = g.sample(p, 0.1);
        assert!((gw as f64 - w).abs() <= 1e-5 * w.max(1.0), "{gw} vs {w}");
        for a in 0..3 {
            assert!((gwv[a] as f64 - wv[a]).abs() <= 1e-5 * w.max(1.0));
        }
    }
}

#[test]
fn sort_does_not_depend_on_the_split() {
    let keys: Vec<u32> = (0..100_000).map(|i| (rnd(i, 9) * 777.0) as u32).collect();
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut s, mut o) = (Vec::new(), Vec::new());
            counting_sort(&keys, 777, &mut s, &mut o, &mut SortScratch::default());
            (s, o.iter().map(|a| a.load(Relaxed)).collect::<Vec<_>>())
        })
    };
    let (a, b) = (run(1), run(3));
    assert_eq!(a, b);
    let mut expect: Vec<u32> = (0..keys.len() as u32).collect();
    expect.sort_by_key(|&i| keys[i as usize]);
    assert_eq!(a.1, expect);
}

#[test]
fn keyed_sort_matches_the_sort_of_the_keys() {
    let keys: Vec<u32> = (0..70_000).map(|i| (rnd(i, 8) * 501.0) as u32).collect();
    let (mut s0, mut o0) = (Vec::new(), Vec::new());
    counting_sort(&keys, 501, &mut s0, &mut o0, &mut SortScratch::default());
    let o0: Vec<u32> = o0.iter().map(|a| a.load(Relaxed)).collect();
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (k, s, o) = pool.install(|| {
            let (mut k, mut s, mut o) = (Vec::new(), Vec::new(), Vec::new());
            let (mut scratch, mut rank) = (SortScratch::default(), Vec::new());
            counting_sort_by(
                keys.len(),
                |i| keys[i],
                501,
                &mut k,
                &mut s,
                &mut o,
                Some(&mut rank),
                &mut scratch,
            );
            let o: Vec<u32> = o.iter().map(|a| a.load(Relaxed)).collect();
            assert!((0..o.len()).all(|i| o[rank[i] as usize] == i as u32));
            (k, s, o)
        });
        assert_eq!((&k, &s, &o), (&keys, &s0, &o0), "{threads} threads");
    }
}

#[test]
fn empty_grid_and_nan_particles() {
    let mut g = FluidGrid::new(0.5).unwrap();
    g.build(0, |_| Vec3::ZERO, |_| Vec3::ZERO).unwrap();
    assert_eq!(g.count(Vec3::splat(0.5), 0.1), 0);
    let pts = [Vec3::splat(f32::NAN), Vec3::splat(0.5)];
    g.build(2, |i| pts[i], |_| Vec3::splat(f32::INFINITY))
        .unwrap();
    let (n, wv, w) = g.sample(Vec3::splat(0.5), 0.1);
    assert_eq!((n, wv, w), (1, Vec3::ZERO, 1.0));
}

#[test]
fn an_extent_beyond_the_limit_is_a_typed_error_not_a_panic() {
    // Two particles 1e19 apart with a search radius of 0.06: the cell count along y
    // once wrapped to 0 (and the sort panicked on a zero chunk size).
    for far in [1e19f32, 3e38, f32::MAX] {
        let pts = [
            Vec3::ZERO,
            Vec3::new(0.0, far, 0.0),
            Vec3::new(0.0, -far, 0.0),
        ];
        let mut g = FluidGrid::new(0.06).unwrap();
        let e = g.build(pts.len(), |i| pts[i], |_| Vec3::ZERO).unwrap_err();
        assert!(e.to_string().contains("extent"), "{far}: {e}");
    }
    // Just inside the limit the grid is built and still finds neighbours.
    let pts = [
        Vec3::ZERO,
        Vec3::new(0.0, 1e5, 0.0),
        Vec3::new(0.01, 0.0, 0.0),
    ];
    let mut g = FluidGrid::new(0.06).unwrap();
    g.build(pts.len(), |i| pts[i], |_| Vec3::ZERO).unwrap();
    assert_eq!(g.count(Vec3::ZERO, 0.06), 2);
    assert!(fitted_spec(Vec3::ZERO, Vec3::splat(1e30), 0.06)
        .dims
        .iter()
        .all(|&d| d > 0));
}
