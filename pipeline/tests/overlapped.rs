//! `Pipeline::step_frame_overlapped` gives the frames of `Pipeline::step_frame`, bit for
//! bit and in order: layers, criteria, stats (less the timings) and the diffuse particles
//! after each call, on scenes with solids (a moving sphere) and emitters, and when the two
//! schedules are mixed.

use spindrift_pipeline::scene;
use spindrift_pipeline::{FrameOutput, Pipeline};

/// A frame's outputs as bits, the timings left out.
fn bits(f: &FrameOutput, p: &Pipeline) -> Vec<u32> {
    let mut out = vec![f.frame];
    for l in &f.layers {
        out.extend(l.depth.iter().map(|x| x.to_bits()));
        out.extend(l.velocity.iter().map(|x| x.to_bits()));
        out.push(l.particles as u32);
    }
    for y in &f.y {
        out.extend(y.iter().map(|x| x.to_bits()));
    }
    let mut s = f.stats.clone();
    (s.flip, s.an, s.dp, s.and_, s.anl, s.dpp, s.capture, s.peel) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    s.flip_stages = Default::default();
    let json = serde_json::to_string(&s).unwrap();
    out.extend(json.bytes().map(u32::from));
    for d in p.diffuse().unwrap_or(&[]) {
        out.extend(d.position.map(f32::to_bits));
        out.extend(d.velocity.map(f32::to_bits));
    }
    out
}

fn pipeline(preset: &str, cells: &str) -> Pipeline {
    let s = scene::load(preset, &[format!("domain.cells={cells}")]).expect("scene");
    Pipeline::new(s).expect("pipeline")
}

/// `frames` frames sequentially, then with `schedule(k)` choosing overlapped (true) or not
/// for call k; the two lists of frames must be equal.
fn check(preset: &str, cells: &str, frames: u32, schedule: impl Fn(u32) -> bool) {
    let mut a = pipeline(preset, cells);
    let mut b = pipeline(preset, cells);
    for k in 0..frames {
        let fa = a.step_frame().expect("sequential");
        let fb = if schedule(k) {
            b.step_frame_overlapped().expect("overlapped")
        } else {
            b.step_frame().expect("sequential after overlapped")
        };
        assert_eq!(fa.frame, k);
        assert!(
            bits(&fa, &a) == bits(&fb, &b),
            "{preset}: frame {k} differs between the schedules"
        );
    }
}

#[test]
fn overlapped_frames_are_the_sequential_ones_with_a_moving_sphere() {
    check("interaction", "[48,32,24]", 30, |_| true);
}

#[test]
fn overlapped_frames_are_the_sequential_ones_with_an_emitter() {
    check("pouring", "[24,16,16]", 24, |_| true);
}

#[test]
fn the_schedules_mix_in_order() {
    // Overlapped, then sequential (which first processes the frame left pending), then
    // overlapped again.
    check("dam-break", "[24,16,12]", 20, |k| !(6..11).contains(&k));
}
