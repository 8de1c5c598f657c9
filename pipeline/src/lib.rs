//! spindrift's pipeline as a library: what `spindrift run` and `spindrift enhance` do, for an
//! engine to embed without the command line or any file.
//!
//! * [`scene`]: scene files (TOML) and the presets of docs/DESIGN.md §5 ([`scene::load`],
//!   [`scene::from_toml`], `--set` overrides with [`scene::apply_set`]) into a validated
//!   [`Scene`].
//! * [`Pipeline`]: one scene frame by frame — the FLIP update, then the [`Enhancer`] over
//!   the solver's particles — generic over the analysis backend
//!   ([`spindrift_core::traits::AnalysisBackend`]; the CPU's by default, the GPU's with the
//!   `wgpu` feature). [`Pipeline::step_frame`] returns the frame's layers, criterion and
//!   [`FrameStats`]; [`Pipeline::step_frame_overlapped`] the same frames with the enhancer
//!   of one beside the FLIP of the next.
//! * [`Enhancer`]: capture, peeling, analysis and the diffuse stage (spray, foam,
//!   bubbles) over any particles: [`Enhancer::process`] takes a frame's positions and
//!   velocities.
//! * [`enhance`]: `spindrift enhance` without its command line: a folder (a glob) of PLY
//!   or `.npy` particle files read and checked, the domain and camera inferred, every frame
//!   through an [`Enhancer`] with what `run` writes ([`enhance::Plan`]).
//! * Files, for those who want them: [`ply`] (fluid and diffuse PLY, read and write),
//!   [`npy`] and [`io`] (`.npy`, atomic writes, `stats.jsonl`), [`preview`] (preview
//!   images and heat maps).
//! * [`limits`] and [`memory`]: the documented limits (README, "Bad input") and the
//!   memory estimate every scene is checked against before anything is allocated.
//!
//! Every fallible function returns [`Error`]; [`Error::one_line`] is the one-line message
//! that `spindrift` prints.
//!
//! ```
//! use spindrift_pipeline::{scene, Pipeline};
//!
//! let sets = ["domain.cells=[24,16,12]".to_string()];
//! let text = scene::preset("dam-break")?;
//! let mut pipe = Pipeline::new(scene::from_toml(text, "dam-break", &sets)?)?;
//! for _ in 0..2 {
//!     let frame = pipe.step_frame()?;
//!     let diffuse = pipe.diffuse().unwrap_or_default();
//!     println!("frame {}: {} fluid, {} diffuse", frame.frame, frame.stats.fluid_particles, diffuse.len());
//! }
//! # Ok::<(), spindrift_pipeline::Error>(())
//! ```

#![warn(missing_docs)]

pub mod enhance;
pub mod enhancer;
pub mod error;
pub mod io;
pub mod limits;
pub mod memory;
pub mod npy;
mod pipeline;
pub mod ply;
pub mod preview;
pub mod scene;

pub use enhancer::{DiffuseCounts, Enhanced, Enhancer, EnhancerConfig, StageTimes};
pub use error::{Error, Result};
pub use pipeline::{diffuse_config, enhancer_config, FrameOutput, FrameStats, Pipeline};
pub use scene::Scene;
