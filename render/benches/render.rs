//! The benchmark: a 1280×720 CPU render of 250k fluid and 100k diffuse particles
//! (median and per pass), and the surface mesh of 250k particles.
//! `cargo bench -p spindrift-render --bench render` (prints `render_median_ms=…` lines).

use criterion::{criterion_group, criterion_main, Criterion};
use glam::Vec3;
use spindrift_render::mesh::{reconstruct, MeshParams};
use spindrift_render::{Camera, Class, DiffusePoint, Domain, Frame, Look, PassTimings, Renderer};

/// A dam-break-like frame: a tilted slab of fluid on a 8-per-cell jittered lattice (250k
/// particles at d_p = 0.62·dx) and 100k diffuse particles spread above and in it.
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
