//! Where the diffuse stage of a frame runs: one driver, [`BackendDiffuse`] over the core's
//! `DiffuseSystem`, on the CPU ([`CpuDiffuse`]) or, with the `wgpu` feature, the GPU
//! ([`WgpuDiffuse`]) (see the [`crate::enhancer`] docs).

use super::DiffuseCounts;
use crate::Error;
use glam::Vec3;
use spindrift_core::diffuse_system::{DiffuseSystem, StepStats};
use spindrift_core::error::check_len;
use spindrift_core::particles::ParticleStages;
use spindrift_core::seeding::SeedLayer;
use spindrift_cpu::diffuse::{
    ClassCounts, Collider, DiffuseConfig, DiffuseParticle, DiffuseTags, SceneGeometry,
};
use spindrift_cpu::{CpuBackend, CpuError};

/// One frame of the diffuse stage: the fluid the particles sample, the analysed layers they
/// are seeded from, the frame's length and the solids.
#[derive(Clone, Copy)]
pub struct DiffuseFrame<'a> {
    /// Fluid particle positions, world units (the capture's frame).
    pub positions: &'a [[f32; 3]],
    /// Fluid particle velocities.
    pub velocities: &'a [[f32; 3]],
    /// The analysed layers, surface first (host vectors: the CPU stage reads them in
    /// place, the GPU's uploads them).
    pub layers: &'a [SeedLayer<'a, Vec<f32>>],
    /// 1/fps, seconds.
    pub frame_dt: f32,
    /// The solids (None: none; the domain walls always bound the particles).
    pub solids: Option<&'a dyn Collider>,
}

/// What one frame of the diffuse stage did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DiffuseFrameStats {
    /// Living particles per class after the frame.
    pub counts: ClassCounts,
    /// Seeds dropped because the pool was full, summed over the substeps.
    pub dropped_seeds: u64,
    /// Seeds born per class at birth, summed over the substeps.
    pub born: ClassCounts,
    /// Sum of the seeds' birth positions (a host pool only; `None` on the GPU, which
    /// reads back the pool once a frame, after the seeds have moved).
    pub born_position_sum: Option<[f64; 3]>,
    /// Diffuse substeps run.
    pub steps: u32,
}

fn add_counts(a: ClassCounts, b: ClassCounts) -> ClassCounts {
    ClassCounts {
        spray: a.spray + b.spray,
        foam: a.foam + b.foam,
        bubble: a.bubble + b.bubble,
    }
}

impl From<ClassCounts> for DiffuseCounts {
    fn from(c: ClassCounts) -> Self {
        Self {
            spray: c.spray as u64,
            foam: c.foam as u64,
            bubble: c.bubble as u64,
        }
    }
}

/// The substeps of a frame: as many as keep each no longer than `max_dt` (the emission
/// stays linear in dt), at least one, all equal.
pub fn diffuse_substeps(frame_dt: f32, max_dt: f32) -> (u32, f32) {
    let n = (frame_dt / max_dt).ceil().max(1.0) as u32;
    (n, frame_dt / n as f32)
}

/// Where the diffuse stage runs (see the module docs); `backend` is the enhancer's.
pub trait DiffuseStage<B>: Send {
    /// Advances the particles over one frame (seeding, classification, advection,
    /// compaction per substep, [`diffuse_substeps`]).
    fn frame(&mut self, backend: &B, f: &DiffuseFrame<'_>) -> Result<DiffuseFrameStats, Error>;
    /// The living particles after the last frame, in pool order.
    fn particles(&self) -> &[DiffuseParticle];
    /// Ids and ages of [`Self::particles`], in the same order.
    fn tags(&self) -> &DiffuseTags;
    /// `"cpu"` or `"wgpu"` (written to `stats.jsonl` as `diffuse_backend`).
    fn backend_name(&self) -> &'static str;
}

/// The diffuse stage on a backend `D`: the core's one driver (`DiffuseSystem<D>`). Per
/// frame one `set_frame` (the fluid uploaded and binned once, the layers uploaded) and the
/// substeps ([`diffuse_substeps`]); then, for a pool in device memory, one read-back for
/// the files and the counts. [`CpuDiffuse`] runs it on the CPU backend whatever the
/// enhancer's, `WgpuDiffuse` on the enhancer's GPU.
pub struct BackendDiffuse<D: ParticleStages> {
    sys: DiffuseSystem<D>,
    name: &'static str,
}

impl<D: ParticleStages> std::fmt::Debug for BackendDiffuse<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BackendDiffuse")
            .field("backend", &self.name)
            .field("system", &self.sys)
            .finish()
    }
}

impl<D: ParticleStages> BackendDiffuse<D>
where
    Error: From<D::Error>,
{
    /// The stage over a driver already built (`name`: `stats.jsonl`'s `diffuse_backend`).
    pub fn new(sys: DiffuseSystem<D>, name: &'static str) -> Self {
        Self { sys, name }
    }

    /// The driver.
    pub fn system(&self) -> &DiffuseSystem<D> {
        &self.sys
    }

    /// One frame on `d` ([`DiffuseStage::frame`]), after its input is on `d`: the fluid
    /// binned, `step(dt)` the driver's step with the frame's layers.
    fn run(
        &mut self,
        d: &D,
        f: &DiffuseFrame<'_>,
        mut step: impl FnMut(&mut DiffuseSystem<D>, f32) -> Result<StepStats, D::Error>,
    ) -> Result<DiffuseFrameStats, Error> {
        let (n, dt) = diffuse_substeps(f.frame_dt, self.sys.max_invariant_dt());
        let mut out = DiffuseFrameStats {
            steps: n,
            ..DiffuseFrameStats::default()
        };
        for _ in 0..n {
            let r = step(&mut self.sys, dt)?;
            out.dropped_seeds += r.dropped_seeds as u64;
            out.born = add_counts(out.born, r.seeded_per_class);
            if let Some(s) = r.seeded_position_sum {
                let sum = out.born_position_sum.get_or_insert([0.0; 3]);
                for (a, b) in sum.iter_mut().zip(s) {
                    *a += b;
                }
            }
            out.counts = r.counts;
        }
        self.sys.end_frame();
        if d.host_pool(self.sys.pool()).is_none() {
            self.sys.read_back(d)?;
        }
        Ok(out)
    }

    /// The living particles after the last frame: the host pool, or the last read-back.
    pub fn particles_on<'a>(&'a self, d: &D) -> &'a [DiffuseParticle] {
        d.host_pool(self.sys.pool())
            .unwrap_or_else(|| self.sys.particles())
    }
}

/// The diffuse stage on the CPU backend, whatever the enhancer's.
pub type CpuDiffuse = BackendDiffuse<CpuBackend>;

impl CpuDiffuse {
    /// The CPU stage of a scene's configuration.
    pub fn from_config(config: DiffuseConfig, geometry: SceneGeometry) -> Result<Self, Error> {
        let cpu = CpuBackend::new();
        let settings = config.settings(&geometry)?;
        let mut sys = DiffuseSystem::new(&cpu, settings)?;
        // Host memory: the frame's copies go as soon as they are not needed.
        sys.keep_buffers(false);
        Ok(Self::new(sys, "cpu"))
    }
}

impl<B> DiffuseStage<B> for CpuDiffuse {
    /// The fluid binned from the host slices and the layers read in place: no copy.
    fn frame(&mut self, _backend: &B, f: &DiffuseFrame<'_>) -> Result<DiffuseFrameStats, Error> {
        let (x, v) = (f.positions, f.velocities);
        check_len("fluid velocities", x.len(), v.len()).map_err(CpuError::from)?;
        self.sys
            .bin_with(|grid| grid.build(x.len(), |i| Vec3::from(x[i]), |i| Vec3::from(v[i])))?;
        let cpu = CpuBackend::new();
        let solids = f.solids;
        self.run(&cpu, f, |sys, dt| sys.step_with(&cpu, f.layers, dt, solids))
    }
    fn particles(&self) -> &[DiffuseParticle] {
        self.particles_on(&CpuBackend::new())
    }
    fn tags(&self) -> &DiffuseTags {
        self.sys.tags()
    }
    fn backend_name(&self) -> &'static str {
        self.name
    }
}

/// The diffuse stage on the GPU, with the CPU stage's settings (so the same pool
/// capacity, step indices and substeps); per frame one upload of the fluid and the layers
/// (binned once), the substeps on the device, and one read-back of the pool for the files
/// and the counts.
#[cfg(feature = "wgpu")]
pub type WgpuDiffuse = BackendDiffuse<spindrift_wgpu::WgpuBackend>;

#[cfg(feature = "wgpu")]
impl WgpuDiffuse {
    /// The GPU twin of `cpu`, starting from its state (particles and step index).
    pub fn from_cpu(g: &spindrift_wgpu::WgpuBackend, cpu: &CpuDiffuse) -> Result<Self, Error> {
        let c = cpu.system();
        let mut sys = DiffuseSystem::new(g, *c.settings())?;
        sys.insert(g, cpu.particles_on(&CpuBackend::new()))?;
        sys.set_step_index(c.step_index());
        sys.read_back(g)?;
        Ok(Self::new(sys, "wgpu"))
    }
}

#[cfg(feature = "wgpu")]
impl DiffuseStage<spindrift_wgpu::WgpuBackend> for WgpuDiffuse {
    fn frame(
        &mut self,
        g: &spindrift_wgpu::WgpuBackend,
        f: &DiffuseFrame<'_>,
    ) -> Result<DiffuseFrameStats, Error> {
        let views: Vec<spindrift_cpu::diffuse::LayerView<'_>> = f
            .layers
            .iter()
            .map(|l| spindrift_cpu::diffuse::LayerView {
                depth_world: l.depth_world,
                velocity: l.velocity,
                y: l.y,
            })
            .collect();
        self.sys.set_frame(
            g,
            bytemuck::cast_slice(f.positions),
            bytemuck::cast_slice(f.velocities),
            &views,
        )?;
        let solids = f.solids;
        self.run(g, f, |sys, dt| sys.step(g, dt, solids))
    }
    fn particles(&self) -> &[DiffuseParticle] {
        self.sys.particles()
    }
    fn tags(&self) -> &DiffuseTags {
        self.sys.tags()
    }
    fn backend_name(&self) -> &'static str {
        self.name
    }
}
