//! The diffuse system (paper §5, §6.4): one driver over [`ParticleStages`], the same for
//! every backend. Per frame [`DiffuseSystem::set_frame`] takes the fluid and the analysed
//! layers (uploaded once, the fluid binned once: every substep of a frame sees the same
//! fluid); per step [`DiffuseSystem::step`] seeds, classifies, advects and compacts, and
//! keeps the ids and ages of [`DiffuseTags`] beside the pool.
//!
//! ## For users
//! Build the [`DiffuseSettings`] (world units; the CPU backend's `DiffuseConfig` converts a
//! scene's configuration into them), then per frame `set_frame` and `step` for each
//! substep, and [`DiffuseSystem::read_back`] when the particles are needed on the host.
//!
//! ## For implementors
//! The backends differ in their [`ParticleStages`] methods only. A backend whose pool lives
//! in host memory returns it from [`ParticleStages::host_pool`]: the driver then reads
//! births and deaths there (and reports the births' position sum) instead of downloading
//! the pool before each compaction.

use crate::error::{check_len, CoreError};
use crate::level::MAX_LAYERS;
use crate::particles::{
    AdvectParams, ClassCounts, ClassifyParams, Collider, DiffuseParticle, NoSolids, ParticleStages,
};
use crate::seeding::{check_layer, LayerView, ProjectedGrid, SeedContext, SeedLayer, SeedParams};
use crate::tags::DiffuseTags;
use alloc::vec::Vec;

/// What a [`DiffuseSystem`] is made of, in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffuseSettings {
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
    /// Pool capacity, `n_seed·n_node + n_max` (paper §6.4).
    pub capacity: usize,
}

impl DiffuseSettings {
    /// Rejects settings no step could run with.
    pub fn validate(&self) -> Result<(), CoreError> {
        self.seeding.validate()?;
        self.grid.validate()?;
        self.advect.domain.validate()?;
        let d = self.particle_diameter;
        if !(d.is_finite() && d > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "particle_diameter",
                value: d as f64,
            });
        }
        Ok(())
    }

    /// The longest step for which the emitted amount stays exactly proportional to dt.
    pub fn max_invariant_dt(&self) -> f32 {
        self.seeding
            .max_invariant_dt(self.particle_diameter, self.advect.gravity.length())
    }
}

/// Milliseconds per stage of one step (zeros without the `std` feature, which has the
/// clock).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DiffuseTimings {
    /// Binning the fluid particles (in the step's frame's [`DiffuseSystem::set_frame`],
    /// reported by the frame's first step).
    pub bin_ms: f64,
    /// Seeding.
    pub seed_ms: f64,
    /// Classification (and the fluid velocity at each particle).
    pub classify_ms: f64,
    /// Advection and collisions.
    pub advect_ms: f64,
    /// Compaction (with the tags' bookkeeping).
    pub compact_ms: f64,
    /// The whole step: the `dp` column of Table 1 / `stats.jsonl`.
    pub total_ms: f64,
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// The step number the random numbers used.
    pub step: u32,
    /// Seeds written into the pool.
    pub seeded: u32,
    /// Seeds written per class at birth.
    pub seeded_per_class: ClassCounts,
    /// Sum of the seeds' birth positions (world units; divide by `seeded` for their
    /// centroid); `None` where the pool is not in host memory.
    pub seeded_position_sum: Option<[f64; 3]>,
    /// Seeds dropped because the pool was full (`dropped_seeds`).
    pub dropped_seeds: u32,
    /// Candidate slots whose probability reached 1 (dt too long for the rate).
    pub saturated_slots: u32,
    /// Particles removed by compaction (`t_life ≤ 0`, including `invalid`).
    pub removed: u32,
    /// Particles killed for non-finite state.
    pub invalid: u32,
    /// Particles per class as classified (before advection and compaction).
    pub classified: ClassCounts,
    /// Living particles per class after the step (`diffuse` of `stats.jsonl`), by the
    /// class they were advected with.
    pub counts: ClassCounts,
    /// Stage timings.
    pub timings: DiffuseTimings,
}

/// A stage clock: milliseconds since it started (0 without `std`).
struct Clock {
    #[cfg(feature = "std")]
    t: std::time::Instant,
}

impl Clock {
    fn start() -> Self {
        Self {
            #[cfg(feature = "std")]
            t: std::time::Instant::now(),
        }
    }
    fn ms(&self) -> f64 {
        #[cfg(feature = "std")]
        {
            self.t.elapsed().as_secs_f64() * 1e3
        }
        #[cfg(not(feature = "std"))]
        {
            0.0
        }
    }
}

/// The device buffers of one layer: depth (world units), velocity (3 per pixel), y.
struct LayerBuffers<B: ParticleStages> {
    depth: B::Buffer,
    velocity: B::Buffer,
    y: B::Buffer,
}

/// The diffuse system of one scene on a backend `B` (see the module docs).
pub struct DiffuseSystem<B: ParticleStages> {
    settings: DiffuseSettings,
    pool: B::Pool,
    grid: B::FluidGrid,
    samples: B::Buffer,
    fluid: Option<(B::Buffer, B::Buffer)>,
    layers: Vec<LayerBuffers<B>>,
    active_layers: usize,
    framed: bool,
    /// Keep the frame's fluid and layer buffers between frames (see
    /// [`DiffuseSystem::keep_buffers`]).
    keep: bool,
    bin_ms: f64,
    step: u32,
    /// Ids and ages in pool order.
    tags: DiffuseTags,
    /// The living particles of the last read-back.
    host: Vec<DiffuseParticle>,
    /// The pool before compaction, for the tags (backends without a host pool).
    before_compact: Vec<DiffuseParticle>,
}

impl<B: ParticleStages> Clone for DiffuseSystem<B>
where
    B::Pool: Clone,
    B::FluidGrid: Clone,
    B::Buffer: Clone,
{
    fn clone(&self) -> Self {
        Self {
            settings: self.settings,
            pool: self.pool.clone(),
            grid: self.grid.clone(),
            samples: self.samples.clone(),
            fluid: self.fluid.clone(),
            layers: self
                .layers
                .iter()
                .map(|l| LayerBuffers {
                    depth: l.depth.clone(),
                    velocity: l.velocity.clone(),
                    y: l.y.clone(),
                })
                .collect(),
            active_layers: self.active_layers,
            framed: self.framed,
            keep: self.keep,
            bin_ms: self.bin_ms,
            step: self.step,
            tags: self.tags.clone(),
            host: self.host.clone(),
            before_compact: Vec::new(),
        }
    }
}

impl<B: ParticleStages> core::fmt::Debug for DiffuseSystem<B> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("DiffuseSystem")
            .field("settings", &self.settings)
            .field("step", &self.step)
            .field("layers", &self.active_layers)
            .field("tags", &self.tags.len())
            .finish()
    }
}

/// Uploads `src` into `slot`, reallocating it when the length changed.
fn upload_into<B: ParticleStages>(
    b: &B,
    slot: &mut B::Buffer,
    src: &[f32],
) -> Result<(), B::Error> {
    if b.len(slot) != src.len() {
        *slot = b.alloc(src.len())?;
    }
    b.upload(slot, src)
}

/// Counts per class of the particles compaction keeps.
fn count_alive(pool: &[DiffuseParticle]) -> ClassCounts {
    let mut c = ClassCounts::default();
    for p in pool.iter().filter(|p| p.is_alive()) {
        c.add(p.class());
    }
    c
}

impl<B: ParticleStages> DiffuseSystem<B> {
    /// Allocates the pool (`settings.capacity`), its samples and the fluid hash over the
    /// domain of `settings.advect`.
    pub fn new(b: &B, settings: DiffuseSettings) -> Result<Self, B::Error> {
        settings.validate()?;
        let pool = b.alloc_pool(settings.capacity)?;
        let grid = b.alloc_fluid_grid(&settings.advect.domain, settings.classify.radius)?;
        let samples_len = settings
            .capacity
            .checked_mul(4)
            .ok_or(CoreError::Capacity {
                what: "diffuse samples",
                capacity: usize::MAX / 4,
            })?;
        Ok(Self {
            samples: b.alloc(samples_len)?,
            settings,
            pool,
            grid,
            fluid: None,
            layers: Vec::new(),
            active_layers: 0,
            framed: false,
            keep: true,
            bin_ms: 0.0,
            step: 0,
            tags: DiffuseTags::with_capacity(settings.capacity),
            host: Vec::new(),
            before_compact: Vec::new(),
        })
    }

    /// The frame's input: uploads the fluid (positions and velocities, 3 floats per
    /// particle, world units) and bins it, and uploads the analysed layers (surface first;
    /// none: no seeding). Every [`Self::step`] until the next call uses them.
    pub fn set_frame(
        &mut self,
        b: &B,
        fluid_positions: &[f32],
        fluid_velocities: &[f32],
        layers: &[LayerView<'_>],
    ) -> Result<(), B::Error> {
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
        check_len(
            "fluid velocities",
            fluid_positions.len(),
            fluid_velocities.len(),
        )?;
        let t = Clock::start();
        let (mut x, mut v) = match self.fluid.take() {
            Some(f) => f,
            None => (b.alloc(0)?, b.alloc(0)?),
        };
        upload_into(b, &mut x, fluid_positions)?;
        upload_into(b, &mut v, fluid_velocities)?;
        b.bin_fluid(&x, &v, &mut self.grid)?;
        if self.keep {
            // Otherwise they go now: the hash holds what the steps need.
            self.fluid = Some((x, v));
        }
        self.bin_ms = t.ms();
        while self.layers.len() < layers.len() {
            self.layers.push(LayerBuffers {
                depth: b.alloc(0)?,
                velocity: b.alloc(0)?,
                y: b.alloc(0)?,
            });
        }
        for (buf, l) in self.layers.iter_mut().zip(layers) {
            upload_into(b, &mut buf.depth, l.depth_world)?;
            upload_into(b, &mut buf.velocity, l.velocity)?;
            upload_into(b, &mut buf.y, l.y)?;
        }
        self.active_layers = layers.len();
        self.framed = true;
        Ok(())
    }

    /// Bins the frame's fluid from buffers the caller holds (positions and velocities, 3
    /// floats per particle): the fluid half of [`Self::set_frame`], for a caller whose
    /// particles are already on the backend.
    pub fn bin(
        &mut self,
        b: &B,
        positions: &B::Buffer,
        velocities: &B::Buffer,
    ) -> Result<(), B::Error> {
        self.bin_with(|grid| b.bin_fluid(positions, velocities, grid))
    }

    /// Bins the frame's fluid by `f` on the backend's hash itself (a host backend's own
    /// binning from host slices, without an upload: the CPU's `FluidGrid::build`), timed
    /// as the step's `bin_ms`.
    pub fn bin_with(
        &mut self,
        f: impl FnOnce(&mut B::FluidGrid) -> Result<(), B::Error>,
    ) -> Result<(), B::Error> {
        let t = Clock::start();
        f(&mut self.grid)?;
        self.bin_ms = t.ms();
        self.framed = true;
        Ok(())
    }

    /// One step of `dt` seconds against the frame of [`Self::set_frame`]: seed, classify,
    /// advect (`solids`: None for none; the domain walls always bound the particles),
    /// compact.
    pub fn step(
        &mut self,
        b: &B,
        dt: f32,
        solids: Option<&dyn Collider>,
    ) -> Result<StepStats, B::Error> {
        let layers = core::mem::take(&mut self.layers);
        let mut views: heapless::Vec<SeedLayer<'_, B::Buffer>, MAX_LAYERS> = heapless::Vec::new();
        for l in &layers[..self.active_layers.min(layers.len())] {
            // At most MAX_LAYERS: set_frame checked.
            let _ = views.push(SeedLayer {
                depth_world: &l.depth,
                velocity: &l.velocity,
                y: &l.y,
            });
        }
        let r = self.step_with(b, &views, dt, solids);
        drop(views);
        self.layers = layers;
        r
    }

    /// [`Self::step`] with the frame's layers given by the caller (surface first, at most
    /// [`MAX_LAYERS`], each of the projected grid's size: a backend checks them), after
    /// [`Self::bin`] or [`Self::bin_with`]: for a caller whose layers are already buffers
    /// of the backend (on the CPU, the host vectors of the capture and the analysis).
    pub fn step_with(
        &mut self,
        b: &B,
        layers: &[SeedLayer<'_, B::Buffer>],
        dt: f32,
        solids: Option<&dyn Collider>,
    ) -> Result<StepStats, B::Error> {
        if !self.framed {
            return Err(CoreError::InvalidParameter {
                name: "diffuse step before set_frame",
                value: self.step as f64,
            }
            .into());
        }
        let t_all = Clock::start();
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
        let mut st = StepStats {
            step: self.step,
            ..StepStats::default()
        };
        st.timings.bin_ms = core::mem::take(&mut self.bin_ms);

        let t = Clock::start();
        if layers.len() > MAX_LAYERS {
            return Err(CoreError::Capacity {
                what: "depth layers",
                capacity: MAX_LAYERS,
            }
            .into());
        }
        let before = b.pool_len(&self.pool);
        let rep = b.seed(&ctx, layers, &self.grid, &s.classify, &mut self.pool)?;
        let after = b.pool_len(&self.pool);
        self.tags.born(after.saturating_sub(before));
        (st.seeded, st.dropped_seeds, st.saturated_slots) =
            (rep.seeded, rep.dropped, rep.saturated);
        st.seeded_per_class = rep.per_class;
        st.seeded_position_sum = b.host_pool(&self.pool).map(|p| {
            let mut sum = [0.0f64; 3];
            for q in p.get(before..).unwrap_or(&[]) {
                for (acc, x) in sum.iter_mut().zip(q.position) {
                    *acc += x as f64;
                }
            }
            sum
        });
        st.timings.seed_ms = t.ms();

        let t = Clock::start();
        st.classified = b.classify(&self.grid, &s.classify, &mut self.pool, &mut self.samples)?;
        st.timings.classify_ms = t.ms();

        let t = Clock::start();
        st.invalid = b.advect(
            &s.advect,
            dt,
            &self.samples,
            solids.unwrap_or(&NoSolids),
            &mut self.pool,
        )?;
        self.tags.age(dt);
        st.timings.advect_ms = t.ms();

        let t = Clock::start();
        st.counts = match b.host_pool(&self.pool) {
            Some(p) => {
                self.tags.retain_alive(p);
                count_alive(p)
            }
            None => {
                let n = b.pool_len(&self.pool);
                self.before_compact.resize(n, DiffuseParticle::default());
                if n > 0 {
                    b.download_pool(&self.pool, &mut self.before_compact)?;
                }
                self.tags.retain_alive(&self.before_compact);
                count_alive(&self.before_compact)
            }
        };
        st.removed = b.compact(&mut self.pool)?;
        st.timings.compact_ms = t.ms();

        self.step = self.step.wrapping_add(1);
        st.timings.total_ms = t_all.ms();
        Ok(st)
    }

    /// Keeps the frame's buffers (the fluid's upload, the layers) for the next frame
    /// (`true`, the default: a device reuses them) or frees them as soon as they are not
    /// needed: the fluid's after binning, the layers' at [`Self::end_frame`] (for a
    /// backend whose buffers are host memory, where every buffer is a copy).
    pub fn keep_buffers(&mut self, keep: bool) {
        self.keep = keep;
    }

    /// Ends the frame: without [`Self::keep_buffers`], frees the layers' buffers (a step
    /// needs a new [`Self::set_frame`] or [`Self::bin`] after this either way).
    pub fn end_frame(&mut self) {
        if !self.keep {
            self.layers.clear();
            self.fluid = None;
        }
        self.active_layers = 0;
        self.framed = false;
    }

    /// Reads the living particles back (pool order) and returns them; [`Self::particles`]
    /// keeps them until the next read-back.
    pub fn read_back(&mut self, b: &B) -> Result<&[DiffuseParticle], B::Error> {
        self.host
            .resize(b.pool_len(&self.pool), DiffuseParticle::default());
        b.download_pool(&self.pool, &mut self.host)?;
        Ok(&self.host)
    }

    /// The particles of the last [`Self::read_back`].
    pub fn particles(&self) -> &[DiffuseParticle] {
        &self.host
    }

    /// Adds particles by hand, as seeds are added (what does not fit is dropped); returns
    /// how many were dropped. Those added get fresh ids and age 0.
    pub fn insert(&mut self, b: &B, particles: &[DiffuseParticle]) -> Result<usize, B::Error> {
        let (added, dropped) = b.append_pool(&mut self.pool, particles)?;
        self.tags.born(added);
        Ok(dropped)
    }

    /// Ids and ages of the living particles, in pool order ([`DiffuseTags`]).
    pub fn tags(&self) -> &DiffuseTags {
        &self.tags
    }

    /// The pool and the tags, for a backend's own host operations (clearing, restarts);
    /// whoever changes the pool keeps the tags in its order.
    pub fn pool_and_tags_mut(&mut self) -> (&mut B::Pool, &mut DiffuseTags) {
        (&mut self.pool, &mut self.tags)
    }

    /// Number of living particles (the paper's `n_now`).
    pub fn len(&self, b: &B) -> usize {
        b.pool_len(&self.pool)
    }
    /// True without living particles.
    pub fn is_empty(&self, b: &B) -> bool {
        self.len(b) == 0
    }
    /// The pool's fixed capacity.
    pub fn capacity(&self) -> usize {
        self.settings.capacity
    }
    /// The pool.
    pub fn pool(&self) -> &B::Pool {
        &self.pool
    }
    /// The step number the next step's random numbers use (0 after [`Self::new`]; each
    /// step increments it, so substeps of one frame draw different numbers).
    pub fn step_index(&self) -> u32 {
        self.step
    }
    /// Sets the step number (to resume a run exactly).
    pub fn set_step_index(&mut self, step: u32) {
        self.step = step;
    }
    /// The settings.
    pub fn settings(&self) -> &DiffuseSettings {
        &self.settings
    }
    /// The longest step for which the emitted amount stays exactly proportional to dt.
    pub fn max_invariant_dt(&self) -> f32 {
        self.settings.max_invariant_dt()
    }
}
