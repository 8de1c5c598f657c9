//! Classification on hand-built neighbourhoods, the fluid velocity kernel, and the force
//! laws through the whole system against their closed forms; walls and solids.

mod diffuse_common;
use diffuse_common::*;
use glam::Vec3;
use spindrift_cpu::diffuse::*;

/// Points on a sphere of radius `r` around `c` (Fibonacci lattice: all distinct).
fn shell(c: Vec3, r: f32, k: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..k)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / k as f32;
            let s = (1.0 - y * y).sqrt();
            let t = golden * i as f32;
            c + Vec3::new(s * t.cos(), y, s * t.sin()) * r
        })
        .collect()
}

fn system(cfg: DiffuseConfig) -> DiffuseSystem {
    DiffuseSystem::new(cfg, geometry(1.0, 64, 32)).unwrap()
}

#[test]
fn thresholds_are_honoured_exactly_on_hand_built_neighbourhoods() {
    // d_p = 1/64 and radius 3·d_p = 3/64: binary fractions, so the particles placed at
    // exactly the radius along the axes are at distance² = r² exactly, and do not count.
    let c = Vec3::new(0.5, 0.25, 0.25);
    let r = 3.0 * DP;
    let on_sphere = [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ]
    .map(|d| c + d * r);
    for (k, class) in [
        (0, Class::Spray),
        (5, Class::Spray),
        (6, Class::Foam),
        (20, Class::Foam),
        (21, Class::Bubble),
        (40, Class::Bubble),
    ] {
        let mut xs = shell(c, 0.5 * r, k);
        xs.extend(on_sphere);
        xs.extend(shell(c, 1.2 * r, 30)); // outside
        let vs = vec![Vec3::new(0.25, 0.0, 0.0); xs.len()];
        let mut sys = system(DiffuseConfig::default());
        sys.insert(&[DiffuseParticle::new(c, Vec3::ZERO, 1.0, Class::Spray)]);
        let st = step(&mut sys, &xs, &vs, &[], 0.0);
        assert_eq!(sys.particles()[0].class(), class, "{k} neighbours");
        assert_eq!(st.counts.get(class), 1);
    }
    // Thresholds are fractions of the bulk count: at bulk 60 the same 21 are foam.
    let mut xs = shell(c, 0.5 * r, 21);
    xs.extend(on_sphere);
    let vs = vec![Vec3::ZERO; xs.len()];
    let mut sys = system(DiffuseConfig {
        thresholds: ClassThresholds {
            bulk_count: 60.0,
            ..ClassThresholds::default()
        },
        ..DiffuseConfig::default()
    });
    sys.insert(&[DiffuseParticle::new(c, Vec3::ZERO, 1.0, Class::Spray)]);
    step(&mut sys, &xs, &vs, &[], 0.0);
    assert_eq!(sys.particles()[0].class(), Class::Foam);
}

#[test]
fn fluid_velocity_is_the_kernel_weighted_mean() {
    // Two neighbours at distances 0.5r (weight 0.75³) and 0.8r (weight 0.36³) with
    // velocities X and Y; the foam particle takes their weighted mean.
    let c = Vec3::new(0.5, 0.25, 0.25);
    let r = 3.0 * DP;
    let mut xs = vec![c + Vec3::X * (0.5 * r), c + Vec3::Y * (0.8 * r)];
    let mut vs = vec![Vec3::X, Vec3::Y];
    // Six more at 0.9r with zero velocity to make it foam (8 neighbours).
    for d in [
        Vec3::NEG_X,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
        Vec3::new(0.6, 0.0, 0.8),
        Vec3::new(0.0, 0.6, -0.8),
    ] {
        xs.push(c + d * (0.9 * r));
        vs.push(Vec3::ZERO);
    }
    let mut sys = system(DiffuseConfig::default());
    sys.insert(&[DiffuseParticle::new(
        c,
        Vec3::new(9.0, 9.0, 9.0),
        1.0,
        Class::Spray,
    )]);
    step(&mut sys, &xs, &vs, &[], 1e-3);
    let p = sys.particles()[0];
    assert_eq!(p.class(), Class::Foam);
    let w = |q: f32| (1.0 - q * q).powi(3);
    let total = w(0.5) + w(0.8) + 6.0 * w(0.9);
    let expect = Vec3::new(w(0.5), w(0.8), 0.0) / total;
    assert!(
        (p.vel() - expect).length() < 1e-6,
        "{} vs {expect}",
        p.vel()
    );
}

#[test]
fn bubble_in_still_fluid_rises_to_the_analytic_terminal_velocity() {
    // A tank at rest; the exact drag law: v(t) = v_∞(1 − e^{−c_d t}), v_∞ = k_b·|g|/c_d up.
    let (xs, vs) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.45, 0.5), Vec3::ZERO);
    let cfg = DiffuseConfig::default();
    let mut sys = system(cfg);
    let DragModel::Rate { c_d } = cfg.drag else {
        unreachable!()
    };
    let cd = c_d / sys.tau();
    let v_inf = cfg.k_b * 9.81 / cd;
    let x0 = Vec3::new(0.5, 0.05, 0.25);
    sys.insert(&[DiffuseParticle::new(x0, Vec3::ZERO, 1.0, Class::Spray)]);
    let dt = 0.005;
    let mut y = x0.y;
    for n in 1..=60 {
        step(&mut sys, &xs, &vs, &[], dt);
        let p = sys.particles()[0];
        assert_eq!(p.class(), Class::Bubble, "step {n}");
        let t = n as f32 * dt;
        let v = v_inf * (1.0 - (-cd * t).exp());
        assert!(
            (p.vel().y - v).abs() < 1e-4 * v_inf,
            "step {n}: {} vs {v}",
            p.vel().y
        );
        assert!(p.vel().x.abs() < 1e-6 && p.vel().z.abs() < 1e-6);
        y += p.vel().y * dt;
        assert!((p.position[1] - y).abs() < 1e-5);
    }
    // After 60 steps (≈ 3.7 relaxation times) within 3% of the terminal velocity.
    let v = sys.particles()[0].vel().y;
    assert!((v - v_inf).abs() < 0.03 * v_inf, "{v} vs {v_inf}");
    assert!(v_inf > 0.3 && v_inf < 0.5, "(k_b/c_d)·√(g·d_p) = {v_inf}");
}

#[test]
fn per_step_drag_snaps_to_the_fluid_and_is_selectable() {
    // k_d = 1 (the paper): the bubble's velocity is v_f − k_b·g·dt after every step.
    let u = Vec3::new(0.3, 0.0, -0.1);
    let (xs, vs) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.45, 0.5), u);
    let cfg = DiffuseConfig {
        drag: DragModel::PerStep { k_d: 1.0 },
        ..DiffuseConfig::default()
    };
    let mut sys = system(cfg);
    sys.insert(&[DiffuseParticle::new(
        Vec3::new(0.3, 0.1, 0.25),
        Vec3::new(-2.0, 1.0, 3.0),
        1.0,
        Class::Spray,
    )]);
    let dt = 0.004;
    for _ in 0..5 {
        step(&mut sys, &xs, &vs, &[], dt);
        let p = sys.particles()[0];
        assert_eq!(p.class(), Class::Bubble);
        let expect = u + Vec3::new(0.0, cfg.k_b * 9.81 * dt, 0.0);
        assert!(
            (p.vel() - expect).length() < 1e-5,
            "{} vs {expect}",
            p.vel()
        );
    }
}

#[test]
fn spray_follows_the_parabola() {
    let mut sys = system(DiffuseConfig::default());
    let (x0, v0) = (Vec3::new(0.1, 0.2, 0.1), Vec3::new(0.8, 1.5, 0.5));
    sys.insert(&[DiffuseParticle::new(x0, v0, 1.0, Class::Spray)]);
    let dt = 0.004;
    for n in 1..=75 {
        step(&mut sys, &[], &[], &[], dt);
        let p = sys.particles()[0];
        let t = n as f32 * dt;
        let x = x0 + v0 * t + Vec3::new(0.0, -0.5 * 9.81 * t * t, 0.0);
        assert_eq!(p.class(), Class::Spray);
        assert!(
            (p.pos() - x).length() < 1e-5,
            "step {n}: {} vs {x}",
            p.pos()
        );
        assert_eq!(p.lifetime, 1.0, "spray keeps its lifetime");
    }
}

#[test]
fn foam_moves_exactly_with_a_uniform_flow_and_loses_lifetime() {
    // Foam at the surface of a slab moving uniformly at u: it moves by u·dt every step.
    let u = Vec3::new(0.25, 0.0, 0.125);
    let (xs0, vs) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.15, 0.5), u);
    let mut sys = system(DiffuseConfig::default());
    let x0 = Vec3::new(0.2, 0.15, 0.2);
    sys.insert(&[DiffuseParticle::new(x0, Vec3::ZERO, 10.0, Class::Spray)]);
    let dt = 0.004;
    for n in 1..=50 {
        // The fluid moves along with its velocity, so the neighbourhood moves with it.
        let shift = u * (n - 1) as f32 * dt;
        let xs: Vec<Vec3> = xs0.iter().map(|x| *x + shift).collect();
        step(&mut sys, &xs, &vs, &[], dt);
        let p = sys.particles()[0];
        assert_eq!(p.class(), Class::Foam, "step {n}");
        assert!((p.vel() - u).length() < 1e-6, "{}", p.vel());
        let x = x0 + u * (n as f32 * dt);
        assert!(
            (p.pos() - x).length() < 1e-5,
            "step {n}: {} vs {x}",
            p.pos()
        );
        // n subtractions of dt from 10 in f32: rounding of ≤ n·ulp(10)/2 ≈ 2.4e-5.
        assert!((p.lifetime - (10.0 - n as f32 * dt)).abs() < 1e-4);
    }
}

#[test]
fn particles_at_the_walls_stay_inside() {
    for e in [0.0, 0.5, 1.0] {
        let mut sys = system(DiffuseConfig {
            restitution: e,
            ..DiffuseConfig::default()
        });
        let dom = sys.geometry().domain;
        let parts: Vec<DiffuseParticle> = (0..3000)
            .map(|i| {
                let x = dom.min
                    + (dom.max - dom.min) * Vec3::new(rnd(1, i, 0), rnd(1, i, 1), rnd(1, i, 2));
                let v = (Vec3::new(rnd(1, i, 3), rnd(1, i, 4), rnd(1, i, 5)) - 0.5) * 100.0;
                DiffuseParticle::new(x, v, 1.0, Class::Spray)
            })
            .collect();
        sys.insert(&parts);
        let (xs, vs) = lattice(
            Vec3::ZERO,
            Vec3::new(1.0, 0.1, 0.5),
            Vec3::new(50.0, 0.0, -50.0),
        );
        for _ in 0..20 {
            step(&mut sys, &xs, &vs, &[], 0.01);
            assert_eq!(sys.len(), 3000);
            for p in sys.particles() {
                let (x, v) = (p.pos(), p.vel());
                assert!(dom.contains(x), "{x} outside");
                // Restitution 0: no velocity into a wall the particle touches.
                if e == 0.0 {
                    for a in 0..3 {
                        if (x[a] == dom.min[a] && v[a] < 0.0) || (x[a] == dom.max[a] && v[a] > 0.0)
                        {
                            panic!("{x} {v} {:?}", p.class());
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn particles_do_not_enter_a_moving_sphere() {
    let ball = SphereCollider {
        center: Vec3::new(0.5, 0.2, 0.25),
        radius: 0.1,
        velocity: Vec3::new(0.0, 0.4, 0.0),
    };
    let mut sys = system(DiffuseConfig::default());
    // A rain of spray above the ball.
    let parts: Vec<DiffuseParticle> = (0..2000)
        .map(|i| {
            let x = Vec3::new(
                0.35 + 0.3 * rnd(2, i, 0),
                0.32 + 0.1 * rnd(2, i, 1),
                0.1 + 0.3 * rnd(2, i, 2),
            );
            DiffuseParticle::new(x, Vec3::new(0.0, -1.0, 0.0), 1.0, Class::Spray)
        })
        .collect();
    sys.insert(&parts);
    let mut hits = 0;
    for k in 0..40 {
        let moving = SphereCollider {
            center: ball.center + ball.velocity * (k as f32 * 0.005),
            ..ball
        };
        sys.step(&StepInput {
            fluid_positions: &[],
            fluid_velocities: &[],
            layers: &[],
            dt: 0.005,
            collider: &moving,
        })
        .unwrap();
        for p in sys.particles() {
            let d = moving.sdf(p.pos());
            assert!(d > -1e-5, "inside the ball by {d}");
            hits += (d < 1e-4) as u32;
        }
    }
    assert!(hits > 100, "{hits}");
}
