//! Walls push but never pull (`PressureConfig::separating`): a stream running off a step
//! leaves the brink and falls in a parabola instead of being sucked down the step's face,
//! and a tank at rest is not disturbed by the rule.

use spindrift_core::flip::MacGrid;
use spindrift_cpu::flip::{Emitter, FlipConfig, FlipSolver, PressureConfig, Solid};

/// The step's top (m) and its face (x, m).
const BRINK_Y: f32 = 0.25;
const BRINK_X: f32 = 0.375;

/// Mean horizontal velocity of the particles on the plateau just before the brink, and of
/// those one to three cells past it and below the brink (on the face if the stream clings).
fn stream(separating: bool) -> (f32, f32, u32) {
    let grid = MacGrid {
        nx: 32,
        ny: 16,
        nz: 4,
        dx: 1.0 / 32.0,
    };
    let mut cfg = FlipConfig::new(grid);
    cfg.open = [false, true, false, true, false, false];
    cfg.max_dt = 0.004;
    cfg.pressure = PressureConfig {
        separating,
        ..PressureConfig::default()
    };
    let solids = vec![Solid::Box {
        min: [0.0, 0.0, 0.0],
        max: [BRINK_X, BRINK_Y, 0.125],
    }];
    let emitters = vec![Emitter {
        min: [0.0, BRINK_Y + 0.01, 0.0],
        max: [0.07, BRINK_Y + 0.07, 0.125],
        velocity: [1.5, 0.0, 0.0],
        start: 0.0,
        end: f32::INFINITY,
    }];
    let mut s = FlipSolver::new(cfg, solids, emitters).unwrap();
    let mut released = 0;
    for _ in 0..30 {
        released += s.advance_frame(1.0 / 60.0).unwrap().pressure_released;
    }
    let dx = grid.dx;
    let mean_vx = |keep: &dyn Fn([f32; 3]) -> bool| {
        let (mut sum, mut n) = (0.0f64, 0u32);
        for (p, v) in s.positions().iter().zip(s.velocities()) {
            if keep(*p) {
                sum += v[0] as f64;
                n += 1;
            }
        }
        assert!(n > 20, "too few particles ({n}) in a probe region");
        (sum / n as f64) as f32
    };
    let before = mean_vx(&|p| p[0] > BRINK_X - 3.0 * dx && p[0] < BRINK_X && p[1] > BRINK_Y);
    let past = mean_vx(&|p| {
        p[0] > BRINK_X + dx && p[0] < BRINK_X + 3.0 * dx && p[1] < BRINK_Y && p[1] > 0.1
    });
    (before, past, released)
}

#[test]
fn a_stream_leaves_the_brink_of_a_step() {
    let (before, past, released) = stream(true);
    println!(
        "separating: vx {before:.2} before the brink, {past:.2} past it; {released} cells released"
    );
    assert!(before > 1.0, "the stream reaches the brink at {before} m/s");
    // Ballistic flight keeps the horizontal velocity.
    assert!(
        past > 0.75 * before,
        "vx {past} past the brink vs {before} before it"
    );
    assert!(released > 0);
}

#[test]
fn without_separating_walls_the_stream_clings_to_the_face() {
    // The failure the rule removes: suction at the face slows the stream past the brink.
    let (before, past, released) = stream(false);
    let (b1, p1, _) = stream(true);
    println!(
        "not separating: vx {before:.2} before the brink, {past:.2} past it ({:.2} of it; separating: {:.2})",
        past / before,
        p1 / b1
    );
    assert_eq!(released, 0);
    assert!(
        past < 0.7 * before && past / before < p1 / b1 - 0.25,
        "vx {past} past the brink vs {before} before it"
    );
}
