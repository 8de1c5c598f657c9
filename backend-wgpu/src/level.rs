//! Level features and the final blend (twin of `core::level`, `backend-cpu/src/level.rs`
//! and `shaders/level.wgsl`). The layers' buffers are copied into one packed buffer on the
//! device (layer k at k·pixels), so the kernel binds two buffers whatever #D is.

use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::level::{check_level_args, LevelScales, MAX_LAYERS};
use spindrift_core::{CoreError, Dims};

/// Uniform parameters of `level::features_main` and `level::blend_main`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct LevelParams {
    pub pixels: u32,
    pub layer: u32,
    pub layers: u32,
    pub vel_layers: u32,
    pub depth_scale: f32,
    pub particle_diameter: f32,
    pub lambda: f32,
    pub inv_v_ref: f32,
    pub has_level: u32,
    pub omega1: f32,
    pub omega2: f32,
    pub one: f32,
}
const _: () = assert!(core::mem::size_of::<LevelParams>() == 48);

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "level",
    source: include_str!("../shaders/level.wgsl"),
    params_size: core::mem::size_of::<LevelParams>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const FEATURES: KernelDesc = KernelDesc {
    entry: "features_main",
    label: "level::features",
    storage: &[(1, Read), (2, Read), (3, ReadWrite)],
};
const BLEND: KernelDesc = KernelDesc {
    entry: "blend_main",
    label: "level::blend",
    storage: &[(4, Read), (5, Read), (6, Read), (7, ReadWrite)],
};

/// The pipelines of the level features and the blend.
pub(crate) struct Kernels {
    features: Kernel,
    blend: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            features: m.kernel(&FEATURES)?,
            blend: m.kernel(&BLEND)?,
        })
    }
}

/// The level stage's scratch buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The layers' depths packed.
    depths: Grown,
    /// The layers' velocities packed.
    velocities: Grown,
    /// A 16-byte stand-in for an optional binding the kernel does not read.
    dummy: Grown,
}

fn pixels(dims: Dims) -> Result<u32, CoreError> {
    u32::try_from(dims.len())
        .ok()
        .filter(|&n| n <= u32::MAX / (4 * MAX_LAYERS as u32))
        .ok_or(CoreError::Capacity {
            what: "pixels per image",
            capacity: u32::MAX as usize / (4 * MAX_LAYERS),
        })
}

impl WgpuBackend {
    pub(crate) fn level_features(
        &self,
        dims: Dims,
        layer: usize,
        depths: &[&WgpuBuffer],
        velocities: Option<&[&WgpuBuffer]>,
        scales: &LevelScales,
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        let n = dims.len();
        let nl = depths.len();
        check_level_args(n, layer, depths, velocities, out.len, |b| b.len)?;
        if n == 0 {
            return Ok(());
        }
        let np = pixels(dims)?;
        let px = n as u64 * 4;
        let mut rec = self.ctx.recorder("level_features");
        let packed_d = rec.scratch(|s| &mut s.level.depths, "level depths", nl as u64 * px)?;
        for (k, d) in depths.iter().enumerate() {
            rec.copy(&d.buffer, 0, &packed_d, k as u64 * px, px);
        }
        let packed_v = match velocities {
            Some(vs) => {
                let b = rec.scratch(|s| &mut s.level.velocities, "level velocities", nl as u64 * 4 * px)?;
                for (k, v) in vs.iter().enumerate() {
                    rec.copy(&v.buffer, 0, &b, k as u64 * 4 * px, 4 * px);
                }
                b
            }
            None => rec.scratch(|s| &mut s.level.dummy, "level dummy", 16)?,
        };
        let p = LevelParams {
            pixels: np,
            layer: layer as u32,
            layers: nl as u32,
            vel_layers: if velocities.is_some() { nl as u32 } else { 0 },
            depth_scale: scales.depth_scale,
            particle_diameter: scales.particle_diameter,
            lambda: scales.lambda,
            inv_v_ref: scales.inv_v_ref,
            has_level: 0,
            omega1: 0.0,
            omega2: 0.0,
            one: 1.0,
        };
        rec.dispatch(
            &self.ctx.kernels.level.features,
            &p,
            &[&packed_d, &packed_v, &out.buffer],
            np,
        )?;
        rec.submit()
    }

    pub(crate) fn blend(
        &self,
        dims: Dims,
        layer: usize,
        y1: &WgpuBuffer,
        level: Option<(&WgpuBuffer, &WgpuBuffer)>,
        omega: [f32; 2],
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        let n = dims.len();
        check_len("y1", n, y1.len)?;
        check_len("y", n, out.len)?;
        if let Some((y2, f)) = level {
            check_len("y2", n, y2.len)?;
            check_len("level features", 4 * n, f.len)?;
        }
        if n == 0 {
            return Ok(());
        }
        let np = pixels(dims)?;
        let mut rec = self.ctx.recorder("blend");
        let dummy = rec.scratch(|s| &mut s.level.dummy, "level dummy", 16)?;
        let (y2, f) = match level {
            Some((y2, f)) => (&y2.buffer, &f.buffer),
            None => (&dummy, &dummy),
        };
        let p = LevelParams {
            pixels: np,
            layer: u32::try_from(layer).unwrap_or(u32::MAX),
            layers: 0,
            vel_layers: 0,
            depth_scale: 0.0,
            particle_diameter: 0.0,
            lambda: 0.0,
            inv_v_ref: 0.0,
            has_level: level.is_some() as u32,
            omega1: omega[0],
            omega2: omega[1],
            one: 1.0,
        };
        rec.dispatch(&self.ctx.kernels.level.blend, &p, &[&y1.buffer, y2, f, &out.buffer], np)?;
        rec.submit()
    }
}
