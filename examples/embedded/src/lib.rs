//! spindrift-core on a microcontroller (or any `no_std` target without an allocator): the
//! per-pixel and per-particle functions of the core, on buffers the caller owns.
//!
//! * [`criterion`]: the regression model `h = σ(θ·x̂)` (paper eq. 9) of one pixel from its
//!   features x1, x2, x3 and a fitted θ (a host can fit θ with `Analyzer` and ship it);
//! * [`seed_frame`]: the seeds of one frame from depth, velocity and criterion images
//!   (paper §5.1), written into a caller's slice, with the drops counted;
//! * [`advect`]: one step of a diffuse particle by the force laws (eq. 15, corrected).
//!
//! Build: `cargo build -p spindrift-embedded-example --target thumbv7em-none-eabihf`.
#![cfg_attr(not(test), no_std)]
#![warn(missing_docs)]
#![forbid(unsafe_code)]

use glam::Vec3;
use spindrift_core::diffuse::{
    bubble_velocity_exact, classify, foam_step, spray_step, Class, ClassThresholds,
};
use spindrift_core::particles::DiffuseParticle;
use spindrift_core::regression::{logit, model_vector, sigmoid};
use spindrift_core::seeding::{
    column_may_emit, seed_particle, seed_slot, Column, LayerView, SeedContext,
};

/// The criterion of a pixel with features `x = [x1, x2, x3]`: `σ(θ·(x1, x2, x3, −1))`,
/// θ₄ the intercept. Never NaN for finite input; in [0, 1].
pub fn criterion(theta: &[f32; 4], x: [f32; 3]) -> f32 {
    sigmoid(logit(theta, &model_vector([x[0], x[1], x[2], 1.0], true)))
}

/// What [`seed_frame`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeedCount {
    /// Seeds written into the output slice.
    pub seeded: usize,
    /// Seeds that did not fit.
    pub dropped: usize,
}

/// Seeds of one step over every node of `ctx.grid` (the same draws as every spindrift
/// backend: the counter-based RNG of the core), each classified at birth by
/// `neighbours(position)` (the caller's count of liquid particles within its radius).
/// Seeds go into `out` in node order; once it is full they are counted as dropped.
pub fn seed_frame(
    ctx: &SeedContext,
    layers: &[LayerView<'_>],
    neighbours: &dyn Fn(Vec3) -> u32,
    thresholds: &ClassThresholds,
    out: &mut [DiffuseParticle],
) -> SeedCount {
    let mut n = SeedCount::default();
    for node in 0..ctx.grid.dims.len() {
        if !column_may_emit(node, layers, ctx.y_min) {
            continue;
        }
        let col = Column::gather(node, layers);
        for slot in 0..ctx.n_seed {
            let (Some(c), _) = seed_slot(ctx, node as u32, &col, slot) else {
                continue;
            };
            let class = classify(neighbours(c.position), thresholds);
            if !c.accepts(ctx.emission_scale[class as usize]) {
                continue;
            }
            match out.get_mut(n.seeded) {
                Some(o) => {
                    *o = seed_particle(&c, class, ctx);
                    n.seeded += 1;
                }
                None => n.dropped += 1,
            }
        }
    }
    n
}

/// One step `dt` of a diffuse particle in a liquid of velocity `v_f` at its position:
/// spray ballistic, foam with the liquid (losing lifetime), bubbles by buoyancy `k_b` and
/// the exact rate-form drag `c_d` toward `v_f`.
pub fn advect(p: &mut DiffuseParticle, v_f: Vec3, g: Vec3, k_b: f32, c_d: f32, dt: f32) {
    let (x, v) = match p.class() {
        Class::Spray => spray_step(p.pos(), p.vel(), g, dt),
        Class::Foam => {
            p.lifetime -= dt;
            foam_step(p.pos(), v_f, dt)
        }
        Class::Bubble => {
            let v = bubble_velocity_exact(p.vel(), v_f, g, k_b, c_d, dt);
            (p.pos() + v * dt, v)
        }
    };
    p.position = x.to_array();
    p.velocity = v.to_array();
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::seeding::{ProjectedGrid, SeedParams};
    use spindrift_core::Dims;

    #[test]
    fn criterion_is_a_probability_rising_with_the_features() {
        let theta = [1.0, 1.0, 1.0, 1.0];
        assert!((criterion(&theta, [1.0, 0.0, 0.0]) - 0.5).abs() < 1e-6);
        assert!(criterion(&theta, [0.0; 3]) < criterion(&theta, [2.0, 0.0, 0.0]));
        assert_eq!(criterion(&theta, [1e30, 0.0, 0.0]), 1.0);
        assert_eq!(criterion(&theta, [-1e30, 0.0, 0.0]), 0.0);
    }

    fn frame(y: f32) -> ([f32; 16], [f32; 48], [f32; 16]) {
        ([0.1; 16], [0.0; 48], [y; 16])
    }

    #[test]
    fn seeds_only_where_the_criterion_is_high_and_never_past_the_slice() {
        let grid = ProjectedGrid {
            dims: Dims::new(4, 4),
            origin_x: 0.0,
            origin_z: 0.0,
            pixel_size: 0.01,
            camera_y: 1.0,
        };
        let params = SeedParams {
            rate: 1.0e6,    // every slot accepted where y = 1 …
            speed_max: 0.0, // … however slowly the water moves (no kinetic gate)
            ..SeedParams::default()
        };
        let ctx = SeedContext::new(&params, &grid, 0.01, 9.81, 1, 0, 0.01).unwrap();
        let th = ClassThresholds::default();
        let mut out = [DiffuseParticle::new(Vec3::ZERO, Vec3::ZERO, 0.0, Class::Foam); 40];
        let (d, v, y) = frame(0.0);
        let calm = [LayerView {
            depth_world: &d,
            velocity: &v,
            y: &y,
        }];
        assert_eq!(
            seed_frame(&ctx, &calm, &|_| 0, &th, &mut out),
            SeedCount::default()
        );
        let (d, v, y) = frame(1.0);
        let splash = [LayerView {
            depth_world: &d,
            velocity: &v,
            y: &y,
        }];
        let n = seed_frame(&ctx, &splash, &|_| 0, &th, &mut out);
        assert_eq!(
            n,
            SeedCount {
                seeded: 40,
                dropped: 16 * 4 - 40
            }
        );
        assert!(out.iter().all(|p| p.class() == Class::Spray)); // no neighbours: spray
                                                                // Spray falls; foam follows the liquid and ages.
        let mut p = out[0];
        advect(
            &mut p,
            Vec3::ZERO,
            Vec3::new(0.0, -9.81, 0.0),
            0.5,
            0.5,
            0.1,
        );
        assert!(p.velocity[1] < out[0].velocity[1]);
        let mut f = DiffuseParticle::new(Vec3::ZERO, Vec3::ZERO, 1.0, Class::Foam);
        advect(&mut f, Vec3::X, Vec3::new(0.0, -9.81, 0.0), 0.5, 0.5, 0.1);
        assert_eq!((f.position, f.lifetime), ([0.1, 0.0, 0.0], 0.9));
    }
}
