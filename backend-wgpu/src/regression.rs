//! Regression kernels (twin of `core::regression`, `backend-cpu/src/regression.rs` and
//! `shaders/regression.wgsl`): the class-split moments in the fixed order of `core::reduce`
//! (chunk sums, then the pairwise tree in one workgroup), reading back only the 33 floats of
//! the total; and the y update, reading back only max |Δy|.

use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::reduce::chunk_count;
use spindrift_core::regression::{Moments, Theta, YUpdate};
use spindrift_core::{CoreError, Dims};

/// Uniform parameters of the regression kernels.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct RegressionParams {
    pub theta: [f32; 4],
    pub pixels: u32,
    pub chunks: u32,
    pub intercept: u32,
    pub hessian: u32,
    pub explicit_step: u32,
    pub a: f32,
    pub b: f32,
    pub one: f32,
}
const _: () = assert!(core::mem::size_of::<RegressionParams>() == 48);

/// [`Moments`] as the shader lays it out: 33 floats, no padding.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
pub(crate) struct MomentsGpu {
    pub count: f32,
    pub mass: [f32; 2],
    pub grad: [[f32; 4]; 2],
    pub hess: [[f32; 10]; 2],
    pub cost: [f32; 2],
}
const _: () = assert!(core::mem::size_of::<MomentsGpu>() == 33 * 4);

impl From<MomentsGpu> for Moments<f32> {
    fn from(m: MomentsGpu) -> Self {
        Moments {
            count: m.count,
            mass: m.mass,
            grad: m.grad,
            hess: m.hess,
            cost: m.cost,
        }
    }
}

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "regression",
    source: include_str!("../shaders/regression.wgsl"),
    params_size: core::mem::size_of::<RegressionParams>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const CHUNKS: KernelDesc = KernelDesc {
    entry: "chunks_main",
    label: "regression::chunks",
    storage: &[(1, Read), (2, Read), (3, ReadWrite)],
};
const TREE: KernelDesc = KernelDesc {
    entry: "tree_main",
    label: "regression::tree",
    storage: &[(3, ReadWrite)],
};
const UPDATE_Y: KernelDesc = KernelDesc {
    entry: "update_y_main",
    label: "regression::update_y",
    storage: &[(1, Read), (4, Read), (5, ReadWrite), (6, ReadWrite)],
};

/// The pipelines of the moments and the y update.
pub(crate) struct Kernels {
    chunks: Kernel,
    tree: Kernel,
    update_y: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            chunks: m.kernel(&CHUNKS)?,
            tree: m.kernel(&TREE)?,
            update_y: m.kernel(&UPDATE_Y)?,
        })
    }
}

/// The regression's scratch buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Chunk sums and the tree's second half.
    partials: Grown,
    /// max |Δy|.
    dy_max: Grown,
}

fn pixels(dims: Dims) -> Result<u32, CoreError> {
    u32::try_from(dims.len())
        .ok()
        .filter(|&n| n <= u32::MAX / 16)
        .ok_or(CoreError::Capacity {
            what: "pixels per image",
            capacity: u32::MAX as usize / 16,
        })
}

impl WgpuBackend {
    pub(crate) fn logistic_moments(
        &self,
        dims: Dims,
        features: &WgpuBuffer,
        y: &WgpuBuffer,
        theta: &Theta<f32>,
        intercept: bool,
        hessian: bool,
    ) -> Result<Moments<f32>, WgpuError> {
        let n = dims.len();
        check_len("features", 4 * n, features.len)?;
        check_len("y", n, y.len)?;
        if n == 0 {
            return Ok(Moments::default());
        }
        let np = pixels(dims)?;
        let chunks = chunk_count(n) as u32;
        let p = RegressionParams {
            theta: *theta,
            pixels: np,
            chunks,
            intercept: intercept as u32,
            hessian: hessian as u32,
            explicit_step: 0,
            a: 0.0,
            b: 0.0,
            one: 1.0,
        };
        let mut rec = self.ctx.recorder("logistic_moments");
        // Chunk sums in the first half, the tree's other level in the second.
        let partials = rec.scratch(|s| &mut s.regression.partials, "regression partials", 2 * chunks as u64 * 33 * 4)?;
        rec.dispatch(
            &self.ctx.kernels.regression.chunks,
            &p,
            &[&features.buffer, &y.buffer, &partials],
            chunks,
        )?;
        rec.dispatch_groups(&self.ctx.kernels.regression.tree, &p, &[&partials], [1, 1, 1])?;
        let mut m = MomentsGpu::default();
        rec.submit_and_read(&partials, 0, bytemuck::bytes_of_mut(&mut m))?;
        Ok(m.into())
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn update_y(
        &self,
        dims: Dims,
        features: &WgpuBuffer,
        y_prev: &WgpuBuffer,
        theta: &Theta<f32>,
        intercept: bool,
        step: YUpdate<f32>,
        y: &mut WgpuBuffer,
    ) -> Result<f32, WgpuError> {
        let n = dims.len();
        check_len("features", 4 * n, features.len)?;
        check_len("y_prev", n, y_prev.len)?;
        check_len("y", n, y.len)?;
        if n == 0 {
            return Ok(0.0);
        }
        let np = pixels(dims)?;
        let (explicit_step, a, b) = match step {
            YUpdate::Exact { inv_two_mu } if inv_two_mu.is_finite() => (0, inv_two_mu, 0.0),
            // μ = 0 (or 1/(2μ) overflowing f32): the threshold limit of the exact step.
            YUpdate::Exact { .. } => (2, 0.0, 0.0),
            YUpdate::Explicit { alpha2, mu } => (1, alpha2, mu),
            YUpdate::Brier { kappa } => (3, kappa, 0.0),
        };
        let chunks = chunk_count(n) as u32;
        let p = RegressionParams {
            theta: *theta,
            pixels: np,
            chunks,
            intercept: intercept as u32,
            hessian: 0,
            explicit_step,
            a,
            b,
            one: 1.0,
        };
        let mut rec = self.ctx.recorder("update_y");
        let dy = rec.scratch(|s| &mut s.regression.dy_max, "regression dy max", 16)?;
        rec.clear(&dy, 16);
        rec.dispatch(
            &self.ctx.kernels.regression.update_y,
            &p,
            &[&features.buffer, &y_prev.buffer, &y.buffer, &dy],
            chunks,
        )?;
        let mut bits = [0u32; 1];
        rec.submit_and_read(&dy, 0, bytemuck::cast_slice_mut(&mut bits))?;
        Ok(f32::from_bits(bits[0]))
    }
}
