//! Classification of the diffuse particles on the GPU (twin of
//! `backend-cpu/src/classify.rs`, `shaders/grid.wgsl` and `shaders/classify.wgsl`).
//!
//! The pool's queries run in cell order (`bin.rs`' [`record_queries`]); per query the
//! 3×3×3 cells around its clamped cell, rows the ball misses skipped and each row trimmed
//! to the ball's chord with slack (only cells that cannot hold a neighbour are left out);
//! squared distances are formed and rounded exactly as on the CPU (no fma), so the
//! **neighbour counts and classes equal the CPU's bit for bit**. The kernel-weighted
//! velocity is summed in this grid's order (z, y, x rows, input order within a cell), the
//! CPU in its own (chord-trimmed rows of its bounding-box grid, four SIMD lanes): the two
//! float32 sums of the same non-negative weights differ by a few roundings of
//! `Σ w·|v| / Σ w` (`conformance/src/classify.rs` states the bound and measures it).
//! One read-back: the 3 class counts.

use crate::bin::{grid_uniforms, record_queries, GridUniforms, WgpuFluidGrid};
use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::particles::to_u32;
use crate::shaders::{after, Stage};
use crate::{WgpuBackend, WgpuBuffer, WgpuError, WgpuPool};
use spindrift_core::error::check_len;
use spindrift_core::particles::{ClassCounts, ClassifyParams};

use Access::ReadWrite;

const SHADER: Stage = Stage {
    name: "classify",
    source: after!("grid", "classify"),
    params_size: core::mem::size_of::<GridUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const CLASSIFY: KernelDesc = KernelDesc {
    entry: "classify_main",
    label: "classify::classify",
    storage: &[
        (5, ReadWrite),
        (7, ReadWrite),
        (8, ReadWrite),
        (9, ReadWrite),
        (10, ReadWrite),
        (17, ReadWrite),
    ],
};

/// The pipeline of `classify_main`.
pub(crate) struct Kernels {
    classify: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            classify: m.kernel(&CLASSIFY)?,
        })
    }
}

/// Classification's scratch buffer.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The per-class counts (8 words).
    counters: Grown,
}

impl WgpuBackend {
    /// `ParticleStages::classify`.
    pub(crate) fn classify(
        &self,
        grid: &WgpuFluidGrid,
        params: &ClassifyParams,
        pool: &mut WgpuPool,
        samples: &mut WgpuBuffer,
    ) -> Result<ClassCounts, WgpuError> {
        let n = pool.len;
        if samples.len < 4 * n {
            check_len("diffuse samples", 4 * n, samples.len)?;
        }
        let mut u = grid_uniforms(grid, params)?;
        if n == 0 {
            return Ok(ClassCounts::default());
        }
        u.n = to_u32(n, "diffuse particles")?;
        let mut rec = self.ctx.recorder("classify");
        let c = rec.scratch(|s| &mut s.classify.counters, "classify counters", 32)?;
        rec.clear(&c, 32);
        // The queries in cell order.
        let order = record_queries(&mut rec, grid, &u, &pool.records, &mut pool.query)?;
        let b = [
            &grid.starts,
            grid.sorted()?,
            &pool.records,
            &samples.buffer,
            &c,
            &order,
        ];
        rec.dispatch(&self.ctx.kernels.classify.classify, &u, &b, u.n)?;
        let mut out = [0u32; 3];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        Ok(ClassCounts {
            spray: out[0],
            foam: out[1],
            bubble: out[2],
        })
    }
}
