//! The conformance suite on the wgpu backend, against the float64 reference and the CPU
//! backend. Under `CI=true` a missing adapter fails; elsewhere each test prints
//! `SKIP: no GPU adapter (…)` and returns.
#![cfg(feature = "wgpu")]

use spindrift_core::traits::Backend;

spindrift_conformance::conformance_tests!(
    spindrift_conformance::wgpu_or_skip(),
    Some(spindrift_conformance::cpu())
);

#[test]
fn adapter_name_is_reported() {
    let Some(g) = spindrift_conformance::wgpu_or_skip() else {
        return;
    };
    let info = g.adapter_info();
    eprintln!(
        "adapter: {} ({:?}, {})",
        info.name, info.device_type, info.driver_info
    );
    assert!(!g.name().trim().is_empty(), "the adapter has no name");
}

#[test]
fn seeding_matches_reference() {
    let _serial = spindrift_conformance::serial();
    let Some(g) = spindrift_conformance::wgpu_or_skip() else {
        return;
    };
    spindrift_conformance::check(spindrift_conformance::seeding::seeding_wgpu(g));
}

/// The one-pass no-solid advection gives the trait path's records (with `NoSolids`) bit
/// for bit, and the same killed count.
#[test]
fn advect_without_solids_matches_the_trait_path() {
    use spindrift_conformance::particles::{particle_cases, run_advect, run_classify, PoolAccess};
    use spindrift_core::particles::{DiffuseParticle, ParticleStages};
    let _serial = spindrift_conformance::serial();
    let Some(g) = spindrift_conformance::wgpu_or_skip() else {
        return;
    };
    for c in particle_cases().into_iter().filter(|c| c.sphere.is_none()) {
        let input = run_classify(g, &c).unwrap();
        let (want, want_killed) = run_advect(g, &c, &input.particles, &input.samples).unwrap();
        let mut pool = g.alloc_pool(input.particles.len()).unwrap();
        g.put(&mut pool, &input.particles).unwrap();
        let mut s = g.alloc(input.samples.len()).unwrap();
        g.upload(&mut s, &input.samples).unwrap();
        let killed = g
            .advect_without_solids(&c.advect, c.dt, &s, &mut pool)
            .unwrap();
        let mut got = vec![DiffuseParticle::default(); want.len()];
        g.download_pool(&pool, &mut got).unwrap();
        assert_eq!(killed, want_killed, "{}", c.name);
        for (i, (a, b)) in got.iter().zip(&want).enumerate() {
            assert_eq!(a.to_words(), b.to_words(), "{} particle {i}", c.name);
        }
    }
}

/// A pool seeded by steps of different grid sizes (its scratch reused, grown and shrunk)
/// ends with the CPU's particles.
#[test]
fn seeding_reuses_its_scratch_across_grid_sizes() {
    use spindrift_conformance::particles::seed_step;
    use spindrift_core::particles::{DiffuseParticle, ParticleStages};
    let _serial = spindrift_conformance::serial();
    let Some(g) = spindrift_conformance::wgpu_or_skip() else {
        return;
    };
    let cpu = spindrift_conformance::cpu();
    let mut cases = spindrift_conformance::seeding::seed_cases();
    cases.sort_by_key(|c| std::cmp::Reverse(c.slots()));
    let (big, small) = (&cases[0], &cases[cases.len() - 1]);
    assert!(big.slots() > small.slots());
    let order = [big, small, big];
    let mut gp = g.alloc_pool(200_000).unwrap();
    let mut cp = cpu.alloc_pool(200_000).unwrap();
    for c in order {
        let (a, b) = (
            seed_step(g, c, &mut gp).unwrap(),
            seed_step(cpu, c, &mut cp).unwrap(),
        );
        assert_eq!(a, b, "{}", c.name);
    }
    let n = cpu.pool_len(&cp);
    assert_eq!(g.pool_len(&gp), n);
    let (mut x, mut y) = (
        vec![DiffuseParticle::default(); n],
        vec![DiffuseParticle::default(); n],
    );
    g.download_pool(&gp, &mut x).unwrap();
    cpu.download_pool(&cp, &mut y).unwrap();
    assert!(x.iter().zip(&y).all(|(a, b)| a.to_words() == b.to_words()));
}
