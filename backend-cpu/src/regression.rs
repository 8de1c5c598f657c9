//! Regression kernels (twin of `core::regression` and `shaders/regression.wgsl`): the
//! class-split moments in the fixed order of `core::reduce` (chunks in parallel, then the
//! pairwise tree), and the y update with a max-reduction.

use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::reduce::{chunk_count, tree_combine, CHUNK};
use spindrift_core::regression::{accumulate_moment, update_y_pixel, Moments, Theta, YUpdate};
use spindrift_core::Dims;

#[inline]
fn feat(f: &[f32], i: usize) -> [f32; 4] {
    [f[4 * i], f[4 * i + 1], f[4 * i + 2], f[4 * i + 3]]
}

pub(crate) fn logistic_moments(
    dims: Dims,
    features: &[f32],
    y: &[f32],
    theta: &Theta<f32>,
    intercept: bool,
    hessian: bool,
) -> Result<Moments<f32>, CpuError> {
    let n = dims.len();
    check_len("features", 4 * n, features.len())?;
    check_len("y", n, y.len())?;
    let mut partials: Vec<Moments<f32>> = (0..chunk_count(n))
        .into_par_iter()
        .map(|c| {
            let mut acc = Moments::<f32>::default();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                accumulate_moment(&mut acc, feat(features, i), y[i], theta, intercept, hessian);
            }
            acc
        })
        .collect();
    Ok(tree_combine(
        &mut partials,
        Moments::default(),
        Moments::add,
    ))
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn update_y(
    dims: Dims,
    features: &[f32],
    y_prev: &[f32],
    theta: &Theta<f32>,
    intercept: bool,
    step: YUpdate<f32>,
    y: &mut [f32],
) -> Result<f32, CpuError> {
    let n = dims.len();
    check_len("features", 4 * n, features.len())?;
    check_len("y_prev", n, y_prev.len())?;
    check_len("y", n, y.len())?;
    let dmax = y
        .par_iter_mut()
        .enumerate()
        .map(|(i, yi)| {
            let ny = update_y_pixel(feat(features, i), *yi, y_prev[i], theta, intercept, step);
            let d = (ny - *yi).abs();
            *yi = ny;
            d
        })
        .reduce(|| 0.0f32, f32::max);
    Ok(dmax)
}
