//! Level features and the final blend (twin of `core::level` and `shaders/level.wgsl`).

use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::level::{blend, check_level_args, level_features_at, LevelScales, MAX_LAYERS};
use spindrift_core::Dims;

pub(crate) fn level_features(
    dims: Dims,
    layer: usize,
    depths: &[&[f32]],
    velocities: Option<&[&[f32]]>,
    scales: &LevelScales,
    out: &mut [f32],
) -> Result<(), CpuError> {
    let nl = depths.len();
    check_level_args(dims.len(), layer, depths, velocities, out.len(), |b| {
        b.len()
    })?;
    out.par_chunks_mut(4).enumerate().for_each(|(i, o)| {
        let mut d = [0.0f32; MAX_LAYERS];
        let mut v = [[0.0f32; 4]; MAX_LAYERS];
        for k in 0..nl {
            d[k] = depths[k][i];
            if let Some(vs) = velocities {
                v[k].copy_from_slice(&vs[k][4 * i..4 * i + 4]);
            }
        }
        let nv = if velocities.is_some() { nl } else { 0 };
        o.copy_from_slice(&level_features_at(layer, &d[..nl], &v[..nv], scales));
    });
    Ok(())
}

pub(crate) fn blend_layer(
    dims: Dims,
    layer: usize,
    y1: &[f32],
    level: Option<(&[f32], &[f32])>,
    omega: [f32; 2],
    out: &mut [f32],
) -> Result<(), CpuError> {
    let n = dims.len();
    check_len("y1", n, y1.len())?;
    check_len("y", n, out.len())?;
    if let Some((y2, f)) = level {
        check_len("y2", n, y2.len())?;
        check_len("level features", 4 * n, f.len())?;
    }
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        *o = match level {
            Some((y2, f)) => blend(layer, y1[i], y2[i], f[4 * i + 3] > 0.0, omega[0], omega[1]),
            None => blend(0, y1[i], 0.0, false, omega[0], omega[1]),
        };
    });
    Ok(())
}
