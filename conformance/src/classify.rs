//! `classify_count` and `classify_velocity` (see `crate::particles`): the float64 brute force
//! of a particle's neighbours and the check of a backend's classification against it and
//! the CPU.

use crate::compare::{compare, Want};
use crate::particles::{particle_cases, run_classify, ParticleCase, PoolAccess};

use crate::suite::{CaseAcc, SuiteResult};
use crate::{tolerance, U32};
use spindrift_core::particles::{DiffuseParticle, FluidSample};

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

pub(crate) fn exact(v: f32) -> Want {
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
