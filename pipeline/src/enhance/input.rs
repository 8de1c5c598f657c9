//! The input of `enhance`: the particle files of a pattern in natural order, each read and
//! checked ([`load`]), whether neighbouring frames can be matched for velocities by
//! differences ([`check_velocity_sources`], [`index_mismatch`]), the differences themselves
//! ([`differences`]), the `--domain` box and the bulk-count estimate.

use crate::ply::{read_particles, ParticleFrame};
use crate::Error;
use glam::Vec3;
use spindrift_cpu::diffuse::{Aabb, FluidGrid};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A sort key that compares runs of digits by value: `f_2` < `f_10`.
pub(crate) fn natural_key(s: &str) -> Vec<(u8, String)> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut digits = false;
    for c in s.chars() {
        if c.is_ascii_digit() != digits && !cur.is_empty() {
            out.push(chunk(&cur, digits));
            cur.clear();
        }
        digits = c.is_ascii_digit();
        cur.push(c);
    }
    if !cur.is_empty() {
        out.push(chunk(&cur, digits));
    }
    out
}

fn chunk(s: &str, digits: bool) -> (u8, String) {
    if digits {
        let t = s.trim_start_matches('0');
        // Zero-pad to a fixed width so that strings compare as numbers.
        (0, format!("{:0>40}", t))
    } else {
        (1, s.to_string())
    }
}

/// The files that match the glob `pattern`, in natural order (runs of digits compared as
/// numbers: `f_2` before `f_10`); none is an error.
pub fn particle_files(pattern: &str) -> Result<Vec<PathBuf>, Error> {
    let mut v: Vec<PathBuf> = glob::glob(pattern)
        .map_err(|source| Error::Pattern {
            pattern: pattern.to_string(),
            source,
        })?
        .filter_map(|p| p.ok())
        .filter(|p| p.is_file())
        .collect();
    v.sort_by_cached_key(|p| (natural_key(&p.to_string_lossy()), p.clone()));
    if v.is_empty() {
        return Err(Error::NoFiles {
            pattern: pattern.to_string(),
        });
    }
    Ok(v)
}

/// What the first pass learnt about a frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FrameInfo {
    pub(crate) count: usize,
    pub(crate) has_vel: bool,
    pub(crate) has_id: bool,
    /// [`index_mismatch`] against the previous frame, where that frame is matched by
    /// index (same count, no ids in both) and one of the two needs differences.
    pub(crate) mismatch_prev: Option<f32>,
}

/// Above this median [`index_mismatch`] (in particle diameters) two frames are taken to
/// hold their particles in different orders.
pub const REORDER_THRESHOLD: f32 = 0.5;

/// How far apart the index-matched displacements of neighbouring particles are: the median,
/// over a sample of up to 2000 particles i of `a`, of `|Δx_i − Δx_j| / d_p` with j the
/// nearest other particle of i in `a` and `Δx = x_b − x_a` by index. A fluid moves
/// neighbours alike (≪ d_p per frame apart, even in a splash, since the gradient acts
/// over one spacing), while a simulator that re-sorts its particles (FLIP by cell, SPH by
/// hash) pairs unrelated particles, whose displacements differ by about the spacing. 0 for
/// frames of fewer than 2 particles.
pub fn index_mismatch(a: &ParticleFrame, b: &ParticleFrame, dp: f32) -> f32 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let key = |p: [f32; 3]| {
        let c = |v: f32| (v / dp).floor() as i64;
        (c(p[0]), c(p[1]), c(p[2]))
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, p) in a.positions[..n].iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i as u32);
    }
    let x = |f: &ParticleFrame, i: usize| Vec3::from_array(f.positions[i]);
    let mut r = Vec::new();
    for i in (0..n).step_by(n.div_ceil(2000)) {
        let (cx, cy, cz) = key(a.positions[i]);
        let mut best = (f32::INFINITY, usize::MAX);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    for &j in grid.get(&(cx + dx, cy + dy, cz + dz)).into_iter().flatten() {
                        let j = j as usize;
                        let d = x(a, i).distance_squared(x(a, j));
                        if j != i && d < best.0 {
                            best = (d, j);
                        }
                    }
                }
            }
        }
        if best.1 != usize::MAX {
            let j = best.1;
            let (di, dj) = (x(b, i) - x(a, i), x(b, j) - x(a, j));
            r.push((di - dj).length() / dp);
        }
    }
    if r.is_empty() {
        return 0.0;
    }
    r.sort_unstable_by(f32::total_cmp);
    r[r.len() / 2]
}

/// `PATH: REASON`.
fn refused(path: &Path, reason: String) -> Error {
    Error::Particles {
        path: path.to_path_buf(),
        reason,
    }
}

/// Reads and checks one frame ([`read_particles`]): finite values, unique ids.
pub fn load(path: &Path) -> Result<ParticleFrame, Error> {
    let f = read_particles(path)?;
    if let Some(i) = f
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        let reason = format!(
            "particle {i} has a non-finite position {:?}",
            f.positions[i]
        );
        return Err(refused(path, reason));
    }
    if let Some(v) = &f.velocities {
        if let Some(i) = v.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            let reason = format!("particle {i} has a non-finite velocity {:?}", v[i]);
            return Err(refused(path, reason));
        }
    }
    if let Some(ids) = &f.ids {
        let mut seen = HashMap::with_capacity(ids.len());
        for (i, &id) in ids.iter().enumerate() {
            if let Some(j) = seen.insert(id, i) {
                let reason = format!("particles {j} and {i} have the same id {id}");
                return Err(refused(path, reason));
            }
        }
    }
    Ok(f)
}

/// Whether frames `a` and `b` (b right after a, `pair_mismatch` their index mismatch) can
/// be matched: by ids, or by index with the same count and the same order.
fn matchable(a: &FrameInfo, b: &FrameInfo, pair_mismatch: Option<f32>) -> bool {
    (a.has_id && b.has_id)
        || (a.count == b.count && pair_mismatch.is_none_or(|m| m <= REORDER_THRESHOLD))
}

/// Checks that every frame without velocities has a neighbour to difference against.
pub(crate) fn check_velocity_sources(paths: &[PathBuf], info: &[FrameInfo]) -> Result<(), Error> {
    for (k, me) in info.iter().enumerate() {
        if me.has_vel {
            continue;
        }
        let prev = k.checked_sub(1).map(|j| &info[j]);
        let next = info.get(k + 1);
        if prev.is_some_and(|p| matchable(p, me, me.mismatch_prev))
            || next.is_some_and(|n| matchable(me, n, n.mismatch_prev))
        {
            continue;
        }
        let path = &paths[k];
        if prev.is_none() && next.is_none() {
            let reason = "no velocities (vx vy vz) and no other frame to take differences with";
            return Err(refused(path, reason.to_string()));
        }
        let reordered = [me.mismatch_prev, next.and_then(|n| n.mismatch_prev)]
            .into_iter()
            .flatten()
            .find(|&m| m > REORDER_THRESHOLD);
        if let Some(m) = reordered {
            let reason = format!(
                "no velocities (vx vy vz), and the particles are not in the same order in the neighbouring frames (index-matched neighbours move {m:.2} d_p apart, median; more than {REORDER_THRESHOLD}): write an `id` property or velocities"
            );
            return Err(refused(path, reason));
        }
        let counts: Vec<String> = [prev, Some(me), next]
            .iter()
            .flatten()
            .map(|i| i.count.to_string())
            .collect();
        let reason = format!(
            "no velocities (vx vy vz), and its particles cannot be matched to a neighbouring frame: counts {} (previous, this, next) and no `id` property in both",
            counts.join(", ")
        );
        return Err(refused(path, reason));
    }
    Ok(())
}

/// How `cur`'s particles are found in a neighbouring frame.
enum Matcher<'a> {
    Id(HashMap<i64, usize>, &'a ParticleFrame),
    Index(&'a ParticleFrame),
}

fn matcher<'a>(cur: &ParticleFrame, o: Option<&'a ParticleFrame>) -> Option<Matcher<'a>> {
    let o = o?;
    match (&cur.ids, &o.ids) {
        (Some(_), Some(ids)) => Some(Matcher::Id(
            ids.iter().enumerate().map(|(i, &id)| (id, i)).collect(),
            o,
        )),
        _ if o.len() == cur.len() => Some(Matcher::Index(o)),
        _ => None,
    }
}

/// Velocities of `cur` by finite differences with its neighbours (see the module docs of
/// [`crate::enhance`]); returns them and the number of particles found in neither
/// neighbour.
pub fn differences(
    cur: &ParticleFrame,
    prev: Option<&ParticleFrame>,
    next: Option<&ParticleFrame>,
    fps: f32,
) -> (Vec<[f32; 3]>, usize) {
    let (mp, mn) = (matcher(cur, prev), matcher(cur, next));
    let find = |m: &Option<Matcher<'_>>, i: usize| -> Option<Vec3> {
        match m.as_ref()? {
            Matcher::Id(map, f) => {
                let id = cur.ids.as_ref()?[i];
                map.get(&id).map(|&j| Vec3::from_array(f.positions[j]))
            }
            Matcher::Index(f) => Some(Vec3::from_array(f.positions[i])),
        }
    };
    let mut unmatched = 0;
    let v = (0..cur.len())
        .map(|i| {
            let x = Vec3::from_array(cur.positions[i]);
            let v = match (find(&mp, i), find(&mn, i)) {
                (Some(a), Some(b)) => (b - a) * (0.5 * fps),
                (None, Some(b)) => (b - x) * fps,
                (Some(a), None) => (x - a) * fps,
                (None, None) => {
                    unmatched += 1;
                    Vec3::ZERO
                }
            };
            v.to_array()
        })
        .collect();
    (v, unmatched)
}

/// Parses `--domain`'s `xmin,ymin,zmin,xmax,ymax,zmax`.
pub fn parse_domain(s: &str) -> Result<Aabb, Error> {
    let bad = |reason: &str| Error::Arg {
        arg: "--domain".into(),
        value: format!("`{s}`"),
        reason: reason.into(),
    };
    let six = "expected six numbers xmin,ymin,zmin,xmax,ymax,zmax";
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad(six))?;
    let [a, b, c, d, e, f] = v[..] else {
        return Err(bad(six));
    };
    let bx = Aabb::new(Vec3::new(a, b, c), Vec3::new(d, e, f));
    if bx.validate().is_err() {
        return Err(bad("every max must exceed its min, all finite"));
    }
    Ok(bx)
}

/// The bulk count: the 95th percentile of the neighbour counts within `radius` of (a
/// sample of) the particles of `f`.
pub fn estimate_bulk_count(f: &ParticleFrame, radius: f32) -> Result<f32, Error> {
    let mut grid = FluidGrid::new(radius)?;
    let pos = |i: usize| Vec3::from_array(f.positions[i]);
    grid.build(f.len(), pos, |_| Vec3::ZERO)?;
    let step = f.len().div_ceil(20_000).max(1);
    let mut counts: Vec<u32> = (0..f.len())
        .step_by(step)
        .map(|i| grid.count(pos(i), radius))
        .collect();
    counts.sort_unstable();
    let q = counts[((counts.len() - 1) as f64 * 0.95).round() as usize];
    Ok((q as f32).max(1.0))
}
