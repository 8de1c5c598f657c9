//! # spindrift-conformance
//!
//! The conformance suite: every backend against the float64 reference (issue 5).
#![warn(missing_docs)]
