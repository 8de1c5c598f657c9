//! The diffuse-particle stages (`spindrift_core::particles::ParticleStages`): the fluid
//! hash and classification, advection, compaction and seeding, on a backend against a
//! float64 brute force (an `O(n·m)` neighbour loop, the force laws in f64) and against the
//! CPU backend.
//!
//! * `classify_count`: per particle the encoded count (−n − 1 where no weight is positive)
//!   and the class, exactly. Against float64 a particle whose count differs is accepted
//!   when every pair that makes the difference lies within rounding of the radius
//!   (`|d² − r²| ≤ 8u·r²`, the float32 squared distance's error); those are counted in the
//!   note. Against the CPU the counts must be equal (the same float32 distances).
//! * `classify_velocity`: the kernel-weighted fluid velocity, in units of
//!   `u·((k + 8)·Σ w·‖v‖∞ + 20·Σ t²·max ‖v‖∞) / Σ w` (k neighbours, `w = t³`,
//!   `t = 1 − d²/r²`): the float32 sum of k terms in the backend's fixed order
//!   ((k − 1)·u), and each float32 weight's absolute error `3t²·δt` with `δt` a few u
//!   (where `1 − d²/r²` cancels the weight's relative error is large). Backends sum in different orders, so against the CPU
//!   the values differ by the same few roundings; the note counts the bit-identical ones.
//! * `advect`: position, lifetime and velocity after `advect_and_collide` with the same
//!   samples, in units of the step's terms (`‖x‖∞ + dt·(‖v‖∞ + ‖v_f‖∞) + dt²·|g|`, and
//!   `‖v‖∞ + ‖v_f‖∞ + |g|·(k_b + 1)·dt` for velocities). A coordinate within rounding of
//!   a wall may be clamped by one side and not the other: its velocity component is
//!   accepted as either branch's (counted).
//! * `compact`: the pool after the stable partition, word for word against the host's
//!   `retain(is_alive)` (lifetimes ≤ 0, −0, NaN, subnormal, ∞).
//! * `seed_pool`: the pool after a seeding step against the CPU's, word for word.
//!
//! The cases and the runs on a backend are here; each stage's reference and check is in
//! its file (`classify`, `advect`, `compact`), re-exported here.

pub use crate::advect::*;
use crate::cases::Rng;
pub use crate::classify::*;
pub use crate::compact::*;
use crate::suite::SuiteError;
use glam::Vec3;
use spindrift_core::diffuse::{Class, ClassThresholds};
use spindrift_core::particles::{
    Aabb, AdvectParams, ClassifyParams, Collider, DiffuseParticle, DragModel, NoSolids,
    ParticleStages, SphereCollider,
};

/// A backend whose pool the suite can fill directly: every [`ParticleStages`] backend,
/// through its `append_pool`.
pub trait PoolAccess: ParticleStages {
    /// Appends particles to a pool (as seeds are appended).
    fn put(&self, pool: &mut Self::Pool, p: &[DiffuseParticle]) -> Result<(), SuiteError>;
}

impl<T: ParticleStages> PoolAccess for T {
    fn put(&self, pool: &mut Self::Pool, p: &[DiffuseParticle]) -> Result<(), SuiteError> {
        self.append_pool(pool, p).map_err(err)?;
        Ok(())
    }
}

pub(crate) fn err(e: impl std::fmt::Display) -> SuiteError {
    SuiteError(format!("particles: {e}"))
}

/// One case of the particle stages.
#[derive(Clone, Debug)]
pub struct ParticleCase {
    /// What it exercises.
    pub name: String,
    /// The walls (and the extent of the GPU hash).
    pub domain: Aabb,
    /// Classification radius and thresholds.
    pub classify: ClassifyParams,
    /// Fluid positions and velocities, 3 floats each.
    pub fluid: (Vec<f32>, Vec<f32>),
    /// The pool before the step.
    pub particles: Vec<DiffuseParticle>,
    /// Advection parameters.
    pub advect: AdvectParams,
    /// Step length.
    pub dt: f32,
    /// A solid sphere, if any.
    pub sphere: Option<SphereCollider>,
}

pub(crate) const G: Vec3 = Vec3::new(0.0, -9.81, 0.0);

fn random_case(name: &str, seed: u32, n_fluid: usize, n_diffuse: usize) -> ParticleCase {
    let domain = Aabb::new(Vec3::new(-0.2, 0.0, 0.1), Vec3::new(0.8, 0.6, 0.9));
    let mut r = Rng::new(seed, 70);
    let ext = domain.max - domain.min;
    let point = |r: &mut Rng, margin: f32| {
        Vec3::new(
            domain.min.x - margin * ext.x + r.u() * (1.0 + 2.0 * margin) * ext.x,
            domain.min.y - margin * ext.y + r.u() * (1.0 + 2.0 * margin) * ext.y * 0.6,
            domain.min.z - margin * ext.z + r.u() * (1.0 + 2.0 * margin) * ext.z,
        )
    };
    let (mut fx, mut fv) = (Vec::new(), Vec::new());
    for _ in 0..n_fluid {
        fx.extend_from_slice(&point(&mut r, 0.05).to_array());
        fv.extend_from_slice(&[r.range(-2.0, 2.0), r.range(-2.0, 2.0), r.range(-2.0, 2.0)]);
    }
    let particles = (0..n_diffuse)
        .map(|_| {
            let x = point(&mut r, 0.1);
            let v = Vec3::new(r.range(-3.0, 3.0), r.range(-3.0, 3.0), r.range(-3.0, 3.0));
            let class = match (r.u() * 3.0) as u32 {
                0 => Class::Spray,
                1 => Class::Foam,
                _ => Class::Bubble,
            };
            DiffuseParticle::new(x, v, r.range(-0.1, 1.0), class)
        })
        .collect();
    ParticleCase {
        name: name.to_string(),
        domain,
        classify: ClassifyParams {
            radius: 0.05,
            thresholds: ClassThresholds {
                bulk_count: 30.0,
                ..ClassThresholds::default()
            },
        },
        fluid: (fx, fv),
        particles,
        advect: AdvectParams::new(G, 0.5, DragModel::Rate { c_d: 0.5 }, 0.02, domain, 0.0),
        dt: 0.004,
        sphere: None,
    }
}

/// The cases: seeded random particles, and the extremes of the module docs.
pub fn particle_cases() -> Vec<ParticleCase> {
    let mut out = vec![random_case("random", 1, 12_000, 3_000)];
    let mut c = random_case("empty pool", 2, 2_000, 0);
    c.particles.clear();
    out.push(c);
    let mut c = random_case("no fluid", 3, 0, 500);
    c.fluid = (Vec::new(), Vec::new());
    out.push(c);
    // At and outside the walls, moving into them, restitution 0.5.
    let mut c = random_case("walls", 4, 3_000, 0);
    let (lo, hi) = (c.domain.min, c.domain.max);
    let mut r = Rng::new(4, 71);
    for k in 0..600 {
        let mut x = Vec3::new(
            r.range(lo.x, hi.x),
            r.range(lo.y, hi.y),
            r.range(lo.z, hi.z),
        );
        let a = k % 3;
        let on_max = (k / 3) % 2 == 1;
        x[a] = match (k / 6) % 3 {
            0 => {
                if on_max {
                    hi[a]
                } else {
                    lo[a]
                }
            }
            1 => {
                if on_max {
                    hi[a] + 0.01
                } else {
                    lo[a] - 0.01
                }
            }
            _ => {
                if on_max {
                    hi[a] * 10.0 + 1.0
                } else {
                    lo[a] * 10.0 - 1.0
                }
            }
        };
        let mut v = Vec3::new(r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0));
        v[a] = if on_max { 2.0 } else { -2.0 };
        let class = [Class::Spray, Class::Foam, Class::Bubble][(k / 18) % 3];
        c.particles.push(DiffuseParticle::new(x, v, 1.0, class));
    }
    c.advect = AdvectParams::new(G, 0.5, DragModel::PerStep { k_d: 1.0 }, 0.02, c.domain, 0.5);
    // The same particles with the top, the x− and the z+ sides open: those that cross one
    // die (t_life = 0) inside the box, the others meet the walls.
    let mut o = c.clone();
    o.name = "open sides".to_string();
    o.advect = o
        .advect
        .with_open_sides([true, false, false, true, false, true]);
    out.push(c);
    out.push(o);
    // Every fluid particle in one cell; diffuse particles in and around it.
    let mut c = random_case("one cell", 5, 0, 0);
    // Inside GPU cell (10, 6, 10) of side 0.05·(1 + 1e-4) from the domain corner.
    let centre = Vec3::new(0.305, 0.305, 0.605);
    let mut r = Rng::new(5, 72);
    let (mut fx, mut fv) = (Vec::new(), Vec::new());
    for _ in 0..1500 {
        let p = centre + Vec3::new(r.u(), r.u(), r.u()) * 0.04;
        fx.extend_from_slice(&p.to_array());
        fv.extend_from_slice(&[r.range(-1.0, 1.0), r.u(), 0.5]);
    }
    c.fluid = (fx, fv);
    c.particles = (0..400)
        .map(|k| {
            let p = centre + Vec3::new(r.u(), r.u(), r.u()) * 0.12 - 0.04;
            DiffuseParticle::new(p, Vec3::X, 0.5, [Class::Foam, Class::Bubble][k % 2])
        })
        .collect();
    out.push(c);
    // Stiff drag: c_d·dt = 500 (exact form), and a solid sphere.
    let mut c = random_case("stiff drag + sphere", 6, 8_000, 2_000);
    for p in &mut c.particles {
        p.class = Class::Bubble as u32;
    }
    c.advect = AdvectParams::new(G, 0.5, DragModel::Rate { c_d: 5e4 }, 1.0, c.domain, 0.3);
    c.dt = 0.01;
    c.sphere = Some(SphereCollider {
        center: Vec3::new(0.3, 0.2, 0.5),
        radius: 0.15,
        velocity: Vec3::new(0.5, 0.0, 0.0),
    });
    out.push(c);
    // NaN and infinite positions and velocities, in both sets.
    let mut c = random_case("non-finite", 7, 4_000, 800);
    for k in 0..c.fluid.0.len() / 3 {
        if k % 7 == 0 {
            c.fluid.0[3 * k + k % 3] = f32::NAN;
        }
        if k % 11 == 0 {
            c.fluid.1[3 * k + 1] = f32::INFINITY;
        }
        if k % 13 == 0 {
            c.fluid.0[3 * k] = f32::NEG_INFINITY;
        }
    }
    for (k, p) in c.particles.iter_mut().enumerate() {
        match k % 9 {
            0 => p.position[k % 3] = f32::NAN,
            1 => p.velocity[1] = f32::NAN,
            2 => p.position[0] = f32::INFINITY,
            3 => p.lifetime = f32::NAN,
            _ => {}
        }
    }
    out.push(c);
    out
}

/// What a backend's classification gave: the pool after it and the samples.
pub struct Classified {
    /// The pool, classes set.
    pub particles: Vec<DiffuseParticle>,
    /// Encoded samples, 4 floats per particle.
    pub samples: Vec<f32>,
}

/// Bins the case's fluid and classifies its particles on `b`.
pub fn run_classify<B: PoolAccess>(b: &B, c: &ParticleCase) -> Result<Classified, SuiteError> {
    let up = |v: &[f32]| -> Result<B::Buffer, SuiteError> {
        let mut buf = b.alloc(v.len()).map_err(err)?;
        b.upload(&mut buf, v).map_err(err)?;
        Ok(buf)
    };
    let (px, pv) = (up(&c.fluid.0)?, up(&c.fluid.1)?);
    let mut grid = b
        .alloc_fluid_grid(&c.domain, c.classify.radius)
        .map_err(err)?;
    b.bin_fluid(&px, &pv, &mut grid).map_err(err)?;
    let mut pool = b.alloc_pool(c.particles.len() + 16).map_err(err)?;
    b.put(&mut pool, &c.particles)?;
    let n = b.pool_len(&pool);
    let mut samples = b.alloc(4 * n).map_err(err)?;
    let counts = b
        .classify(&grid, &c.classify, &mut pool, &mut samples)
        .map_err(err)?;
    let mut particles = vec![DiffuseParticle::default(); n];
    b.download_pool(&pool, &mut particles).map_err(err)?;
    let mut s = vec![0.0; 4 * n];
    b.download(&samples, &mut s).map_err(err)?;
    let mut check = spindrift_core::particles::ClassCounts::default();
    for p in &particles {
        check.add(p.class());
    }
    if check != counts {
        return Err(err(format!(
            "`{}`: classify returned {counts:?}, the pool holds {check:?}",
            c.name
        )));
    }
    Ok(Classified {
        particles,
        samples: s,
    })
}

/// Advects `particles` (with `samples`) on `b`; `free` uses the backend's no-solid path.
pub fn run_advect<B: PoolAccess>(
    b: &B,
    c: &ParticleCase,
    particles: &[DiffuseParticle],
    samples: &[f32],
) -> Result<(Vec<DiffuseParticle>, u32), SuiteError> {
    let mut pool = b.alloc_pool(particles.len()).map_err(err)?;
    b.put(&mut pool, particles)?;
    let mut s = b.alloc(samples.len()).map_err(err)?;
    b.upload(&mut s, samples).map_err(err)?;
    let solid: &dyn Collider = match &c.sphere {
        Some(s) => s,
        None => &NoSolids,
    };
    let killed = b
        .advect(&c.advect, c.dt, &s, solid, &mut pool)
        .map_err(err)?;
    let mut out = vec![DiffuseParticle::default(); particles.len()];
    b.download_pool(&pool, &mut out).map_err(err)?;
    Ok((out, killed))
}
