//! `enhance` as a library: spray, foam and bubbles for particle sequences from any
//! simulator (SPH, FLIP in Blender or Houdini, FleX, …), by the same capture, peeling,
//! analysis and diffuse stage as `spindrift run` ([`crate::Enhancer`]). `spindrift
//! enhance` is this module behind a command line (arguments, progress, the output folder).
//!
//! [`Plan::new`] reads and checks every file of a pattern and decides everything before
//! the first output (the domain, the camera, the image, the bulk count);
//! [`Plan::write_frames`] runs an [`Enhancer`](crate::Enhancer) over the frames and writes what `run`
//! writes into a folder. An engine calls both without the command line:
//!
//! ```no_run
//! use spindrift_pipeline::enhance::{EnhanceOptions, Plan};
//! use spindrift_pipeline::Enhancer;
//! use std::path::Path;
//!
//! let mut opts = EnhanceOptions::new("sim/fluid_*.ply", 0.0124);
//! opts.sets.push("output.heatmap_every=0".to_string());
//! let plan = Plan::new(&opts)?;
//! let enhancer = Enhancer::with_backend(*plan.config(), spindrift_cpu::CpuBackend::new())?;
//! let out = Path::new("out/whitewater");
//! std::fs::create_dir_all(out).expect("an output folder");
//! plan.write_frames(enhancer, out, |k| eprintln!("frame {k} written"))?;
//! # Ok::<(), spindrift_pipeline::Error>(())
//! ```
//!
//! ## Input
//! [`EnhanceOptions::particles`] is a glob of `.ply` (ASCII or binary, [`crate::ply`]) or
//! `.npy` (N×3 or N×6) files, one frame each, ordered by name with runs of digits compared
//! as numbers (`f_2` before `f_10`), `1/fps` apart. y is up. Every file is read and
//! checked before anything is written: a bad file is a one-line error naming it, and no
//! output appears.
//!
//! * **Velocities**: from the file (`vx vy vz`, or columns 4–6 of an N×6 array); where a
//!   frame has none, by finite differences of positions: central
//!   `(x_{k+1} − x_{k−1})·fps/2`, one-sided at the ends of the sequence or where a
//!   particle is missing from one neighbour. Particles are matched by their `id` property
//!   when both frames have one, else by index when both frames have the same count and the
//!   same order: many simulators re-sort their particles every step (spindrift's own FLIP
//!   sorts by cell, so `run`'s fluid PLY cannot be differenced by index), which
//!   [`index_mismatch`] detects. A frame with no matchable neighbour (a single frame,
//!   changed counts or a new order without ids) is an error; a particle whose id is in
//!   neither neighbour gets zero velocity, counted as `velocity_unmatched` in
//!   `stats.jsonl`.
//! * **Non-finite** positions or velocities and **duplicate ids** are errors naming the
//!   file and vertex. **Empty frames** are valid (no fluid: nothing is seeded, the diffuse
//!   particles fly on ballistically); a sequence with no particles at all needs a domain.
//! * **Domain** (the walls of every diffuse particle and the camera: the top of the domain
//!   is the camera plane): [`Domain`] (`--domain xmin,ymin,zmin,xmax,ymax,zmax`), else the
//!   bounding box of the particle centres of all frames, lowered by `d_p/2` (the floor half
//!   a diameter below the lowest centres, where a container leaves them) and raised by half
//!   its height (room for spray). The sides are not widened: the depth image then ends on
//!   the outermost particles, so fluid against a container wall meets the image border as
//!   it does in `run`. An empty strip between the fluid and the border reads as a fluid
//!   edge, i.e. as detail: widening the sides by one pixel made the self-consistency test's
//!   dam break emit 7× the whitewater of `run`. Particles outside the domain are left out
//!   of the frame and counted (`outside_domain`).
//! * **Advection**: the diffuse particles sample the fluid velocity interpolated from the
//!   input particles (the kernel-weighted mean within 3·d_p, as in `run`) and collide with
//!   the domain walls; the input has no solids.
//! * Every file is read twice (checked in a first pass, processed in the second), so at
//!   most three frames are in memory at once.
//!
//! ## Settings
//! The pixel size is [`EnhanceOptions::pixel_size`] (default: one pixel per particle
//! diameter, docs/DESIGN.md §7). [`EnhanceOptions::sets`] (`--set section.key=VALUE`) takes
//! the keys of a scene file ([`Settings`]): `analysis.*` (`layers`, default 4; `lambda`,
//! default 3; `v_ref` and the paper's names), `capture.kernel_radius`, `diffuse.*` plus
//! `diffuse.bulk_count`, `output.*` (`ply`, `ply_every`, `up`, `preview`, `heatmap_every`,
//! `heatmap_frames`; `fluid_ply` is accepted and changes nothing: enhance writes no fluid
//! files), `domain.gravity` and `domain.open` (the sides diffuse particles leave
//! through, as in `run`). The classification's bulk count is, unless `diffuse.bulk_count`
//! sets it, estimated from the first non-empty frame: the 95th percentile of the number of
//! particles within the classification radius (3·d_p) of each particle (a sample of up to
//! 20 000), so surface and wall particles, which see a partial sphere, do not lower it.
//!
//! ## Output (as `run`)
//! `diffuse_NNNN.ply`, `preview_NNNN.png`, heat maps per layer, `stats.jsonl` (the keys
//! of `run` that apply — `frame`, `time` (k/fps), `fluid_particles`, `diffuse`,
//! `dropped_seeds`, `max_speed`, `front_x`, `layers`, `an`, `and`, `anl`, `dp`, `dpp`,
//! `capture`, `peel`, `fluid_pixels` — plus `file`, `velocity` ("file" or "differences"),
//! `velocity_unmatched`, `outside_domain` and `read`, the ms to read the frame) and
//! `enhance.json` ([`Summary`]: the domain, image size, pixel size and bulk count used).
//! Diffuse positions are in the input's world coordinates.

mod frames;
mod input;
mod plan;
mod settings;
#[cfg(test)]
mod tests;

pub use input::{
    differences, estimate_bulk_count, index_mismatch, load, parse_domain, particle_files,
    REORDER_THRESHOLD,
};
pub use plan::{Plan, Summary};
pub use settings::{Settings, DEFAULT_LAYERS};

use spindrift_cpu::diffuse::Aabb;

/// The domain box of an enhance run: the walls of the diffuse particles and, at its top,
/// the camera plane.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Domain {
    /// The particles' bounding box, ½ d_p lower and half its height higher (module docs).
    #[default]
    FromParticles,
    /// This box.
    Given(Aabb),
    /// `xmin,ymin,zmin,xmax,ymax,zmax` as `--domain` takes it ([`parse_domain`]), parsed
    /// where the command line checks it (after the settings, before the files).
    Text(String),
}

/// What an enhance run is asked to do (the arguments of `spindrift enhance`).
#[derive(Clone, Debug)]
pub struct EnhanceOptions {
    /// Particle files, one frame each: a glob such as `DIR/frame_*.ply` (`.ply` or `.npy`).
    pub particles: String,
    /// Particle diameter d_p (world units).
    pub particle_diameter: f32,
    /// Frames per second of the sequence (60).
    pub fps: f64,
    /// The domain box ([`Domain::FromParticles`]).
    pub domain: Domain,
    /// Depth-buffer pixel side (world units) [the particle diameter].
    pub pixel_size: Option<f32>,
    /// Seed of the diffuse stage's random numbers (1, as `run`'s default particles.seed).
    pub seed: u32,
    /// `section.key=VALUE` overrides ([`Settings::from_sets`]).
    pub sets: Vec<String>,
}

impl EnhanceOptions {
    /// The files of `particles` (a glob) with diameter `particle_diameter`, and the
    /// command line's defaults for the rest.
    pub fn new(particles: impl Into<String>, particle_diameter: f32) -> Self {
        Self {
            particles: particles.into(),
            particle_diameter,
            fps: 60.0,
            domain: Domain::FromParticles,
            pixel_size: None,
            seed: 1,
            sets: Vec::new(),
        }
    }
}
