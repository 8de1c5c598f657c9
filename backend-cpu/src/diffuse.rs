//! Diffuse particles on the CPU (issue 4): placeholder.
