//! The benchmark: a 1280×720 CPU render of 250k fluid and 100k diffuse particles
//! (median and per pass), and the surface mesh of 250k particles.
//! `cargo bench -p spindrift-render --bench render` (prints `render_median_ms=…` lines).

use criterion::{criterion_group, criterion_main, Criterion};
use spindrift_render::mesh::{reconstruct, MeshParams};
use spindrift_render::{Camera, Frame, Look, PassTimings, Renderer};

fn bench(c: &mut Criterion) {
    let (dom, fluid, diffuse) = spindrift_render::synthetic::benchmark_frame();
    let cam = Camera::three_quarter(dom.min, dom.max, 1280, 720);
    let mut r = Renderer::new(cam, Look::default()).expect("renderer");
    let frame = Frame {
        fluid: &fluid,
        diffuse: &diffuse,
        solids: &[],
    };
    let mut runs: Vec<PassTimings> = Vec::new();
    for _ in 0..9 {
        // A single frame: the background is traced every time (a sequence with static
        // solids traces it once; `render_sequence_median_ms` below).
        r.forget_background();
        r.render(&dom, &frame).expect("render");
        runs.push(r.timings);
    }
    let med = |f: &dyn Fn(&PassTimings) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "render 1280x720, {} fluid + {} diffuse, {} threads: render_median_ms={:.1} (background {:.1}, splat {:.1}, smooth {:.1}, shade {:.1}, whitewater {:.1}, composite {:.1})",
        fluid.len(),
        diffuse.len(),
        rayon::current_num_threads(),
        med(&|t| t.total()),
        med(&|t| t.background),
        med(&|t| t.splat),
        med(&|t| t.smooth),
        med(&|t| t.shade),
        med(&|t| t.whitewater),
        med(&|t| t.composite)
    );
    let mut seq: Vec<f64> = (0..9)
        .map(|_| {
            r.render(&dom, &frame).expect("render");
            r.timings.total()
        })
        .collect();
    seq.sort_by(f64::total_cmp);
    println!(
        "render in a sequence (background traced once): render_sequence_median_ms={:.1}",
        seq[4]
    );
    let mut ms: Vec<f64> = (0..3)
        .map(|_| {
            let t = std::time::Instant::now();
            let m =
                reconstruct(&fluid, dom.particle_diameter, &MeshParams::default()).expect("mesh");
            std::hint::black_box(m.triangles.len());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    println!(
        "mesh of {} particles: mesh_median_ms={:.1}",
        fluid.len(),
        ms[1]
    );
    let mut g = c.benchmark_group("render");
    g.sample_size(10);
    g.bench_function("render_1280x720_250k_100k", |b| {
        b.iter(|| {
            r.forget_background();
            r.render(&dom, &frame).expect("render")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
