//! The benchmark on the GPU renderer: the scene of `render/benches/render.rs`
//! (1280×720, 250k fluid + 100k diffuse particles), median total and per pass.
//! `cargo bench -p spindrift-render-wgpu --bench render` prints `gpu_render_median_ms=…`.
//!
//! It runs on whatever adapter `GpuRenderer::new` opens — Mesa lavapipe (a CPU rasteriser)
//! on a machine without a GPU, so there it is slow; the number is meant for a real GPU.
//! Per-pass times are wall-clock around each pass's upload, submission and wait.

use criterion::{criterion_group, criterion_main, Criterion};
use glam::Vec3;
use spindrift_render::{Camera, Class, DiffusePoint, Domain, Frame, Look, PassTimings};
use spindrift_render_wgpu::GpuRenderer;

/// A dam-break-like frame: a tilted slab of fluid on a 8-per-cell jittered lattice (250k
/// particles at d_p = 0.62·dx) and 100k diffuse particles spread above and in it (the CPU
/// benchmark's scene, verbatim).
fn scene() -> (Domain, Vec<[f32; 3]>, Vec<DiffusePoint>) {
    let dx = 1.5 / 96.0f32;
    let h = 0.5 * dx;
    let mut s = 0x2545_F491u32;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s as f32 / u32::MAX as f32
    };
    let mut fluid = Vec::with_capacity(250_000);
    'fill: for i in 0..192 {
        for k in 0..96 {
            let x = (i as f32 + 0.5) * h;
            let top = 0.45 - 0.25 * x / 1.5;
            for j in 0..((top / h) as i32) {
                fluid.push([
                    x + (rnd() - 0.5) * h,
                    (j as f32 + 0.5) * h,
                    (k as f32 + 0.5) * h,
                ]);
                if fluid.len() == 250_000 {
                    break 'fill;
                }
            }
        }
    }
    let diffuse = (0..100_000)
        .map(|i| DiffusePoint {
            position: [rnd() * 1.5, rnd() * 0.6, rnd() * 0.75],
            class: [Class::Spray, Class::Foam, Class::Bubble][i % 3],
        })
        .collect();
    let d_p = (6.0 / std::f32::consts::PI * dx * dx * dx / 8.0).cbrt();
    let dom = Domain {
        min: Vec3::ZERO,
        max: Vec3::new(1.5, 1.0, 0.75),
        particle_diameter: d_p,
    };
    (dom, fluid, diffuse)
}

fn bench(c: &mut Criterion) {
    let (dom, fluid, diffuse) = scene();
    let cam = Camera::three_quarter(dom.min, dom.max, 1280, 720);
    let mut r = match GpuRenderer::new(cam, Look::default()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("skipped: {e}");
            return;
        }
    };
    let frame = Frame {
        fluid: &fluid,
        diffuse: &diffuse,
        solids: &[],
    };
    let runs: usize = std::env::var("GPU_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(9)
        .max(1);
    r.render(&dom, &frame).expect("render"); // warm-up (pipeline compilation, buffers)
    let mut timings: Vec<PassTimings> = Vec::new();
    let mut totals: Vec<f64> = Vec::new();
    for _ in 0..runs {
        let t = std::time::Instant::now();
        std::hint::black_box(r.render(&dom, &frame).expect("render"));
        totals.push(t.elapsed().as_secs_f64() * 1e3);
        timings.push(r.timings);
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let pass = |f: &dyn Fn(&PassTimings) -> f64| med(timings.iter().map(f).collect());
    println!(
        "gpu render 1280x720, {} fluid + {} diffuse, adapter `{}`, {runs} runs: gpu_render_median_ms={:.1} \
         (background {:.1}, splat {:.1}, smooth {:.1}, shade {:.1}, whitewater {:.1}, composite {:.1})",
        fluid.len(),
        diffuse.len(),
        r.adapter_name(),
        med(totals),
        pass(&|t| t.background),
        pass(&|t| t.splat),
        pass(&|t| t.smooth),
        pass(&|t| t.shade),
        pass(&|t| t.whitewater),
        pass(&|t| t.composite)
    );
    if std::env::var("GPU_BENCH_QUICK").is_ok() {
        return;
    }
    let mut g = c.benchmark_group("gpu_render");
    g.sample_size(10);
    g.bench_function("gpu_render_1280x720_250k_100k", |b| {
        b.iter(|| r.render(&dom, &frame).expect("render"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
