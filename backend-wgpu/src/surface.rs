//! Surface features (twin of `core::surface`, `backend-cpu/src/surface.rs` and
//! `shaders/surface.wgsl`): one invocation per pixel.

use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::surface::FeatureScales;
use spindrift_core::{CoreError, Dims};

/// Uniform parameters of `surface::main`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct SurfaceParams {
    pub width: u32,
    pub height: u32,
    pub has_velocity: u32,
    pub invocations: u32,
    pub depth_scale: f32,
    pub pixel_size: f32,
    pub particle_diameter: f32,
    pub inv_v_ref: f32,
    pub one: f32,
    pub _pad: [u32; 3],
}
const _: () = assert!(core::mem::size_of::<SurfaceParams>() == 48);

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "surface",
    source: include_str!("../shaders/surface.wgsl"),
    params_size: core::mem::size_of::<SurfaceParams>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const FEATURES: KernelDesc = KernelDesc {
    entry: "main",
    label: "surface::features",
    storage: &[
        (1, Read),
        (2, Read),
        (3, Read),
        (4, Read),
        (5, Read),
        (6, Read),
        (7, ReadWrite),
    ],
};

/// The pipeline of `surface::main`.
pub(crate) struct Kernels {
    features: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            features: m.kernel(&FEATURES)?,
        })
    }
}

/// The surface features' scratch buffer.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// A 16-byte stand-in for the velocity bindings when there is no velocity.
    dummy: Grown,
}

impl WgpuBackend {
    pub(crate) fn surface_features(
        &self,
        dims: Dims,
        depth: &WgpuBuffer,
        q: [&WgpuBuffer; 3],
        velocity: Option<(&WgpuBuffer, &WgpuBuffer)>,
        scales: &FeatureScales,
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        let n = dims.len();
        check_len("depth", n, depth.len)?;
        for qi in q {
            check_len("guided output", n, qi.len)?;
        }
        if let Some((v, p)) = velocity {
            check_len("velocity", 4 * n, v.len)?;
            check_len("previous velocity", 4 * n, p.len)?;
        }
        check_len("features", 4 * n, out.len)?;
        if n == 0 {
            return Ok(());
        }
        let np = u32::try_from(n).map_err(|_| CoreError::Capacity {
            what: "pixels per image",
            capacity: u32::MAX as usize,
        })?;
        let mut rec = self.ctx.recorder("surface_features");
        let dummy = rec.scratch(|s| &mut s.surface.dummy, "surface dummy", 16)?;
        let (v, pv) = match velocity {
            Some((v, p)) => (&v.buffer, &p.buffer),
            None => (&dummy, &dummy),
        };
        let p = SurfaceParams {
            width: dims.width,
            height: dims.height,
            has_velocity: velocity.is_some() as u32,
            invocations: np,
            depth_scale: scales.depth_scale,
            pixel_size: scales.pixel_size,
            particle_diameter: scales.particle_diameter,
            inv_v_ref: scales.inv_v_ref,
            one: 1.0,
            _pad: [0; 3],
        };
        rec.dispatch(
            &self.ctx.kernels.surface.features,
            &p,
            &[
                &depth.buffer,
                &q[0].buffer,
                &q[1].buffer,
                &q[2].buffer,
                v,
                pv,
                &out.buffer,
            ],
            np,
        )?;
        rec.submit()
    }
}
