//! Per-kernel criterion benchmarks of the analysis stages on the CPU backend, through the
//! same trait methods `core::analysis::Analyzer` (and so `spindrift run`) calls:
//!
//! * `guided/<w>x<h>/r<r>`: the guided filter at r = 2, 5, 7 on the dam-break depth buffer
//!   (288×144) and on 2048×2048, on a seeded depth-like image in [0, 1] with 3% no-fluid
//!   pixels;
//! * `regression/moments+hessian`, `regression/update_y`: one Newton iteration's reduction
//!   and one exact y step at 288×144;
//! * `level/4_layers`: the level features of layer 1 of 4 at 288×144;
//! * `surface_features`: x1, x2, x3 at 288×144.
//!
//! * `diffuse/classify_100k_in_250k`, `diffuse/advect_100k`: the classification (fluid
//!   hash built once outside the timing, as the DP step builds it once per step) and the
//!   advection of 100k diffuse particles among 250k fluid particles at the FLIP density
//!   (8 per cell of side 3·d_p), in the dam-break domain.
//!
//! The whole DP step (seeding + hash + classification + advection) is the `diffuse` bench.
//! `cargo bench -p spindrift-cpu --bench kernels`.

use criterion::{criterion_group, criterion_main, Criterion};
use spindrift_core::image::{Dims, EMPTY};
use spindrift_core::level::LevelScales;
use spindrift_core::regression::YUpdate;
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::surface::FeatureScales;
use spindrift_core::traits::{ImageStages, Regression};
use spindrift_core::SceneScales;
use spindrift_cpu::CpuBackend;
use std::time::Duration;

fn rnd(i: usize, k: u32) -> f32 {
    uniform(Counter {
        seed: 7,
        frame: 0,
        node: i as u32,
        index: k,
    })
}

/// Smooth waves, a step and 1% noise, in [0, 1]; ~3% of the pixels hold no fluid.
fn depth(dims: Dims, layer: u32) -> Vec<f32> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    (0..w * h)
        .map(|i| {
            let (x, z) = ((i % w) as f32 / w as f32, (i / w) as f32 / h as f32);
            if rnd(i, 9) < 0.03 {
                return EMPTY;
            }
            let v = 0.5
                + 0.15 * (6.0 * x).sin() * (4.0 * z).cos()
                + if x > 0.6 { -0.2 } else { 0.0 }
                + 0.01 * (rnd(i, layer) - 0.5)
                + 0.02 * layer as f32;
            v.clamp(0.0, 1.0)
        })
        .collect()
}

fn velocity(dims: Dims, layer: u32) -> Vec<f32> {
    (0..dims.len())
        .flat_map(|i| {
            [
                rnd(i, 10 + layer) - 0.5,
                rnd(i, 20 + layer) - 0.5,
                rnd(i, 30 + layer) - 0.5,
                1.0,
            ]
        })
        .collect()
}

fn scales() -> SceneScales {
    let dp = 1.0 / 288.0;
    SceneScales::new(dp, dp, 1.0)
}

fn guided(c: &mut Criterion) {
    let b = CpuBackend::new();
    let mut g = c.benchmark_group("guided");
    for (w, h) in [(288u32, 144u32), (2048, 2048)] {
        let dims = Dims::new(w, h);
        let input = depth(dims, 0);
        let mut out = vec![0.0f32; dims.len()];
        if w > 1000 {
            g.sample_size(10).measurement_time(Duration::from_secs(4));
        }
        for r in [2u32, 5, 7] {
            g.bench_function(format!("{w}x{h}/r{r}"), |bch| {
                bch.iter(|| b.guided_filter(dims, &input, r, 0.01, &mut out).unwrap())
            });
        }
    }
    g.finish();
}

/// Features of a synthetic frame through the real surface-feature kernel.
fn features(b: &CpuBackend, dims: Dims) -> Vec<f32> {
    let d = depth(dims, 0);
    let mut q = [
        vec![0.0f32; dims.len()],
        vec![0.0f32; dims.len()],
        vec![0.0f32; dims.len()],
    ];
    for (k, r) in [2u32, 5, 7].into_iter().enumerate() {
        b.guided_filter(dims, &d, r, 0.01, &mut q[k]).unwrap();
    }
    let (v, pv) = (velocity(dims, 0), velocity(dims, 1));
    let mut f = vec![0.0f32; 4 * dims.len()];
    b.surface_features(
        dims,
        &d,
        [&q[0], &q[1], &q[2]],
        Some((&v, &pv)),
        &FeatureScales::from(&scales()),
        &mut f,
    )
    .unwrap();
    f
}

fn analysis_stages(c: &mut Criterion) {
    let b = CpuBackend::new();
    let dims = Dims::new(288, 144);
    let n = dims.len();
    let mut g = c.benchmark_group("stages_288x144");
    // Surface features.
    let d = depth(dims, 0);
    let q: Vec<Vec<f32>> = [2u32, 5, 7]
        .iter()
        .map(|&r| {
            let mut o = vec![0.0f32; n];
            b.guided_filter(dims, &d, r, 0.01, &mut o).unwrap();
            o
        })
        .collect();
    let (v, pv) = (velocity(dims, 0), velocity(dims, 1));
    let fs = FeatureScales::from(&scales());
    let mut f = vec![0.0f32; 4 * n];
    g.bench_function("surface_features", |bch| {
        bch.iter(|| {
            b.surface_features(
                dims,
                &d,
                [&q[0], &q[1], &q[2]],
                Some((&v, &pv)),
                &fs,
                &mut f,
            )
            .unwrap()
        })
    });
    // One regression iteration: the moment reduction with the Hessian, and a y step.
    let f = features(&b, dims);
    let y: Vec<f32> = (0..n).map(|i| rnd(i, 40)).collect();
    let y_prev: Vec<f32> = (0..n).map(|i| rnd(i, 41)).collect();
    let theta = [1.0f32, 0.5, 0.25, 1.0];
    g.bench_function("regression/moments+hessian", |bch| {
        bch.iter(|| {
            b.logistic_moments(dims, &f, &y, &theta, true, true)
                .unwrap()
        })
    });
    let mut yo = vec![0.0f32; n];
    g.bench_function("regression/update_y", |bch| {
        bch.iter(|| {
            b.update_y(
                dims,
                &f,
                &y_prev,
                &theta,
                true,
                YUpdate::Exact { inv_two_mu: 0.1 },
                &mut yo,
            )
            .unwrap()
        })
    });
    // Level features of layer 1 of 4.
    let depths: Vec<Vec<f32>> = (0..4).map(|l| depth(dims, l)).collect();
    let vels: Vec<Vec<f32>> = (0..4).map(|l| velocity(dims, l)).collect();
    let s = scales();
    let ls = LevelScales {
        depth_scale: s.depth_scale,
        particle_diameter: s.particle_diameter,
        lambda: s.lambda,
        inv_v_ref: 1.0 / s.v_ref,
    };
    let dr: Vec<&Vec<f32>> = depths.iter().collect();
    let vr: Vec<&Vec<f32>> = vels.iter().collect();
    let mut lf = vec![0.0f32; 4 * n];
    g.bench_function("level/4_layers", |bch| {
        bch.iter(|| {
            b.level_features(dims, 1, &dr, Some(&vr), &ls, &mut lf)
                .unwrap()
        })
    });
    g.finish();
}

fn diffuse(c: &mut Criterion) {
    use glam::Vec3;
    use spindrift_core::diffuse::Class;
    use spindrift_core::diffuse::ClassThresholds;
    use spindrift_core::particles::{bulk_count, ClassifyParams, NoSolids};
    use spindrift_cpu::diffuse::advect::advect_particles;
    use spindrift_cpu::diffuse::classify::{classify_particles, ClassifyScratch};
    use spindrift_cpu::diffuse::{
        Aabb, DiffuseConfig, DiffuseParticle, DiffuseSystem, FluidGrid, ProjectedGrid,
        SceneGeometry,
    };
    const FLUID: usize = 250_000;
    const DIFFUSE: usize = 100_000;
    let size = Vec3::new(1.5, 1.0, 0.75);
    let d_p = 1.5f32 / 288.0;
    let density = 8.0 / (3.0 * d_p).powi(3);
    let slab = FLUID as f32 / density / (size.x * size.z);
    let xs: Vec<Vec3> = (0..FLUID)
        .map(|i| Vec3::new(rnd(i, 50) * size.x, rnd(i, 51) * slab, rnd(i, 52) * size.z))
        .collect();
    let vs: Vec<Vec3> = xs
        .iter()
        .map(|x| Vec3::new((x.z * 9.0).sin(), 0.3 * (x.x * 7.0).cos(), 0.2))
        .collect();
    let mut parts: Vec<DiffuseParticle> = (0..DIFFUSE)
        .map(|i| {
            let y = match i % 4 {
                0 | 1 => rnd(i, 53) * slab,
                2 => slab + (rnd(i, 53) - 0.5) * 2.0 * d_p,
                _ => slab + rnd(i, 53) * 0.5,
            };
            let p = Vec3::new(rnd(i, 54) * size.x, y, rnd(i, 55) * size.z);
            DiffuseParticle::new(p, Vec3::new(0.5, 0.5, 0.0), 1.0e3, Class::Foam)
        })
        .collect();
    // The system's own parameters in world units (radius 3·d_p, thresholds, drag).
    let config = DiffuseConfig {
        thresholds: ClassThresholds {
            bulk_count: bulk_count(3.0 * d_p, density),
            ..ClassThresholds::default()
        },
        ..DiffuseConfig::default()
    };
    let geometry = SceneGeometry {
        domain: Aabb::new(Vec3::ZERO, size),
        grid: ProjectedGrid {
            dims: Dims::new(288, 144),
            origin_x: 0.0,
            origin_z: 0.0,
            pixel_size: d_p,
            camera_y: size.y,
        },
        particle_diameter: d_p,
        open: [false; 6],
    };
    let sys = DiffuseSystem::new(config, geometry).unwrap();
    let cp: ClassifyParams = *sys.classify_params();
    let ap = *sys.advect_params();
    let mut grid = FluidGrid::new(cp.radius).unwrap();
    grid.build(FLUID, |i| xs[i], |i| vs[i]).unwrap();
    let mut samples = vec![0.0f32; 4 * DIFFUSE];
    let mut scratch = ClassifyScratch::default();
    let mut g = c.benchmark_group("diffuse");
    g.sample_size(20);
    g.bench_function("classify_100k_in_250k", |b| {
        b.iter(|| classify_particles(&grid, &cp, &mut parts, &mut samples, &mut scratch).unwrap())
    });
    classify_particles(&grid, &cp, &mut parts, &mut samples, &mut scratch).unwrap();
    let start = parts.clone();
    g.bench_function("advect_100k", |b| {
        b.iter_batched_ref(
            || start.clone(),
            |p| advect_particles(&ap, 0.004, &samples, &NoSolids, p).unwrap(),
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = guided, analysis_stages, diffuse
}
criterion_main!(benches);
