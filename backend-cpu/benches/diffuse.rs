//! The DP stage (seed + classify + advect, with the fluid hash and compaction) for 100k
//! diffuse particles among 250k fluid particles: a random slab of fluid at the density of
//! a FLIP simulation with 8 particles per cell of side 3·d_p, in the dam-break domain with
//! its 288×144 depth buffer and 4 layers. Target on 2 cores: ≤ 15 ms per step.
//!
//! Two orders of the same particles: `random` (fluid and diffuse arrays in random order:
//! every gather misses the cache, the worst case) and `coherent` (both arrays sorted by
//! position, as FLIP seeding per cell and the diffuse pool's node-order seeding leave
//! them).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use glam::Vec3;
use spindrift_core::diffuse::Class;
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::Dims;
use spindrift_cpu::diffuse::*;
use std::time::Duration;

const FLUID: usize = 250_000;
const DIFFUSE: usize = 100_000;
const W: u32 = 288;
const H: u32 = 144;

fn rnd(i: usize, k: u32) -> f32 {
    uniform(Counter {
        seed: 2016,
        frame: 0,
        node: i as u32,
        index: k,
    })
}

struct Scene {
    sys: DiffuseSystem,
    xs: Vec<Vec3>,
    vs: Vec<Vec3>,
    layers: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
}

fn scene() -> Scene {
    let size = Vec3::new(1.5, 1.0, 0.75);
    let d_p = 1.5 / W as f32;
    let density = 8.0 / (3.0 * d_p).powi(3);
    let slab = FLUID as f32 / density / (size.x * size.z);
    let xs: Vec<Vec3> = (0..FLUID)
        .map(|i| Vec3::new(rnd(i, 0) * size.x, rnd(i, 1) * slab, rnd(i, 2) * size.z))
        .collect();
    let vs: Vec<Vec3> = xs
        .iter()
        .map(|x| Vec3::new((x.z * 9.0).sin(), 0.3 * (x.x * 7.0).cos(), 0.2))
        .collect();
    let geometry = SceneGeometry {
        domain: Aabb::new(Vec3::ZERO, size),
        grid: ProjectedGrid {
            dims: Dims::new(W, H),
            origin_x: 0.0,
            origin_z: 0.0,
            pixel_size: d_p,
            camera_y: size.y,
        },
        particle_diameter: d_p,
        open: [false; 6],
    };
    let config = DiffuseConfig {
        seed: 1,
        n_max: 400_000,
        thresholds: ClassThresholds {
            bulk_count: spindrift_core::particles::bulk_count(3.0 * d_p, density),
            ..ClassThresholds::default()
        },
        ..DiffuseConfig::default()
    };
    let mut sys = DiffuseSystem::new(config, geometry).unwrap();
    // 100k particles: half in the slab, a quarter at its surface, a quarter in the air.
    let parts: Vec<DiffuseParticle> = (0..DIFFUSE)
        .map(|i| {
            let y = match i % 4 {
                0 | 1 => rnd(i, 4) * slab,
                2 => slab + (rnd(i, 4) - 0.5) * 2.0 * d_p,
                _ => slab + rnd(i, 4) * 0.5,
            };
            let p = Vec3::new(rnd(i, 3) * size.x, y, rnd(i, 5) * size.z);
            DiffuseParticle::new(p, Vec3::new(0.5, 0.5, 0.0), 1.0e3, Class::Foam)
        })
        .collect();
    assert_eq!(sys.insert(&parts), 0);
    // The timed steps are steady-state steps: every buffer already allocated by an earlier
    // step (here one of dt = 0, which seeds nothing and moves nothing), as in a run.
    let n = (W * H) as usize;
    let layers = (0..4)
        .map(|l| {
            let depth = vec![size.y - slab + l as f32 * 3.0 * d_p; n];
            let vel: Vec<f32> = (0..n).flat_map(|_| [0.5f32, 0.2, 0.0]).collect();
            // Criterion high in about a tenth of the pixels.
            let y: Vec<f32> = (0..n)
                .map(|i| {
                    let (x, z) = ((i % W as usize) as f32, (i / W as usize) as f32);
                    if ((x * 0.11).sin() * (z * 0.07).cos()) > 0.8 {
                        0.9
                    } else {
                        0.0
                    }
                })
                .collect();
            (depth, vel, y)
        })
        .collect();
    Scene {
        sys,
        xs,
        vs,
        layers,
    }
}

/// The same scene with both particle arrays in spatial (cell) order.
fn coherent(mut sc: Scene) -> Scene {
    let h = 3.0 * 1.5 / W as f32;
    let key = |p: Vec3| {
        let c = (p / h).as_uvec3();
        (c.z, c.y, c.x)
    };
    let mut idx: Vec<usize> = (0..sc.xs.len()).collect();
    idx.sort_by_key(|&i| key(sc.xs[i]));
    sc.xs = idx.iter().map(|&i| sc.xs[i]).collect();
    sc.vs = idx.iter().map(|&i| sc.vs[i]).collect();
    let mut parts = sc.sys.particles().to_vec();
    parts.sort_by_key(|p| key(p.pos()));
    sc.sys.clear();
    sc.sys.insert(&parts);
    sc
}

fn bench(c: &mut Criterion) {
    let sc = scene();
    run(c, "random", &sc);
    run(c, "coherent", &coherent(sc));
}

fn run(c: &mut Criterion, order: &str, sc: &Scene) {
    let views: Vec<LayerView<'_>> = sc
        .layers
        .iter()
        .map(|(d, v, y)| LayerView {
            depth_world: d,
            velocity: v,
            y,
        })
        .collect();
    let input = StepInput {
        fluid_positions: &sc.xs,
        fluid_velocities: &sc.vs,
        layers: &views,
        dt: 0.004,
        collider: &NoSolids,
    };
    let warm = {
        let mut s = sc.sys.clone();
        s.step(&StepInput { dt: 0.0, ..input }).unwrap();
        s
    };
    {
        let mut s = warm.clone();
        let st = s.step(&input).unwrap();
        eprintln!(
            "{order}: one step: {} live, {:?}, seeded {}, timings {:?}",
            s.len(),
            st.counts,
            st.seeded,
            st.timings
        );
    }
    let mut g = c.benchmark_group("diffuse");
    g.sample_size(30).measurement_time(Duration::from_secs(8));
    g.bench_function(format!("dp_step_100k_in_250k_{order}"), |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |s| s.step(&input).unwrap(),
            BatchSize::LargeInput,
        )
    });
    let r = sc.sys.classify_params().radius;
    let mut grid = FluidGrid::new(r).unwrap();
    g.bench_function(format!("bin_fluid_250k_{order}"), |b| {
        b.iter(|| grid.build(sc.xs.len(), |i| sc.xs[i], |i| sc.vs[i]).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
