//! Advection of the diffuse particles on the GPU (twin of `core::advect::advect_and_collide`,
//! `backend-cpu/src/advect.rs` and `shaders/advect.wgsl`): line for line (`expm1f`
//! is the libm port); given the same samples it is **bit-identical to the CPU** on
//! lavapipe. The [`Collider`] is a host trait: the force law runs on the GPU, the pool is
//! read back and `collide_solid` runs on the host, the records it moved are written back,
//! and the walls and the finiteness check run on the GPU. Without solids
//! [`WgpuBackend::advect_without_solids`] does all of it in one pass, no read-back but the
//! killed count.

use crate::context::Recorder;
use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::particles::{to_u32, WORDS};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError, WgpuPool};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::particles::{
    collide_solid, AdvectParams, Collider, DiffuseParticle, DragModel,
};
use spindrift_core::CoreError;

use Access::{Read, ReadWrite};

/// Uniform parameters of `advect.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct AdvectUniforms {
    pub n: u32,
    pub mode: u32,
    pub drag_kind: u32,
    pub open: u32,
    pub gravity: [f32; 3],
    pub k_b: f32,
    pub drag: f32,
    pub dt: f32,
    pub restitution: f32,
    pub one: f32,
    pub min: [f32; 3],
    pub max: [f32; 3],
    pub pad1: [f32; 2],
}
const _: () = assert!(core::mem::size_of::<AdvectUniforms>() == 80);

const SHADER: Stage = Stage {
    name: "advect",
    source: include_str!("../shaders/advect.wgsl"),
    params_size: core::mem::size_of::<AdvectUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const ADVECT: KernelDesc = KernelDesc {
    entry: "advect_main",
    label: "advect::advect",
    storage: &[(1, ReadWrite), (2, Read), (3, ReadWrite)],
};

/// The pipeline of `advect_main`.
pub(crate) struct Kernels {
    advect: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            advect: m.kernel(&ADVECT)?,
        })
    }
}

/// Advection's scratch buffer.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The killed count (8 words).
    counters: Grown,
}

fn check_advect(pool: &WgpuPool, dt: f32, samples: &WgpuBuffer) -> Result<(), WgpuError> {
    if samples.len < 4 * pool.len {
        check_len("diffuse samples", 4 * pool.len, samples.len)?;
    }
    if !(dt.is_finite() && dt >= 0.0) {
        return Err(CoreError::InvalidParameter {
            name: "dt",
            value: dt as f64,
        }
        .into());
    }
    Ok(())
}

fn advect_uniforms(params: &AdvectParams, dt: f32, n: u32, mode: u32) -> AdvectUniforms {
    let (drag_kind, drag) = match params.drag {
        DragModel::PerStep { k_d } => (0, k_d),
        DragModel::Rate { c_d } => (1, c_d),
    };
    AdvectUniforms {
        n,
        mode,
        drag_kind,
        open: params.open,
        gravity: params.gravity.to_array(),
        k_b: params.k_b,
        drag,
        dt,
        restitution: params.restitution,
        one: 1.0,
        min: params.domain.min.to_array(),
        max: params.domain.max.to_array(),
        pad1: [0.0; 2],
    }
}

/// Records one advect pass after clearing the counters (the killed count goes to word 0);
/// returns the counters.
fn record_advect(
    rec: &mut Recorder<'_>,
    u: &AdvectUniforms,
    pool: &WgpuPool,
    samples: &WgpuBuffer,
) -> Result<wgpu::Buffer, WgpuError> {
    let c = rec.scratch(|s| &mut s.advect.counters, "advect counters", 32)?;
    rec.clear(&c, 32);
    let k = &rec.ctx().kernels.advect.advect;
    rec.dispatch(k, u, &[&pool.records, &samples.buffer, &c], u.n)?;
    Ok(c)
}

impl WgpuBackend {
    /// [`ParticleStages::advect`](spindrift_core::particles::ParticleStages::advect) without
    /// solids: force law, walls and the finiteness check in one pass on the device (no
    /// read-back but the killed count).
    pub fn advect_without_solids(
        &self,
        params: &AdvectParams,
        dt: f32,
        samples: &WgpuBuffer,
        pool: &mut WgpuPool,
    ) -> Result<u32, WgpuError> {
        check_advect(pool, dt, samples)?;
        if pool.len == 0 {
            return Ok(0);
        }
        let n = to_u32(pool.len, "diffuse particles")?;
        let mut rec = self.ctx.recorder("advect");
        let u = advect_uniforms(params, dt, n, 2);
        let c = record_advect(&mut rec, &u, pool, samples)?;
        let mut out = [0u32; 1];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        Ok(out[0])
    }

    /// `ParticleStages::advect`.
    pub(crate) fn advect(
        &self,
        params: &AdvectParams,
        dt: f32,
        samples: &WgpuBuffer,
        solid: &dyn Collider,
        pool: &mut WgpuPool,
    ) -> Result<u32, WgpuError> {
        check_advect(pool, dt, samples)?;
        let n = pool.len;
        if n == 0 {
            return Ok(0);
        }
        let nu = to_u32(n, "diffuse particles")?;
        // 1. The force law on the device, and the pool back to the host.
        let mut words = vec![0u32; WORDS * n];
        {
            let mut rec = self.ctx.recorder("advect (force)");
            let u = advect_uniforms(params, dt, nu, 0);
            record_advect(&mut rec, &u, pool, samples)?;
            rec.submit_and_read(&pool.records, 0, bytemuck::cast_slice_mut(&mut words))?;
        }
        // 2. Solids on the host (collide_solid); the records it changed go back.
        let e = params.restitution;
        let mut changed: Vec<(usize, [u32; WORDS])> = Vec::new();
        for (i, w) in words.chunks_exact(WORDS).enumerate() {
            let mut a = [0u32; WORDS];
            a.copy_from_slice(w);
            let mut p = DiffuseParticle::from_words(a);
            let (x, v) = collide_solid(p.pos(), p.vel(), solid, e);
            p.position = x.to_array();
            p.velocity = v.to_array();
            let b = p.to_words();
            if b != a {
                changed.push((i, b));
            }
        }
        // 3. Walls and the finiteness check on the device.
        let mut rec = self.ctx.recorder("advect (walls)");
        for (i, b) in &changed {
            self.ctx.queue.write_buffer(
                &pool.records,
                (WORDS * 4 * i) as u64,
                bytemuck::cast_slice(b),
            );
        }
        let u = advect_uniforms(params, dt, nu, 1);
        let c = record_advect(&mut rec, &u, pool, samples)?;
        let mut out = [0u32; 1];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        Ok(out[0])
    }
}
