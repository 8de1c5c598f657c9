//! The diffuse system on the GPU: [`GpuDiffuse`] is the core's one driver,
//! `spindrift_core::diffuse_system::DiffuseSystem`, over the `ParticleStages` of
//! [`WgpuBackend`] (`src/particles.rs`) — bin the fluid, seed, classify, advect, compact —
//! with the pool, the fluid hash, the samples and the layers kept on the device between
//! steps. The CPU's `spindrift_cpu::diffuse::DiffuseSystem` is the same driver over the
//! CPU backend.
//!
//! ```no_run
//! # fn frame(g: &spindrift_wgpu::WgpuBackend, s: spindrift_wgpu::diffuse::GpuDiffuseSettings,
//! #          x: &[f32], v: &[f32], layers: &[spindrift_core::seeding::LayerView<'_>])
//! #          -> Result<(), spindrift_wgpu::WgpuError> {
//! use spindrift_wgpu::diffuse::GpuDiffuse;
//! let mut sys = GpuDiffuse::new(g, s)?;
//! sys.set_frame(g, x, v, layers)?; // once per frame: upload and bin
//! for _ in 0..4 {
//!     sys.step(g, 0.001, None)?; // no solids: advection in one pass
//! }
//! let particles = sys.read_back(g)?; // once per frame, for the files
//! # let _ = particles; Ok(()) }
//! ```
//!
//! **Against the CPU.** The driver bins the fluid once per frame (`set_frame`), since
//! every substep of a frame sees the same fluid. Seeding uses the same step index, the
//! core's counter-based draws and the classification at birth (neighbour counts bit for
//! bit), so the seeding decisions and the pool order equal the CPU's; the compaction is
//! stable, as the CPU's. What differs is the classification's kernel-weighted fluid
//! velocity (another fixed summation order: a few roundings), and with it the advected
//! particles' last bits, and from there the later neighbour counts of particles within
//! rounding of a class boundary.
//!
//! Read-backs per step: the seeding report (6 words), the class counts (3), the killed
//! count (1; with solids the whole pool, for `collide_solid` on the host), the pool before
//! compaction (for the ids and ages of `DiffuseTags` and the counts alive, kept on the
//! host as the CPU keeps them: the same tags wherever the pool is the same) and the count
//! alive (1); per frame `read_back` reads the living particles.

use crate::WgpuBackend;

/// The diffuse system of one scene on the GPU (see the module docs).
pub type GpuDiffuse = spindrift_core::diffuse_system::DiffuseSystem<WgpuBackend>;
/// What a [`GpuDiffuse`] is made of, in world units (the CPU's `DiffuseConfig::settings`).
pub type GpuDiffuseSettings = spindrift_core::diffuse_system::DiffuseSettings;
/// What one step did.
pub type GpuStepStats = spindrift_core::diffuse_system::StepStats;
