//! Tests of `crate::particles`.

use super::*;

const G: Vec3 = Vec3::new(0.0, -9.81, 0.0);

fn unit_box() -> Aabb {
    Aabb::new(Vec3::ZERO, Vec3::ONE)
}

#[test]
fn words_round_trip_and_class_fallback() {
    let p = DiffuseParticle::new(Vec3::new(1.0, -2.0, 3.5), Vec3::X, 0.25, Class::Bubble);
    assert_eq!(DiffuseParticle::from_words(p.to_words()), p);
    assert_eq!(p.class(), Class::Bubble);
    let q = DiffuseParticle { class: 258, ..p };
    assert_eq!(q.class(), Class::Spray);
}

#[test]
fn grid_clamps_outside_points_to_neighbouring_cells() {
    let s = HashGridSpec::covering(&unit_box(), 0.3).unwrap();
    assert_eq!(s.dims, [4, 4, 4]);
    assert_eq!(s.coords(Vec3::new(-5.0, 0.5, 9.0)), [0, 1, 3]);
    assert_eq!(
        s.coords(Vec3::new(f32::NAN, f32::INFINITY, -0.0)),
        [0, 3, 0]
    );
    // Two points closer than a cell, one outside, stay in neighbouring cells.
    let (a, b) = (Vec3::new(-0.1, 0.5, 0.5), Vec3::new(0.15, 0.5, 0.5));
    let (ca, cb) = (s.coords(a), s.coords(b));
    assert!(ca[0].abs_diff(cb[0]) <= 1);
    assert!(HashGridSpec::covering(&unit_box(), 1e-9).is_err());
}

#[test]
fn kernel_is_poly6_shaped_and_zero_outside() {
    assert_eq!(kernel_weight(0.0, 4.0), 1.0);
    assert_eq!(kernel_weight(4.0, 4.0), 0.0);
    assert_eq!(kernel_weight(f32::NAN, 4.0), 0.0);
    assert!((kernel_weight(2.0, 4.0) - 0.125).abs() < 1e-7);
}

#[test]
fn sample_encoding_round_trips() {
    for s in [
        FluidSample::from_sums(7, Vec3::new(2.0, 4.0, 6.0), 2.0),
        FluidSample::from_sums(0, Vec3::ZERO, 0.0),
        FluidSample::from_sums(3, Vec3::ZERO, 0.0),
    ] {
        assert_eq!(FluidSample::decode(s.encode()), s);
    }
    assert_eq!(
        FluidSample::from_sums(7, Vec3::new(2.0, 4.0, 6.0), 2.0).velocity,
        Some(Vec3::new(1.0, 2.0, 3.0))
    );
}

#[test]
fn walls_clamp_and_zero_or_reflect_the_normal_velocity() {
    let b = unit_box();
    let (x, v) = collide_walls(
        Vec3::new(-0.5, 1.5, 0.5),
        Vec3::new(-2.0, 3.0, 1.0),
        &b,
        0.0,
    );
    assert_eq!(x, Vec3::new(0.0, 1.0, 0.5));
    assert_eq!(v, Vec3::new(0.0, 0.0, 1.0));
    let (_, v) = collide_walls(
        Vec3::new(-0.5, 0.5, 0.5),
        Vec3::new(-2.0, 0.0, 0.0),
        &b,
        0.5,
    );
    assert_eq!(v, Vec3::new(1.0, 0.0, 0.0));
    // Moving away from the wall already: the velocity is kept.
    let (_, v) = collide_walls(Vec3::new(-0.5, 0.5, 0.5), Vec3::new(2.0, 0.0, 0.0), &b, 0.0);
    assert_eq!(v, Vec3::new(2.0, 0.0, 0.0));
}

#[test]
fn sphere_pushes_out_and_removes_inward_velocity() {
    let s = SphereCollider {
        center: Vec3::ZERO,
        radius: 1.0,
        velocity: Vec3::ZERO,
    };
    let (x, v) = collide_solid(Vec3::new(0.5, 0.0, 0.0), Vec3::new(-1.0, 2.0, 0.0), &s, 0.0);
    assert!((x - Vec3::X).length() < 1e-6);
    assert!((v - Vec3::new(0.0, 2.0, 0.0)).length() < 1e-6);
    // The default normal (central differences) agrees with the closed form.
    struct Ball;
    impl Collider for Ball {
        fn sdf(&self, p: Vec3) -> f32 {
            p.length() - 1.0
        }
    }
    let n = Ball.normal(Vec3::new(0.3, 0.4, 0.0));
    assert!((n - Vec3::new(0.6, 0.8, 0.0)).length() < 1e-3, "{n}");
    // A moving sphere drags the particle's normal velocity along.
    let m = SphereCollider {
        velocity: Vec3::new(3.0, 0.0, 0.0),
        ..s
    };
    let (_, v) = collide_solid(Vec3::new(0.9, 0.0, 0.0), Vec3::ZERO, &m, 0.0);
    assert!((v - Vec3::new(3.0, 0.0, 0.0)).length() < 1e-5, "{v}");
}

#[test]
fn foam_alone_loses_lifetime() {
    let a = AdvectParams::new(G, 0.5, DragModel::Rate { c_d: 1.0 }, 0.05, unit_box(), 0.0);
    for c in [Class::Spray, Class::Foam, Class::Bubble] {
        let p = DiffuseParticle::new(Vec3::splat(0.5), Vec3::ZERO, 1.0, c);
        let q = advect_particle(p, Vec3::X, &a, 0.25);
        let expect = if c == Class::Foam { 0.75 } else { 1.0 };
        assert_eq!(q.lifetime, expect, "{c:?}");
    }
}

#[test]
fn a_particle_that_crosses_an_open_side_dies_inside_the_box_and_the_closed_sides_hold() {
    let closed = AdvectParams::new(G, 0.5, DragModel::Rate { c_d: 1.0 }, 0.05, unit_box(), 0.0);
    let top = closed.with_open_sides([false, false, false, true, false, false]);
    assert_eq!((closed.open, top.open), (0, 0b1000));
    // Spray rising through the top at 2 m/s: closed, it stops at the lid alive; open,
    // it is killed (t_life = 0) and its record stays inside the box.
    let up = DiffuseParticle::new(Vec3::new(0.5, 0.95, 0.5), Vec3::Y * 2.0, 1.0, Class::Spray);
    let (q, bad) = advect_and_collide(up, Vec3::ZERO, &closed, 0.1, &NoSolids);
    assert!(!bad && q.is_alive() && q.pos().y == 1.0);
    let (q, bad) = advect_and_collide(up, Vec3::ZERO, &top, 0.1, &NoSolids);
    assert!(!bad && !q.is_alive() && q.pos().y == 1.0 && unit_box().contains(q.pos()));
    // The open top does not open the floor or the side walls.
    for (x, v) in [
        (Vec3::new(0.5, 0.05, 0.5), Vec3::NEG_Y * 2.0),
        (Vec3::new(0.95, 0.5, 0.5), Vec3::X * 2.0),
        (Vec3::new(0.5, 0.5, 0.05), Vec3::NEG_Z * 2.0),
    ] {
        let p = DiffuseParticle::new(x, v, 1.0, Class::Spray);
        assert!(advect_and_collide(p, Vec3::ZERO, &top, 0.1, &NoSolids)
            .0
            .is_alive());
    }
    // On the side itself is inside; every side opens on its own bit.
    assert!(!leaves_open_side(
        Vec3::new(0.5, 1.0, 0.5),
        &unit_box(),
        0b1000
    ));
    for k in 0..6 {
        let mut x = Vec3::splat(0.5);
        x[k / 2] = if k % 2 == 0 { -0.01 } else { 1.01 };
        assert!(leaves_open_side(x, &unit_box(), 1 << k), "side {k}");
        assert!(
            !leaves_open_side(x, &unit_box(), 0b111111 & !(1 << k)),
            "side {k}"
        );
    }
}

#[test]
fn non_finite_state_kills_the_particle_inside_the_box() {
    let a = AdvectParams::new(G, 0.5, DragModel::Rate { c_d: 1.0 }, 0.05, unit_box(), 0.0);
    let p = DiffuseParticle::new(Vec3::splat(0.5), Vec3::ZERO, 1.0, Class::Foam);
    let (q, bad) = advect_and_collide(p, Vec3::new(f32::NAN, 0.0, 0.0), &a, 0.1, &NoSolids);
    assert!(bad && !q.is_alive() && unit_box().contains(q.pos()));
    let (q, bad) = advect_and_collide(p, Vec3::X, &a, 0.1, &NoSolids);
    assert!(!bad && q.is_alive());
}

#[test]
fn bulk_count_of_a_flip_lattice() {
    // 8 particles per cell of side 3 (d_p = 1), radius 3: (4/3)π·27·8/27 ≈ 33.5.
    let n = bulk_count(3.0, 8.0 / 27.0);
    assert!((n - 33.51).abs() < 0.01, "{n}");
}
