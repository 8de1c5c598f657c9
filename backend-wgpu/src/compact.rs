//! Compaction of the diffuse pool on the GPU (twin of `DiffusePool::compact` and
//! `shaders/compact.wgsl`): the stable partition by a prefix sum (`scan.rs`) over the alive
//! flags (`t_life > 0` on the bits) and a scatter into a second buffer, swapped in; its
//! module is `scan.wgsl` (the uniforms and the flags' binding), then `compact.wgsl`. Its host
//! side is `ParticleStages::compact` in `particles.rs`; this file owns the kernels.

use crate::kernel::{Access, Kernel, KernelDesc, Module};
use crate::scan::ScanUniforms;
use crate::shaders::{after, Stage};
use crate::WgpuError;

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "compact",
    source: after!("scan", "compact"),
    params_size: core::mem::size_of::<ScanUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const COMPACT_FLAGS: KernelDesc = KernelDesc {
    entry: "compact_flags",
    label: "compact::flags",
    storage: &[(1, ReadWrite), (3, Read)],
};
const COMPACT_SCATTER: KernelDesc = KernelDesc {
    entry: "compact_scatter",
    label: "compact::scatter",
    storage: &[(1, ReadWrite), (3, Read), (4, ReadWrite)],
};

/// The pipelines of the alive flags and the scatter.
pub(crate) struct Kernels {
    pub(crate) flags: Kernel,
    pub(crate) scatter: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            flags: m.kernel(&COMPACT_FLAGS)?,
            scatter: m.kernel(&COMPACT_SCATTER)?,
        })
    }
}

/// No scratch buffers: the flags, their scan and the spare records are the pool's.
pub(crate) type Scratch = ();
