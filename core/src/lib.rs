//! # spindrift-core
//!
//! The `no_std` mathematics of spindrift (Qiu et al. 2016, "Novel fluid detail enhancement
//! based on multi-layer depth regression analysis and FLIP fluid simulation"), with the
//! corrections of `SPEC.md`:
//!
//! * [`guided`] — the guided filter (eq. 4–8) on clipped windows, with box sums whose cost
//!   does not depend on the radius, and the multi-scale detail feature.
//! * [`features`] — the surface features x1 (detail), x2 (mean curvature), x3 (velocity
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
//! ## For implementors
//! Implement [`traits::Backend`], [`traits::ImageStages`] and [`traits::Regression`]. Each
//! method maps one of the pure per-pixel functions of this crate over buffers; the
//! conformance crate checks the result against the float64 reference in [`reference`].
#![no_std]
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// Math code: index loops over small fixed matrices read like the equations they implement,
// and `!(x > 0)` is the deliberate NaN-rejecting form of a comparison.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod analysis;
pub mod capture;
pub mod diffuse;
pub mod error;
pub mod features;
pub mod flip;
pub mod guided;
pub mod image;
pub mod level;
pub mod math;
pub mod params;
pub mod particles;
pub mod reduce;
#[cfg(feature = "alloc")]
pub mod reference;
pub mod regression;
pub mod rng;
pub mod seeding;
pub mod traits;

pub use error::{CoreError, Error, ErrorKind};
pub use image::{is_fluid, Dims, EMPTY};
pub use math::Real;
pub use params::{AnalysisParams, SceneScales, SolverKind};
