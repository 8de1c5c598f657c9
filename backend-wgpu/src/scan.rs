//! Prefix sums on the GPU (`shaders/scan.wgsl`), a helper of the particle stages like
//! `math.wgsl` of the shaders: bin, classify, seeding and compact each scan their own words
//! with [`record_scan`] (an exclusive prefix sum in blocks of 64, recursively over the
//! blocks' totals; integer sums, exact in any order), keeping the block sums in a
//! [`ScanLevels`] of their own.

use crate::context::Recorder;
use crate::kernel::{Access, Kernel, KernelDesc, Module};
use crate::particles::capacity_error;
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuError};
use bytemuck::{Pod, Zeroable};

use Access::ReadWrite;

/// Elements per block of the prefix sum (`WORKGROUP`).
const BLOCK: u32 = 64;

/// Uniform parameters of `scan.wgsl` (and of `compact.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct ScanUniforms {
    pub n: u32,
    pub one: f32,
    pub pad0: u32,
    pub pad1: u32,
}
const _: () = assert!(core::mem::size_of::<ScanUniforms>() == 16);

const SHADER: Stage = Stage {
    name: "scan",
    source: include_str!("../shaders/scan.wgsl"),
    params_size: core::mem::size_of::<ScanUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const SCAN_UP: KernelDesc = KernelDesc {
    entry: "scan_up",
    label: "scan::up",
    storage: &[(1, ReadWrite), (2, ReadWrite)],
};
const SCAN_DOWN: KernelDesc = KernelDesc {
    entry: "scan_down",
    label: "scan::down",
    storage: &[(1, ReadWrite), (2, ReadWrite)],
};

/// The pipelines of the two passes of a prefix sum.
pub(crate) struct Kernels {
    up: Kernel,
    down: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            up: m.kernel(&SCAN_UP)?,
            down: m.kernel(&SCAN_DOWN)?,
        })
    }
}

/// No scratch buffers: each caller keeps its [`ScanLevels`].
pub(crate) type Scratch = ();

/// The block sums of a prefix sum of up to `cap` words, one buffer per level.
#[derive(Debug, Default)]
pub(crate) struct ScanLevels {
    cap: u32,
    bufs: Vec<wgpu::Buffer>,
}

impl ScanLevels {
    pub(crate) fn ensure(&mut self, g: &WgpuBackend, n: u32) -> Result<(), WgpuError> {
        if n <= self.cap && !self.bufs.is_empty() {
            return Ok(());
        }
        self.bufs.clear();
        let mut m = n.max(1);
        loop {
            let blocks = m.div_ceil(BLOCK);
            self.bufs
                .push(g.ctx.storage_buffer("scan sums", 4 * blocks as u64)?);
            if blocks <= 1 {
                break;
            }
            m = blocks;
        }
        self.cap = n;
        Ok(())
    }
}

/// Records the exclusive prefix sum of the first `n` words of `data` in place.
pub(crate) fn record_scan(
    rec: &mut Recorder<'_>,
    data: &wgpu::Buffer,
    n: u32,
    levels: &ScanLevels,
) -> Result<(), WgpuError> {
    if n > levels.cap {
        return Err(capacity_error("prefix-sum words", levels.cap as usize));
    }
    let kernels = &rec.ctx().kernels.scan;
    let u = |n| ScanUniforms {
        n,
        one: 1.0,
        pad0: 0,
        pad1: 0,
    };
    let mut chain: Vec<(&wgpu::Buffer, u32)> = vec![(data, n)];
    let mut k = 0;
    loop {
        let (buf, m) = chain[chain.len() - 1];
        let sums = &levels.bufs[k];
        rec.dispatch(&kernels.up, &u(m), &[buf, sums], m)?;
        let blocks = m.div_ceil(BLOCK);
        if blocks <= 1 {
            break;
        }
        chain.push((sums, blocks));
        k += 1;
    }
    for j in (0..chain.len() - 1).rev() {
        let (buf, m) = chain[j];
        rec.dispatch(&kernels.down, &u(m), &[buf, chain[j + 1].0], m)?;
    }
    Ok(())
}
