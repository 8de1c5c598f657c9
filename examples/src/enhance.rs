//! `spindrift enhance`: spray, foam and bubbles for particle sequences from any simulator
//! (SPH, FLIP in Blender or Houdini, FleX, …), by the same capture, peeling, analysis and
//! diffuse stage as `spindrift run` ([`spindrift_pipeline::Enhancer`]).
//!
//! ## Input
//! `--particles` is a glob of `.ply` (ASCII or binary, [`spindrift_pipeline::ply`]) or `.npy` (N×3 or
//! N×6) files, one frame each, ordered by name with runs of digits compared as numbers
//! (`f_2` before `f_10`), `1/fps` apart. y is up. Every file is read and checked before
//! anything is written: a bad file is a one-line error naming it, and no output appears.
//!
//! * **Velocities**: from the file (`vx vy vz`, or columns 4–6 of an N×6 array); where a
//!   frame has none, by finite differences of positions: central
//!   `(x_{k+1} − x_{k−1})·fps/2`, one-sided at the ends of the sequence or where a
//!   particle is missing from one neighbour. Particles are matched by their `id` property
//!   when both frames have one, else by index when both frames have the same count and the
//!   same order: many simulators re-sort their particles every step (spindrift's own FLIP
//!   sorts by cell, so `run`'s fluid PLY cannot be differenced by index), which
//!   [`index_mismatch`] detects. A frame with no matchable neighbour (a single frame,
//!   changed counts or a new order without ids) is an error; a particle whose id is in
//!   neither neighbour gets zero velocity, counted as `velocity_unmatched` in
//!   `stats.jsonl`.
//! * **Non-finite** positions or velocities and **duplicate ids** are errors naming the
//!   file and vertex. **Empty frames** are valid (no fluid: nothing is seeded, the diffuse
//!   particles fly on ballistically); a sequence with no particles at all needs `--domain`.
//! * **Domain** (the walls of every diffuse particle and the camera: the top of the domain
//!   is the camera plane): `--domain xmin,ymin,zmin,xmax,ymax,zmax`, else the bounding box
//!   of the particle centres of all frames, lowered by `d_p/2` (the floor half a diameter
//!   below the lowest centres, where a container leaves them) and raised by half its height
//!   (room for spray). The sides are not widened: the depth image then ends on the
//!   outermost particles, so fluid against a container wall meets the image border as it
//!   does in `run`. An empty strip between the fluid and the border reads as a fluid edge,
//!   i.e. as detail: widening the sides by one pixel made the self-consistency test's dam
//!   break emit 7× the whitewater of `run`. Particles outside `--domain` are left out of
//!   the frame and counted (`outside_domain`).
//! * **Advection**: the diffuse particles sample the fluid velocity interpolated from the
//!   input particles (the kernel-weighted mean within 3·d_p, as in `run`) and collide with
//!   the domain walls; the input has no solids.
//! * Every file is read twice (checked in a first pass, processed in the second), so at
//!   most three frames are in memory at once.
//!
//! ## Settings
//! The pixel size is `--pixel-size` (default: one pixel per particle diameter, docs/DESIGN.md §7).
//! `--set section.key=VALUE` takes the keys of a scene file (README, "The command line"):
//! `analysis.*` (`layers`, default 4; `lambda`, default 3; `v_ref` and the paper's names),
//! `capture.kernel_radius`, `diffuse.*` plus `diffuse.bulk_count`, `output.*` (`ply`,
//! `ply_every`, `up`, `preview`, `heatmap_every`, `heatmap_frames`; `fluid_ply` is
//! accepted and changes nothing: enhance writes no fluid files), `domain.gravity` and
//! `domain.open` (the sides diffuse particles leave through, as in `run`).
//! The classification's bulk count is, unless `diffuse.bulk_count` sets it, estimated from
//! the first non-empty frame: the 95th percentile of the number of particles within the
//! classification radius (3·d_p) of each particle (a sample of up to 20 000), so
//! surface and wall particles, which see a partial sphere, do not lower it.
//!
//! ## Output (as `run`)
//! `diffuse_NNNN.ply`, `preview_NNNN.png`, heat maps per layer, `stats.jsonl` (the keys
//! of `run` that apply — `frame`, `time` (k/fps), `fluid_particles`, `diffuse`,
//! `dropped_seeds`, `max_speed`, `front_x`, `layers`, `an`, `and`, `anl`, `dp`, `dpp`,
//! `capture`, `peel`, `fluid_pixels` — plus `file`, `velocity` ("file" or "differences"),
//! `velocity_unmatched`, `outside_domain` and `read`, the ms to read the frame) and
//! `enhance.json` (the domain, image size, pixel size and bulk count used). Diffuse
//! positions are in the input's world coordinates.
//!
//! (Over 600 lines: argument handling, input matching and the frame loop of one command,
//! then its unit tests (line 1007 on); the loop drives the library's `Enhancer`, and
//! moving the input matching into the library is left to issue 13's later items.)

use crate::backend::BackendChoice;
use crate::outdir::OutputDir;
use anyhow::{anyhow, bail, Context, Result};
use glam::Vec3;
use serde::Serialize;
use spindrift_core::capture::CaptureParams;
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{AnalysisParams, Dims, SceneScales};
use spindrift_cpu::diffuse::{ply_file_name, Aabb, FluidGrid, ProjectedGrid, SceneGeometry};
use spindrift_pipeline::io::{write_atomic, StatsLog};
use spindrift_pipeline::ply::{
    diffuse_ply_options, read_particles, write_diffuse_ply, ParticleFrame,
};
use spindrift_pipeline::preview::{write_frame_preview, write_heat_maps};
use spindrift_pipeline::scene::{apply_set, DiffuseDef, OutputDef};
use spindrift_pipeline::{DiffuseCounts, Enhancer, EnhancerConfig};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `spindrift enhance`.
#[derive(clap::Args)]
pub struct EnhanceArgs {
    /// Particle files, one frame each: a glob such as 'DIR/frame_*.ply' (.ply or .npy).
    #[arg(long)]
    pub particles: String,
    /// Particle diameter d_p (world units).
    #[arg(long)]
    pub particle_diameter: f32,
    /// Frames per second of the sequence.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// The domain box (walls, and the camera at its top) [the particles' bounding box, ½ d_p
    /// lower and half its height higher].
    #[arg(
        long,
        value_name = "XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
        allow_hyphen_values = true
    )]
    pub domain: Option<String>,
    /// Depth-buffer pixel side (world units) [the particle diameter].
    #[arg(long)]
    pub pixel_size: Option<f32>,
    /// Output folder.
    #[arg(long)]
    pub output: PathBuf,
    /// Backend of the analysis.
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
    /// Seed of the diffuse stage's random numbers (1, as `run`'s default particles.seed).
    #[arg(long, default_value_t = 1)]
    pub seed: u32,
    /// Override a setting: `section.key=VALUE` (analysis, capture, diffuse, output,
    /// domain.gravity), repeatable.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub out: crate::outdir::OutputArgs,
}

/// `analysis.layers` unless `--set` changes it: four, as the dam break and pouring presets
/// (paper Table 1). A sequence from elsewhere may hold plunging jets, and their bubbles are
/// seeded in the layers below the surface: one layer made 852 bubbles where `run`'s four
/// made 18,439 on the same dam break.
const DEFAULT_LAYERS: usize = 4;

/// The settings `--set` can change.
struct Settings {
    params: AnalysisParams,
    layers: usize,
    lambda_dp: f32,
    v_ref: Option<f32>,
    kernel_radius_dp: f32,
    diffuse: DiffuseDef,
    bulk_count: Option<f32>,
    output: OutputDef,
    gravity: Vec3,
    /// `domain.open`: sides diffuse particles leave through (run's open sides).
    open: [bool; 6],
    /// `render.*`: shaded frames of the output over the input particles, after the run.
    render: spindrift_render::RenderSection,
}

fn settings(sets: &[String]) -> Result<Settings> {
    let mut table = toml::Table::new();
    for s in sets {
        apply_set(&mut table, s)?;
    }
    let mut st = Settings {
        params: AnalysisParams::default(),
        layers: DEFAULT_LAYERS,
        lambda_dp: 3.0,
        v_ref: None,
        kernel_radius_dp: 2.0,
        diffuse: DiffuseDef::default(),
        bulk_count: None,
        output: OutputDef::default(),
        gravity: Vec3::new(0.0, -9.81, 0.0),
        open: [false; 6],
        render: Default::default(),
    };
    let num = |key: &str, v: &toml::Value| -> Result<f64> {
        v.as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .ok_or_else(|| anyhow!("{key}: expected a number, got {v}"))
    };
    for (section, v) in table {
        let toml::Value::Table(t) = v else {
            bail!("--set {section}: expected section.key=VALUE");
        };
        match section.as_str() {
            "analysis" => {
                // The scene reader's own parser: the same keys, values and messages.
                let ak = spindrift_pipeline::scene::analysis_keys(&t)?;
                st.params = ak.params;
                if let Some(n) = ak.layers {
                    st.layers = n;
                }
                if let Some(l) = ak.lambda {
                    st.lambda_dp = l as f32;
                }
                if let Some(r) = ak.v_ref {
                    st.v_ref = Some(r as f32);
                }
            }
            "capture" => {
                for (k, v) in t {
                    let key = format!("capture.{k}");
                    match k.as_str() {
                        "kernel_radius" => {
                            let r = num(&key, &v)?;
                            if !(r.is_finite() && r > 0.0) {
                                bail!("{key} = {r}: must be positive (particle diameters)");
                            }
                            st.kernel_radius_dp = r as f32;
                        }
                        "pixel_size" => bail!("{key}: use --pixel-size"),
                        _ => bail!("{key}: unknown key (known: kernel_radius)"),
                    }
                }
            }
            "diffuse" => {
                let mut t = t;
                if let Some(v) = t.remove("bulk_count") {
                    let b = num("diffuse.bulk_count", &v)?;
                    if !(b.is_finite() && b > 0.0) {
                        bail!("diffuse.bulk_count = {b}: must be positive");
                    }
                    st.bulk_count = Some(b as f32);
                }
                st.diffuse = deserialize("diffuse", t)?;
            }
            "output" => st.output = deserialize("output", t)?,
            "render" => {
                st.render = deserialize("render", t)?;
                crate::render::check(&st.render)?;
            }
            "domain" => {
                for (k, v) in t {
                    if k == "open" {
                        let sides: Vec<String> = v.clone().try_into().map_err(|_| {
                            anyhow!("domain.open: expected a list of sides, got {v}")
                        })?;
                        st.open = spindrift_pipeline::scene::open_sides(&sides)?;
                        continue;
                    }
                    if k != "gravity" {
                        bail!(
                            "domain.{k}: unknown key (known: gravity, open; the box is --domain)"
                        );
                    }
                    let g: [f64; 3] = v
                        .clone()
                        .try_into()
                        .map_err(|_| anyhow!("domain.gravity: expected [x, y, z], got {v}"))?;
                    let g = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32);
                    if !(g.length().is_finite() && g.length() > 0.0) {
                        bail!("domain.gravity = {v}: must be non-zero, its magnitude a finite float32");
                    }
                    st.gravity = g;
                }
            }
            other => bail!(
                "--set {other}.…: unknown section (analysis, capture, diffuse, output, domain, render)"
            ),
        }
    }
    if st.output.ply_every == 0 {
        bail!("output.ply_every must be at least 1");
    }
    if st.render.enabled && !st.output.ply {
        bail!("render.enabled = true needs output.ply = true: enhance renders the diffuse files it wrote over the input particles, after the run");
    }
    if st.render.enabled && st.output.up.is_z() {
        bail!("render.enabled = true needs output.up = \"y\": enhance renders the diffuse files it wrote over the input particles, in their axes");
    }
    Ok(st)
}

fn deserialize<T: serde::de::DeserializeOwned>(section: &str, t: toml::Table) -> Result<T> {
    serde_path_to_error::deserialize(toml::Value::Table(t)).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let inner = inner.lines().next().unwrap_or("").trim().to_string();
        if path == "." || path.is_empty() {
            anyhow!("{section}: {inner}")
        } else {
            anyhow!("{section}.{path}: {inner}")
        }
    })
}

/// A sort key that compares runs of digits by value: `f_2` < `f_10`.
fn natural_key(s: &str) -> Vec<(u8, String)> {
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

fn expand(pattern: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = glob::glob(pattern)
        .with_context(|| format!("bad --particles pattern `{pattern}`"))?
        .filter_map(|p| p.ok())
        .filter(|p| p.is_file())
        .collect();
    v.sort_by_cached_key(|p| (natural_key(&p.to_string_lossy()), p.clone()));
    if v.is_empty() {
        bail!("no particle files match `{pattern}`");
    }
    Ok(v)
}

/// What the first pass learnt about a frame.
#[derive(Clone, Copy, Debug)]
struct FrameInfo {
    count: usize,
    has_vel: bool,
    has_id: bool,
    /// [`index_mismatch`] against the previous frame, where that frame is matched by
    /// index (same count, no ids in both) and one of the two needs differences.
    mismatch_prev: Option<f32>,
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
fn index_mismatch(a: &ParticleFrame, b: &ParticleFrame, dp: f32) -> f32 {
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

/// Reads and checks one frame: finite values, unique ids.
fn load(path: &Path) -> Result<ParticleFrame> {
    let f = read_particles(path)?;
    let name = path.display();
    if let Some(i) = f
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        bail!(
            "{name}: particle {i} has a non-finite position {:?}",
            f.positions[i]
        );
    }
    if let Some(v) = &f.velocities {
        if let Some(i) = v.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            bail!("{name}: particle {i} has a non-finite velocity {:?}", v[i]);
        }
    }
    if let Some(ids) = &f.ids {
        let mut seen = HashMap::with_capacity(ids.len());
        for (i, &id) in ids.iter().enumerate() {
            if let Some(j) = seen.insert(id, i) {
                bail!("{name}: particles {j} and {i} have the same id {id}");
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
fn check_velocity_sources(paths: &[PathBuf], info: &[FrameInfo]) -> Result<()> {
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
        let name = paths[k].display();
        if prev.is_none() && next.is_none() {
            bail!("{name}: no velocities (vx vy vz) and no other frame to take differences with");
        }
        let reordered = [me.mismatch_prev, next.and_then(|n| n.mismatch_prev)]
            .into_iter()
            .flatten()
            .find(|&m| m > REORDER_THRESHOLD);
        if let Some(m) = reordered {
            bail!(
                "{name}: no velocities (vx vy vz), and the particles are not in the same order in the neighbouring frames (index-matched neighbours move {m:.2} d_p apart, median; more than {REORDER_THRESHOLD}): write an `id` property or velocities"
            );
        }
        let counts: Vec<String> = [prev, Some(me), next]
            .iter()
            .flatten()
            .map(|i| i.count.to_string())
            .collect();
        bail!(
            "{name}: no velocities (vx vy vz), and its particles cannot be matched to a neighbouring frame: counts {} (previous, this, next) and no `id` property in both",
            counts.join(", ")
        );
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

/// Velocities of `cur` by finite differences with its neighbours (see the module docs);
/// returns them and the number of particles found in neither neighbour.
fn differences(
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

fn parse_domain(s: &str) -> Result<Aabb> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            anyhow!("--domain `{s}`: expected six numbers xmin,ymin,zmin,xmax,ymax,zmax")
        })?;
    let [a, b, c, d, e, f] = v[..] else {
        bail!("--domain `{s}`: expected six numbers xmin,ymin,zmin,xmax,ymax,zmax");
    };
    let bx = Aabb::new(Vec3::new(a, b, c), Vec3::new(d, e, f));
    if bx.validate().is_err() {
        bail!("--domain `{s}`: every max must exceed its min, all finite");
    }
    Ok(bx)
}

/// The bulk count: the 95th percentile of the neighbour counts within `radius` of (a
/// sample of) the particles of `f`.
fn estimate_bulk_count(f: &ParticleFrame, radius: f32) -> Result<f32> {
    let mut grid = FluidGrid::new(radius).map_err(|e| anyhow!("{e}"))?;
    let pos = |i: usize| Vec3::from_array(f.positions[i]);
    grid.build(f.len(), pos, |_| Vec3::ZERO)
        .map_err(|e| anyhow!("{e}"))?;
    let step = f.len().div_ceil(20_000).max(1);
    let mut counts: Vec<u32> = (0..f.len())
        .step_by(step)
        .map(|i| grid.count(pos(i), radius))
        .collect();
    counts.sort_unstable();
    let q = counts[((counts.len() - 1) as f64 * 0.95).round() as usize];
    Ok((q as f32).max(1.0))
}

/// The summary written to `enhance.json`.
#[derive(Serialize)]
struct Summary {
    frames: usize,
    domain_min: [f32; 3],
    domain_max: [f32; 3],
    domain_from: &'static str,
    image: [u32; 2],
    pixel_size: f32,
    particle_diameter: f32,
    layers: usize,
    bulk_count: f32,
    bulk_count_from: &'static str,
    fps: f64,
    seed: u32,
}

/// One line of `stats.jsonl` (the keys of `run` that apply, plus the input's).
#[derive(Serialize)]
struct EnhanceStats {
    frame: u32,
    file: String,
    time: f64,
    fluid_particles: usize,
    diffuse: DiffuseCounts,
    dropped_seeds: u64,
    born: DiffuseCounts,
    born_centroid: Option<[f32; 3]>,
    diffuse_backend: Option<&'static str>,
    max_speed: f32,
    front_x: Option<f32>,
    layers: usize,
    velocity: &'static str,
    velocity_unmatched: usize,
    outside_domain: usize,
    read: f64,
    an: f64,
    #[serde(rename = "and")]
    and_: f64,
    anl: f64,
    dp: f64,
    dpp: f64,
    capture: f64,
    peel: f64,
    fluid_pixels: Vec<usize>,
}

/// Everything decided before the first output is written.
struct Plan {
    paths: Vec<PathBuf>,
    domain: Aabb,
    config: EnhancerConfig,
    settings: Settings,
    summary: Summary,
}

fn plan(a: &EnhanceArgs) -> Result<Plan> {
    let dp = a.particle_diameter;
    if !(dp.is_finite() && dp > 0.0) {
        bail!("--particle-diameter {dp}: must be positive");
    }
    spindrift_pipeline::limits::check_fps("--fps", a.fps)?;
    let pixel = a.pixel_size.unwrap_or(dp);
    if !(pixel.is_finite() && pixel > 0.0) {
        bail!("--pixel-size {pixel}: must be positive");
    }
    let st = settings(&[a.set.clone(), a.out.sets()].concat())?;
    let given = a.domain.as_deref().map(parse_domain).transpose()?;
    let paths = expand(&a.particles)?;
    if st.render.enabled {
        let not_ply = |f: &&PathBuf| !f.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply"));
        if let Some(bad) = paths.iter().find(not_ply) {
            bail!(
                "render.enabled = true needs .ply particle files (the renderer reads PLY): {}",
                bad.display()
            );
        }
    }
    // Pass 1: read and check every frame; the bounding box and the bulk-count frame.
    let mut info = Vec::with_capacity(paths.len());
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut bulk_frame = None;
    let mut last: Option<ParticleFrame> = None;
    for p in &paths {
        let f = load(p)?;
        let mismatch_prev = match &last {
            Some(l)
                if l.len() == f.len()
                    && !(l.ids.is_some() && f.ids.is_some())
                    && (l.velocities.is_none() || f.velocities.is_none()) =>
            {
                Some(index_mismatch(l, &f, dp))
            }
            _ => None,
        };
        for x in &f.positions {
            let x = Vec3::from_array(*x);
            lo = lo.min(x);
            hi = hi.max(x);
        }
        info.push(FrameInfo {
            count: f.len(),
            has_vel: f.velocities.is_some(),
            has_id: f.ids.is_some(),
            mismatch_prev,
        });
        if bulk_frame.is_none() && !f.positions.is_empty() && st.bulk_count.is_none() {
            let inside: Vec<[f32; 3]> = match given {
                Some(d) => f
                    .positions
                    .iter()
                    .copied()
                    .filter(|x| d.contains(Vec3::from_array(*x)))
                    .collect(),
                None => f.positions.clone(),
            };
            if !inside.is_empty() {
                bulk_frame = Some(ParticleFrame {
                    positions: inside,
                    ..ParticleFrame::default()
                });
            }
        }
        last = Some(f);
    }
    check_velocity_sources(&paths, &info)?;
    let domain = match given {
        Some(d) => d,
        None => {
            if lo.x > hi.x {
                bail!("no frame has any particle: give the domain with --domain");
            }
            // Sides: the image edge on the outermost centres (module docs); at least d_p
            // wide so a single particle still has a domain.
            let (lo, hi) = (lo.min(hi - Vec3::splat(dp)), hi);
            let top = (0.5 * (hi.y - lo.y)).max(4.0 * dp);
            Aabb::new(
                lo - Vec3::new(0.0, 0.5 * dp, 0.0),
                hi + Vec3::new(0.0, top, 0.0),
            )
        }
    };
    let size = domain.max - domain.min;
    let max_side = spindrift_pipeline::limits::MAX_EXTENT_DP * dp;
    if size.max_element().is_nan() || size.max_element() > max_side {
        let from = if given.is_some() {
            "--domain"
        } else {
            "the particles' bounding box"
        };
        bail!(
            "{from}: a side of {:e} is more than 2^20 particle diameters ({max_side:e}); give a smaller --domain (particles outside it are left out) or check the positions",
            size.max_element()
        );
    }
    let max_count = info.iter().map(|i| i.count).max().unwrap_or(0);
    // Three frames in memory (positions, velocities, ids) and the fluid grid: 256 bytes a
    // particle.
    spindrift_pipeline::limits::check_memory(
        256.0 * max_count as f64,
        &format!("{max_count} particles in a frame"),
    )?;
    let capture = CaptureParams::new(size.x, size.z, size.y, dp, pixel, st.kernel_radius_dp * dp)
        .map_err(|e| anyhow!("capture: {e}"))?;
    if capture.dims().len() > 1 << 24 {
        bail!(
            "--pixel-size {pixel}: {}×{} pixels is too many",
            capture.width,
            capture.height
        );
    }
    let mut scales = SceneScales::new(dp, pixel, size.y).with_scene_width(size.x.max(size.z));
    scales.lambda = st.lambda_dp * dp;
    if let Some(v) = st.v_ref {
        scales.v_ref = v;
    }
    scales.validate().map_err(|e| anyhow!("analysis: {e}"))?;
    let d = &st.diffuse;
    let mut c = st.diffuse.to_config(a.seed, st.gravity)?;
    c.seeding = c
        .seeding
        .for_scene(pixel, dp, size.x, size.z)
        .map_err(|e| anyhow!("diffuse: {e}"))?;
    let (bulk, bulk_from) = match (st.bulk_count, &bulk_frame) {
        (Some(b), _) => (b, "diffuse.bulk_count"),
        (None, Some(f)) => (
            estimate_bulk_count(f, c.classify_radius * dp)?,
            "estimated from the first non-empty frame",
        ),
        (None, None) => (
            c.thresholds.bulk_count,
            "default (no particles to estimate from)",
        ),
    };
    c.thresholds.bulk_count = bulk;
    c.validate().map_err(|e| anyhow!("diffuse: {e}"))?;
    let geometry = SceneGeometry {
        domain: Aabb::new(Vec3::ZERO, size),
        grid: ProjectedGrid {
            dims: capture.dims(),
            origin_x: 0.0,
            origin_z: 0.0,
            pixel_size: pixel,
            camera_y: capture.camera_y,
        },
        particle_diameter: dp,
        open: st.open,
    };
    let config = EnhancerConfig {
        capture,
        layers: st.layers,
        lambda: st.lambda_dp * dp,
        params: st.params,
        scales,
        fps: a.fps,
        diffuse: d.enabled.then_some((c, geometry)),
    };
    let Dims { width, height } = capture.dims();
    let summary = Summary {
        frames: paths.len(),
        domain_min: domain.min.to_array(),
        domain_max: domain.max.to_array(),
        domain_from: if given.is_some() {
            "--domain"
        } else {
            "bounding box"
        },
        image: [width, height],
        pixel_size: pixel,
        particle_diameter: dp,
        layers: st.layers,
        bulk_count: bulk,
        bulk_count_from: bulk_from,
        fps: a.fps,
        seed: a.seed,
    };
    Ok(Plan {
        paths,
        domain,
        config,
        settings: st,
        summary,
    })
}

pub fn main(a: EnhanceArgs) -> Result<()> {
    #[cfg(not(feature = "wgpu"))]
    if a.backend == BackendChoice::Wgpu {
        return Err(crate::backend::wgpu_unavailable());
    }
    a.out.apply_memory_budget()?;
    let p = plan(&a)?;
    match a.backend {
        BackendChoice::Cpu => {
            let e = Enhancer::with_backend(p.config, spindrift_cpu::CpuBackend::new())?;
            enhance_frames(e, p, &a.output, a.out.force, a.backend)
        }
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                let g = spindrift_wgpu::WgpuBackend::new()?;
                let mut e = Enhancer::with_backend(p.config, g)?;
                e.use_gpu_capture();
                e.use_gpu_diffuse()?;
                enhance_frames(e, p, &a.output, a.out.force, a.backend)
            }
            #[cfg(not(feature = "wgpu"))]
            Err(crate::backend::wgpu_unavailable())
        }
    }
}

/// Pass 2 into `out` ([`OutputDir`]: refused when not empty unless `force`, removed
/// again when a frame fails).
fn enhance_frames<B: AnalysisBackend>(
    e: Enhancer<B>,
    p: Plan,
    out: &Path,
    force: bool,
    backend: BackendChoice,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let dir = OutputDir::prepare(out, force)?;
    let render = render_step(&p, out, backend)?;
    let mut done = 0;
    // `write_frames` takes the enhancer and drops it before the render allocates its images.
    let res = write_frames(e, p, out, &mut done)
        .and_then(|()| render.map(crate::render::RunRender::render).transpose());
    match res {
        Ok(line) => {
            dir.finish()?;
            if let Some(l) = line {
                println!("{l}");
            }
            Ok(())
        }
        Err(err) => Err(dir.abandon(err, done)),
    }
}

/// `--set render.enabled=true`: the render of the output over the input particles (PLY
/// only: the renderer reads PLY), the frames matched as `output.ply_every` wrote them.
fn render_step(
    p: &Plan,
    out: &Path,
    backend: BackendChoice,
) -> Result<Option<crate::render::RunRender>> {
    let st = &p.settings;
    if !st.render.enabled {
        return Ok(None);
    }
    let every = st.output.ply_every as usize;
    let files = p.paths.iter().step_by(every.max(1)).cloned().collect();
    let place = crate::render::Placement {
        domain: (p.domain.min, p.domain.max),
        particle_diameter: p.summary.particle_diameter,
        fps: p.summary.fps,
        solids: Vec::new(),
    };
    crate::render::RunRender::with(
        &st.render,
        place,
        out,
        spindrift_render::sequence::FluidInput::Files(files),
        backend,
    )
}

/// Every frame through the enhancer, outputs written as `run` writes them.
fn write_frames<B: AnalysisBackend>(
    mut e: Enhancer<B>,
    p: Plan,
    out: &Path,
    done: &mut u32,
) -> Result<()>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    write_atomic(&out.join("enhance.json"), |f| {
        serde_json::to_writer_pretty(&mut *f, &p.summary)?;
        Ok(f.write_all(b"\n")?)
    })?;
    let cfg = *e.config();
    let offset = p.domain.min;
    let size = (p.domain.max - p.domain.min).to_array();
    let local = Aabb::new(Vec3::ZERO, Vec3::from_array(size));
    let fps = cfg.fps as f32;
    let dp = cfg.scales.particle_diameter;
    let o = &p.settings.output;
    let mut log = StatsLog::new(out);
    let bar = crate::run::progress_bar(p.paths.len() as u64);
    // A window of three frames: the previous, this and the next (for differences).
    // Each frame carries the milliseconds its reading took.
    let read = |k: usize| -> Result<Option<(ParticleFrame, f64)>> {
        match p.paths.get(k) {
            Some(path) => {
                let t = Instant::now();
                let f = load(path)?;
                Ok(Some((f, t.elapsed().as_secs_f64() * 1e3)))
            }
            None => Ok(None),
        }
    };
    let mut prev: Option<(ParticleFrame, f64)> = None;
    let mut cur = read(0)?;
    let mut next = read(1)?;
    let mut pos = Vec::new();
    let mut vel = Vec::new();
    for (k, path) in p.paths.iter().enumerate() {
        let (f, read_ms) = cur.take().expect("the window holds the current frame");
        let (v, unmatched, source) = match &f.velocities {
            Some(v) => (v.clone(), 0, "file"),
            None => {
                let (v, u) = differences(
                    &f,
                    prev.as_ref().map(|p| &p.0),
                    next.as_ref().map(|n| &n.0),
                    fps,
                );
                (v, u, "differences")
            }
        };
        // Into the capture frame (origin at the domain's min corner), dropping outsiders.
        pos.clear();
        vel.clear();
        let mut outside = 0;
        for (x, v) in f.positions.iter().zip(&v) {
            let x = Vec3::from_array(*x) - offset;
            if local.contains(x) {
                pos.push(x.to_array());
                vel.push(*v);
            } else {
                outside += 1;
            }
        }
        let r = e.process(&pos, &vel, None)?;
        let f_idx = k as u32;
        if let (Some(sys), Some(tags)) = (e.diffuse(), e.diffuse_tags()) {
            if o.ply && f_idx.is_multiple_of(o.ply_every) {
                let opt = diffuse_ply_options(p.settings.render.look.diffuse_size, dp, o.up);
                write_diffuse_ply(&out.join(ply_file_name(f_idx)), sys, tags, offset, &opt)?;
            }
            if o.preview {
                write_frame_preview(
                    &out.join(format!("preview_{f_idx:04}.png")),
                    size,
                    &pos,
                    sys,
                )?;
            }
        }
        write_heat_maps(out, o, &cfg.capture, f_idx, &r.layers, &r.y)?;
        let t = r.times;
        let max_speed = vel
            .iter()
            .map(|v| Vec3::from_array(*v).length())
            .fold(0.0f32, f32::max);
        let front_x = pos
            .iter()
            .filter(|x| x[1] <= 2.0 * dp)
            .map(|x| x[0] + offset.x)
            .reduce(f32::max);
        log.push(&EnhanceStats {
            frame: f_idx,
            file: path.to_string_lossy().into_owned(),
            time: k as f64 / cfg.fps,
            fluid_particles: pos.len(),
            diffuse: r.diffuse,
            dropped_seeds: r.dropped_seeds,
            born: r.born,
            born_centroid: r.born_centroid,
            diffuse_backend: r.diffuse_backend,
            max_speed,
            front_x,
            layers: cfg.layers,
            velocity: source,
            velocity_unmatched: unmatched,
            outside_domain: outside,
            read: read_ms,
            an: t.an,
            and_: t.and_,
            anl: t.anl,
            dp: t.dp,
            dpp: t.dpp,
            capture: t.capture,
            peel: t.peel,
            fluid_pixels: r.layers.iter().map(|l| l.fluid_pixels()).collect(),
        })?;
        prev = Some((f, read_ms));
        cur = next.take();
        next = read(k + 2)?;
        bar.inc(1);
        *done += 1;
    }
    bar.finish_and_clear();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_compares_numbers_by_value() {
        let mut v = vec!["f_10.ply", "f_2.ply", "f_1.ply", "g_0.ply", "f_02.ply"];
        v.sort_by_cached_key(|s| (natural_key(s), s.to_string()));
        assert_eq!(v, ["f_1.ply", "f_02.ply", "f_2.ply", "f_10.ply", "g_0.ply"]);
    }

    fn frame(x: &[f32], ids: Option<Vec<i64>>) -> ParticleFrame {
        ParticleFrame {
            positions: x.iter().map(|&x| [x, 0.0, 0.0]).collect(),
            velocities: None,
            ids,
        }
    }

    #[test]
    fn differences_central_one_sided_by_id_and_by_index() {
        // Index matching: x = t² at t = 0, 1, 2 (fps 1): central 2 at t = 1, ends one-sided.
        let (a, b, c) = (
            frame(&[0.0], None),
            frame(&[1.0], None),
            frame(&[4.0], None),
        );
        assert_eq!(differences(&b, Some(&a), Some(&c), 1.0).0[0][0], 2.0);
        assert_eq!(differences(&a, None, Some(&b), 1.0).0[0][0], 1.0);
        assert_eq!(differences(&c, Some(&b), None, 2.0).0[0][0], 6.0);
        // Id matching through a reordering, a newcomer (forward), a particle in neither.
        let prev = frame(&[0.0, 10.0], Some(vec![7, 8]));
        let cur = frame(&[20.0, 1.0, 5.0, 50.0], Some(vec![9, 7, 8, 3]));
        let next = frame(&[2.0, 24.0, 6.0], Some(vec![7, 9, 8]));
        let (v, unmatched) = differences(&cur, Some(&prev), Some(&next), 1.0);
        let vx: Vec<f32> = v.iter().map(|v| v[0]).collect();
        assert_eq!(vx, [4.0, 1.0, -2.0, 0.0]);
        assert_eq!(unmatched, 1);
        // Counts differ and no ids: that neighbour is unusable.
        let (v, unmatched) = differences(&b, Some(&frame(&[0.0, 1.0], None)), None, 1.0);
        assert_eq!((v[0], unmatched), ([0.0; 3], 1));
    }

    #[test]
    fn frames_without_a_matchable_neighbour_are_refused() {
        let i = |count, has_id| FrameInfo {
            count,
            has_vel: false,
            has_id,
            mismatch_prev: None,
        };
        let paths: Vec<PathBuf> = (0..4).map(|k| PathBuf::from(format!("f{k}"))).collect();
        assert!(check_velocity_sources(&paths[..1], &[i(5, true)]).is_err());
        // One-sided where only one neighbour has the same count.
        let ok = [i(5, false), i(5, false), i(6, false), i(6, false)];
        assert!(check_velocity_sources(&paths, &ok).is_ok());
        let e = check_velocity_sources(&paths[..3], &[i(5, false), i(6, false), i(7, false)])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f0: no velocities"), "{e}");
        let ids = [i(5, true), i(6, true), i(7, true)];
        assert!(check_velocity_sources(&paths[..3], &ids).is_ok());
        let with_vel = FrameInfo {
            has_vel: true,
            ..i(1, false)
        };
        assert!(check_velocity_sources(&paths[..1], &[with_vel]).is_ok());
        let shuffled = FrameInfo {
            mismatch_prev: Some(1.0),
            ..i(5, false)
        };
        let e = check_velocity_sources(&paths[..2], &[i(5, false), shuffled])
            .unwrap_err()
            .to_string();
        assert!(e.contains("not in the same order"), "{e}");
    }

    #[test]
    fn reordered_particles_are_told_from_a_fast_smooth_flow() {
        // A jittered lattice (spacing 0.6 d_p) turning by 0.2 rad and moving by 4 d_p.
        let dp = 0.01;
        let mut a = ParticleFrame::default();
        for i in 0..20 {
            for j in 0..20 {
                for k in 0..10 {
                    let r = spindrift_core::rng::uniform(spindrift_core::rng::Counter {
                        seed: 1,
                        frame: 0,
                        node: i * 400 + j * 20 + k,
                        index: 0,
                    });
                    let p = [
                        i as f32 * 0.6 * dp + 0.2 * r * dp,
                        j as f32 * 0.6 * dp,
                        k as f32 * 0.6 * dp,
                    ];
                    a.positions.push(p);
                }
            }
        }
        let (c, s) = (0.2f32.cos(), 0.2f32.sin());
        let moved = ParticleFrame {
            positions: a
                .positions
                .iter()
                .map(|p| [c * p[0] - s * p[1] + 4.0 * dp, s * p[0] + c * p[1], p[2]])
                .collect(),
            ..ParticleFrame::default()
        };
        let m = index_mismatch(&a, &moved, dp);
        // Neighbours 0.6 d_p apart separate by 0.2 rad · 0.6 d_p = 0.12 d_p.
        assert!((0.1..0.15).contains(&m), "smooth flow: {m}");
        // The same frame sorted by a coarse cell (as FLIP does) is a different order.
        let mut sorted = moved.clone();
        sorted.positions.sort_by_key(|p| {
            let c = |v: f32| (v / (1.6 * dp)).floor() as i64;
            (c(p[1]), c(p[2]), c(p[0]))
        });
        let m = index_mismatch(&a, &sorted, dp);
        assert!(
            m > REORDER_THRESHOLD,
            "re-sorted particles read as matched: {m}"
        );
    }

    #[test]
    fn domain_parsing() {
        let d = parse_domain("-1,0,0.5, 2,3,4").unwrap();
        assert_eq!(
            (d.min, d.max),
            (Vec3::new(-1.0, 0.0, 0.5), Vec3::new(2.0, 3.0, 4.0))
        );
        for bad in ["1,2,3", "0,0,0,1,1,x", "0,0,0,1,0,1", "0,0,0,1,1,inf"] {
            assert!(parse_domain(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn bulk_count_estimate_matches_a_lattice() {
        // A jitter-free lattice (spacing h), 40 points on a side: more than half the points
        // are farther than r = 3.5h from every face, so the 95th percentile is the count of
        // lattice points strictly inside a ball of radius 3.5h.
        let h = 0.01;
        let mut positions = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                for k in 0..40 {
                    positions.push([i as f32 * h, j as f32 * h, k as f32 * h]);
                }
            }
        }
        let f = ParticleFrame {
            positions,
            ..ParticleFrame::default()
        };
        let b = estimate_bulk_count(&f, 3.5 * h).unwrap();
        let mut inside = 0;
        for i in -4i32..=4 {
            for j in -4i32..=4 {
                for k in -4i32..=4 {
                    inside += (i * i + j * j + k * k <= 12) as u32;
                }
            }
        }
        assert_eq!(b, inside as f32);
    }
}
