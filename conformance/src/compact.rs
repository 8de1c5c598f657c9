//! `compact` and `seed_pool` (see `crate::particles`): the stable partition against the
//! host's `retain(is_alive)`, and the pool after a seeding step against the CPU's.

use crate::cases::Rng;
use crate::compare::compare;
use crate::particles::{err, exact, PoolAccess};

use crate::suite::{CaseAcc, SuiteError, SuiteResult};
use crate::tolerance;
use glam::Vec3;
use spindrift_core::diffuse::{Class, ClassThresholds};
use spindrift_core::particles::{Aabb, ClassifyParams, DiffuseParticle};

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
