//! Seeding: still water emits nothing, the emitted amount depends neither on the step size
//! nor on the scene's size, per-class emission scales and saturation behave as documented.

mod diffuse_common;
use diffuse_common::*;
use glam::Vec3;
use spindrift_core::seeding::{emission_ramp, time_scale};
use spindrift_cpu::diffuse::*;

fn config(rate: f32, lifetime: f32) -> DiffuseConfig {
    DiffuseConfig {
        seed: 7,
        seeding: SeedParams {
            rate,
            lifetime_scale: [lifetime; 3],
            // The emission law alone (the kinetic gate has its own tests in the core).
            speed_max: 0.0,
            ..SeedParams::default()
        },
        n_max: 1000,
        ..DiffuseConfig::default()
    }
}

#[test]
fn zero_criterion_emits_nothing() {
    let (w, h) = (64, 32);
    let (xs, vs) = lattice(
        Vec3::ZERO,
        Vec3::new(1.0, 0.15, 0.5),
        Vec3::new(0.5, 0.0, 0.0),
    );
    let n = (w * h) as usize;
    // Two layers at rest with y = 0, and y exactly at the threshold y_min: nothing.
    for y0 in [0.0, SeedParams::default().y_min] {
        let l0 = Layer::new(n, 0.35, |_| y0, |_| Vec3::new(0.5, 0.0, 0.0));
        let l1 = Layer::new(n, 0.35 + 3.0 * DP, |_| y0, |_| Vec3::new(0.5, 0.0, 0.0));
        let mut sys = DiffuseSystem::new(config(1.0e4, 10.0), geometry(1.0, w, h)).unwrap();
        for _ in 0..20 {
            let st = step(&mut sys, &xs, &vs, &[l0.view(), l1.view()], 0.004);
            assert_eq!((st.seeded, st.saturated_slots), (0, 0));
        }
        assert!(sys.is_empty());
    }
    // The same scene with a little criterion does emit (so the test can fail).
    let l0 = Layer::new(n, 0.35, |i| if i == 100 { 0.5 } else { 0.0 }, |_| Vec3::X);
    let mut sys = DiffuseSystem::new(config(1.0e4, 10.0), geometry(1.0, w, h)).unwrap();
    assert!(step(&mut sys, &xs, &vs, &[l0.view()], 0.004).seeded > 0);
}

/// Seeds emitted over `steps` steps of `dt` (lifetime scale 0: seeds are removed again at
/// once, so the pool never fills), per step.
fn emitted(s: f32, sv: f32, dt: f32, steps: usize, layer: &Layer, w: u32, h: u32) -> Vec<u32> {
    let layer = layer.scaled(s, sv);
    let mut sys = DiffuseSystem::new(config(2.0, 0.0), geometry(s, w, h)).unwrap();
    (0..steps)
        .map(|_| {
            let st = step(&mut sys, &[], &[], &[layer.view()], dt);
            assert_eq!(st.saturated_slots, 0);
            assert!(sys.is_empty());
            st.seeded
        })
        .collect()
}

/// E[N] and Var[N] of the seeds of `steps` steps of `dt`: every slot is a Bernoulli trial
/// with p = rate·ρ(y)·(dt/τ)/n_seed (one layer: ρ is constant along the column).
fn expectation(ys: &[f32], dt: f32, steps: usize) -> (f64, f64) {
    let p0 = SeedParams::default();
    let tau = time_scale(DP, 9.81) as f64;
    let n_seed = p0.n_seed as f64;
    let (mut e, mut v) = (0.0, 0.0);
    for &y in ys {
        let p = 2.0 * emission_ramp(y, p0.y_min) as f64 * (dt as f64 / tau) / n_seed;
        e += n_seed * p;
        v += n_seed * p * (1.0 - p);
    }
    (e * steps as f64, v * steps as f64)
}

#[test]
fn emitted_amount_is_independent_of_the_step_size() {
    // 16384 nodes with criteria spread over [0, 1); T = 8τ in 16 steps and in 64 steps.
    let (w, h) = (128, 128);
    let n = (w * h) as usize;
    let layer = Layer::new(
        n,
        0.1,
        |i| rnd(1, i as u32, 0),
        |_| Vec3::new(1.0, 0.0, 0.0),
    );
    let tau = time_scale(DP, 9.81);
    let t = 8.0 * tau;
    let (na, nb) = (16, 64);
    let a: u64 = emitted(1.0, 1.0, t / na as f32, na, &layer, w, h)
        .iter()
        .map(|&c| c as u64)
        .sum();
    let b: u64 = emitted(1.0, 1.0, t / nb as f32, nb, &layer, w, h)
        .iter()
        .map(|&c| c as u64)
        .sum();
    let (ea, va) = expectation(&layer.y, t / na as f32, na);
    let (eb, vb) = expectation(&layer.y, t / nb as f32, nb);
    println!(
        "dt: {a} seeds (E {ea:.0} ± {:.0}); dt/4: {b} seeds (E {eb:.0} ± {:.0})",
        va.sqrt(),
        vb.sqrt()
    );
    // The expectations agree to rounding; the counts are sums of independent Bernoulli
    // trials, so each lies within 5σ of it (a false failure has probability ~6e-7) and
    // their difference within 5·√(σa² + σb²). 5σ is ≈ 1.5% of the count here, while a rate
    // per step instead of per time would give 4× the seeds with dt/4.
    assert!((ea - eb).abs() < 1e-3 * ea, "{ea} {eb}");
    assert!((a as f64 - ea).abs() < 5.0 * va.sqrt(), "dt: {a} vs {ea}");
    assert!((b as f64 - eb).abs() < 5.0 * vb.sqrt(), "dt/4: {b} vs {eb}");
    assert!(
        (a as f64 - b as f64).abs() < 5.0 * (va + vb).sqrt(),
        "{a} vs {b}"
    );
}

#[test]
fn emitted_amount_is_independent_of_the_scene_size_at_equal_dimensionless_time() {
    // The same 64×64-node setup at 1×, 4× and 3× the length: steps of equal dimensionless
    // length dt·√(g/L) (dt ×√s), velocities ×√s (Froude), the same number of steps.
    let (w, h) = (64, 64);
    let n = (w * h) as usize;
    let layer = Layer::new(
        n,
        0.1,
        |i| rnd(2, i as u32, 0),
        |i| Vec3::new(1.0, rnd(3, i as u32, 0), 0.0),
    );
    let dt = 0.25 * time_scale(DP, 9.81);
    let a = emitted(1.0, 1.0, dt, 40, &layer, w, h);
    let b = emitted(4.0, 2.0, 2.0 * dt, 40, &layer, w, h);
    // Scaling by 4 is exact in binary floating point and dt/τ is then bit-identical, so
    // every slot draws the same numbers against the same probability: equal per step.
    assert_eq!(a, b);
    let total: u32 = a.iter().sum();
    assert!(total > 10_000, "{total}");
    // A factor 3 rounds differently at the ulp level: only the rare slot whose uniform
    // lies within an ulp of its probability may flip.
    let c: u32 = emitted(3.0, 3f32.sqrt(), 3f32.sqrt() * dt, 40, &layer, w, h)
        .iter()
        .sum();
    assert!(
        (c as f64 - total as f64).abs() <= 1e-3 * total as f64,
        "{c} vs {total}"
    );
}

#[test]
fn whole_state_is_scale_invariant() {
    // Fluid, seeding, classification, advection and walls at 1× and 4×: every particle of
    // the 4× run is the 1× particle with positions ×4, velocities and lifetimes ×2 (all
    // exact: powers of two), the same class and the same order.
    let (w, h) = (64, 32);
    let n = (w * h) as usize;
    let run = |s: f32| {
        let sv = s.sqrt();
        let (xs, _) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.15, 0.5), Vec3::ZERO);
        let xs: Vec<Vec3> = xs.iter().map(|x| *x * s).collect();
        let vs: Vec<Vec3> = xs
            .iter()
            .map(|x| Vec3::new(0.5, 0.2 * (x.x / s * 9.0).sin(), 0.0) * sv)
            .collect();
        let blob = |i: usize| {
            let (x, z) = ((i % w as usize) as f32, (i / w as usize) as f32);
            if (x - 20.0).powi(2) + (z - 16.0).powi(2) < 64.0 {
                0.9
            } else {
                0.0
            }
        };
        let l0 = Layer::new(n, 0.35, blob, |_| Vec3::new(0.5, 0.8, 0.1)).scaled(s, sv);
        let l1 = Layer::new(n, 0.35 + 4.0 * DP, blob, |_| Vec3::new(0.5, 0.0, 0.0)).scaled(s, sv);
        let mut cfg = config(4.0, 10.0);
        cfg.n_max = 20_000;
        let mut sys = DiffuseSystem::new(cfg, geometry(s, w, h)).unwrap();
        let dt = 0.004 * sv;
        for _ in 0..40 {
            step(&mut sys, &xs, &vs, &[l0.view(), l1.view()], dt);
        }
        sys
    };
    let (a, b) = (run(1.0), run(4.0));
    assert_eq!(a.len(), b.len());
    let c = a.counts();
    println!("{} particles: {c:?}", a.len());
    assert!(c.spray > 0 && c.foam > 0 && c.bubble > 0, "{c:?}");
    for (p, q) in a.particles().iter().zip(b.particles()) {
        assert_eq!(p.class, q.class);
        assert_eq!(p.pos() * 4.0, q.pos());
        assert_eq!(p.vel() * 2.0, q.vel());
        assert_eq!(p.lifetime * 2.0, q.lifetime);
    }
}

#[test]
fn saturation_is_reported_past_the_invariant_step() {
    let (w, h) = (16, 16);
    let n = (w * h) as usize;
    let layer = Layer::new(n, 0.1, |_| 1.0, |_| Vec3::X);
    let mut sys = DiffuseSystem::new(config(2.0, 0.0), geometry(1.0, w, h)).unwrap();
    let dt = sys.max_invariant_dt();
    assert!((dt - 4.0 * sys.tau() / 2.0).abs() < 1e-6);
    let st = step(&mut sys, &[], &[], &[layer.view()], 0.99 * dt);
    assert_eq!(st.saturated_slots, 0);
    let st = step(&mut sys, &[], &[], &[layer.view()], 1.01 * dt);
    assert_eq!(st.saturated_slots, 4 * n as u32);
    // Saturated: every slot emits, n_seed per node and no more.
    assert_eq!(st.seeded, 4 * n as u32);
}

#[test]
fn per_class_emission_scales_thin_each_class() {
    let (w, h) = (64, 32);
    let n = (w * h) as usize;
    // A deep lattice: seeds in the column are bubbles or foam; none without fluid are spray.
    let (xs, vs) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.3, 0.5), Vec3::ZERO);
    let layer = Layer::new(n, 0.2, |i| 0.2 + 0.8 * rnd(4, i as u32, 0), |_| Vec3::X);
    let l1 = Layer::new(n, 0.2 + 6.0 * DP, |_| 1.0, |_| Vec3::X);
    let run = |e: [f32; 3]| {
        let mut cfg = config(4.0, 0.0);
        cfg.seeding.emission_scale = e;
        let mut sys = DiffuseSystem::new(cfg, geometry(1.0, w, h)).unwrap();
        let mut c = ClassCounts::default();
        for _ in 0..20 {
            c = c.merged(
                step(&mut sys, &xs, &vs, &[layer.view(), l1.view()], 0.004).seeded_per_class,
            );
        }
        c
    };
    let full = run([1.0; 3]);
    let half_bubbles = run([1.0, 1.0, 0.5]);
    let no_bubbles = run([1.0, 1.0, 0.0]);
    println!("full {full:?} half {half_bubbles:?} none {no_bubbles:?}");
    assert!(full.bubble > 2000 && full.foam > 200, "{full:?}");
    // The same uniforms decide: the other classes are untouched, bubbles thinned.
    assert_eq!(
        (half_bubbles.spray, half_bubbles.foam),
        (full.spray, full.foam)
    );
    assert_eq!(
        (no_bubbles.spray, no_bubbles.foam, no_bubbles.bubble),
        (full.spray, full.foam, 0)
    );
    let ratio = half_bubbles.bubble as f64 / full.bubble as f64;
    // Binomial thinning of ≥ 2000 seeds: σ(ratio) ≤ 0.5/√2000 ≈ 0.011; 5σ.
    assert!((ratio - 0.5).abs() < 0.056, "{ratio}");
}

#[test]
fn seeds_start_with_the_fluid_velocity_and_a_bounded_disturbance() {
    let (w, h) = (32, 32);
    let n = (w * h) as usize;
    let v = Vec3::new(0.7, -0.2, 0.3);
    let layer = Layer::new(n, 0.3, |_| 1.0, |_| v);
    let mut cfg = config(4.0, 10.0);
    cfg.gravity = Vec3::new(0.0, -9.81, 0.0);
    let mut sys = DiffuseSystem::new(cfg, geometry(1.0, w, h)).unwrap();
    // dt = 0: no simulated time, no seeds.
    let st = step(&mut sys, &[], &[], &[layer.view()], 0.0);
    assert_eq!(st.seeded, 0, "no time, no seeds");
    let mut sys = DiffuseSystem::new(cfg, geometry(1.0, w, h)).unwrap();
    sys.set_step_index(3);
    let dt = 0.01;
    let st = step(&mut sys, &[], &[], &[layer.view()], dt);
    assert!(st.seeded > 100);
    let j = cfg.seeding.jitter * (9.81 * DP).sqrt();
    let g = Vec3::new(0.0, -9.81 * dt, 0.0);
    let mut mean = Vec3::ZERO;
    let dom = sys.geometry().domain;
    let inner = sys
        .particles()
        .iter()
        .filter(|p| p.pos().cmpgt(dom.min).all() && p.pos().cmplt(dom.max).all());
    let mut k = 0;
    for p in inner {
        k += 1;
        // Spray (no fluid): one ballistic step after seeding.
        let dv = p.vel() - g - v;
        assert!(dv.abs().max_element() <= j * 1.0001, "{dv}");
        mean += dv;
        // Lifetime |v_f|·L/g.
        assert!((p.lifetime - v.length() * 10.0 / 9.81).abs() < 1e-6);
    }
    // Those on a wall had their normal velocity removed; enough remain.
    assert!(k > st.seeded as usize / 2, "{k}");
    mean /= k as f32;
    assert!(mean.abs().max_element() < 0.2 * j, "{mean}");
}
