//! Seeding decisions on the GPU (twin of `core::seeding::seed_slot`, the CPU's
//! `backend-cpu/src/diffuse/seeding.rs` and `shaders/seeding.wgsl`): one invocation per
//! (node, slot) draws the core's counter-based uniforms (the same words on every backend),
//! interpolates the column and takes the acceptance test against the largest emission
//! scale; accepted slots also get their position and velocity.
//!
//! This is the first stage of a GPU `ParticleStages::seed`: the classification at birth
//! (a neighbour count in the fluid hash), the per-class test `u < p·e_c` and the append by
//! a prefix sum over the per-slot flags in node order are not on the GPU yet.
//!
//! The layers' buffers are copied into packed scratch buffers (layer k at k·nodes), so the
//! kernel binds three buffers whatever #D is; one submission, no read-back.

use crate::context::{Access, KernelDesc, Scratch, K};
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::level::MAX_LAYERS;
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

pub(crate) const SEED: KernelDesc = KernelDesc {
    stage: "seeding",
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
        let d = rec.scratch(Scratch::SeedDepths, nl * px)?;
        let y = rec.scratch(Scratch::SeedYs, nl * px)?;
        let v = rec.scratch(Scratch::SeedVelocities, nl * 3 * px)?;
        for (k, l) in layers.iter().enumerate() {
            let k = k as u64;
            rec.copy(&l.depth_world.buffer, 0, &d, k * px, px);
            rec.copy(&l.y.buffer, 0, &y, k * px, px);
            rec.copy(&l.velocity.buffer, 0, &v, 3 * k * px, 3 * px);
        }
        let counts = rec.scratch(Scratch::SeedCounts, 16)?;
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
        rec.dispatch(K::SeedSlots, &u, &[&d, &y, &v, &out.buffer, &counts], ns)?;
        rec.submit()
    }
}
