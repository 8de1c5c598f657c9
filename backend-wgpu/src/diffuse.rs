//! The diffuse system on the GPU: [`GpuDiffuse`] runs the step of the CPU's
//! `spindrift_cpu::diffuse::DiffuseSystem::step` — bin the fluid, seed, classify, advect,
//! compact — through the [`ParticleStages`] of [`WgpuBackend`] (`src/particles.rs`), with
//! the pool, the fluid hash, the samples and the layers kept on the device between steps.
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
//! **Against the CPU.** The CPU bins the fluid in every step; here [`GpuDiffuse::set_frame`]
//! bins it once per frame, since every substep of a frame sees the same fluid (the hash is
//! a function of its input only, so nothing changes). Seeding uses the same step index, the
//! core's counter-based draws and the classification at birth (neighbour counts bit for
//! bit), so the seeding decisions and the pool order equal the CPU's; the compaction is
//! stable, as the CPU's. What differs is the classification's kernel-weighted fluid
//! velocity (another fixed summation order: a few roundings), and with it the advected
//! particles' last bits, and from there the later neighbour counts of particles within
//! rounding of a class boundary.
//!
//! Read-backs per step: the seeding report (6 words), the class counts (3), the killed
//! count (1; with solids the whole pool, for `collide_solid` on the host), the pool before
//! compaction (for the ids and ages of [`DiffuseTags`], kept on the host as the CPU keeps
//! them: the same tags wherever the pool is the same) and the count alive (1); per frame
//! [`GpuDiffuse::read_back`] reads the living particles.

use crate::{WgpuBackend, WgpuBuffer, WgpuError, WgpuFluidGrid, WgpuPool};
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::particles::{
    AdvectParams, ClassCounts, ClassifyParams, Collider, DiffuseParticle, ParticleStages,
};
use spindrift_core::seeding::{check_layer, LayerView, ProjectedGrid, SeedContext, SeedParams};
use spindrift_core::tags::DiffuseTags;
use spindrift_core::traits::Backend;
use spindrift_core::CoreError;
use std::time::Instant;

/// What a [`GpuDiffuse`] is made of, in world units: the CPU system's configuration after
/// its conversion (`DiffuseSystem::classify_params`, `advect_params`, `capacity`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuDiffuseSettings {
    /// Seed of the counter-based random numbers.
    pub seed: u32,
    /// Emission parameters.
    pub seeding: SeedParams,
    /// The projected grid (one node per depth-buffer pixel).
    pub grid: ProjectedGrid,
    /// d_p, world units.
    pub particle_diameter: f32,
    /// Classification radius (the fluid hash is built for it) and thresholds.
    pub classify: ClassifyParams,
    /// Force laws, walls (the domain: the fluid hash covers it) and gravity (whose length
    /// sets the seeding's time scale).
    pub advect: AdvectParams,
    /// Pool capacity (`n_seed·n_node + n_max` on the CPU).
    pub capacity: usize,
}

/// Milliseconds per stage of one [`GpuDiffuse::step`] (each stage waits for its counts).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuDiffuseTimings {
    /// Seeding.
    pub seed_ms: f64,
    /// Classification.
    pub classify_ms: f64,
    /// Advection.
    pub advect_ms: f64,
    /// Compaction.
    pub compact_ms: f64,
    /// The whole step.
    pub total_ms: f64,
}

/// What one step did (the CPU's `StepStats`, less the counts after compaction, which need
/// the pool: [`GpuDiffuse::read_back`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuStepStats {
    /// The step number the random numbers used.
    pub step: u32,
    /// Seeds written into the pool.
    pub seeded: u32,
    /// Seeds written per class at birth.
    pub seeded_per_class: ClassCounts,
    /// Seeds dropped because the pool was full.
    pub dropped_seeds: u32,
    /// Candidate slots whose probability reached 1.
    pub saturated_slots: u32,
    /// Particles removed by compaction.
    pub removed: u32,
    /// Particles killed for non-finite state.
    pub invalid: u32,
    /// Particles per class as classified (before advection and compaction).
    pub classified: ClassCounts,
    /// Stage timings.
    pub timings: GpuDiffuseTimings,
}

/// The device buffers of one layer: depth (world units), velocity (3 per pixel), y.
#[derive(Debug)]
struct LayerBuffers {
    depth: WgpuBuffer,
    velocity: WgpuBuffer,
    y: WgpuBuffer,
}

/// The diffuse system of one scene on the GPU (see the module docs).
#[derive(Debug)]
pub struct GpuDiffuse {
    settings: GpuDiffuseSettings,
    pool: WgpuPool,
    grid: WgpuFluidGrid,
    samples: WgpuBuffer,
    fluid: Option<(WgpuBuffer, WgpuBuffer)>,
    layers: Vec<LayerBuffers>,
    active_layers: usize,
    framed: bool,
    step: u32,
    host: Vec<DiffuseParticle>,
    /// Ids and ages in pool order, as the CPU's `DiffuseSystem` keeps them.
    tags: DiffuseTags,
    /// The pool before compaction (read back for the tags).
    before_compact: Vec<DiffuseParticle>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Uploads `src` into `slot`, reallocating it when the length changed.
fn upload_into(g: &WgpuBackend, slot: &mut WgpuBuffer, src: &[f32]) -> Result<(), WgpuError> {
    if slot.len != src.len() {
        *slot = g.alloc(src.len())?;
    }
    g.upload(slot, src)
}

impl GpuDiffuse {
    /// Allocates the pool (`settings.capacity`), its samples and the fluid hash over the
    /// domain of `settings.advect`.
    pub fn new(g: &WgpuBackend, settings: GpuDiffuseSettings) -> Result<Self, WgpuError> {
        settings.seeding.validate()?;
        settings.grid.validate()?;
        settings.advect.domain.validate()?;
        let pool = g.alloc_pool(settings.capacity)?;
        let grid = g.alloc_fluid_grid(&settings.advect.domain, settings.classify.radius)?;
        let samples_len = settings
            .capacity
            .checked_mul(4)
            .ok_or(CoreError::Capacity {
                what: "diffuse samples",
                capacity: usize::MAX / 4,
            })?;
        Ok(Self {
            samples: g.alloc(samples_len)?,
            settings,
            pool,
            grid,
            fluid: None,
            layers: Vec::new(),
            active_layers: 0,
            framed: false,
            step: 0,
            host: Vec::new(),
            tags: DiffuseTags::with_capacity(settings.capacity),
            before_compact: Vec::new(),
        })
    }

    /// The frame's input: uploads the fluid (positions and velocities, 3 floats per
    /// particle, world units) and bins it, and uploads the analysed layers (surface first;
    /// none: no seeding). Every [`Self::step`] until the next call uses them.
    pub fn set_frame(
        &mut self,
        g: &WgpuBackend,
        fluid_positions: &[f32],
        fluid_velocities: &[f32],
        layers: &[LayerView<'_>],
    ) -> Result<(), WgpuError> {
        if layers.len() > MAX_LAYERS {
            return Err(CoreError::Capacity {
                what: "depth layers",
                capacity: MAX_LAYERS,
            }
            .into());
        }
        let nodes = self.settings.grid.dims.len();
        for l in layers {
            check_layer(l, nodes)?;
        }
        if self.fluid.is_none() {
            self.fluid = Some((g.alloc(0)?, g.alloc(0)?));
        }
        if let Some((x, v)) = self.fluid.as_mut() {
            upload_into(g, x, fluid_positions)?;
            upload_into(g, v, fluid_velocities)?;
            g.bin_fluid(x, v, &mut self.grid)?;
        }
        while self.layers.len() < layers.len() {
            self.layers.push(LayerBuffers {
                depth: g.alloc(0)?,
                velocity: g.alloc(0)?,
                y: g.alloc(0)?,
            });
        }
        for (b, l) in self.layers.iter_mut().zip(layers) {
            upload_into(g, &mut b.depth, l.depth_world)?;
            upload_into(g, &mut b.velocity, l.velocity)?;
            upload_into(g, &mut b.y, l.y)?;
        }
        self.active_layers = layers.len();
        self.framed = true;
        Ok(())
    }

    /// One step of `dt` seconds against the frame of [`Self::set_frame`]: seed, classify,
    /// advect (`solids`: None for none, the walls only, in one pass on the device; a host
    /// collider reads the pool back), compact.
    pub fn step(
        &mut self,
        g: &WgpuBackend,
        dt: f32,
        solids: Option<&dyn Collider>,
    ) -> Result<GpuStepStats, WgpuError> {
        if !self.framed {
            return Err(CoreError::InvalidParameter {
                name: "diffuse step before set_frame",
                value: self.step as f64,
            }
            .into());
        }
        let t_all = Instant::now();
        let s = &self.settings;
        let ctx = SeedContext::new(
            &s.seeding,
            &s.grid,
            s.particle_diameter,
            s.advect.gravity.length(),
            s.seed,
            self.step,
            dt,
        )?;
        let mut st = GpuStepStats {
            step: self.step,
            ..GpuStepStats::default()
        };

        let t = Instant::now();
        let views: Vec<_> = self.layers[..self.active_layers]
            .iter()
            .map(|b| spindrift_core::seeding::SeedLayer {
                depth_world: &b.depth,
                velocity: &b.velocity,
                y: &b.y,
            })
            .collect();
        let before = self.pool.len();
        let rep = g.seed(&ctx, &views, &self.grid, &s.classify, &mut self.pool)?;
        self.tags.born(self.pool.len() - before);
        (st.seeded, st.dropped_seeds, st.saturated_slots) =
            (rep.seeded, rep.dropped, rep.saturated);
        st.seeded_per_class = rep.per_class;
        st.timings.seed_ms = ms(t);

        let t = Instant::now();
        st.classified = g.classify(&self.grid, &s.classify, &mut self.pool, &mut self.samples)?;
        st.timings.classify_ms = ms(t);

        let t = Instant::now();
        st.invalid = match solids {
            None => g.advect_without_solids(&s.advect, dt, &self.samples, &mut self.pool)?,
            Some(c) => g.advect(&s.advect, dt, &self.samples, c, &mut self.pool)?,
        };
        self.tags.age(dt);
        st.timings.advect_ms = ms(t);

        let t = Instant::now();
        if !self.pool.is_empty() {
            self.before_compact
                .resize(self.pool.len(), DiffuseParticle::default());
            g.download_pool(&self.pool, &mut self.before_compact)?;
            self.tags.retain_alive(&self.before_compact);
        }
        st.removed = g.compact(&mut self.pool)?;
        st.timings.compact_ms = ms(t);

        self.step = self.step.wrapping_add(1);
        st.timings.total_ms = ms(t_all);
        Ok(st)
    }

    /// Reads the living particles back (pool order) and returns them; [`Self::particles`]
    /// keeps them until the next read-back.
    pub fn read_back(&mut self, g: &WgpuBackend) -> Result<&[DiffuseParticle], WgpuError> {
        self.host
            .resize(self.pool.len(), DiffuseParticle::default());
        g.download_pool(&self.pool, &mut self.host)?;
        Ok(&self.host)
    }

    /// The particles of the last [`Self::read_back`].
    pub fn particles(&self) -> &[DiffuseParticle] {
        &self.host
    }

    /// Adds particles by hand, as seeds are added (what does not fit is dropped); returns
    /// how many were dropped.
    pub fn insert(
        &mut self,
        g: &WgpuBackend,
        particles: &[DiffuseParticle],
    ) -> Result<usize, WgpuError> {
        let (added, dropped) = g.append_pool(&mut self.pool, particles)?;
        self.tags.born(added);
        Ok(dropped)
    }

    /// Ids and ages of the living particles, in pool order ([`DiffuseTags`]).
    pub fn tags(&self) -> &DiffuseTags {
        &self.tags
    }

    /// Living particles on the device.
    pub fn len(&self) -> usize {
        self.pool.len()
    }
    /// True without living particles.
    pub fn is_empty(&self) -> bool {
        self.pool.is_empty()
    }
    /// The pool's fixed capacity.
    pub fn capacity(&self) -> usize {
        self.pool.capacity()
    }
    /// The device pool.
    pub fn pool(&self) -> &WgpuPool {
        &self.pool
    }
    /// The step number the next step's random numbers use.
    pub fn step_index(&self) -> u32 {
        self.step
    }
    /// Sets the step number (to resume a run exactly).
    pub fn set_step_index(&mut self, step: u32) {
        self.step = step;
    }
    /// The settings.
    pub fn settings(&self) -> &GpuDiffuseSettings {
        &self.settings
    }
    /// The longest step for which the emitted amount stays exactly proportional to dt (as
    /// the CPU's `DiffuseSystem::max_invariant_dt`).
    pub fn max_invariant_dt(&self) -> f32 {
        let s = &self.settings;
        s.seeding
            .max_invariant_dt(s.particle_diameter, s.advect.gravity.length())
    }
}
