//! Buffers (twin of `shaders/buffers.wgsl`): allocation, transfers and fill — the
//! [`spindrift_core::traits::Backend`] part of the backend.

use crate::kernel::{Access, Kernel, KernelDesc, Module};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;

/// Uniform parameters of `fill_main`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct FillParams {
    pub len: u32,
    pub value: f32,
    pub one: f32,
    pub _pad: u32,
}
const _: () = assert!(core::mem::size_of::<FillParams>() == 16);

const SHADER: Stage = Stage {
    name: "buffers",
    source: include_str!("../shaders/buffers.wgsl"),
    params_size: core::mem::size_of::<FillParams>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const FILL: KernelDesc = KernelDesc {
    entry: "fill_main",
    label: "buffers::fill",
    storage: &[(1, Access::ReadWrite)],
};

/// The pipeline of `fill_main`.
pub(crate) struct Kernels {
    fill: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            fill: m.kernel(&FILL)?,
        })
    }
}

/// No scratch buffers.
pub(crate) type Scratch = ();

/// Bytes of `len` floats.
fn bytes(len: usize) -> u64 {
    (len * 4) as u64
}

impl WgpuBackend {
    pub(crate) fn alloc_buffer(&self, len: usize) -> Result<WgpuBuffer, WgpuError> {
        let buffer = self.ctx.storage_buffer("spindrift buffer", bytes(len))?;
        // New wgpu buffers are zero-initialised.
        Ok(WgpuBuffer { buffer, len })
    }

    pub(crate) fn upload_buffer(&self, dst: &mut WgpuBuffer, src: &[f32]) -> Result<(), WgpuError> {
        check_len("upload", dst.len, src.len())?;
        if !src.is_empty() {
            // Serialised with the batches (see `context`): the write lands before the next
            // submission in queue order.
            let rec = self.ctx.recorder("upload");
            self.ctx
                .queue
                .write_buffer(&dst.buffer, 0, bytemuck::cast_slice(src));
            rec.submit()?;
        }
        Ok(())
    }

    pub(crate) fn download_buffer(
        &self,
        src: &WgpuBuffer,
        dst: &mut [f32],
    ) -> Result<(), WgpuError> {
        check_len("download", src.len, dst.len())?;
        if dst.is_empty() {
            return Ok(());
        }
        let rec = self.ctx.recorder("download");
        rec.submit_and_read(&src.buffer, 0, bytemuck::cast_slice_mut(dst))
    }

    pub(crate) fn copy_buffer(
        &self,
        src: &WgpuBuffer,
        dst: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        check_len("copy", src.len, dst.len)?;
        let mut rec = self.ctx.recorder("copy");
        rec.copy(&src.buffer, 0, &dst.buffer, 0, bytes(src.len));
        rec.submit()
    }

    pub(crate) fn fill_buffer(&self, dst: &mut WgpuBuffer, value: f32) -> Result<(), WgpuError> {
        if dst.len == 0 {
            return Ok(());
        }
        let n = u32::try_from(dst.len).map_err(|_| spindrift_core::CoreError::Capacity {
            what: "pixels per buffer",
            capacity: u32::MAX as usize,
        })?;
        let mut rec = self.ctx.recorder("fill");
        let p = FillParams {
            len: n,
            value,
            one: 1.0,
            _pad: 0,
        };
        rec.dispatch(&self.ctx.kernels.buffers.fill, &p, &[&dst.buffer], n)?;
        rec.submit()
    }
}
