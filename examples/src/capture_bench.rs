//! `spindrift bench capture`: the depth capture and peeling of one simulated frame of a
//! preset, timed alone — `spindrift_cpu::capture::capture_frame` (binning, the depth and
//! velocity passes and the peels of all `#D` layers) repeated on the same particles. Prints
//! the medians of the whole and of its parts, and a hash of every output bit (depth and
//! velocity of each layer, the peel flags), so that two builds can be compared for both
//! speed and identity; `median_ms=<number>` last, for scripts. `--particles FILE` captures
//! a frame read from a `.ply` or `.npy` file instead (another simulator's, or `run`'s
//! `fluid_NNNN.ply`, which gives the bits of the simulated frame), with the scene's
//! capture settings.

use crate::bench::median;
use anyhow::{bail, Result};
use spindrift_cpu::capture::{capture_frame, CaptureScratch, SplatLanes};
use spindrift_cpu::flip::FlipSolver;
use spindrift_pipeline::scene;
use std::time::Instant;

/// Options of `bench capture`.
#[derive(clap::Args, Clone, Debug)]
pub struct CaptureArgs {
    /// The preset (or scene file) whose frame is captured.
    #[arg(long, default_value = "dam-break")]
    pub scene: String,
    /// Frames simulated before the capture (the frame captured is the last).
    #[arg(long, default_value_t = 30)]
    pub frames: u32,
    /// Timed captures of that frame.
    #[arg(long, default_value_t = 20)]
    pub repeat: u32,
    /// Capture this particle frame (`.ply` or `.npy`, y up; without velocities they are
    /// zero) instead of simulating `--frames`.
    #[arg(long, value_name = "FILE")]
    pub particles: Option<std::path::PathBuf>,
    /// Scene overrides `section.key=VALUE`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// The lanes of the velocity splat: `best` (eight AVX2 lanes where the CPU has them)
    /// or `portable` (four on every CPU); the output is the same bits.
    #[arg(long, value_enum, default_value_t = Lanes::Best)]
    pub lanes: Lanes,
}

/// `--lanes` of `bench capture`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lanes {
    /// Eight lanes where the CPU has AVX2, four otherwise.
    Best,
    /// Four lanes on every CPU.
    Portable,
}

/// FNV-1a over 32-bit words.
fn fnv(h: &mut u64, words: impl IntoIterator<Item = u32>) {
    for w in words {
        for b in w.to_le_bytes() {
            *h ^= b as u64;
            *h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// Runs the bench and prints its report.
pub fn main(a: &CaptureArgs) -> Result<()> {
    if a.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let s = scene::load(&a.scene, &a.sets)?;
    spindrift_pipeline::limits::check_scene(&s)?;
    let (pos, vel, what) = match &a.particles {
        Some(path) => {
            let f = spindrift_pipeline::ply::read_particles(path)?;
            let vel = f
                .velocities
                .unwrap_or_else(|| vec![[0.0; 3]; f.positions.len()]);
            (f.positions, vel, path.display().to_string())
        }
        None => {
            let mut solver = FlipSolver::new(s.flip, s.solids.clone(), s.emitters.clone())?;
            solver.seed(&s.fluid)?;
            for _ in 0..a.frames {
                solver.advance_frame((1.0 / s.fps) as f32)?;
            }
            let what = format!("{} frame {}", s.name, a.frames);
            (
                solver.positions().to_vec(),
                solver.velocities().to_vec(),
                what,
            )
        }
    };
    let (pos, vel) = (&pos[..], &vel[..]);
    let (p, layers, lambda) = (&s.capture, s.layers, s.scales.lambda);
    let mut scratch = CaptureScratch::default();
    let lanes = match a.lanes {
        Lanes::Best => SplatLanes::Best,
        Lanes::Portable => SplatLanes::Portable,
    };
    scratch.set_splat_lanes(lanes);
    let mut active = Vec::new();
    let mut runs = Vec::with_capacity(a.repeat as usize);
    let mut hash = None;
    for _ in 0..a.repeat {
        let clock = Instant::now();
        let (out, t) = capture_frame(p, pos, vel, layers, lambda, &mut scratch, &mut active);
        let ms = clock.elapsed().as_secs_f64() * 1e3;
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for l in &out {
            fnv(&mut h, l.depth.iter().map(|d| d.to_bits()));
            fnv(&mut h, l.velocity.iter().map(|v| v.to_bits()));
        }
        fnv(&mut h, active.iter().map(|&f| f as u32));
        if *hash.get_or_insert(h) != h {
            bail!("two captures of the same frame differ");
        }
        runs.push((ms, t));
    }
    let med = |f: &dyn Fn(&(f64, spindrift_cpu::capture::CaptureTimings)) -> f64| {
        median(runs.iter().map(f).collect())
    };
    println!(
        "capture of {what}: {} particles, {}×{} pixels, #D = {layers}; {} runs; velocity splat on {} lanes",
        pos.len(),
        p.width,
        p.height,
        a.repeat,
        lanes.width(),
    );
    println!(
        "median {:.2} ms = bin {:.2} + depth {:.2} + velocity {:.2} + peel {:.2} (+ the rest)",
        med(&|r| r.0),
        med(&|r| r.1.bin * 1e3),
        med(&|r| r.1.depth * 1e3),
        med(&|r| r.1.velocity * 1e3),
        med(&|r| r.1.peel * 1e3),
    );
    println!("output hash {:016x}", hash.unwrap_or(0));
    println!("median_ms={:.2}", med(&|r| r.0));
    Ok(())
}
