//! Advection on the CPU (twin of `core::advect::advect_and_collide` and
//! `backend-wgpu/shaders/advect.wgsl`): one independent update per particle.

use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::particles::{
    advect_and_collide, AdvectParams, Collider, DiffuseParticle, FluidSample,
};
use spindrift_core::CoreError;

/// Advects `particles` by one step `dt` with the samples of the last classification.
/// Returns the number of particles killed for non-finite state.
pub fn advect_particles(
    params: &AdvectParams,
    dt: f32,
    samples: &[f32],
    solid: &dyn Collider,
    particles: &mut [DiffuseParticle],
) -> Result<u32, CpuError> {
    let n = particles.len();
    if samples.len() < 4 * n {
        check_len("diffuse samples", 4 * n, samples.len())?;
    }
    if !(dt.is_finite() && dt >= 0.0) {
        return Err(CoreError::InvalidParameter {
            name: "dt",
            value: dt as f64,
        }
        .into());
    }
    let invalid = particles
        .par_iter_mut()
        .zip(samples[..4 * n].par_chunks(4))
        .with_min_len(256)
        .map(|(p, s)| {
            let sample = FluidSample::decode([s[0], s[1], s[2], s[3]]);
            let v_f = sample.velocity_or(p.vel());
            let (q, bad) = advect_and_collide(*p, v_f, params, dt, solid);
            *p = q;
            bad as u32
        })
        .sum();
    Ok(invalid)
}
