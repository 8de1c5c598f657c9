//! # spindrift-wgpu
//!
//! The wgpu (WGSL compute) backend of spindrift (issue 5). Placeholder until it lands.
#![warn(missing_docs)]
