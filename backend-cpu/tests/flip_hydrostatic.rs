//! A half-full tank at rest stays at rest (issue 3): 2 s of simulated time on a reduced grid.

use spindrift_core::flip::{MacGrid, SphereMotion};
use spindrift_cpu::flip::{FlipConfig, FlipSolver, FluidBox, Solid};

fn mean_height(s: &FlipSolver) -> f64 {
    let p = s.positions();
    p.iter().map(|x| x[1] as f64).sum::<f64>() / p.len() as f64
}

/// The default steps (CFL 1, at most 1/120 s) and the presets' (CFL 5, at most a frame).
const STEPS: [(f32, f32); 2] = [(1.0, 1.0 / 120.0), (5.0, 1.0 / 60.0)];

#[test]
fn flip_half_full_tank_stays_at_rest() {
    for (cfl, max_dt) in STEPS {
        half_full_tank(cfl, max_dt);
    }
}

#[test]
fn flip_tank_with_a_submerged_obstacle_stays_at_rest() {
    for (cfl, max_dt) in STEPS {
        tank_with_obstacles(cfl, max_dt);
    }
}

fn half_full_tank(cfl: f32, max_dt: f32) {
    let grid = MacGrid {
        nx: 16,
        ny: 16,
        nz: 8,
        dx: 1.0 / 16.0,
    };
    let h = 0.5f32;
    let mut cfg = FlipConfig::new(grid);
    cfg.seed = 3;
    (cfg.cfl, cfg.max_dt) = (cfl, max_dt);
    let mut s = FlipSolver::new(cfg, vec![], vec![]).unwrap();
    let n0 = s
        .seed(&[FluidBox {
            min: [0.0; 3],
            max: [1.0, h, 0.5],
            velocity: [0.0; 3],
        }])
        .unwrap();
    assert_eq!(n0, 16 * 8 * 8 * 8);
    let y0 = mean_height(&s);
    let fps = 60.0;
    let limit = 0.01 * (9.81f32 * h).sqrt();
    let mut worst = 0.0f32;
    let mut iters = 0;
    for frame in 0..120 {
        let r = s.advance_frame(1.0 / fps).unwrap();
        iters = iters.max(r.pcg_max_iterations);
        let v = s.max_speed();
        worst = worst.max(v);
        assert!(
            v < limit,
            "frame {frame}: max |v| = {v} ≥ 1% of √(gh) = {limit}"
        );
        assert_eq!(s.particle_count(), n0, "frame {frame}");
    }
    let drift = (mean_height(&s) - y0).abs();
    println!(
        "CFL {cfl}: t = {:.2} s: max |v| = {worst:.3e} (limit {limit:.3e}), mean height drift = {drift:.3e} (limit {:.3e}), max PCG iterations {iters}",
        s.time(),
        0.1 * grid.dx
    );
    assert!((s.time() - 2.0).abs() < 1e-4);
    assert!(drift < 0.1 * grid.dx as f64, "mean height drift {drift}");
}

fn tank_with_obstacles(cfl: f32, max_dt: f32) {
    // The surface at 0.47 m is not on a cell face, and a static sphere and a box on the
    // floor cut faces partly (variational face fractions).
    let grid = MacGrid {
        nx: 16,
        ny: 16,
        nz: 8,
        dx: 1.0 / 16.0,
    };
    let h = 0.47f32;
    let solids = vec![
        Solid::Sphere(SphereMotion {
            centre: [0.5, 0.22, 0.25],
            radius: 0.13,
            amplitude: [0.0; 3],
            period: 1.0,
            phase: 0.0,
        }),
        Solid::Box {
            min: [0.75, 0.0, 0.0],
            max: [0.9, 0.11, 0.3],
        },
    ];
    let mut cfg = FlipConfig::new(grid);
    (cfg.cfl, cfg.max_dt) = (cfl, max_dt);
    let mut s = FlipSolver::new(cfg, solids, vec![]).unwrap();
    let n0 = s
        .seed(&[FluidBox {
            min: [0.0; 3],
            max: [1.0, h, 0.5],
            velocity: [0.0; 3],
        }])
        .unwrap();
    let y0 = mean_height(&s);
    let limit = 0.01 * (9.81f32 * h).sqrt();
    let mut worst = 0.0f32;
    for frame in 0..120 {
        s.advance_frame(1.0 / 60.0).unwrap();
        worst = worst.max(s.max_speed());
        assert!(worst < limit, "frame {frame}: max |v| = {worst} ≥ {limit}");
        assert_eq!(s.particle_count(), n0, "frame {frame}");
    }
    let drift = (mean_height(&s) - y0).abs();
    println!("CFL {cfl}, with obstacles: max |v| = {worst:.3e} (limit {limit:.3e}), mean height drift = {drift:.3e}");
    assert!(drift < 0.1 * grid.dx as f64, "mean height drift {drift}");
}
