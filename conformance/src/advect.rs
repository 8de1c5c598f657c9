//! `advect` (see `crate::particles`): the float64 `advect_and_collide` and the check of a
//! backend's advection against it and the CPU.

use crate::compare::{compare, Want};
use crate::particles::{
    err, exact, particle_cases, run_advect, run_classify, ParticleCase, PoolAccess,
};

use crate::suite::{CaseAcc, SuiteResult};
use crate::{tolerance, U32};
use spindrift_core::diffuse::Class;
use spindrift_core::particles::{DiffuseParticle, DragModel, FluidSample};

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
