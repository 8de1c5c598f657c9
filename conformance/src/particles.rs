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
//! (Over 600 lines: the float64 references and cases of classification, advection and
//! compaction, which share one particle set; splitting per stage is issue 13's work.)

use crate::cases::Rng;
use crate::compare::{compare, Want};
use crate::suite::{CaseAcc, SuiteError, SuiteResult};
use crate::{tolerance, U32};
use glam::Vec3;
use spindrift_core::diffuse::{Class, ClassThresholds};
use spindrift_core::particles::{
    Aabb, AdvectParams, ClassifyParams, Collider, DiffuseParticle, DragModel, FluidSample,
    NoSolids, ParticleStages, SphereCollider,
};

/// A backend whose pool the suite can fill directly.
pub trait PoolAccess: ParticleStages {
    /// Appends particles to a pool (as seeds are appended).
    fn put(&self, pool: &mut Self::Pool, p: &[DiffuseParticle]) -> Result<(), SuiteError>;
}

impl PoolAccess for spindrift_cpu::CpuBackend {
    fn put(&self, pool: &mut Self::Pool, p: &[DiffuseParticle]) -> Result<(), SuiteError> {
        pool.append(p);
        Ok(())
    }
}

#[cfg(feature = "wgpu")]
impl PoolAccess for spindrift_wgpu::WgpuBackend {
    fn put(&self, pool: &mut Self::Pool, p: &[DiffuseParticle]) -> Result<(), SuiteError> {
        self.append_pool(pool, p).map_err(err)?;
        Ok(())
    }
}

fn err(e: impl std::fmt::Display) -> SuiteError {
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

const G: Vec3 = Vec3::new(0.0, -9.81, 0.0);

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

fn fluid_at(c: &ParticleCase, i: usize) -> ([f64; 3], [f64; 3]) {
    let (x, v) = (&c.fluid.0, &c.fluid.1);
    let p = [x[3 * i] as f64, x[3 * i + 1] as f64, x[3 * i + 2] as f64];
    let mut q = [v[3 * i] as f64, v[3 * i + 1] as f64, v[3 * i + 2] as f64];
    if !q.iter().all(|a| a.is_finite()) {
        q = [0.0; 3];
    }
    (p, q)
}

/// The float64 brute force of one particle: count within the radius, pairs within the
/// rounding band inside and outside, the weighted velocity and its error scale.
struct Brute {
    count: u32,
    band_in: u32,
    band_out: u32,
    velocity: Option<[f64; 3]>,
    scale: f64,
}

fn brute(c: &ParticleCase, p: &DiffuseParticle) -> Brute {
    let r2 = (c.classify.radius as f64).powi(2);
    let band = 8.0 * U32 * r2;
    let x = p.position.map(|a| a as f64);
    let (mut count, mut band_in, mut band_out) = (0, 0, 0);
    let (mut w, mut wv, mut wabs) = (0.0f64, [0.0f64; 3], 0.0f64);
    let (mut t2, mut vall) = (0.0f64, 0.0f64);
    for i in 0..c.fluid.0.len() / 3 {
        let (q, v) = fluid_at(c, i);
        let d2: f64 = (0..3).map(|a| (q[a] - x[a]).powi(2)).sum();
        if d2.is_nan() {
            continue;
        }
        if (d2 - r2).abs() <= band {
            if d2 < r2 {
                band_in += 1;
            } else {
                band_out += 1;
            }
        }
        if d2 < r2 {
            count += 1;
            let t = (r2 - d2) / r2;
            let k = t * t * t;
            w += k;
            let vmax = v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
            wabs += k * vmax;
            t2 += t * t;
            vall = vall.max(vmax);
            for a in 0..3 {
                wv[a] += k * v[a];
            }
        }
    }
    let velocity = (w > 0.0).then(|| wv.map(|a| a / w));
    let scale = if w > 0.0 {
        U32 * ((count as f64 + 8.0) * wabs + 20.0 * t2 * vall) / w
    } else {
        1.0
    };
    Brute {
        count,
        band_in,
        band_out,
        velocity,
        scale,
    }
}

fn exact(v: f32) -> Want {
    Want::Value {
        v: v as f64,
        scale: 1.0,
    }
}

/// `classify_count` and `classify_velocity` of `b` over [`particle_cases`], against the
/// float64 brute force and, with `cpu`, the CPU backend.
pub fn classification<B: PoolAccess>(
    b: &B,
    cpu: Option<&spindrift_cpu::CpuBackend>,
) -> SuiteResult {
    let name = b.name().to_string();
    let (tc, tv) = (tolerance("classify_count"), tolerance("classify_velocity"));
    let (mut cr, mut vr, mut cc, mut vc) = (
        CaseAcc::default(),
        CaseAcc::default(),
        CaseAcc::default(),
        CaseAcc::default(),
    );
    let (mut particles, mut differ, mut in_band, mut near) = (0usize, 0usize, 0usize, 0usize);
    let (mut same_bits, mut with_v) = (0usize, 0usize);
    for c in particle_cases() {
        let got = run_classify(b, &c)?;
        let host = match cpu {
            Some(h) => Some(run_classify(h, &c)?),
            None => None,
        };
        let (mut g_count, mut w_count) = (Vec::new(), Vec::new());
        let (mut g_vel, mut w_vel) = (Vec::new(), Vec::new());
        let (mut h_count, mut h_vel, mut g_vel_h) = (Vec::new(), Vec::new(), Vec::new());
        for (i, p) in c.particles.iter().enumerate() {
            particles += 1;
            let s =
                FluidSample::decode(got.samples[4 * i..4 * i + 4].try_into().unwrap_or([0.0; 4]));
            let gp = &got.particles[i];
            let br = brute(&c, p);
            near += (br.band_in + br.band_out > 0) as usize;
            let lo = br.count - br.band_in;
            let hi = br.count + br.band_out;
            let ok = (lo..=hi).contains(&s.neighbours);
            if s.neighbours != br.count {
                differ += 1;
                in_band += ok as usize;
            }
            let want_n = if ok { s.neighbours } else { br.count };
            let want_class = spindrift_core::diffuse::classify(want_n, &c.classify.thresholds);
            // The encoded count (velocity present or not) and the class.
            g_count.push(got.samples[4 * i + 3]);
            let has_v = if ok {
                s.velocity.is_some()
            } else {
                br.velocity.is_some()
            };
            w_count.push(exact(if has_v {
                want_n as f32
            } else {
                -(want_n as f32) - 1.0
            }));
            g_count.push(gp.class as f32);
            w_count.push(exact(want_class as u32 as f32));
            if let (Some(v), Some(w)) = (s.velocity, br.velocity) {
                for a in 0..3 {
                    g_vel.push(v[a]);
                    w_vel.push(Want::Value {
                        v: w[a],
                        scale: br.scale,
                    });
                }
            }
            if let Some(h) = &host {
                let hs = &h.samples[4 * i..4 * i + 4];
                h_count.push(exact(hs[3]));
                h_count.push(exact(h.particles[i].class as f32));
                let hsd = FluidSample::decode(hs.try_into().unwrap_or([0.0; 4]));
                if let (Some(v), Some(w)) = (s.velocity, hsd.velocity) {
                    with_v += 1;
                    same_bits +=
                        (v.to_array().map(f32::to_bits) == w.to_array().map(f32::to_bits)) as usize;
                    for a in 0..3 {
                        g_vel_h.push(v[a]);
                        h_vel.push(Want::Value {
                            v: w[a] as f64,
                            scale: br.scale,
                        });
                    }
                }
            }
        }
        cr.add(compare(&g_count, w_count, &tc), &c.name);
        vr.add(compare(&g_vel, w_vel, &tv), &c.name);
        if host.is_some() {
            cc.add(compare(&g_count, h_count, &tc), &c.name);
            vc.add(compare(&g_vel_h, h_vel, &tv), &c.name);
        }
    }
    let mut out = vec![
        cr.outcome(
            "classify_count",
            &name,
            "reference",
            format!(
                "{particles} particles; {differ} counts differ from float64, {in_band} of them \
                 within rounding of the radius ({near} particles have a pair that close)"
            ),
        ),
        vr.outcome("classify_velocity", &name, "reference", String::new()),
    ];
    if cpu.is_some() {
        out.push(cc.outcome("classify_count", &name, "cpu", String::new()));
        out.push(vc.outcome(
            "classify_velocity",
            &name,
            "cpu",
            format!("{same_bits} of {with_v} velocities bit-identical to the cpu"),
        ));
    }
    Ok(out)
}

/// The float64 `advect_and_collide` of one particle; also whether each axis ended within
/// rounding of a wall, with the velocity component of the other branch.
fn reference_advect(
    c: &ParticleCase,
    p: &DiffuseParticle,
    v_f: [f64; 3],
) -> ([f64; 8], [Option<f64>; 3], f64, f64, bool) {
    let a = &c.advect;
    let dt = c.dt as f64;
    let g = a.gravity.to_array().map(|x| x as f64);
    let (kb, e) = (a.k_b as f64, a.restitution as f64);
    let mut x = p.position.map(|x| x as f64);
    let mut v = p.velocity.map(|x| x as f64);
    let mut life = p.lifetime as f64;
    let norm = |u: &[f64; 3]| u.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    let gn = norm(&g);
    let xs = norm(&x) + dt * (norm(&v) + norm(&v_f)) + dt * dt * gn;
    let vs = norm(&v) + norm(&v_f) + gn * (kb + 1.0) * dt;
    match p.class() {
        Class::Spray => {
            for k in 0..3 {
                x[k] += v[k] * dt + 0.5 * g[k] * dt * dt;
                v[k] += g[k] * dt;
            }
        }
        Class::Foam => {
            life -= dt;
            for k in 0..3 {
                x[k] += v_f[k] * dt;
            }
            v = v_f;
        }
        Class::Bubble => {
            for k in 0..3 {
                v[k] = match a.drag {
                    DragModel::PerStep { k_d } => {
                        v[k] - g[k] * kb * dt + (v_f[k] - v[k]) * k_d as f64
                    }
                    DragModel::Rate { c_d } => {
                        let cd = c_d as f64;
                        let phi = -(-cd * dt).exp_m1();
                        let poc = if cd * dt > 1e-12 { phi / cd } else { dt };
                        v[k] + (v_f[k] - v[k]) * phi - g[k] * kb * poc
                    }
                };
                x[k] += v[k] * dt;
            }
        }
    }
    if let Some(s) = &c.sphere {
        let cen = s.center.to_array().map(|x| x as f64);
        let d: [f64; 3] = std::array::from_fn(|k| x[k] - cen[k]);
        let len = d.iter().map(|a| a * a).sum::<f64>().sqrt();
        let sdf = len - s.radius as f64;
        if sdf < 0.0 && len > 0.0 {
            let n = d.map(|a| a / len);
            for k in 0..3 {
                x[k] -= n[k] * sdf;
            }
            let sv = s.velocity.to_array().map(|x| x as f64);
            let vn: f64 = (0..3).map(|k| (v[k] - sv[k]) * n[k]).sum();
            if vn < 0.0 {
                for k in 0..3 {
                    v[k] -= n[k] * (1.0 + e) * vn;
                }
            }
        }
    }
    let (lo, hi) = (a.domain.min.to_array(), a.domain.max.to_array());
    // leaves_open_side, before the walls clamp it back in.
    let left = (0..3).any(|k| {
        (a.open >> (2 * k) & 1 == 1 && x[k] < lo[k] as f64)
            || (a.open >> (2 * k + 1) & 1 == 1 && x[k] > hi[k] as f64)
    });
    let mut alt = [None; 3];
    let band = 8.0 * U32 * xs;
    for k in 0..3 {
        let (l, h) = (lo[k] as f64, hi[k] as f64);
        let (xp, free) = (x[k], v[k]);
        if xp <= l {
            x[k] = l;
            if v[k] < 0.0 {
                v[k] *= -e;
            }
        } else if xp >= h {
            x[k] = h;
            if v[k] > 0.0 {
                v[k] *= -e;
            }
        }
        let (near_lo, near_hi) = ((xp - l).abs() <= band, (xp - h).abs() <= band);
        if near_lo || near_hi {
            let into = if near_lo { free < 0.0 } else { free > 0.0 };
            let clamped = if into { -e * free } else { free };
            alt[k] = Some(if v[k] == free { clamped } else { free });
        }
    }
    if left {
        life = 0.0;
    }
    let finite = x.iter().chain(&v).all(|a| a.is_finite()) && !life.is_nan();
    if !finite {
        life = 0.0;
        x = lo.map(|a| a as f64);
        v = [0.0; 3];
        alt = [None; 3];
    }
    (
        [x[0], x[1], x[2], life, v[0], v[1], v[2], p.class as f64],
        alt,
        xs.max(f64::MIN_POSITIVE),
        vs.max(f64::MIN_POSITIVE),
        finite,
    )
}

/// `advect` of `b` over [`particle_cases`] (the CPU's classification as the samples),
/// against the float64 step and, with `cpu`, the CPU backend.
pub fn advection<B: PoolAccess>(b: &B, cpu: Option<&spindrift_cpu::CpuBackend>) -> SuiteResult {
    let name = b.name().to_string();
    let ta = tolerance("advect");
    let host_cpu = spindrift_cpu::CpuBackend::new();
    let (mut ar, mut ac) = (CaseAcc::default(), CaseAcc::default());
    let (mut n, mut walls, mut identical, mut killed_total) = (0usize, 0usize, 0usize, 0u32);
    for c in particle_cases() {
        // Classes and samples from the CPU, so that every backend advects the same input.
        let input = run_classify(&host_cpu, &c)?;
        let (got, killed) = run_advect(b, &c, &input.particles, &input.samples)?;
        let mut expect_killed = 0u32;
        let (mut g, mut w) = (Vec::new(), Vec::new());
        for (i, p) in input.particles.iter().enumerate() {
            n += 1;
            let s = FluidSample::decode(
                input.samples[4 * i..4 * i + 4]
                    .try_into()
                    .unwrap_or([0.0; 4]),
            );
            let v_f = s.velocity_or(p.vel()).to_array().map(|a| a as f64);
            let (r, alt, xs, vs, finite) = reference_advect(&c, p, v_f);
            let q = &got[i];
            let gw = [
                q.position[0],
                q.position[1],
                q.position[2],
                q.lifetime,
                q.velocity[0],
                q.velocity[1],
                q.velocity[2],
                q.class as f32,
            ];
            expect_killed += !finite as u32;
            for k in 0..8 {
                let scale = match k {
                    0..=2 => xs,
                    3 => 1.0 + c.dt as f64,
                    7 => 1.0,
                    _ => vs,
                };
                let mut want = r[k];
                if (4..7).contains(&k) {
                    if let Some(o) = alt[k - 4] {
                        if (gw[k] as f64 - o).abs() < (gw[k] as f64 - want).abs() {
                            want = o;
                            walls += 1;
                        }
                    }
                }
                g.push(gw[k]);
                w.push(Want::Value { v: want, scale });
            }
        }
        if killed != expect_killed {
            return Err(err(format!(
                "advect `{}`: {killed} particles killed, float64 kills {expect_killed}",
                c.name
            )));
        }
        killed_total += killed;
        ar.add(compare(&g, w, &ta), &c.name);
        if let Some(h) = cpu {
            let (hc, hk) = run_advect(h, &c, &input.particles, &input.samples)?;
            if hk != killed {
                return Err(err(format!(
                    "advect `{}`: {killed} particles killed, the cpu killed {hk}",
                    c.name
                )));
            }
            let mut gv = Vec::new();
            let mut hv = Vec::new();
            for (q, h) in got.iter().zip(&hc) {
                identical += (q.to_words() == h.to_words()) as usize;
                let (qw, hw) = (q.to_words(), h.to_words());
                for k in 0..8 {
                    gv.push(f32::from_bits(qw[k]));
                    hv.push(exact(f32::from_bits(hw[k])));
                }
            }
            // Killed records hold the domain corner; NaN never reaches here.
            ac.add(compare(&gv, hv, &ta), &c.name);
        }
    }
    let mut out = vec![ar.outcome(
        "advect",
        &name,
        "reference",
        format!(
            "{n} particles, {killed_total} killed for non-finite state; {walls} velocity \
             components within rounding of a wall took the other branch"
        ),
    )];
    if cpu.is_some() {
        out.push(ac.outcome(
            "advect",
            &name,
            "cpu",
            format!("{identical} of {n} records bit-identical to the cpu"),
        ));
    }
    Ok(out)
}

/// `compact` of `b`: a pool of every kind of lifetime, against `retain(is_alive)`.
pub fn compaction<B: PoolAccess>(b: &B) -> SuiteResult {
    let name = b.name().to_string();
    let t = tolerance("compact");
    let mut acc = CaseAcc::default();
    let lifetimes = [
        1.0,
        0.0,
        -0.0,
        -1.0,
        f32::NAN,
        f32::from_bits(1),
        f32::INFINITY,
        f32::NEG_INFINITY,
        1e-30,
    ];
    let mut removed_total = 0;
    for (case, n) in [("none", 0usize), ("small", 37), ("large", 20_000)] {
        let mut r = Rng::new(9, n as u32);
        let ps: Vec<DiffuseParticle> = (0..n)
            .map(|i| {
                let life = if r.u() < 0.5 {
                    lifetimes[(r.u() * lifetimes.len() as f32) as usize % lifetimes.len()]
                } else {
                    r.range(-1.0, 1.0)
                };
                DiffuseParticle::new(Vec3::splat(i as f32), Vec3::ONE, life, Class::Foam)
            })
            .collect();
        let mut pool = b.alloc_pool(n + 5).map_err(err)?;
        b.put(&mut pool, &ps)?;
        let removed = b.compact(&mut pool).map_err(err)?;
        let want: Vec<DiffuseParticle> = ps.iter().copied().filter(|p| p.is_alive()).collect();
        if removed as usize != n - want.len() || b.pool_len(&pool) != want.len() {
            return Err(err(format!(
                "compact `{case}`: removed {removed}, {} left; {} expected",
                b.pool_len(&pool),
                want.len()
            )));
        }
        removed_total += removed;
        let mut got = vec![DiffuseParticle::default(); want.len()];
        b.download_pool(&pool, &mut got).map_err(err)?;
        let gw: Vec<f32> = got
            .iter()
            .flat_map(|p| p.to_words())
            .map(|w| w as f32)
            .collect();
        let ww = want
            .iter()
            .flat_map(|p| p.to_words())
            .map(|w| exact(w as f32));
        // Words compared as integers (their f32 values are exact below 2^24 only for the
        // class; equality of the bits is checked next).
        let mut s = compare(&gw, ww, &t);
        let same = got
            .iter()
            .zip(&want)
            .all(|(a, b)| a.to_words() == b.to_words());
        if !same {
            s.failures += 1;
        }
        acc.add(s, case);
    }
    Ok(vec![acc.outcome(
        "compact",
        &name,
        "reference",
        format!("{removed_total} removed; words compared bit for bit"),
    )])
}

/// `seed_pool`: one seeding step of `b` over the seeding suite's cases, with a fluid hash of
/// random fluid in the scene, against the CPU backend's pool, word for word.
pub fn seeding_pool<B: PoolAccess>(b: &B, cpu: &spindrift_cpu::CpuBackend) -> SuiteResult {
    let name = b.name().to_string();
    let t = tolerance("seed_pool");
    let mut acc = CaseAcc::default();
    let mut total = 0usize;
    let mut reports = String::new();
    for c in crate::seeding::seed_cases() {
        let (gp, grep) = seed_once(b, &c)?;
        let (hp, hrep) = seed_once(cpu, &c)?;
        if grep != hrep {
            return Err(err(format!(
                "seed `{}`: report {grep} vs the cpu's {hrep}",
                c.name
            )));
        }
        reports = hrep;
        total += hp.len();
        if gp.len() != hp.len() {
            return Err(err(format!(
                "seed `{}`: {} seeds vs the cpu's {}",
                c.name,
                gp.len(),
                hp.len()
            )));
        }
        let gv: Vec<f32> = gp
            .iter()
            .flat_map(|p| p.to_words())
            .map(f32::from_bits)
            .collect();
        let hv = hp
            .iter()
            .flat_map(|p| p.to_words())
            .map(|w| exact(f32::from_bits(w)));
        let mut s = compare(&gv, hv, &t);
        if gp
            .iter()
            .zip(&hp)
            .any(|(a, b)| a.to_words() != b.to_words())
        {
            s.failures += 1;
        }
        acc.add(s, &c.name);
    }
    Ok(vec![acc.outcome(
        "seed_pool",
        &name,
        "cpu",
        format!("{total} seeds, records compared bit for bit (last report: {reports})"),
    )])
}

/// The fluid scene of a seeding case: the domain under its camera, classification at
/// 3·d_p, and 4000 fluid particles in the top fifth.
pub fn seed_scene(c: &crate::seeding::SeedCase) -> (Aabb, ClassifyParams, Vec<f32>, Vec<f32>) {
    let g = &c.ctx.grid;
    let w = g.dims.width as f32 * g.pixel_size;
    let h = g.dims.height as f32 * g.pixel_size;
    let domain = Aabb::new(
        Vec3::new(g.origin_x, 0.0, g.origin_z),
        Vec3::new(g.origin_x + w, g.camera_y, g.origin_z + h),
    );
    let dp = g.pixel_size;
    let classify = ClassifyParams {
        radius: 3.0 * dp,
        thresholds: ClassThresholds {
            bulk_count: 12.0,
            ..ClassThresholds::default()
        },
    };
    let mut r = Rng::new(31, 5);
    let (mut fx, mut fv) = (Vec::new(), Vec::new());
    for _ in 0..4000 {
        fx.extend_from_slice(&[
            domain.min.x + r.u() * w,
            g.camera_y - r.u() * 0.2 * g.camera_y,
            domain.min.z + r.u() * h,
        ]);
        fv.extend_from_slice(&[r.u(), r.u(), r.u()]);
    }
    (domain, classify, fx, fv)
}

/// One seeding step of case `c` (its [`seed_scene`]) on `b` into `pool`.
pub fn seed_step<B: PoolAccess>(
    b: &B,
    c: &crate::seeding::SeedCase,
    pool: &mut B::Pool,
) -> Result<spindrift_core::particles::SeedReport, SuiteError> {
    use spindrift_core::seeding::SeedLayer;
    let (domain, classify, fx, fv) = seed_scene(c);
    let up = |v: &[f32]| -> Result<B::Buffer, SuiteError> {
        let mut buf = b.alloc(v.len()).map_err(err)?;
        b.upload(&mut buf, v).map_err(err)?;
        Ok(buf)
    };
    let (px, pv) = (up(&fx)?, up(&fv)?);
    let mut grid = b.alloc_fluid_grid(&domain, classify.radius).map_err(err)?;
    b.bin_fluid(&px, &pv, &mut grid).map_err(err)?;
    let bufs = c
        .layers
        .iter()
        .map(|(d, v, y)| Ok((up(d)?, up(v)?, up(y)?)))
        .collect::<Result<Vec<_>, SuiteError>>()?;
    let layers: Vec<SeedLayer<'_, B::Buffer>> = bufs
        .iter()
        .map(|(d, v, y)| SeedLayer {
            depth_world: d,
            velocity: v,
            y,
        })
        .collect();
    b.seed(&c.ctx, &layers, &grid, &classify, pool).map_err(err)
}

fn seed_once<B: PoolAccess>(
    b: &B,
    c: &crate::seeding::SeedCase,
) -> Result<(Vec<DiffuseParticle>, String), SuiteError> {
    // A pool a little smaller than the candidates, so that the drop is exercised too.
    let cap = (c.slots() / 40).max(3);
    let mut pool = b.alloc_pool(cap).map_err(err)?;
    b.put(&mut pool, &[DiffuseParticle::default()])?;
    let rep = seed_step(b, c, &mut pool)?;
    let mut out = vec![DiffuseParticle::default(); b.pool_len(&pool)];
    b.download_pool(&pool, &mut out).map_err(err)?;
    Ok((out, format!("{rep:?}")))
}
