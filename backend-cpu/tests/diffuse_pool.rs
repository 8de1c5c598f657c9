//! The pool never overflows and compacts in order; seeded runs repeat bit for bit (and
//! with any thread count, and through the kernel trait); degenerate scenes do not panic;
//! the PLY output is the documented format.

mod diffuse_common;
use diffuse_common::*;
use glam::Vec3;
use spindrift_core::particles::ParticleStages;
use spindrift_core::seeding::{SeedContext, SeedLayer};
use spindrift_core::Error as _;
use spindrift_core::ErrorKind;
use spindrift_cpu::diffuse::*;
use spindrift_cpu::CpuBackend;

fn saturating_config(n_seed: u32, n_max: usize) -> DiffuseConfig {
    DiffuseConfig {
        seed: 3,
        seeding: SeedParams {
            n_seed,
            rate: 1.0e6,    // every slot of every emitting node accepts
            speed_max: 0.0, // pool mechanics: no kinetic gate
            ..SeedParams::default()
        },
        n_max,
        ..DiffuseConfig::default()
    }
}

#[test]
fn full_pool_drops_and_counts_seeds_and_never_grows() {
    let (w, h) = (16, 16);
    let n = (w * h) as usize;
    let layer = Layer::new(n, 0.2, |_| 1.0, |_| Vec3::new(0.3, 0.0, 0.0));
    let mut sys = DiffuseSystem::new(saturating_config(2, 10), geometry(1.0, w, h)).unwrap();
    let cap = sys.capacity();
    assert_eq!(cap, 2 * n + 10);
    let st = step(&mut sys, &[], &[], &[layer.view()], 0.004);
    assert_eq!((st.seeded, st.dropped_seeds), (2 * n as u32, 0));
    // Only the n_max slots are left: 10 fit, the rest is dropped and counted.
    let st = step(&mut sys, &[], &[], &[layer.view()], 0.004);
    assert_eq!((st.seeded, st.dropped_seeds), (10, 2 * n as u32 - 10));
    assert_eq!(sys.len(), cap);
    for _ in 0..5 {
        let st = step(&mut sys, &[], &[], &[layer.view()], 0.004);
        assert_eq!((st.seeded, st.dropped_seeds), (0, 2 * n as u32));
        assert_eq!((sys.len(), sys.capacity()), (cap, cap));
    }
    // Hand insertion obeys the same bound.
    let extra = vec![sys.particles()[0]; 5];
    assert_eq!(sys.insert(&extra), 5);
    assert_eq!(sys.len(), cap);
}

#[test]
fn compaction_is_stable() {
    let mut pool = DiffusePool::with_capacity(1000).unwrap();
    let parts: Vec<DiffuseParticle> = (0..1000)
        .map(|i| {
            let life = if i % 3 == 0 {
                0.0
            } else if i % 7 == 0 {
                -1.0
            } else {
                1.0
            };
            DiffuseParticle::new(Vec3::new(i as f32, 0.0, 0.0), Vec3::ZERO, life, Class::Foam)
        })
        .collect();
    assert_eq!(pool.append(&parts), (1000, 0));
    let removed = pool.compact();
    let expect: Vec<f32> = (0..1000)
        .filter(|i| i % 3 != 0 && i % 7 != 0)
        .map(|i| i as f32)
        .collect();
    assert_eq!(removed, 1000 - expect.len());
    let got: Vec<f32> = pool.as_slice().iter().map(|p| p.position[0]).collect();
    assert_eq!(got, expect);
    // NaN lifetimes are dead too.
    let mut pool = DiffusePool::with_capacity(2).unwrap();
    let p = DiffuseParticle::new(Vec3::ZERO, Vec3::ZERO, f32::NAN, Class::Foam);
    pool.append(&[p, DiffuseParticle { lifetime: 1.0, ..p }]);
    assert_eq!(pool.compact(), 1);
}

#[test]
fn expired_foam_is_removed_in_order_by_the_step() {
    let (xs, vs) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.15, 0.5), Vec3::ZERO);
    let mut sys = DiffuseSystem::new(DiffuseConfig::default(), geometry(1.0, 64, 32)).unwrap();
    // Foam-class particles at the slab's surface with lifetimes 1..=20 steps.
    let dt = 0.01;
    let parts: Vec<DiffuseParticle> = (0..20)
        .map(|i| {
            let x = Vec3::new(0.1 + 0.04 * i as f32, 0.15, 0.25);
            DiffuseParticle::new(x, Vec3::ZERO, (i as f32 + 0.5) * dt, Class::Foam)
        })
        .collect();
    sys.insert(&parts);
    for k in 0..20 {
        let st = step(&mut sys, &xs, &vs, &[], dt);
        assert_eq!(st.counts.foam as usize, 19 - k, "step {k}");
        assert_eq!(st.removed, 1);
        // The survivors are the longer-lived ones, still in their order.
        let xs_left: Vec<f32> = sys.particles().iter().map(|p| p.position[0]).collect();
        assert!(xs_left.windows(2).all(|w| w[0] < w[1]));
        // Their ids are those of the inserted particles that live longest, in order, and
        // they are k + 1 steps old.
        let ids: Vec<u32> = (k as u32 + 1..20).collect();
        assert_eq!(sys.tags().ids(), &ids[..], "step {k}");
        for a in sys.tags().ages() {
            assert!((a - (k + 1) as f32 * dt).abs() < 1e-6, "step {k}: age {a}");
        }
    }
}

/// Over a seeded run with a solid: ids stay unique and in pool order (births at the back,
/// a stable compaction), a survivor keeps its id (it moved by at most its speed times the
/// step) and ages by the step, births get ids never used before, and the tags repeat.
#[test]
fn ids_and_ages_follow_the_particles() {
    let (w, h) = (64, 32);
    let n = (w * h) as usize;
    let (xs, _) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.15, 0.5), Vec3::ZERO);
    let vs: Vec<Vec3> = xs
        .iter()
        .map(|x| Vec3::new(0.4, (x.x * 20.0).sin() * 0.3, 0.1))
        .collect();
    let l0 = Layer::new(
        n,
        0.35,
        |i| rnd(8, i as u32, 0),
        |i| Vec3::new(0.4, rnd(9, i as u32, 0), 0.0),
    );
    let cfg = DiffuseConfig {
        seed: 5,
        n_max: 3000,
        seeding: SeedParams {
            rate: 6.0,
            speed_max: 0.0,
            // Foam that dies within a few steps: compaction at work.
            lifetime_scale: [1.0, 0.2, 1.0],
            ..SeedParams::default()
        },
        ..DiffuseConfig::default()
    };
    let run = || {
        let mut sys = DiffuseSystem::new(cfg, geometry(1.0, w, h)).unwrap();
        let mut frames = Vec::new();
        let mut removed = 0;
        for k in 0..25 {
            let dt = 0.002 + 0.001 * (k % 3) as f32;
            let st = sys
                .step(&StepInput {
                    fluid_positions: &xs,
                    fluid_velocities: &vs,
                    layers: &[l0.view()],
                    dt,
                    collider: &NoSolids,
                })
                .unwrap();
            removed += st.removed;
            let t = sys.tags();
            assert_eq!(t.len(), sys.len());
            frames.push((dt, sys.particles().to_vec(), t.clone()));
        }
        assert!(
            removed > 0,
            "nothing died: the test would not see compaction"
        );
        frames
    };
    let frames = run();
    assert!(frames == run(), "tags differ between two runs");
    for w in frames.windows(2) {
        let ((_, pa, ta), (dt, pb, tb)) = (&w[0], &w[1]);
        assert!(
            tb.ids().windows(2).all(|i| i[0] < i[1]),
            "ids not increasing"
        );
        let before: std::collections::HashMap<u32, (usize, f32)> = ta
            .ids()
            .iter()
            .zip(ta.ages())
            .enumerate()
            .map(|(i, (&id, &a))| (id, (i, a)))
            .collect();
        let mut born = 0;
        for (j, (&id, &age)) in tb.ids().iter().zip(tb.ages()).enumerate() {
            match before.get(&id) {
                Some(&(i, a)) => {
                    assert_eq!(age, a + dt, "id {id}");
                    let v = pa[i].vel().length().max(pb[j].vel().length());
                    let d = pa[i].pos().distance(pb[j].pos());
                    assert!(d <= 2.0 * v * dt + 1e-6, "id {id} jumped {d}");
                }
                None => {
                    assert!(id >= ta.next_id(), "id {id} reused");
                    assert_eq!(age, *dt);
                    born += 1;
                }
            }
        }
        assert!(tb.next_id() - ta.next_id() >= born);
    }
}

fn scripted_run(threads: usize, seed: u32) -> Vec<Vec<[u32; 8]>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let (w, h) = (64, 32);
        let n = (w * h) as usize;
        let (xs, _) = lattice(Vec3::ZERO, Vec3::new(1.0, 0.15, 0.5), Vec3::ZERO);
        let vs: Vec<Vec3> = xs
            .iter()
            .map(|x| Vec3::new(0.4, (x.x * 20.0).sin() * 0.3, 0.1))
            .collect();
        let l0 = Layer::new(
            n,
            0.35,
            |i| rnd(8, i as u32, 0),
            |i| Vec3::new(0.4, rnd(9, i as u32, 0), 0.0),
        );
        let l1 = Layer::new(n, 0.35 + 3.0 * DP, |i| rnd(8, i as u32, 1), |_| Vec3::X);
        let cfg = DiffuseConfig {
            seed,
            n_max: 3000,
            seeding: SeedParams {
                rate: 6.0,
                speed_max: 0.0, // pool mechanics: no kinetic gate
                ..SeedParams::default()
            },
            ..DiffuseConfig::default()
        };
        let mut sys = DiffuseSystem::new(cfg, geometry(1.0, w, h)).unwrap();
        let ball = SphereCollider {
            center: Vec3::new(0.5, 0.15, 0.25),
            radius: 0.05,
            velocity: Vec3::new(0.0, 0.5, 0.0),
        };
        let mut frames = Vec::new();
        for k in 0..30 {
            let st = sys
                .step(&StepInput {
                    fluid_positions: &xs,
                    fluid_velocities: &vs,
                    layers: &[l0.view(), l1.view()],
                    dt: 0.002 + 0.001 * (k % 3) as f32,
                    collider: &ball,
                })
                .unwrap();
            assert!(st.seeded + st.dropped_seeds > 0);
            frames.push(words(&sys));
        }
        frames
    })
}

#[test]
fn seeded_runs_are_bit_identical_for_any_thread_count() {
    let a = scripted_run(2, 42);
    let b = scripted_run(2, 42);
    let c = scripted_run(1, 42);
    assert!(a.last().unwrap().len() > 1000);
    assert!(a == b, "two runs differ");
    assert!(a == c, "1 thread differs from 2");
    // A different seed gives a different run (so the comparison can fail).
    assert!(a != scripted_run(2, 43));
}

#[test]
fn trait_path_matches_the_system_path() {
    let (w, h) = (48, 32);
    let n = (w * h) as usize;
    let (xs, vs) = lattice(
        Vec3::ZERO,
        Vec3::new(0.75, 0.15, 0.5),
        Vec3::new(0.2, 0.0, 0.0),
    );
    let l0 = Layer::new(
        n,
        0.35,
        |i| rnd(5, i as u32, 0),
        |_| Vec3::new(0.2, 0.5, 0.0),
    );
    let cfg = DiffuseConfig {
        seed: 9,
        seeding: SeedParams {
            rate: 8.0,
            speed_max: 0.0, // pool mechanics: no kinetic gate
            ..SeedParams::default()
        },
        ..DiffuseConfig::default()
    };
    let geo = geometry(1.0, w, h);
    let mut sys = DiffuseSystem::new(cfg, geo).unwrap();
    let b = CpuBackend::new();
    let mut pool = b.alloc_pool(sys.capacity()).unwrap();
    let mut grid = b
        .alloc_fluid_grid(&geo.domain, sys.classify_params().radius)
        .unwrap();
    let flat = |v: &[Vec3]| v.iter().flat_map(|x| x.to_array()).collect::<Vec<f32>>();
    let (fx, fv) = (flat(&xs), flat(&vs));
    let layer = SeedLayer {
        depth_world: &l0.depth,
        velocity: &l0.vel,
        y: &l0.y,
    };
    let mut samples = Vec::new();
    for k in 0..10u32 {
        let dt = 0.004;
        step(&mut sys, &xs, &vs, &[l0.view()], dt);
        b.bin_fluid(&fx, &fv, &mut grid).unwrap();
        let ctx = SeedContext::new(
            &cfg.seeding,
            &geo.grid,
            geo.particle_diameter,
            9.81,
            cfg.seed,
            k,
            dt,
        )
        .unwrap();
        b.seed(&ctx, &[layer], &grid, sys.classify_params(), &mut pool)
            .unwrap();
        samples.resize(4 * b.pool_len(&pool), 0.0);
        b.classify(&grid, sys.classify_params(), &mut pool, &mut samples)
            .unwrap();
        b.advect(sys.advect_params(), dt, &samples, &NoSolids, &mut pool)
            .unwrap();
        b.compact(&mut pool).unwrap();
        let mut host = vec![DiffuseParticle::default(); b.pool_len(&pool)];
        b.download_pool(&pool, &mut host).unwrap();
        let w2: Vec<[u32; 8]> = host.iter().map(|p| p.to_words()).collect();
        assert_eq!(words(&sys), w2, "step {k}");
    }
    assert!(sys.len() > 100);
}

#[test]
fn empty_and_degenerate_scenes_do_not_panic() {
    let (w, h) = (16, 16);
    let n = (w * h) as usize;
    // No fluid particles, no layers.
    let mut sys = DiffuseSystem::new(DiffuseConfig::default(), geometry(1.0, w, h)).unwrap();
    let st = step(&mut sys, &[], &[], &[], 0.004);
    assert_eq!((st.seeded, st.counts.total()), (0, 0));
    // No fluid particles but a criterion everywhere: seeds are spray; a full pool keeps going.
    let layer = Layer::new(n, 0.2, |_| 1.0, |_| Vec3::X);
    let mut sys = DiffuseSystem::new(saturating_config(4, 0), geometry(1.0, w, h)).unwrap();
    for _ in 0..3 {
        let st = step(&mut sys, &[], &[], &[layer.view()], 0.004);
        assert_eq!(st.counts.spray as usize, sys.len());
    }
    // An empty projected grid.
    let mut g0 = geometry(1.0, w, h);
    g0.grid.dims = spindrift_core::Dims::new(0, 0);
    let mut sys = DiffuseSystem::new(DiffuseConfig::default(), g0).unwrap();
    assert_eq!(step(&mut sys, &[], &[], &[], 0.004).seeded, 0);
    // Non-finite input: NaN fluid positions and velocities, NaN criteria and depths.
    let (xs, mut vs) = lattice(Vec3::ZERO, Vec3::new(0.25, 0.1, 0.25), Vec3::X);
    let mut xs = xs;
    xs[3] = Vec3::NAN;
    vs[5] = Vec3::new(f32::INFINITY, 0.0, f32::NAN);
    let mut bad = Layer::new(
        n,
        0.4,
        |i| if i % 2 == 0 { f32::NAN } else { 1.0 },
        |_| Vec3::NAN,
    );
    bad.depth[7] = f32::NAN;
    let mut sys = DiffuseSystem::new(DiffuseConfig::default(), geometry(1.0, w, h)).unwrap();
    for _ in 0..5 {
        step(&mut sys, &xs, &vs, &[bad.view()], 0.004);
    }
    let dom = sys.geometry().domain;
    assert!(sys
        .particles()
        .iter()
        .all(|p| dom.contains(p.pos()) && p.vel().is_finite()));
}

#[test]
fn bad_input_is_a_typed_error() {
    let mut sys = DiffuseSystem::new(DiffuseConfig::default(), geometry(1.0, 8, 8)).unwrap();
    let l = Layer::new(63, 0.2, |_| 1.0, |_| Vec3::X);
    let xs = [Vec3::ZERO; 3];
    let e = sys
        .step(&StepInput {
            fluid_positions: &xs,
            fluid_velocities: &xs[..2],
            layers: &[],
            dt: 0.01,
            collider: &NoSolids,
        })
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Shape);
    let e = sys
        .step(&StepInput {
            fluid_positions: &xs,
            fluid_velocities: &xs,
            layers: &[l.view()],
            dt: 0.01,
            collider: &NoSolids,
        })
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Shape);
    let e = sys
        .step(&StepInput {
            fluid_positions: &xs,
            fluid_velocities: &xs,
            layers: &[],
            dt: f32::NAN,
            collider: &NoSolids,
        })
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let bad = DiffuseConfig {
        drag: DragModel::PerStep { k_d: 2.5 },
        ..DiffuseConfig::default()
    };
    assert!(DiffuseSystem::new(bad, geometry(1.0, 8, 8)).is_err());
    let mut g = geometry(1.0, 8, 8);
    g.particle_diameter = 0.0;
    assert!(DiffuseSystem::new(DiffuseConfig::default(), g).is_err());
}

#[test]
fn ply_has_the_documented_layout() {
    let parts = [
        DiffuseParticle::new(
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(-1.0, 0.5, 0.25),
            7.5,
            Class::Bubble,
        ),
        DiffuseParticle::new(Vec3::new(0.1, 0.2, 0.3), Vec3::ZERO, 0.125, Class::Foam),
    ];
    let mut out = Vec::new();
    let mut tags = DiffuseTags::default();
    tags.born(2);
    tags.age(0.5);
    let opt = PlyOptions {
        pscale: [0.1, 0.2, 0.3],
        z_up: false,
    };
    write_ply(&mut out, &parts, &tags, &opt).unwrap();
    let head_end = out.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let head = std::str::from_utf8(&out[..head_end]).unwrap();
    assert!(head.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(head.contains("element vertex 2\n"));
    let props: Vec<&str> = head.lines().filter(|l| l.starts_with("property")).collect();
    assert_eq!(
        props,
        [
            "property float x",
            "property float y",
            "property float z",
            "property float vx",
            "property float vy",
            "property float vz",
            "property uchar class",
            "property float lifetime",
            "property uint id",
            "property float age",
            "property float pscale"
        ]
    );
    let body = &out[head_end..];
    assert_eq!(body.len(), 2 * PLY_VERTEX_BYTES);
    let f = |o: usize| f32::from_le_bytes(body[o..o + 4].try_into().unwrap());
    assert_eq!(
        [f(0), f(4), f(8), f(12), f(16), f(20)],
        [1.0, 2.0, 3.0, -1.0, 0.5, 0.25]
    );
    assert_eq!(body[24], 2);
    assert_eq!(f(25), 7.5);
    let u = |o: usize| u32::from_le_bytes(body[o..o + 4].try_into().unwrap());
    assert_eq!((u(29), f(33), f(37)), (0, 0.5, 0.3));
    let r = PLY_VERTEX_BYTES;
    assert_eq!(body[r + 24], 1);
    assert_eq!(f(r + 25), 0.125);
    assert_eq!((u(r + 29), f(r + 33), f(r + 37)), (1, 0.5, 0.2));
    // Z-up: (x, y, z) → (x, −z, y), velocities alike; the other columns unchanged.
    let mut zup = Vec::new();
    write_ply(&mut zup, &parts, &tags, &PlyOptions { z_up: true, ..opt }).unwrap();
    let body = &zup[head_end..];
    let f = |o: usize| f32::from_le_bytes(body[o..o + 4].try_into().unwrap());
    assert_eq!(
        [f(0), f(4), f(8), f(12), f(16), f(20)],
        [1.0, -3.0, 2.0, -1.0, -0.25, 0.5]
    );
    assert_eq!(&body[24..r], &out[head_end + 24..head_end + r]);
    assert_eq!(ply_file_name(7), "diffuse_0007.ply");
}
