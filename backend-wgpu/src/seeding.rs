//! Seeding decisions on the GPU (twin of `core::seeding::seed_slot`, the CPU's
//! `backend-cpu/src/seeding.rs` and `shaders/seeding.wgsl`): one invocation per
//! (node, slot) draws the core's counter-based uniforms (the same words on every backend),
//! interpolates the column and takes the acceptance test against the largest emission
//! scale; accepted slots also get their position and velocity.
//!
//! The layers' buffers are copied into packed scratch buffers (layer k at k·nodes), so the
//! kernel binds three buffers whatever #D is; one submission, no read-back.
//!
//! `ParticleStages::seed` ([`WgpuBackend::seed_pool`]) follows with
//! `shaders/seeding_append.wgsl` (after `grid.wgsl`): per slot the classification at birth
//! (the neighbour count at the candidate in the fluid hash), the per-class test
//! `u < p·e_c`, a prefix sum over the accepted flags in slot order (`scan.rs`) and the
//! append: the CPU's seeds, in its order (node order, slot order within a node), bit for
//! bit. One read-back: 6 words (the per-class and saturation counts, the accepted).

use crate::bin::{grid_uniforms, GridUniforms, WgpuFluidGrid};
use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::particles::{capacity_error, to_u32};
use crate::scan::{record_scan, ScanLevels};
use crate::shaders::{after, Stage};
use crate::{WgpuBackend, WgpuBuffer, WgpuError, WgpuPool};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::particles::{ClassCounts, ClassifyParams, SeedReport};
use spindrift_core::seeding::{SeedContext, SeedLayer};
use spindrift_core::CoreError;

/// Floats per slot in the output of [`WgpuBackend::seed_slots`]: 4 vec4s.
pub const SLOT_FLOATS: usize = 16;

/// What the GPU decided for one (node, slot), read back from the output of
/// [`WgpuBackend::seed_slots`] (see [`SlotDecision::from_floats`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotDecision {
    /// False where the node was skipped before any draw (no fluid, or still water).
    pub drawn: bool,
    /// `u < p·max e_c`: a candidate (the per-class test follows classification).
    pub candidate: bool,
    /// The acceptance uniform.
    pub u: f32,
    /// `p_unit·ρ(y_All(d))`.
    pub p: f32,
    /// `p·max e_c ≥ 1`.
    pub saturated: bool,
    /// The candidate's position (0 unless a candidate).
    pub position: [f32; 3],
    /// Its initial velocity `v_f + v_random`.
    pub velocity: [f32; 3],
    /// The fluid velocity `v_f`.
    pub fluid_velocity: [f32; 3],
}

impl SlotDecision {
    /// Decodes the [`SLOT_FLOATS`] floats of one slot.
    pub fn from_floats(f: &[f32]) -> Self {
        let v = |k: usize| [f[4 * k], f[4 * k + 1], f[4 * k + 2]];
        Self {
            drawn: f[0] >= 1.0,
            candidate: f[0] >= 2.0,
            u: f[1],
            p: f[2],
            saturated: f[3] > 0.0,
            position: v(1),
            velocity: v(2),
            fluid_velocity: v(3),
        }
    }
}

/// Uniform parameters of `seeding::seed_main`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct SeedUniforms {
    pub width: u32,
    pub nodes: u32,
    pub layers: u32,
    pub n_seed: u32,
    pub seed: u32,
    pub step: u32,
    pub origin_x: f32,
    pub origin_z: f32,
    pub pixel_size: f32,
    pub camera_y: f32,
    pub p_unit: f32,
    pub y_min: f32,
    pub max_emission_scale: f32,
    pub pad: f32,
    pub jitter: f32,
    pub one: f32,
    pub gate_lo2: f32,
    pub gate_inv_span: f32,
    pub max_gap: f32,
    pub pad1: f32,
}
const _: () = assert!(core::mem::size_of::<SeedUniforms>() == 80);

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "seeding",
    source: include_str!("../shaders/seeding.wgsl"),
    params_size: core::mem::size_of::<SeedUniforms>(),
};
const APPEND_SHADER: Stage = Stage {
    name: "seeding_append",
    source: after!("grid", "seeding_append"),
    params_size: core::mem::size_of::<GridUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER, APPEND_SHADER];

const SEED: KernelDesc = KernelDesc {
    entry: "seed_main",
    label: "seeding::slots",
    storage: &[
        (1, Read),
        (2, Read),
        (3, Read),
        (4, ReadWrite),
        (5, ReadWrite),
    ],
};

const SEED_CLASSIFY: KernelDesc = KernelDesc {
    entry: "seed_classify",
    label: "seeding::classify",
    storage: &[
        (5, ReadWrite),
        (7, ReadWrite),
        (11, Read),
        (12, ReadWrite),
        (13, ReadWrite),
    ],
};
const SEED_WRITE: KernelDesc = KernelDesc {
    entry: "seed_write",
    label: "seeding::write",
    storage: &[
        (8, ReadWrite),
        (10, ReadWrite),
        (11, Read),
        (12, ReadWrite),
        (13, ReadWrite),
    ],
};

/// The pipelines of the slot decisions, the classification at birth and the append.
pub(crate) struct Kernels {
    slots: Kernel,
    classify: Kernel,
    write: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        let append = Module::new(device, APPEND_SHADER)?;
        Ok(Self {
            slots: m.kernel(&SEED)?,
            classify: append.kernel(&SEED_CLASSIFY)?,
            write: append.kernel(&SEED_WRITE)?,
        })
    }
}

/// Seeding's scratch buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The layers' depths packed.
    depths: Grown,
    /// The layers' criteria packed.
    ys: Grown,
    /// The layers' velocities packed.
    velocities: Grown,
    /// Candidate and saturation counts (written by `seed_slots`, read by `seed_pool`).
    counts: Grown,
    /// Per-class counts, then the totals (8 words).
    counters: Grown,
}

/// The per-step scratch of seeding, kept with the pool.
#[derive(Debug, Default)]
pub(crate) struct PoolScratch {
    slots: Option<WgpuBuffer>,
    flags: Grown,
    birth: Grown,
    scan: ScanLevels,
}

impl WgpuBackend {
    /// Evaluates every (node, slot) of one seeding step into `out`
    /// (`SLOT_FLOATS·nodes·n_seed` floats, slot `k` of node `i` at `i·n_seed + k`, decoded by
    /// [`SlotDecision::from_floats`]). Like the CPU's seeding, nothing is drawn when there
    /// are no layers, `n_seed = 0` or `p_unit ≤ 0` (every slot reads "not drawn").
    pub fn seed_slots(
        &self,
        ctx: &SeedContext,
        layers: &[SeedLayer<'_, WgpuBuffer>],
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        if layers.len() > MAX_LAYERS {
            return Err(CoreError::Capacity {
                what: "depth layers",
                capacity: MAX_LAYERS,
            }
            .into());
        }
        let n = ctx.grid.dims.len();
        for l in layers {
            check_len("layer depth_world", n, l.depth_world.len)?;
            check_len("layer velocity", 3 * n, l.velocity.len)?;
            check_len("layer y", n, l.y.len)?;
        }
        let slots = n
            .checked_mul(ctx.n_seed as usize)
            .ok_or(CoreError::Capacity {
                what: "seed slots",
                capacity: u32::MAX as usize,
            })?;
        check_len("seed slots", SLOT_FLOATS * slots, out.len)?;
        let ns = u32::try_from(slots)
            .ok()
            .filter(|&k| k <= u32::MAX / SLOT_FLOATS as u32)
            .ok_or(CoreError::Capacity {
                what: "seed slots",
                capacity: u32::MAX as usize / SLOT_FLOATS,
            })?;
        let mut rec = self.ctx.recorder("seed_slots");
        if slots == 0 {
            return rec.submit();
        }
        let live = !layers.is_empty() && ctx.p_unit > 0.0 && ctx.grid.dims.width > 0;
        if !live {
            rec.clear(&out.buffer, 4 * (SLOT_FLOATS * slots) as u64);
            return rec.submit();
        }
        let px = 4 * n as u64;
        let nl = layers.len() as u64;
        let d = rec.scratch(|s| &mut s.seeding.depths, "seed depths", nl * px)?;
        let y = rec.scratch(|s| &mut s.seeding.ys, "seed ys", nl * px)?;
        let v = rec.scratch(|s| &mut s.seeding.velocities, "seed velocities", nl * 3 * px)?;
        for (k, l) in layers.iter().enumerate() {
            let k = k as u64;
            rec.copy(&l.depth_world.buffer, 0, &d, k * px, px);
            rec.copy(&l.y.buffer, 0, &y, k * px, px);
            rec.copy(&l.velocity.buffer, 0, &v, 3 * k * px, 3 * px);
        }
        let counts = rec.scratch(|s| &mut s.seeding.counts, "seed counts", 16)?;
        rec.clear(&counts, 16);
        let g = &ctx.grid;
        let u = SeedUniforms {
            width: g.dims.width,
            nodes: n as u32,
            layers: layers.len() as u32,
            n_seed: ctx.n_seed,
            seed: ctx.seed,
            step: ctx.step,
            origin_x: g.origin_x,
            origin_z: g.origin_z,
            pixel_size: g.pixel_size,
            camera_y: g.camera_y,
            p_unit: ctx.p_unit,
            y_min: ctx.y_min,
            max_emission_scale: ctx.max_emission_scale,
            pad: ctx.pad,
            jitter: ctx.jitter,
            one: 1.0,
            gate_lo2: ctx.gate_lo2,
            gate_inv_span: ctx.gate_inv_span,
            max_gap: ctx.max_gap,
            pad1: 0.0,
        };
        let k = &self.ctx.kernels.seeding.slots;
        rec.dispatch(k, &u, &[&d, &y, &v, &out.buffer, &counts], ns)?;
        rec.submit()
    }

    /// `ParticleStages::seed`: [`Self::seed_slots`], then the classification at birth and
    /// the append (module docs).
    pub(crate) fn seed(
        &self,
        ctx: &SeedContext,
        layers: &[SeedLayer<'_, WgpuBuffer>],
        grid: &WgpuFluidGrid,
        classify: &ClassifyParams,
        pool: &mut WgpuPool,
    ) -> Result<SeedReport, WgpuError> {
        if layers.len() > MAX_LAYERS {
            return Err(capacity_error("depth layers", MAX_LAYERS));
        }
        let nodes = ctx.grid.dims.len();
        for l in layers {
            check_len("layer depth_world", nodes, l.depth_world.len)?;
            check_len("layer velocity", 3 * nodes, l.velocity.len)?;
            check_len("layer y", nodes, l.y.len)?;
        }
        let live = !layers.is_empty()
            && ctx.n_seed > 0
            && ctx.p_unit > 0.0
            && ctx.grid.dims.width > 0
            && nodes > 0;
        if !live {
            return Ok(SeedReport::default());
        }
        let slots = nodes
            .checked_mul(ctx.n_seed as usize)
            .ok_or(capacity_error("seed slots", u32::MAX as usize))?;
        let ns = to_u32(slots, "seed slots")?;
        let mut u = grid_uniforms(grid, classify)?;
        u.n = ns;
        u.base = pool.len as u32;
        u.capacity = pool.capacity as u32;
        u.emission = ctx.emission_scale;
        u.life = ctx.lifetime_per_speed;
        let s = &mut pool.seed;
        if s.slots
            .as_ref()
            .is_none_or(|b| b.len != SLOT_FLOATS * slots)
        {
            s.slots = Some(self.alloc_buffer(SLOT_FLOATS * slots)?);
        }
        let flags = s.flags.get(&self.ctx, "seed flags", 4 * (slots as u64 + 1))?;
        let birth = s.birth.get(&self.ctx, "seed classes", 4 * slots as u64)?;
        s.scan.ensure(self, ns + 1)?;
        let Some(slot_buf) = s.slots.as_mut() else {
            return Err(capacity_error("seed slots", 0));
        };
        self.seed_slots(ctx, layers, slot_buf)?;
        let k = &self.ctx.kernels.seeding;
        let mut rec = self.ctx.recorder("seed");
        let c = rec.scratch(|s| &mut s.seeding.counters, "seed counters", 32)?;
        rec.clear(&c, 32);
        let seed_counts = rec.scratch(|s| &mut s.seeding.counts, "seed counts", 16)?;
        let sorted = grid.sorted()?;
        let sb = &slot_buf.buffer;
        let b = [&grid.starts, sorted, sb, &flags, &birth];
        rec.dispatch(&k.classify, &u, &b, ns + 1)?;
        record_scan(&mut rec, &flags, ns + 1, &s.scan)?;
        let b = [&pool.records, &c, sb, &flags, &birth];
        rec.dispatch(&k.write, &u, &b, ns)?;
        rec.copy(&flags, 4 * slots as u64, &c, 16, 4);
        rec.copy(&seed_counts, 4, &c, 20, 4);
        let mut out = [0u32; 6];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        let accepted = out[4] as usize;
        let seeded = accepted.min(pool.capacity - pool.len);
        pool.len += seeded;
        Ok(SeedReport {
            seeded: seeded as u32,
            dropped: (accepted - seeded) as u32,
            saturated: out[5],
            per_class: ClassCounts {
                spray: out[0],
                foam: out[1],
                bubble: out[2],
            },
        })
    }
}
