//! Diffuse materials on the CPU (issue 4; paper §5, §6.4, §6.5; docs/DESIGN.md §4): spray, foam and
//! bubbles seeded where the analysis criterion `y_All` is high, classified by their fluid
//! neighbours and advected by the force laws of `spindrift_core::diffuse`.
//!
//! ## For users
//! ```no_run
//! use spindrift_cpu::diffuse::*;
//! # fn frame(fluid_x: &[glam::Vec3], fluid_v: &[glam::Vec3], depth: &[f32], vel: &[f32],
//! #          y: &[f32]) -> Result<(), spindrift_cpu::CpuError> {
//! let geometry = SceneGeometry {
//!     domain: Aabb::new(glam::Vec3::ZERO, glam::Vec3::new(1.5, 1.0, 0.75)),
//!     grid: ProjectedGrid {
//!         dims: spindrift_core::Dims::new(288, 144),
//!         origin_x: 0.0,
//!         origin_z: 0.0,
//!         pixel_size: 1.5 / 288.0,
//!         camera_y: 1.0,
//!     },
//!     particle_diameter: 1.5 / 288.0,
//!     open: [false; 6],
//! };
//! let mut system = DiffuseSystem::new(DiffuseConfig::default(), geometry)?;
//! let layers = [LayerView { depth_world: depth, velocity: vel, y }];
//! let stats = system.step(&StepInput {
//!     fluid_positions: fluid_x,
//!     fluid_velocities: fluid_v,
//!     layers: &layers,
//!     dt: 0.004,
//!     collider: &NoSolids,
//! })?;
//! let mut file = std::io::BufWriter::new(std::fs::File::create(ply_file_name(0)).unwrap());
//! system
//!     .write_ply(&mut file, &PlyOptions::for_diameter(1.5 / 288.0))
//!     .unwrap();
//! # let _ = stats; Ok(()) }
//! ```
//! One [`DiffuseSystem::step`] runs, in order: the fluid hash ([`bin`]), seeding
//! ([`seeding`]), classification ([`classify`]), advection ([`advect`]) and compaction
//! ([`compact`], with the pool); [`StepStats`] reports the counts of `stats.jsonl` (`diffuse`,
//! `dropped_seeds`) and the milliseconds of the `dp` stage. The loop is the core's one
//! driver, `spindrift_core::diffuse_system::DiffuseSystem`, over the CPU backend's
//! [`ParticleStages`] (the GPU runs the same driver over its own); this type adds the
//! scene's configuration and host views of the pool. A pipeline that runs frames of
//! substeps calls the driver itself ([`DiffuseSystem::driver_mut`]: `set_frame` once,
//! `step` per substep), as `spindrift-pipeline` does.
//!
//! Everything is in scene units, so a scene scaled in size (same cell count, Froude
//! scaling of time) gives the same particles at equal dimensionless time: rates per τ =
//! √(d_p/|g|), radii in particle diameters, speeds in √(|g|·d_p) (`spindrift_core::seeding`
//! explains why the emitted amount depends neither on the step nor on the scale).
//!
//! ## For implementors
//! [`ParticleStages`] on [`CpuBackend`] is what the driver calls: the pool is host memory
//! ([`ParticleStages::host_pool`]), the classification's sort buffers live in the pool.

pub mod ply;

pub use crate::{advect, bin, classify, compact, seeding};

pub use bin::FluidGrid;
pub use compact::DiffusePool;
pub use ply::{ply_file_name, ply_header, to_up, write_ply, PlyOptions, PLY_VERTEX_BYTES};
pub use spindrift_core::diffuse::{Class, ClassThresholds};
pub use spindrift_core::particles::{
    Aabb, ClassCounts, Collider, DiffuseParticle, DragModel, NoSolids, SeedReport, SphereCollider,
};
pub use spindrift_core::seeding::{LayerView, ProjectedGrid, SeedParams};
pub use spindrift_core::tags::DiffuseTags;

pub use spindrift_core::diffuse_system::{DiffuseSettings, DiffuseTimings, StepStats};

use crate::{CpuBackend, CpuError};
use glam::Vec3;
use spindrift_core::diffuse_system::DiffuseSystem as CoreSystem;
use spindrift_core::error::check_len;
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::particles::{AdvectParams, ClassifyParams, ParticleStages};
use spindrift_core::seeding::{time_scale, SeedContext, SeedLayer};
use spindrift_core::CoreError;

/// The controls of the diffuse system, in scene units (defaults in parentheses).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffuseConfig {
    /// Seed of the counter-based random numbers (0).
    pub seed: u32,
    /// Emission: `n_seed` (4), rate per τ (3), `y_min` (0.1), per-class emission and
    /// lifetime scales (1; 10), column pad (0.5 d_p), v_random (0.25 √(|g|·d_p)).
    pub seeding: SeedParams,
    /// Extra pool room beyond one full step of seeds (the paper's `n_max`) (200 000).
    pub n_max: usize,
    /// Classification radius and support of the velocity kernel, in particle diameters
    /// (3). Set `thresholds.bulk_count` to the bulk count at this radius
    /// ([`spindrift_core::particles::bulk_count`]; ≈ 33.5 for 8 particles per cell of side
    /// 3·d_p).
    pub classify_radius: f32,
    /// Spray below 6/30, bubble above 20/30 of a bulk count of 30 (Ihmsen).
    pub thresholds: ClassThresholds,
    /// Buoyancy coefficient k_b of eq. 15 (0.5).
    pub k_b: f32,
    /// Bubble drag [`DragModel::Rate`] with `c_d = 0.5/τ`: a terminal rise of √(|g|·d_p)
    /// relative to the fluid. [`DragModel::PerStep`] with `k_d = 1` is the paper's.
    pub drag: DragModel,
    /// Restitution of walls and solids, 0 (slide) to 1 (reflect) (0).
    pub restitution: f32,
    /// Gravity, world units per s² ((0, −9.81, 0)).
    pub gravity: Vec3,
}

impl Default for DiffuseConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            seeding: SeedParams::default(),
            n_max: 200_000,
            classify_radius: 3.0,
            thresholds: ClassThresholds::default(),
            k_b: 0.5,
            drag: DragModel::Rate { c_d: 0.5 },
            restitution: 0.0,
            gravity: Vec3::new(0.0, -9.81, 0.0),
        }
    }
}

fn invalid(name: &'static str, value: f32) -> CpuError {
    CoreError::InvalidParameter {
        name,
        value: value as f64,
    }
    .into()
}

impl DiffuseConfig {
    /// Rejects values outside their documented ranges.
    pub fn validate(&self) -> Result<(), CpuError> {
        self.seeding.validate()?;
        let g = self.gravity.length();
        if !(self.gravity.is_finite() && g > 0.0) {
            return Err(invalid("gravity", g));
        }
        if !(self.classify_radius.is_finite() && self.classify_radius > 0.0) {
            return Err(invalid("classify_radius", self.classify_radius));
        }
        let t = &self.thresholds;
        if !(t.bulk_count.is_finite() && t.bulk_count > 0.0) {
            return Err(invalid("bulk_count", t.bulk_count));
        }
        for (n, v) in [
            ("spray_fraction", t.spray_fraction),
            ("bubble_fraction", t.bubble_fraction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(n, v));
            }
        }
        if !self.k_b.is_finite() {
            return Err(invalid("k_b", self.k_b));
        }
        match self.drag {
            DragModel::PerStep { k_d } if !(0.0..2.0).contains(&k_d) => {
                return Err(invalid("k_d", k_d));
            }
            DragModel::Rate { c_d } if !(c_d.is_finite() && c_d >= 0.0) => {
                return Err(invalid("c_d", c_d));
            }
            _ => {}
        }
        if !(0.0..=1.0).contains(&self.restitution) {
            return Err(invalid("restitution", self.restitution));
        }
        Ok(())
    }
}

/// Where the scene is: the walls, the camera's pixel grid, the particle diameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneGeometry {
    /// The domain box: its walls bound every diffuse particle.
    pub domain: Aabb,
    /// The projected grid (one node per depth-buffer pixel).
    pub grid: ProjectedGrid,
    /// d_p, world units.
    pub particle_diameter: f32,
    /// Sides of the domain that are open (x−, x+, y−, y+, z−, z+, as the FLIP solver's
    /// `open`): a diffuse particle that crosses one is removed, as the fluid is.
    pub open: [bool; 6],
}

/// One step's input.
#[derive(Clone, Copy)]
pub struct StepInput<'a> {
    /// Fluid particle positions, world units.
    pub fluid_positions: &'a [Vec3],
    /// Fluid particle velocities (same length).
    pub fluid_velocities: &'a [Vec3],
    /// The analysed layers of this frame, surface first (up to 8; none: no seeding).
    pub layers: &'a [LayerView<'a>],
    /// Step length, seconds (finite, ≥ 0).
    pub dt: f32,
    /// The solids.
    pub collider: &'a dyn Collider,
}

/// The diffuse system of one scene on the CPU: the one driver of
/// `spindrift_core::diffuse_system` over [`CpuBackend`], with the scene's configuration
/// and host views of the pool (no read-back: the pool is host memory).
#[derive(Clone, Debug)]
pub struct DiffuseSystem {
    config: DiffuseConfig,
    geometry: SceneGeometry,
    tau: f32,
    inner: CoreSystem<CpuBackend>,
}

impl DiffuseConfig {
    /// The world-unit settings of the driver for a scene: the classification radius and
    /// thresholds, the force laws and walls, and the pool capacity `n_seed·n_node + n_max`
    /// (paper §6.4).
    pub fn settings(&self, geometry: &SceneGeometry) -> Result<DiffuseSettings, CpuError> {
        self.validate()?;
        geometry.domain.validate()?;
        geometry.grid.validate()?;
        let d_p = geometry.particle_diameter;
        if !(d_p.is_finite() && d_p > 0.0) {
            return Err(invalid("particle_diameter", d_p));
        }
        let tau = time_scale(d_p, self.gravity.length());
        let radius = self.classify_radius * d_p;
        let capacity = (self.seeding.n_seed as usize)
            .checked_mul(geometry.grid.dims.len())
            .and_then(|c| c.checked_add(self.n_max))
            .ok_or(CoreError::Capacity {
                what: "diffuse particle pool",
                capacity: usize::MAX,
            })?;
        Ok(DiffuseSettings {
            seed: self.seed,
            seeding: self.seeding,
            grid: geometry.grid,
            particle_diameter: d_p,
            classify: ClassifyParams {
                radius,
                thresholds: self.thresholds,
            },
            advect: AdvectParams::new(
                self.gravity,
                self.k_b,
                self.drag,
                tau,
                geometry.domain,
                self.restitution,
            )
            .with_open_sides(geometry.open),
            capacity,
        })
    }
}

impl DiffuseSystem {
    /// A system with a pool of `n_seed·n_node + n_max` particles (paper §6.4).
    pub fn new(config: DiffuseConfig, geometry: SceneGeometry) -> Result<Self, CpuError> {
        let settings = config.settings(&geometry)?;
        let tau = time_scale(geometry.particle_diameter, config.gravity.length());
        Ok(Self {
            config,
            geometry,
            tau,
            inner: CoreSystem::new(&CpuBackend::new(), settings)?,
        })
    }

    /// One step: bin the fluid, seed, classify, advect, compact (the driver's `set_frame`
    /// and `step`; the fluid and the layers are copied into the driver's buffers).
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepStats, CpuError> {
        let (xs, vs) = (input.fluid_positions, input.fluid_velocities);
        check_len("fluid velocities", xs.len(), vs.len())?;
        let cpu = CpuBackend::new();
        self.inner.set_frame(
            &cpu,
            bytemuck::cast_slice(xs),
            bytemuck::cast_slice(vs),
            input.layers,
        )?;
        self.inner.step(&cpu, input.dt, Some(input.collider))
    }

    /// The driver, for a pipeline that runs it over frames of substeps (`set_frame` once,
    /// then `step` per substep).
    pub fn driver_mut(&mut self) -> &mut CoreSystem<CpuBackend> {
        &mut self.inner
    }
    /// The driver.
    pub fn driver(&self) -> &CoreSystem<CpuBackend> {
        &self.inner
    }
    /// The driver's world-unit settings.
    pub fn settings(&self) -> &DiffuseSettings {
        self.inner.settings()
    }
    /// The living particles, in pool order.
    pub fn particles(&self) -> &[DiffuseParticle] {
        self.inner.pool().as_slice()
    }
    /// Number of living particles.
    pub fn len(&self) -> usize {
        self.inner.pool().len()
    }
    /// True without living particles.
    pub fn is_empty(&self) -> bool {
        self.inner.pool().is_empty()
    }
    /// The pool's fixed capacity `n_seed·n_node + n_max`.
    pub fn capacity(&self) -> usize {
        self.inner.pool().capacity()
    }
    /// Living particles per class.
    pub fn counts(&self) -> ClassCounts {
        count_classes(self.particles())
    }
    /// Positions of the living particles.
    pub fn positions(&self) -> impl ExactSizeIterator<Item = Vec3> + '_ {
        self.particles().iter().map(DiffuseParticle::pos)
    }
    /// Velocities of the living particles.
    pub fn velocities(&self) -> impl ExactSizeIterator<Item = Vec3> + '_ {
        self.particles().iter().map(DiffuseParticle::vel)
    }
    /// Classes of the living particles.
    pub fn classes(&self) -> impl ExactSizeIterator<Item = Class> + '_ {
        self.particles().iter().map(DiffuseParticle::class)
    }
    /// Lifetimes of the living particles, seconds.
    pub fn lifetimes(&self) -> impl ExactSizeIterator<Item = f32> + '_ {
        self.particles().iter().map(|p| p.lifetime)
    }
    /// Ids and ages of the living particles, in pool order ([`DiffuseTags`]).
    pub fn tags(&self) -> &DiffuseTags {
        self.inner.tags()
    }
    /// Writes the living particles as `diffuse_NNNN.ply` content ([`write_ply`]).
    pub fn write_ply<W: std::io::Write>(&self, w: W, opt: &PlyOptions) -> std::io::Result<()> {
        write_ply(w, self.particles(), self.tags(), opt)
    }
    /// Adds particles by hand (a custom emitter, a restart, a test), as seeds are added:
    /// those that do not fit are dropped; returns how many were dropped. Those added get
    /// fresh ids and age 0.
    pub fn insert(&mut self, particles: &[DiffuseParticle]) -> usize {
        let (pool, tags) = self.inner.pool_and_tags_mut();
        let (added, dropped) = pool.append(particles);
        tags.born(added);
        dropped
    }
    /// Removes every particle; the step counter and the next id are kept.
    pub fn clear(&mut self) {
        let (pool, tags) = self.inner.pool_and_tags_mut();
        pool.clear();
        tags.clear();
    }
    /// The step number the next step's random numbers use (0 after [`Self::new`]; each
    /// step increments it, so substeps of one frame draw different numbers).
    pub fn step_index(&self) -> u32 {
        self.inner.step_index()
    }
    /// Sets the step number (to resume a run exactly).
    pub fn set_step_index(&mut self, step: u32) {
        self.inner.set_step_index(step);
    }
    /// The configuration.
    pub fn config(&self) -> &DiffuseConfig {
        &self.config
    }
    /// The geometry.
    pub fn geometry(&self) -> &SceneGeometry {
        &self.geometry
    }
    /// The scene's time scale τ = √(d_p/|g|), seconds.
    pub fn tau(&self) -> f32 {
        self.tau
    }
    /// The longest step for which the emitted amount stays exactly proportional to dt.
    pub fn max_invariant_dt(&self) -> f32 {
        self.inner.max_invariant_dt()
    }
    /// The classification parameters in world units.
    pub fn classify_params(&self) -> &ClassifyParams {
        &self.settings().classify
    }
    /// The advection parameters in world units.
    pub fn advect_params(&self) -> &AdvectParams {
        &self.settings().advect
    }
}

/// Counts per class of a slice of particles.
pub fn count_classes(particles: &[DiffuseParticle]) -> ClassCounts {
    let mut c = ClassCounts::default();
    for p in particles {
        c.add(p.class());
    }
    c
}

fn triples(buf: &[f32], what: &'static str) -> Result<usize, CpuError> {
    if !buf.len().is_multiple_of(3) {
        return Err(CoreError::Shape {
            what,
            expected: buf.len() / 3 * 3,
            actual: buf.len(),
        }
        .into());
    }
    Ok(buf.len() / 3)
}

#[inline]
fn vec3_at(b: &[f32], i: usize) -> Vec3 {
    Vec3::new(b[3 * i], b[3 * i + 1], b[3 * i + 2])
}

impl ParticleStages for CpuBackend {
    type Pool = DiffusePool;
    type FluidGrid = FluidGrid;

    fn alloc_pool(&self, capacity: usize) -> Result<DiffusePool, CpuError> {
        DiffusePool::with_capacity(capacity)
    }

    fn pool_len(&self, pool: &DiffusePool) -> usize {
        pool.len()
    }

    fn append_pool(
        &self,
        pool: &mut DiffusePool,
        particles: &[DiffuseParticle],
    ) -> Result<(usize, usize), CpuError> {
        Ok(pool.append(particles))
    }

    fn host_pool<'a>(&self, pool: &'a DiffusePool) -> Option<&'a [DiffuseParticle]> {
        Some(pool.as_slice())
    }

    fn download_pool(
        &self,
        pool: &DiffusePool,
        dst: &mut [DiffuseParticle],
    ) -> Result<(), CpuError> {
        check_len("download_pool", pool.len(), dst.len())?;
        dst.copy_from_slice(pool.as_slice());
        Ok(())
    }

    fn alloc_fluid_grid(&self, domain: &Aabb, radius: f32) -> Result<FluidGrid, CpuError> {
        domain.validate()?;
        FluidGrid::new(radius)
    }

    fn bin_fluid(
        &self,
        positions: &Vec<f32>,
        velocities: &Vec<f32>,
        grid: &mut FluidGrid,
    ) -> Result<(), CpuError> {
        let n = triples(positions, "fluid positions")?;
        check_len("fluid velocities", positions.len(), velocities.len())?;
        grid.build(n, |i| vec3_at(positions, i), |i| vec3_at(velocities, i))
    }

    fn seed(
        &self,
        ctx: &SeedContext,
        layers: &[SeedLayer<'_, Vec<f32>>],
        grid: &FluidGrid,
        classify: &ClassifyParams,
        pool: &mut DiffusePool,
    ) -> Result<SeedReport, CpuError> {
        let mut views: heapless::Vec<LayerView<'_>, MAX_LAYERS> = heapless::Vec::new();
        for l in layers {
            views
                .push(LayerView {
                    depth_world: l.depth_world.as_slice(),
                    velocity: l.velocity.as_slice(),
                    y: l.y.as_slice(),
                })
                .map_err(|_| CoreError::Capacity {
                    what: "depth layers",
                    capacity: MAX_LAYERS,
                })?;
        }
        seeding::seed_nodes(ctx, &views, grid, classify, pool)
    }

    fn classify(
        &self,
        grid: &FluidGrid,
        params: &ClassifyParams,
        pool: &mut DiffusePool,
        samples: &mut Vec<f32>,
    ) -> Result<ClassCounts, CpuError> {
        let (particles, scratch) = pool.parts_mut();
        classify::classify_particles(grid, params, particles, samples, scratch)
    }

    fn advect(
        &self,
        params: &AdvectParams,
        dt: f32,
        samples: &Vec<f32>,
        solid: &dyn Collider,
        pool: &mut DiffusePool,
    ) -> Result<u32, CpuError> {
        advect::advect_particles(params, dt, samples, solid, pool.as_mut_slice())
    }

    fn compact(&self, pool: &mut DiffusePool) -> Result<u32, CpuError> {
        Ok(pool.compact() as u32)
    }
}
