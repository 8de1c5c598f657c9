//! Seeding of diffuse particles (issue 4): placeholder, filled by the diffuse work.
