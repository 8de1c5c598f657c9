//! The benchmark on the GPU renderer: the scene of `render/benches/render.rs`
//! (1280×720, 250k fluid + 100k diffuse particles), median total and per pass.
//! `cargo bench -p spindrift-render-wgpu --bench render` prints `gpu_render_median_ms=…`.
//!
//! It runs on whatever adapter `GpuRenderer::new` opens — Mesa lavapipe (a CPU rasteriser)
//! on a machine without a GPU, so there it is slow; the number is meant for a real GPU.
//! Per-pass times are wall-clock around each pass's upload, submission and wait.

use criterion::{criterion_group, criterion_main, Criterion};
use spindrift_render::{Camera, Frame, Look, PassTimings};
use spindrift_render_wgpu::GpuRenderer;

fn bench(c: &mut Criterion) {
    let (dom, fluid, diffuse) = spindrift_render::synthetic::benchmark_frame();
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
