//! The space and time–space analysis of a short synthetic sequence on the CPU backend.
//!
//! A calm tank with travelling waves; from frame 3 to 6 a splash breaks the surface near
//! the right wall. The criterion y should rise there and stay ≈ 0 elsewhere.
//!
//! `cargo run --release -p spindrift-examples --example analysis_cpu`
//! (`analysis_wgpu` runs the same sequence on the GPU and compares.)

use spindrift_core::analysis::Analyzer;
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{AnalysisParams, Dims, SceneScales};
use std::time::{Duration, Instant};

/// Image size of the sequence.
pub const DIMS: Dims = Dims::new(96, 48);
/// Frames of the sequence.
pub const FRAMES: u32 = 8;

/// Frame `k`: world depth (NaN where there is no fluid) and velocity (3 per pixel).
pub fn frame(k: u32) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (DIMS.width as usize, DIMS.height as usize);
    let mut depth = vec![0.0f32; w * h];
    let mut vel = vec![0.0f32; 3 * w * h];
    let noise = |i: usize, s: u32| {
        uniform(Counter {
            seed: 7,
            frame: k,
            node: i as u32,
            index: s,
        }) - 0.5
    };
    for z in 0..h {
        for x in 0..w {
            let i = z * w + x;
            let phase = x as f32 * 0.2 - k as f32 * 0.3;
            let (cx, cz) = (x as f32 - 0.75 * w as f32, z as f32 - 0.5 * h as f32);
            let splash = (3..7).contains(&k) && cx * cx + cz * cz < 60.0;
            depth[i] = 0.3 + 0.005 * phase.sin() + 0.001 * noise(i, 0);
            vel[3 * i] = 0.2 * phase.cos();
            if splash {
                depth[i] += 0.04 * noise(i, 1);
                vel[3 * i + 1] = 2.0 * noise(i, 2);
            }
        }
    }
    // A dry strip along the left wall.
    for z in 0..h {
        for x in 0..3 {
            depth[z * w + x] = f32::NAN;
        }
    }
    (depth, vel)
}

/// What one frame's analysis produced.
pub struct FrameResult {
    /// The criterion per pixel.
    pub y: Vec<f32>,
    /// θ after the frame.
    pub theta: [f64; 4],
    /// Time of `analyze_layer` (space + time–space analysis).
    pub time: Duration,
}

/// Analyses the sequence on backend `b` (paper parameters, the default Newton schedule).
pub fn analyse<B: AnalysisBackend>(b: &B) -> Result<Vec<FrameResult>, B::Error> {
    let scales = SceneScales::new(0.0078, 0.0052, 1.0);
    let mut an = Analyzer::new(b, DIMS, 1, AnalysisParams::default(), scales)?;
    let mut scratch = vec![0.0f32; 4 * DIMS.len()];
    let mut out = Vec::new();
    for k in 0..FRAMES {
        let (depth, vel) = frame(k);
        an.set_layer(b, 0, &depth, Some(&vel), &mut scratch)?;
        let t = Instant::now();
        an.analyze_layer(b, 0)?;
        let time = t.elapsed();
        let mut y = vec![0.0f32; DIMS.len()];
        b.download(an.y(0), &mut y)?;
        out.push(FrameResult {
            y,
            theta: an.theta(0),
            time,
        });
        an.end_frame(b)?;
    }
    Ok(out)
}

/// Mean y inside the splash disc and outside it.
pub fn splash_and_calm(y: &[f32]) -> (f32, f32) {
    let (w, h) = (DIMS.width as usize, DIMS.height as usize);
    let (mut s, mut ns, mut c, mut nc) = (0.0, 0, 0.0, 0);
    for z in 0..h {
        for x in 3..w {
            let (cx, cz) = (x as f32 - 0.75 * w as f32, z as f32 - 0.5 * h as f32);
            if cx * cx + cz * cz < 60.0 {
                s += y[z * w + x];
                ns += 1;
            } else {
                c += y[z * w + x];
                nc += 1;
            }
        }
    }
    (s / ns.max(1) as f32, c / nc.max(1) as f32)
}

/// Prints one line per frame.
pub fn print(name: &str, frames: &[FrameResult]) {
    println!("backend: {name}");
    println!("frame  mean y (splash)  mean y (calm)  theta                          analyze_layer");
    for (k, f) in frames.iter().enumerate() {
        let (s, c) = splash_and_calm(&f.y);
        let t = f.theta;
        println!(
            "{k:>5}  {s:>15.4}  {c:>13.4}  [{:>6.2} {:>6.2} {:>6.2} {:>6.2}]  {:>9.2?}",
            t[0], t[1], t[2], t[3], f.time
        );
    }
}

#[allow(dead_code)]
fn main() {
    let cpu = spindrift_cpu::CpuBackend::new();
    match analyse(&cpu) {
        Ok(frames) => print("cpu (rayon)", &frames),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
