//! Seeded runs are bit-identical (issue 3), whatever the number of rayon threads: every
//! parallel loop maps element-wise or reduces over fixed chunks in a fixed order.

use spindrift_core::capture::CaptureParams;
use spindrift_core::flip::{MacGrid, SphereMotion};
use spindrift_cpu::capture::{capture_frame, CaptureScratch};
use spindrift_cpu::flip::{
    Emitter, FlipConfig, FlipSolver, FluidBox, HeightField, Preconditioner, Solid,
};

/// Everything at once: a terrain, a moving sphere, an emitter, an open side.
fn run(seed: u32, preconditioner: Preconditioner) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f32>) {
    let g = MacGrid {
        nx: 20,
        ny: 12,
        nz: 10,
        dx: 0.05,
    };
    let mut cfg = FlipConfig::new(g);
    cfg.seed = seed;
    cfg.open[1] = true;
    cfg.pressure.preconditioner = preconditioner;
    let solids = vec![
        Solid::Terrain(HeightField {
            nx: 3,
            nz: 2,
            heights: vec![0.1, 0.0, 0.05, 0.1, 0.0, 0.05],
        }),
        Solid::Sphere(SphereMotion {
            centre: [0.6, 0.2, 0.25],
            radius: 0.08,
            amplitude: [0.2, 0.05, 0.0],
            period: 0.5,
            phase: 0.3,
        }),
    ];
    let em = Emitter {
        min: [0.0, 0.4, 0.2],
        max: [0.1, 0.5, 0.3],
        velocity: [1.5, -0.2, 0.1],
        start: 0.0,
        end: f32::INFINITY,
    };
    let mut s = FlipSolver::new(cfg, solids, vec![em]).unwrap();
    s.seed(&[FluidBox {
        min: [0.0, 0.0, 0.0],
        max: [0.5, 0.3, 0.5],
        velocity: [0.2, 0.0, 0.0],
    }])
    .unwrap();
    for _ in 0..12 {
        s.advance_frame(1.0 / 60.0).unwrap();
    }
    let dp = g.dx / 3.0;
    let cam = CaptureParams::new(1.0, 0.5, 0.6, dp, dp, 2.0 * dp).unwrap();
    let (layers, _) = capture_frame(
        &cam,
        s.positions(),
        s.velocities(),
        3,
        3.0 * dp,
        &mut CaptureScratch::default(),
        &mut Vec::new(),
    );
    let img: Vec<f32> = layers
        .iter()
        .flat_map(|l| l.depth.iter().chain(&l.velocity).copied())
        .collect();
    (s.positions().to_vec(), s.velocities().to_vec(), img)
}

fn bits(v: &[[f32; 3]]) -> Vec<u32> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn flip_seeded_runs_are_bit_identical_across_thread_counts() {
    for pc in [Preconditioner::Mic0, Preconditioner::BlockMic0] {
        let runs: Vec<_> = [1usize, 2, 3]
            .iter()
            .map(|&t| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .unwrap()
                    .install(|| run(7, pc))
            })
            .collect();
        let (p0, v0, i0) = &runs[0];
        assert!(p0.len() > 1000);
        for (p, v, i) in &runs[1..] {
            assert_eq!(bits(p0), bits(p), "{pc:?}: positions differ");
            assert_eq!(bits(v0), bits(v), "{pc:?}: velocities differ");
            let ib = |x: &[f32]| x.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(ib(i0), ib(i), "{pc:?}: captured layers differ");
        }
    }
    // The seed matters.
    let (a, _, _) = run(7, Preconditioner::Mic0);
    let (b, _, _) = run(8, Preconditioner::Mic0);
    assert_ne!(bits(&a), bits(&b));
}

/// The blend of a step depends on its length only through `a^(dt/blend_step)`: two half
/// steps damp the PIC share as much as one whole step, and `blend_step = 0` is `a` per step.
#[test]
fn the_step_blend_composes_over_substeps() {
    use spindrift_cpu::flip::{blend_step_for, step_blend};
    let a = 0.95f32;
    // 1/360 s on the presets' grids, √-scaled with the cell (Froude).
    let g = [0.0, -9.81, 0.0];
    let step = blend_step_for(1.5 / 96.0, g);
    assert!((step - 1.0 / 360.0).abs() < 2e-5, "{step}");
    assert!((blend_step_for(4.0 * 1.5 / 96.0, g) - 2.0 * step).abs() < 1e-6);
    const BLEND_STEP: f32 = 1.0 / 360.0;
    assert_eq!(step_blend(a, BLEND_STEP, BLEND_STEP), a);
    for dt in [1.0 / 600.0, 1.0 / 120.0, 1.0 / 60.0, 0.1] {
        let whole = step_blend(a, BLEND_STEP, dt);
        let halves = step_blend(a, BLEND_STEP, 0.5 * dt).powi(2);
        assert!((whole - halves).abs() < 1e-5, "{dt}: {whole} vs {halves}");
        assert!((0.0..=1.0).contains(&whole));
        assert_eq!(step_blend(a, 0.0, dt), a);
    }
    assert_eq!(step_blend(1.0, BLEND_STEP, 1.0), 1.0);
    assert_eq!(step_blend(0.0, BLEND_STEP, 0.01), 0.0);
}
