//! Where the diffuse stage of a frame runs: the CPU's `DiffuseSystem` or, with the `wgpu`
//! feature, [`WgpuDiffuse`] (see the [`crate::enhancer`] docs).

use super::DiffuseCounts;
use crate::Error;
use glam::Vec3;
use spindrift_cpu::diffuse::{
    ClassCounts, Collider, DiffuseParticle, DiffuseSystem, DiffuseTags, LayerView, NoSolids,
    StepInput,
};

/// One frame of the diffuse stage: the fluid the particles sample, the analysed layers they
/// are seeded from, the frame's length and the solids.
#[derive(Clone, Copy)]
pub struct DiffuseFrame<'a> {
    /// Fluid particle positions, world units (the capture's frame).
    pub positions: &'a [[f32; 3]],
    /// Fluid particle velocities.
    pub velocities: &'a [[f32; 3]],
    /// The analysed layers, surface first.
    pub layers: &'a [LayerView<'a>],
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
    /// Sum of the seeds' birth positions (the CPU stage only; `None` on the GPU, which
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

/// The diffuse stage on the CPU: `DiffuseSystem::step` per substep, whatever the backend.
impl<B> DiffuseStage<B> for DiffuseSystem {
    fn frame(&mut self, _backend: &B, f: &DiffuseFrame<'_>) -> Result<DiffuseFrameStats, Error> {
        // Zero-copy views: [f32; 3] and glam's Vec3 are both 12-byte Pod.
        let fluid_positions: &[Vec3] = bytemuck::cast_slice(f.positions);
        let fluid_velocities: &[Vec3] = bytemuck::cast_slice(f.velocities);
        let (n, dt) = diffuse_substeps(f.frame_dt, self.max_invariant_dt());
        let mut out = DiffuseFrameStats {
            steps: n,
            ..DiffuseFrameStats::default()
        };
        for _ in 0..n {
            let r = self.step(&StepInput {
                fluid_positions,
                fluid_velocities,
                layers: f.layers,
                dt,
                collider: f.solids.unwrap_or(&NoSolids),
            })?;
            out.dropped_seeds += r.dropped_seeds as u64;
            out.born = add_counts(out.born, r.seeded_per_class);
            let sum = out.born_position_sum.get_or_insert([0.0; 3]);
            for (a, b) in sum.iter_mut().zip(r.seeded_position_sum) {
                *a += b;
            }
            out.counts = r.counts;
        }
        Ok(out)
    }
    fn particles(&self) -> &[DiffuseParticle] {
        DiffuseSystem::particles(self)
    }
    fn tags(&self) -> &DiffuseTags {
        DiffuseSystem::tags(self)
    }
    fn backend_name(&self) -> &'static str {
        "cpu"
    }
}

/// The diffuse stage on the GPU: `spindrift_wgpu::diffuse::GpuDiffuse` with the CPU
/// system's parameters (so the same pool capacity, step indices and substeps); per frame
/// one upload of the fluid and the layers (binned once), the substeps on the device, and
/// one read-back of the pool for the files and the counts.
#[cfg(feature = "wgpu")]
#[derive(Debug)]
pub struct WgpuDiffuse {
    sys: spindrift_wgpu::diffuse::GpuDiffuse,
}

#[cfg(feature = "wgpu")]
impl WgpuDiffuse {
    /// The GPU twin of `cpu`, starting from its state (particles and step index).
    pub fn from_cpu(g: &spindrift_wgpu::WgpuBackend, cpu: &DiffuseSystem) -> Result<Self, Error> {
        let c = cpu.config();
        let geo = cpu.geometry();
        let settings = spindrift_wgpu::diffuse::GpuDiffuseSettings {
            seed: c.seed,
            seeding: c.seeding,
            grid: geo.grid,
            particle_diameter: geo.particle_diameter,
            classify: *cpu.classify_params(),
            advect: *cpu.advect_params(),
            capacity: cpu.capacity(),
        };
        let mut sys = spindrift_wgpu::diffuse::GpuDiffuse::new(g, settings)?;
        sys.insert(g, DiffuseSystem::particles(cpu))?;
        sys.set_step_index(cpu.step_index());
        sys.read_back(g)?;
        Ok(Self { sys })
    }
}

#[cfg(feature = "wgpu")]
impl DiffuseStage<spindrift_wgpu::WgpuBackend> for WgpuDiffuse {
    fn frame(
        &mut self,
        g: &spindrift_wgpu::WgpuBackend,
        f: &DiffuseFrame<'_>,
    ) -> Result<DiffuseFrameStats, Error> {
        self.sys.set_frame(
            g,
            bytemuck::cast_slice(f.positions),
            bytemuck::cast_slice(f.velocities),
            f.layers,
        )?;
        let (n, dt) = diffuse_substeps(f.frame_dt, self.sys.max_invariant_dt());
        let mut out = DiffuseFrameStats {
            steps: n,
            ..DiffuseFrameStats::default()
        };
        for _ in 0..n {
            let r = self.sys.step(g, dt, f.solids)?;
            out.dropped_seeds += r.dropped_seeds as u64;
            out.born = add_counts(out.born, r.seeded_per_class);
        }
        out.counts = spindrift_cpu::diffuse::count_classes(self.sys.read_back(g)?);
        Ok(out)
    }
    fn particles(&self) -> &[DiffuseParticle] {
        self.sys.particles()
    }
    fn tags(&self) -> &DiffuseTags {
        self.sys.tags()
    }
    fn backend_name(&self) -> &'static str {
        "wgpu"
    }
}
