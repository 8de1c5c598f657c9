//! FLIP substep and capture + peeling at the dam-break preset size (docs/DESIGN.md §5: 96×64×48
//! cells, 248,832 particles, 288×144 pixels, #D = 4, λ = 3·d_p), after 0.25 s of collapse.
//!
//! `cargo bench -p spindrift-cpu --bench flip` first prints medians of the per-stage split
//! over a run of substeps for each preconditioner (transfer, pressure with its iteration
//! count and residual, advection) and of one frame's capture + peeling, then criterion's
//! estimates. `SPLIT_ONLY=1` prints the split only.

use criterion::{criterion_group, Criterion};
use spindrift_core::capture::CaptureParams;
use spindrift_core::flip::MacGrid;
use spindrift_cpu::capture::{capture_frame, CaptureScratch};
use spindrift_cpu::flip::{FlipConfig, FlipSolver, FluidBox, Preconditioner, PressureConfig};
use std::time::{Duration, Instant};

const DX: f32 = 1.5 / 96.0;

/// The dam-break preset: a column 18 cells wide and 36 high across the whole z depth.
fn dam_break() -> FlipSolver {
    let grid = MacGrid {
        nx: 96,
        ny: 64,
        nz: 48,
        dx: DX,
    };
    let mut cfg = FlipConfig::new(grid);
    cfg.max_dt = 0.004;
    let mut s = FlipSolver::new(cfg, vec![], vec![]).expect("config");
    s.seed(&[FluidBox {
        min: [0.0; 3],
        max: [18.0 * DX, 36.0 * DX, 0.75],
        velocity: [0.0; 3],
    }])
    .expect("seed");
    for _ in 0..15 {
        s.advance_frame(1.0 / 60.0).expect("frame");
    }
    s
}

fn camera() -> CaptureParams {
    let dp = DX / 3.0;
    CaptureParams::new(1.5, 0.75, 1.0, dp, dp, 2.0 * dp).expect("camera")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn split_report(s: &mut FlipSolver) {
    println!(
        "dam-break, {} particles, t = {:.3} s, {} rayon threads",
        s.particle_count(),
        s.time(),
        rayon::current_num_threads()
    );
    for pc in [
        Preconditioner::Mic0,
        Preconditioner::BlockMic0,
        Preconditioner::Jacobi,
    ] {
        s.set_pressure(PressureConfig {
            preconditioner: pc,
            ..PressureConfig::default()
        })
        .expect("pressure config");
        let mut rows: Vec<[f64; 9]> = Vec::new();
        for _ in 0..9 {
            let dt = s.cfl_step().expect("cfl");
            let t = Instant::now();
            let r = s.step(dt).expect("step");
            let total = t.elapsed().as_secs_f64();
            let m = r.timings;
            rows.push([
                total,
                m.transfer(),
                m.sort,
                m.p2g,
                m.extrapolate,
                m.g2p,
                m.pressure,
                m.pcg,
                m.advect,
            ]);
            rows.last_mut().expect("row");
            let _ = (r.pressure.iterations, r.pressure.residual);
            if rows.len() == 9 {
                println!(
                    "  last step: {} PCG iterations, residual {:.1e}, {} unknowns",
                    r.pressure.iterations, r.pressure.residual, r.pressure.cells
                );
            }
        }
        let col = |k: usize| 1e3 * median(rows.iter().map(|r| r[k]).collect());
        println!(
            "  {:<10} substep median {:6.1} ms = transfer {:5.1} (sort {:.1}, p2g {:.1}, extrapolate {:.1}, g2p {:.1}) + pressure {:5.1} (pcg {:.1}) + advection {:5.1}",
            pc.name(), col(0), col(1), col(2), col(3), col(4), col(5), col(6), col(7), col(8)
        );
    }
    s.set_pressure(PressureConfig::default()).expect("pressure");
    let cam = camera();
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    let (mut cap, mut peel, mut px) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..9 {
        let (layers, t) = capture_frame(
            &cam,
            s.positions(),
            s.velocities(),
            4,
            3.0 * DX / 3.0,
            &mut scratch,
            &mut active,
        );
        cap.push(t.capture);
        peel.push(t.peel);
        px = layers.iter().map(|l| l.fluid_pixels()).collect();
    }
    println!(
        "  capture 4 layers {}×{}: median capture {:.1} ms + peeling {:.1} ms (fluid pixels per layer {:?})",
        cam.width,
        cam.height,
        1e3 * median(cap),
        1e3 * median(peel),
        px
    );
}

fn bench(c: &mut Criterion) {
    let mut s = dam_break();
    let mut g = c.benchmark_group("dam_break");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("flip_substep", |b| {
        b.iter(|| {
            let dt = s.cfl_step().expect("cfl");
            s.step(dt).expect("step")
        })
    });
    let cam = camera();
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    g.bench_function("capture_and_peel_4_layers", |b| {
        b.iter(|| {
            capture_frame(
                &cam,
                s.positions(),
                s.velocities(),
                4,
                DX,
                &mut scratch,
                &mut active,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    let mut s = dam_break();
    split_report(&mut s);
    if std::env::var_os("SPLIT_ONLY").is_some() {
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
