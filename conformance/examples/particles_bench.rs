//! Per-stage times of the diffuse-particle stages (`ParticleStages`) on the CPU backend and,
//! with `--features wgpu`, on the GPU: 250k fluid particles (8 per cell of side 3·d_p at the
//! dam-break's d_p), 100k diffuse particles, median of 7 runs after a warm-up.
//!
//! `cargo run --release -p spindrift-conformance --features wgpu --example particles_bench`

use glam::Vec3;
use spindrift_conformance::cases::Rng;
use spindrift_conformance::particles::PoolAccess;
use spindrift_core::diffuse::{Class, ClassThresholds};
use spindrift_core::particles::{
    Aabb, AdvectParams, ClassifyParams, DiffuseParticle, DragModel, NoSolids,
};
use std::time::Instant;

const FLUID: usize = 250_000;
const DIFFUSE: usize = 100_000;
const RUNS: usize = 7;

struct Scene {
    domain: Aabb,
    fluid: (Vec<f32>, Vec<f32>),
    particles: Vec<DiffuseParticle>,
    classify: ClassifyParams,
    advect: AdvectParams,
}

fn scene() -> Scene {
    let domain = Aabb::new(Vec3::ZERO, Vec3::new(1.5, 1.0, 0.75));
    let dp = 1.5 / 288.0;
    // 8 particles per (3·d_p)³: the slab's height for FLUID particles.
    let density = 8.0 / (27.0 * dp * dp * dp);
    let h = FLUID as f32 / density / (1.5 * 0.75);
    let mut r = Rng::new(3, 1);
    let (mut x, mut v) = (Vec::new(), Vec::new());
    for _ in 0..FLUID {
        x.extend_from_slice(&[r.u() * 1.5, r.u() * h, r.u() * 0.75]);
        v.extend_from_slice(&[r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)]);
    }
    let particles = (0..DIFFUSE)
        .map(|_| {
            let p = Vec3::new(r.u() * 1.5, r.u() * 2.0 * h, r.u() * 0.75);
            DiffuseParticle::new(p, Vec3::ZERO, 1.0, Class::Foam)
        })
        .collect();
    let radius = 3.0 * dp;
    let tau = (dp / 9.81f32).sqrt();
    Scene {
        domain,
        fluid: (x, v),
        particles,
        classify: ClassifyParams {
            radius,
            thresholds: ClassThresholds {
                bulk_count: spindrift_core::particles::bulk_count(radius, density),
                ..ClassThresholds::default()
            },
        },
        advect: AdvectParams::new(
            Vec3::new(0.0, -9.81, 0.0),
            0.5,
            DragModel::Rate { c_d: 0.5 },
            tau,
            domain,
            0.0,
        ),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Milliseconds of `f`, median of RUNS after one warm-up; `wait` blocks until the device
/// is idle.
fn time(mut f: impl FnMut(), wait: &dyn Fn()) -> f64 {
    f();
    wait();
    let mut t = Vec::new();
    for _ in 0..RUNS {
        let c = Instant::now();
        f();
        wait();
        t.push(c.elapsed().as_secs_f64() * 1e3);
    }
    median(t)
}

fn bench<B: PoolAccess>(name: &str, b: &B, s: &Scene, wait: &dyn Fn()) {
    let up = |v: &[f32]| {
        let mut buf = b.alloc(v.len()).expect("alloc");
        b.upload(&mut buf, v).expect("upload");
        buf
    };
    let (px, pv) = (up(&s.fluid.0), up(&s.fluid.1));
    let mut grid = b
        .alloc_fluid_grid(&s.domain, s.classify.radius)
        .expect("grid");
    let bin = time(|| b.bin_fluid(&px, &pv, &mut grid).expect("bin"), wait);
    let mut pool = b.alloc_pool(DIFFUSE).expect("pool");
    b.put(&mut pool, &s.particles).expect("put");
    let mut samples = b.alloc(4 * DIFFUSE).expect("samples");
    let classify = time(
        || {
            b.classify(&grid, &s.classify, &mut pool, &mut samples)
                .expect("classify");
        },
        wait,
    );
    let counts = b
        .classify(&grid, &s.classify, &mut pool, &mut samples)
        .expect("classify");
    // Advect with dt = 0, so that every run sees the same pool.
    let advect = time(
        || {
            b.advect(&s.advect, 0.0, &samples, &NoSolids, &mut pool)
                .expect("advect");
        },
        wait,
    );
    // Compaction of a pool with every other particle dead (refilled between runs).
    let mut half = s.particles.clone();
    for p in half.iter_mut().step_by(2) {
        p.lifetime = 0.0;
    }
    let mut t = Vec::new();
    for k in 0..=RUNS {
        let mut pool = b.alloc_pool(DIFFUSE).expect("pool");
        b.put(&mut pool, &half).expect("put");
        wait();
        let c = Instant::now();
        let removed = b.compact(&mut pool).expect("compact");
        wait();
        assert_eq!(removed as usize, DIFFUSE / 2);
        if k > 0 {
            t.push(c.elapsed().as_secs_f64() * 1e3);
        }
    }
    let compact = median(t);
    println!(
        "{name:<10} bin {bin:8.2} ms  classify {classify:8.2} ms  advect {advect:8.2} ms  \
         compact {compact:6.2} ms  (classes {counts:?})"
    );
}

fn main() {
    let s = scene();
    println!("{FLUID} fluid, {DIFFUSE} diffuse particles; medians of {RUNS} runs");
    let cpu = spindrift_cpu::CpuBackend::new();
    bench("cpu", &cpu, &s, &|| {});
    #[cfg(feature = "wgpu")]
    match spindrift_wgpu::WgpuBackend::new() {
        Ok(g) => {
            let name = g.adapter_info().name.clone();
            let wait = || g.wait().expect("wait");
            bench(&name, &g, &s, &wait);
            // The no-solid path: one pass, no read-back of the pool.
            let (px, pv) = {
                use spindrift_core::traits::Backend;
                let mut a = g.alloc(s.fluid.0.len()).expect("alloc");
                g.upload(&mut a, &s.fluid.0).expect("upload");
                let mut b = g.alloc(s.fluid.1.len()).expect("alloc");
                g.upload(&mut b, &s.fluid.1).expect("upload");
                (a, b)
            };
            use spindrift_core::particles::ParticleStages;
            use spindrift_core::traits::Backend;
            let mut grid = g
                .alloc_fluid_grid(&s.domain, s.classify.radius)
                .expect("grid");
            g.bin_fluid(&px, &pv, &mut grid).expect("bin");
            let mut pool = g.alloc_pool(DIFFUSE).expect("pool");
            g.put(&mut pool, &s.particles).expect("put");
            let mut samples = g.alloc(4 * DIFFUSE).expect("samples");
            g.classify(&grid, &s.classify, &mut pool, &mut samples)
                .expect("classify");
            let free = time(
                || {
                    g.advect_without_solids(&s.advect, 0.0, &samples, &mut pool)
                        .expect("advect");
                },
                &wait,
            );
            println!("{name:<10} advect without solids (one pass) {free:8.2} ms");
        }
        Err(e) => eprintln!("SKIP: {e}"),
    }
}
