//! # spindrift-core
//!
//! The `no_std` mathematics of spindrift (Qiu et al. 2016, "Novel fluid detail enhancement
//! based on multi-layer depth regression analysis and FLIP fluid simulation"), with the
//! corrections of `docs/DESIGN.md` §7:
//!
//! * [`guided`] — the guided filter (eq. 4–8) on clipped windows, with box sums whose cost
//!   does not depend on the radius, and the multi-scale detail feature.
//! * [`surface`] — the surface features x1 (detail), x2 (mean curvature), x3 (velocity
//!   change), dimensionless by fixed scene scales.
//! * [`regression`] — the logistic model, the cost `E = E_s + μ·E_t` (eq. 9, 10), the
//!   gradient updates (eq. 11, 12), the exact y minimiser, a Newton θ step and the solver
//!   schedules (the literal paper schedule stays selectable).
//! * [`level`] — level features across peeled layers (eq. 13, 14), the ω-blend and the
//!   interpolation between layers.
//! * [`reduce`] — the fixed summation order every backend reproduces.
//! * [`rng`] — counter-based random numbers shared by every backend.
//! * [`diffuse`] — the diffuse-particle force laws (eq. 15, corrected sign).
//! * [`traits`] — the kernel traits a backend implements, and [`analysis`], the per-frame
//!   orchestration written once against them.
//!
//! ## For users
//! Pick a backend crate (`spindrift-cpu`, `spindrift-wgpu`), build an
//! [`analysis::Analyzer`] for it and feed it one frame of depth layers at a time.
//!
//! ## For engine integrators
//! An engine that owns its liquid (particles, a depth buffer it renders itself) needs
//! nothing else from spindrift. Per frame:
//! 1. Render the liquid from above into a **depth image** (world units below the camera
//!    plane, `f32::INFINITY` or [`EMPTY`] where there is no liquid; pixel (x, z) at flat
//!    index `z·width + x`, y up) and a **velocity image** (3 floats per pixel, the liquid's
//!    velocity at the surface point). With peeling, one pair per layer, surface first.
//! 2. [`analysis::Analyzer::set_layer`] and [`analysis::Analyzer::analyze_layer`] for each
//!    layer, [`analysis::Analyzer::analyze_levels`], read the criterion y per layer
//!    ([`analysis::Analyzer::y`], then the backend's `download`), and
//!    [`analysis::Analyzer::end_frame`]. The analyzer carries y and θ from frame to frame:
//!    keep one per camera, and feed frames in order.
//! 3. Seeds: build a [`seeding::SeedContext`] for the step (dt, the frame number as the
//!    RNG's step, your seed), and per pixel [`seeding::column_may_emit`] (skip still
//!    water), [`seeding::Column::gather`], then [`seeding::seed_slot`] for each of the
//!    `n_seed` slots. A candidate gets its class from your own neighbour count
//!    ([`diffuse::classify`], bulk count from [`particles::bulk_count`]) and becomes a
//!    particle if [`seeding::Candidate::accepts`] its class's emission scale
//!    ([`seeding::seed_particle`]).
//! 4. The diffuse particles are then yours: move them with [`diffuse::spray_step`],
//!    [`diffuse::foam_step`] and [`diffuse::bubble_velocity_exact`] (or let
//!    `spindrift_cpu::diffuse::DiffuseSystem` do classification, advection and the pool).
//!
//! Scales are the engine's: [`SceneScales`] takes the particle diameter, the pixel size
//! and the camera-to-floor distance; features are made dimensionless by them, so a scene
//! in centimetres behaves as one in metres. `examples/examples/engine_integration.rs` is a
//! complete engine loop; `examples/embedded` uses steps 3–4 with no allocator, for
//! `thumbv7em-none-eabihf`. Without `alloc` the core still offers every per-pixel and
//! per-particle function (seeding, force laws, the regression model, the guided filter's
//! pieces); the [`analysis::Analyzer`] needs a backend (`spindrift-cpu`, `spindrift-wgpu`,
//! or your own implementation of [`traits::AnalysisBackend`]).
//!
//! ## For implementors
//! Implement [`traits::Backend`], [`traits::ImageStages`] and [`traits::Regression`]. Each
//! method maps one of the pure per-pixel functions of this crate over buffers; the
//! conformance crate checks the result against the float64 reference in
//! [`reference`](mod@reference).
#![no_std]
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// Math code: index loops over small fixed matrices read like the equations they implement,
// and `!(x > 0)` is the deliberate NaN-rejecting form of a comparison.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

/// The snippets of `core/README.md`, compiled and run by `cargo test --doc`.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod advect;
pub mod analysis;
pub mod bin;
pub mod capture;
pub mod classify;
pub mod diffuse;
#[cfg(feature = "alloc")]
pub mod diffuse_system;
pub mod error;
pub mod flip;
pub mod guided;
pub mod image;
pub mod level;
pub mod math;
pub mod optics;
pub mod params;
pub mod particles;
pub mod reduce;
#[cfg(feature = "alloc")]
pub mod reference;
pub mod regression;
pub mod rng;
pub mod seeding;
pub mod surface;
#[cfg(feature = "alloc")]
pub mod tags;
pub mod traits;

pub use error::{CoreError, Error, ErrorKind};
pub use image::{is_fluid, Dims, EMPTY};
pub use math::Real;
pub use params::{AnalysisParams, SceneScales, SolverKind};
