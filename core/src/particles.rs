//! Particle kernel traits for diffuse materials (issue 4): placeholder.
