//! Tests of `crate::seeding`.

use super::*;
use crate::image::{Dims, EMPTY};

fn grid(w: u32, h: u32) -> ProjectedGrid {
    ProjectedGrid {
        dims: Dims::new(w, h),
        origin_x: 0.0,
        origin_z: 0.0,
        pixel_size: 0.01,
        camera_y: 1.0,
    }
}

fn column(depth: &[f32], y: &[f32]) -> Column {
    let v: [f32; 3 * MAX_LAYERS] = core::array::from_fn(|i| (i / 3) as f32);
    let mut layers: [LayerView<'_>; MAX_LAYERS] = [LayerView {
        depth_world: &[],
        velocity: &[],
        y: &[],
    }; MAX_LAYERS];
    for k in 0..depth.len() {
        layers[k] = LayerView {
            depth_world: &depth[k..k + 1],
            velocity: &v[3 * k..3 * k + 3],
            y: &y[k..k + 1],
        };
    }
    Column::gather(0, &layers[..depth.len()])
}

#[test]
fn ramp_is_zero_up_to_the_threshold_and_one_at_full_criterion() {
    assert_eq!(emission_ramp(0.0, 0.1), 0.0);
    assert_eq!(emission_ramp(0.1, 0.1), 0.0);
    assert_eq!(emission_ramp(1.0, 0.1), 1.0);
    assert!((emission_ramp(0.55, 0.1) - 0.5).abs() < 1e-6);
    assert_eq!(emission_ramp(f32::NAN, 0.1), 0.0);
    assert_eq!(emission_ramp(0.0, 0.0), 0.0);
}

#[test]
fn column_stops_at_the_first_empty_layer_and_lerps_like_interpolate_column() {
    let c = column(&[0.1, 0.2, EMPTY, 0.4], &[1.0, 0.0, 0.5, 0.5]);
    assert_eq!(c.layers, 2);
    for &d in &[0.0, 0.1, 0.12, 0.15, 0.2, 0.3] {
        let (a, b, t) = c.lerp_weights(d);
        let y = c.y[a] + (c.y[b] - c.y[a]) * t;
        assert!((y - c.y_at(d)).abs() < 1e-6, "{d}");
    }
    assert!((c.velocity_at(0.15) - Vec3::splat(0.5)).length() < 1e-6);
    assert!(c.may_emit(0.5) && !column(&[0.1], &[0.05]).may_emit(0.1));
    let (d, y, v) = ([0.1f32, 0.2, EMPTY], [0.0f32, 0.7, 0.9], [0.0f32; 3]);
    let ls = |k: usize| LayerView {
        depth_world: &d[k..k + 1],
        velocity: &v,
        y: &y[k..k + 1],
    };
    assert!(column_may_emit(0, &[ls(0), ls(1)], 0.5));
    assert!(!column_may_emit(0, &[ls(0), ls(1)], 0.7));
    assert!(
        !column_may_emit(0, &[ls(0), ls(2)], 0.5),
        "stops at the empty layer"
    );
    assert_eq!(column(&[EMPTY], &[1.0]).layers, 0);
    let nan = column(&[0.1], &[f32::NAN]);
    assert_eq!(nan.y[0], 0.0);
}

#[test]
fn kinetic_gate_is_linear_in_kinetic_energy_and_closed_at_rest() {
    let p = SeedParams::default();
    let (dp, g) = (0.01f32, 9.81f32);
    let ctx = SeedContext::new(&p, &grid(2, 2), dp, g, 0, 0, 0.01).unwrap();
    let vs = speed_scale(dp, g);
    let gate = |v: f32| kinetic_gate(Vec3::new(v, 0.0, 0.0), ctx.gate_lo2, ctx.gate_inv_span);
    assert_eq!(gate(0.0), 0.0);
    assert_eq!(gate(p.speed_min * vs * 0.999), 0.0);
    assert_eq!(gate(p.speed_max * vs * 1.001), 1.0);
    assert_eq!(gate(1e30), 1.0);
    assert_eq!(gate(f32::NAN), 0.0);
    // Halfway in v² between the two speeds: one half.
    let (lo, hi) = (p.speed_min * vs, p.speed_max * vs);
    let mid = ((lo * lo + hi * hi) / 2.0).sqrt();
    assert!((gate(mid) - 0.5).abs() < 1e-4, "{}", gate(mid));
    // The direction does not matter; speed_max = 0 turns the gate off.
    let v = Vec3::new(0.3, -0.4, 0.0) * (mid / 0.5);
    assert!((kinetic_gate(v, ctx.gate_lo2, ctx.gate_inv_span) - 0.5).abs() < 1e-4);
    let off = SeedParams {
        speed_max: 0.0,
        ..p
    };
    let c = SeedContext::new(&off, &grid(2, 2), dp, g, 0, 0, 0.01).unwrap();
    assert_eq!(kinetic_gate(Vec3::ZERO, c.gate_lo2, c.gate_inv_span), 1.0);
    let bad = SeedParams {
        speed_min: 2.0,
        speed_max: 1.0,
        ..p
    };
    assert!(bad.validate().is_err());
}

#[test]
fn the_gate_of_a_scene_width_opens_at_the_same_speed_at_every_resolution() {
    let g = 9.81;
    // A 1.5 m wide scene at 48, 96 and 144 cells: d_p = 1.5/96, 1.5/192, 1.5/288.
    let p = SeedParams {
        speed_length: crate::params::speed_length(1.5),
        ..SeedParams::default()
    };
    let ctxs = [96.0f32, 192.0, 288.0]
        .map(|n| SeedContext::new(&p, &grid(2, 2), 1.5 / n, g, 0, 0, 0.01).unwrap());
    for c in &ctxs[1..] {
        assert_eq!(c.gate_lo2, ctxs[0].gate_lo2);
        assert_eq!(c.gate_inv_span, ctxs[0].gate_inv_span);
    }
    // 2·√(g·1.5/192) ≈ 0.554 m/s: closed just below, open above 4·√(g·ℓ).
    let unit = (g * 1.5 / 192.0f32).sqrt();
    let gate = |v: f32| kinetic_gate(Vec3::X * v, ctxs[2].gate_lo2, ctxs[2].gate_inv_span);
    assert_eq!(gate(2.0 * unit * 0.999), 0.0);
    assert_eq!(gate(4.0 * unit * 1.001), 1.0);
    // At the reference resolution ℓ is d_p: the same context as with ℓ = 0 (d_p).
    let by_dp = SeedContext::new(
        &SeedParams::default(),
        &grid(2, 2),
        1.5 / 192.0,
        g,
        0,
        0,
        0.01,
    )
    .unwrap();
    assert_eq!(by_dp.gate_lo2, ctxs[1].gate_lo2);
    assert_eq!(by_dp.gate_inv_span, ctxs[1].gate_inv_span);
    for bad in [-1.0, f32::NAN, f32::INFINITY] {
        let q = SeedParams {
            speed_length: bad,
            ..p
        };
        assert!(q.validate().is_err(), "{bad}");
    }
}

#[test]
fn nothing_is_seeded_in_the_air_between_two_layers() {
    // Layer 0 a droplet 0.4 m above the water of layer 1: with d_p = 0.01, only the
    // 4 d_p below each layer (and the pad below the last) emit.
    let p = SeedParams {
        rate: 1.0e6,
        speed_max: 0.0,
        ..SeedParams::default()
    };
    let ctx = SeedContext::new(&p, &grid(4, 4), 0.01, 9.81, 1, 0, 0.01).unwrap();
    let c = column(&[0.1, 0.5], &[1.0, 1.0]);
    let (mut near, mut far) = (0, 0);
    for slot in 0..2000 {
        if let (Some(cand), _) = seed_slot(&ctx, 5, &c, slot) {
            let d = ctx.grid.camera_y - cand.position.y;
            let ok = (0.1..=0.1 + 0.04 + 1e-6).contains(&d) || d >= 0.5 - 1e-6;
            assert!(ok, "seed at depth {d} in the gap");
            if d < 0.2 {
                near += 1
            } else {
                far += 1
            }
        }
    }
    // Slots draw depths uniformly over [0.1, 0.505]: ≈ 0.04/0.405 near the droplet and
    // 0.005/0.405 below the water's top: both present, nothing in between.
    assert!(near > 100 && far > 5, "{near} {far}");
}

#[test]
fn water_at_rest_never_seeds_at_full_criterion() {
    let p = SeedParams {
        rate: 1.0e6,
        max_gap: 1e6,
        ..SeedParams::default()
    };
    let ctx = SeedContext::new(&p, &grid(4, 4), 0.01, 9.81, 1, 0, 0.01).unwrap();
    let mut c = column(&[0.1, 0.2], &[1.0, 1.0]);
    c.velocity = [Vec3::ZERO; MAX_LAYERS];
    for slot in 0..1000 {
        assert_eq!(seed_slot(&ctx, 5, &c, slot).0, None);
    }
    // The same column moving at 3 √(g·d_p) seeds in every slot.
    c.velocity = [Vec3::new(1.0, 0.0, 0.0); MAX_LAYERS];
    assert!((0..100).all(|s| seed_slot(&ctx, 5, &c, s).0.is_some()));
}

#[test]
fn zero_criterion_never_seeds() {
    let p = SeedParams {
        rate: 1.0e6, // every slot would saturate if the criterion were positive
        ..SeedParams::default()
    };
    let ctx = SeedContext::new(&p, &grid(4, 4), 0.01, 9.81, 1, 0, 0.01).unwrap();
    let c = column(&[0.1, 0.2], &[0.0, 0.0]);
    for slot in 0..1000 {
        assert_eq!(seed_slot(&ctx, 5, &c, slot).0, None);
    }
}

#[test]
fn candidate_lies_in_the_footprint_and_the_column() {
    let p = SeedParams {
        rate: 1.0e6,
        speed_max: 0.0, // no kinetic gate and no air gap: every slot saturates
        max_gap: 1e6,
        ..SeedParams::default()
    };
    let g = grid(4, 3);
    let ctx = SeedContext::new(&p, &g, 0.01, 9.81, 3, 7, 0.01).unwrap();
    let c = column(&[0.1, 0.3], &[1.0, 1.0]);
    let node = 4 + 2; // pixel (2, 1) of a 4-wide grid
    for slot in 0..200 {
        let (cand, sat) = seed_slot(&ctx, node, &c, slot);
        let cand = cand.expect("saturated slots always pass");
        assert!(sat);
        let x = cand.position;
        assert!(
            (0.02..=0.03).contains(&x.x) && (0.01..=0.02).contains(&x.z),
            "{x}"
        );
        // depth ∈ [0.1, 0.3 + 0.5·d_p] → y ∈ [0.695, 0.9]
        assert!((0.695 - 1e-6..=0.9 + 1e-6).contains(&x.y), "{x}");
        let j = cand.velocity - cand.fluid_velocity;
        assert!(j.abs().max_element() <= ctx.jitter, "{j}");
    }
}

#[test]
fn context_scales_are_invariant_under_froude_scaling() {
    // 4× the lengths and 2× the step: the same p_unit; lifetimes and jitter ×2.
    let p = SeedParams::default();
    let a = SeedContext::new(&p, &grid(2, 2), 0.01, 9.81, 0, 0, 0.002).unwrap();
    let g4 = ProjectedGrid {
        pixel_size: 0.04,
        ..grid(2, 2)
    };
    let b = SeedContext::new(&p, &g4, 0.04, 9.81, 0, 0, 0.004).unwrap();
    assert_eq!(a.p_unit, b.p_unit);
    assert_eq!(2.0 * a.jitter, b.jitter);
    assert_eq!(a.lifetime_per_speed, b.lifetime_per_speed);
    let dt = p.max_invariant_dt(0.01, 9.81);
    let c = SeedContext::new(&p, &grid(1, 1), 0.01, 9.81, 0, 0, dt).unwrap();
    assert!((c.p_unit * c.max_emission_scale - 1.0).abs() < 1e-6);
}

#[test]
fn for_scene_sets_the_gate_length_and_the_node_weight_of_the_scene() {
    let p = SeedParams::default()
        .for_scene(0.005, 0.01, 1.5, 0.75)
        .unwrap();
    assert_eq!(p.speed_length, crate::params::speed_length(1.5));
    assert_eq!(
        p.node_weight,
        crate::params::node_weight(0.005, 0.01, 1.5, 0.75).unwrap()
    );
    assert_eq!(p.rate, SeedParams::default().rate);
    assert!(SeedParams::default()
        .for_scene(0.005, 0.0, 1.5, 0.75)
        .is_err());
}

#[test]
fn the_node_weight_multiplies_the_acceptance_and_shortens_the_invariant_step() {
    let one = SeedParams::default();
    let w = SeedParams {
        node_weight: 2.5,
        ..one
    };
    let a = SeedContext::new(&one, &grid(2, 2), 0.01, 9.81, 0, 0, 0.002).unwrap();
    let b = SeedContext::new(&w, &grid(2, 2), 0.01, 9.81, 0, 0, 0.002).unwrap();
    assert!((b.p_unit / a.p_unit - 2.5).abs() < 1e-6);
    let (da, db) = (
        one.max_invariant_dt(0.01, 9.81),
        w.max_invariant_dt(0.01, 9.81),
    );
    assert!((da / db - 2.5).abs() < 1e-5);
    // At the shorter bound a slot of full criterion just reaches 1.
    let c = SeedContext::new(&w, &grid(1, 1), 0.01, 9.81, 0, 0, db).unwrap();
    assert!((c.p_unit * c.max_emission_scale - 1.0).abs() < 1e-6);
    // Weight 0 emits nothing and never saturates.
    let off = SeedParams {
        node_weight: 0.0,
        ..one
    };
    assert_eq!(off.max_invariant_dt(0.01, 9.81), f32::INFINITY);
    let z = SeedContext::new(&off, &grid(1, 1), 0.01, 9.81, 0, 0, 1.0).unwrap();
    assert_eq!(z.p_unit, 0.0);
}

#[test]
fn parameters_are_validated() {
    let bad = [
        SeedParams {
            y_min: 1.0,
            ..SeedParams::default()
        },
        SeedParams {
            rate: f32::NAN,
            ..SeedParams::default()
        },
        SeedParams {
            emission_scale: [1.0, -1.0, 1.0],
            ..SeedParams::default()
        },
        SeedParams {
            node_weight: f32::INFINITY,
            ..SeedParams::default()
        },
        SeedParams {
            node_weight: -0.5,
            ..SeedParams::default()
        },
    ];
    for p in bad {
        assert!(SeedContext::new(&p, &grid(1, 1), 0.01, 9.81, 0, 0, 0.01).is_err());
    }
    let p = SeedParams::default();
    assert!(SeedContext::new(&p, &grid(1, 1), 0.01, 9.81, 0, 0, -1.0).is_err());
    assert!(SeedContext::new(&p, &grid(1, 1), 0.0, 9.81, 0, 0, 0.01).is_err());
}
