//! Particle accounting (issue 3): closed scenes lose no fluid particle at any frame; a
//! particle that leaves through an open side or would enter a solid is counted, never
//! silently deleted.

use spindrift_core::flip::{MacGrid, SphereMotion};
use spindrift_cpu::flip::{Emitter, FlipConfig, FlipSolver, FluidBox, HeightField, Solid};

fn grid(n: [u32; 3], dx: f32) -> MacGrid {
    MacGrid {
        nx: n[0],
        ny: n[1],
        nz: n[2],
        dx,
    }
}

fn fluid(min: [f32; 3], max: [f32; 3]) -> FluidBox {
    FluidBox {
        min,
        max,
        velocity: [0.0; 3],
    }
}

/// The default steps (CFL 1, at most 1/120 s) and the presets' (CFL 5, at most a frame).
const STEPS: [(f32, f32); 2] = [(1.0, 1.0 / 120.0), (5.0, 1.0 / 60.0)];

fn config(g: MacGrid, (cfl, max_dt): (f32, f32)) -> FlipConfig {
    let mut c = FlipConfig::new(g);
    (c.cfl, c.max_dt) = (cfl, max_dt);
    c
}

/// `particles = seeded + emitted − left − lost` after every frame; returns the counters.
/// Also: the ids stay unique and below the number of particles ever created, and each id
/// follows one particle (its move over a frame is within what the flow's speed allows).
fn run_and_check(s: &mut FlipSolver, frames: u32, closed: bool) {
    let n0 = s.particle_count();
    let by_id = |s: &FlipSolver| {
        let mut m = std::collections::HashMap::new();
        for (&id, p) in s.ids().iter().zip(s.positions()) {
            assert!(m.insert(id, *p).is_none(), "id {id} twice");
        }
        m
    };
    let mut before = by_id(s);
    let mut v_before = s.max_speed();
    let dt = 1.0 / 60.0;
    for f in 0..frames {
        s.advance_frame(dt).unwrap();
        let c = s.counters();
        assert_eq!(s.ids().len(), s.particle_count());
        let now = by_id(s);
        let reach = 1.5 * v_before.max(s.max_speed()) * dt + s.grid().dx;
        for (id, p) in &now {
            assert!((*id as u64) < c.seeded + c.emitted, "frame {f}: id {id}");
            if let Some(q) = before.get(id) {
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                assert!(d <= reach, "frame {f}: id {id} jumped {d} (reach {reach})");
            }
        }
        (before, v_before) = (now, s.max_speed());
        let expected = c.seeded + c.emitted - c.left_domain - c.lost_in_solid;
        assert_eq!(s.particle_count() as u64, expected, "frame {f}: {c:?}");
        if closed {
            assert_eq!(c.left_domain, 0, "frame {f}");
            assert_eq!(c.lost_in_solid, 0, "frame {f}");
            if c.emitted == 0 {
                assert_eq!(s.particle_count(), n0, "frame {f}");
            }
        }
        for p in s.positions() {
            assert!(
                s.solid_distance(*p) >= 0.0,
                "frame {f}: particle {p:?} inside a solid"
            );
        }
    }
}

#[test]
fn flip_closed_dam_break_with_obstacles_keeps_every_particle() {
    for step in STEPS {
        closed_dam_break_with_obstacles_keeps_every_particle(step);
    }
}

fn closed_dam_break_with_obstacles_keeps_every_particle(step: (f32, f32)) {
    let g = grid([24, 16, 12], 1.5 / 24.0);
    let terrain = HeightField {
        nx: 3,
        nz: 2,
        heights: vec![0.0, 0.0, 0.15, 0.0, 0.0, 0.15],
    };
    let mut s = FlipSolver::new(
        config(g, step),
        vec![
            Solid::Box {
                min: [0.7, 0.0, 0.2],
                max: [0.85, 0.3, 0.45],
            },
            Solid::Terrain(terrain),
        ],
        vec![],
    )
    .unwrap();
    s.seed(&[fluid([0.0; 3], [0.4, 0.7, 0.75])]).unwrap();
    assert!(s.particle_count() > 1000);
    run_and_check(&mut s, 60, true);
    // The surge really hit the obstacles.
    assert!(s.counters().solid_pushouts > 0);
    println!("counters after 1 s: {:?}", s.counters());
}

#[test]
fn flip_closed_moving_sphere_keeps_every_particle() {
    for step in STEPS {
        closed_moving_sphere_keeps_every_particle(step);
    }
}

fn closed_moving_sphere_keeps_every_particle(step: (f32, f32)) {
    let g = grid([24, 16, 12], 1.5 / 24.0);
    let sphere = SphereMotion {
        centre: [0.75, 0.2, 0.375],
        radius: 0.15,
        amplitude: [0.4, 0.05, 0.0],
        period: 1.0,
        phase: 0.0,
    };
    let mut s = FlipSolver::new(config(g, step), vec![Solid::Sphere(sphere)], vec![]).unwrap();
    s.seed(&[fluid([0.0; 3], [1.5, 0.2, 0.75])]).unwrap();
    run_and_check(&mut s, 60, true);
    assert!(s.counters().solid_pushouts > 0);
    // The sphere stirred the pool.
    assert!(s.max_speed() > 0.1, "{}", s.max_speed());
}

#[test]
fn flip_emitter_into_a_closed_tank_adds_and_keeps_particles() {
    for step in STEPS {
        emitter_into_a_closed_tank_adds_and_keeps_particles(step);
    }
}

fn emitter_into_a_closed_tank_adds_and_keeps_particles(step: (f32, f32)) {
    let g = grid([16, 16, 8], 1.0 / 16.0);
    let e = Emitter {
        min: [0.0, 0.5, 0.2],
        max: [0.13, 0.63, 0.3],
        velocity: [1.5, 0.0, 0.0],
        start: 0.0,
        end: f32::INFINITY,
    };
    // A second, submerged nozzle.
    let e2 = Emitter {
        min: [0.9, 0.0, 0.2],
        max: [1.0, 0.13, 0.3],
        velocity: [-1.0, 0.0, 0.0],
        start: 0.1,
        end: 0.5,
    };
    let mut s = FlipSolver::new(config(g, step), vec![], vec![e, e2]).unwrap();
    s.seed(&[fluid([0.0; 3], [1.0, 0.2, 0.5])]).unwrap();
    let n0 = s.particle_count();
    run_and_check(&mut s, 40, true);
    let c = s.counters();
    assert!(c.emitted > 100, "{c:?}");
    assert_eq!(s.particle_count() as u64, n0 as u64 + c.emitted);
}

#[test]
fn flip_open_side_counts_particles_that_leave() {
    let g = grid([16, 12, 6], 1.0 / 16.0);
    let mut cfg = FlipConfig::new(g);
    cfg.open = [false, true, false, false, false, false];
    let e = Emitter {
        min: [0.0, 0.3, 0.1],
        max: [0.13, 0.43, 0.3],
        velocity: [2.0, 0.0, 0.0],
        start: 0.0,
        end: f32::INFINITY,
    };
    let mut s = FlipSolver::new(cfg, vec![], vec![e]).unwrap();
    s.seed(&[FluidBox {
        min: [0.5, 0.0, 0.0],
        max: [1.0, 0.3, 0.375],
        velocity: [1.0, 0.0, 0.0],
    }])
    .unwrap();
    run_and_check(&mut s, 40, false);
    let c = s.counters();
    assert!(c.left_domain > 100, "{c:?}");
    // Nothing is outside the domain.
    for p in s.positions() {
        assert!(p[0] <= 1.0 && p[0] >= 0.0);
    }
}

#[test]
fn flip_particle_inside_a_solid_is_pushed_out_and_counted() {
    let g = grid([16, 16, 8], 1.0 / 16.0);
    let mut s = FlipSolver::new(
        FlipConfig::new(g),
        vec![Solid::Box {
            min: [0.4, 0.0, 0.0],
            max: [0.6, 0.4, 0.5],
        }],
        vec![],
    )
    .unwrap();
    s.seed(&[fluid([0.0; 3], [0.3, 0.3, 0.5])]).unwrap();
    let n0 = s.particle_count();
    // Seeding skips the solid.
    assert!(s.positions().iter().all(|p| s.solid_distance(*p) > 0.0));
    // Two particles placed inside the box, one near its top face.
    s.add_particles(
        &[[0.5, 0.38, 0.25], [0.45, 0.2, 0.1]],
        &[[0.0, -1.0, 0.0]; 2],
    )
    .unwrap();
    let r = s.step(0.004).unwrap();
    assert!(r.solid_pushouts >= 2, "{r:?}");
    assert_eq!(s.particle_count(), n0 + 2);
    assert_eq!(s.counters().lost_in_solid, 0);
    assert!(s.positions().iter().all(|p| s.solid_distance(*p) >= 0.0));
}
