//! Surface features (twin of `core::features` and `shaders/surface.wgsl`).

use crate::{CpuBackend, CpuError};
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::features::{surface_features_at, FeatureScales};
use spindrift_core::Dims;

pub(crate) fn surface_features(
    dims: Dims,
    depth: &[f32],
    q: [&[f32]; 3],
    velocity: Option<(&[f32], &[f32])>,
    scales: &FeatureScales,
    out: &mut [f32],
) -> Result<(), CpuError> {
    let n = dims.len();
    check_len("depth", n, depth.len())?;
    for qi in q {
        check_len("guided output", n, qi.len())?;
    }
    if let Some((v, p)) = velocity {
        check_len("velocity", 4 * n, v.len())?;
        check_len("previous velocity", 4 * n, p.len())?;
    }
    check_len("features", 4 * n, out.len())?;
    if n == 0 {
        return Ok(());
    }
    let w = dims.width as usize;
    let (v, p) = match velocity {
        Some((v, p)) => (Some(v), Some(p)),
        None => (None, None),
    };
    out.par_chunks_mut(4 * w).enumerate().for_each(|(z, row)| {
        for x in 0..w {
            let f = surface_features_at(dims, x as u32, z as u32, depth, q, v, p, scales);
            row[4 * x..4 * x + 4].copy_from_slice(&f);
        }
    });
    let _ = CpuBackend::new;
    Ok(())
}
