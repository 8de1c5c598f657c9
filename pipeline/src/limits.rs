//! The documented limits of the tool (README, "Bad input"): every value that would make a
//! command run for ever, exhaust the machine or turn non-finite is refused up front, with
//! one line that names the value and the limit.
//!
//! * **Substeps**: a frame may take at most [`MAX_SUBSTEPS`] FLIP substeps and as many
//!   diffuse substeps. The FLIP count is estimated before the run from the fastest speed
//!   the scene can reach — the largest initial, emitter or moving-solid speed plus free
//!   fall over the domain's diagonal, `√(2|g|·L)` — the way the solver picks its CFL
//!   steps; the diffuse count is `⌈(1/fps) / (n_seed·τ/(rate·max e_c))⌉` exactly.
//! * **Analysis iterations**: `max_outer` ≤ [`MAX_OUTER`], `max_theta_iters` and
//!   `max_y_iters` ≤ [`MAX_INNER_ITERS`].
//! * **Memory**: the bytes a scene needs (FLIP grid, particles, depth layers, diffuse pool)
//!   are estimated and refused beyond the budget: `--max-memory` when given, else what the
//!   machine has free — the least of `MemAvailable`, the cgroup's room and the
//!   address-space and data-size limits (`ulimit -v`, `ulimit -d`) less what the process
//!   maps already and room for the threads' allocator arenas.

use crate::scene::Scene;
use crate::Error;
use spindrift_core::AnalysisParams;
use std::sync::OnceLock;

/// The most FLIP substeps, and the most diffuse substeps, of one frame.
pub const MAX_SUBSTEPS: u32 = spindrift_cpu::flip::MAX_SUBSTEPS;
/// The most candidate slots per node and step (`diffuse.n_seed`).
pub const MAX_N_SEED: u32 = 256;
/// The most frames per second (1/fps stays a normal float32).
pub const MAX_FPS: f64 = 1e6;
/// The most outer (θ, y) alternations per frame.
pub const MAX_OUTER: u32 = 64;
/// The most θ iterations, and the most explicit y iterations, per outer iteration.
pub const MAX_INNER_ITERS: u32 = 10_000;
/// The longest side of an `enhance` domain, in particle diameters: beyond it float32
/// positions no longer resolve d_p and the neighbour grid degenerates.
pub const MAX_EXTENT_DP: f32 = (1u32 << 20) as f32;

/// The largest magnitude of a pixel value (`filter`) or a depth or velocity (`analyze`),
/// exclusive: the square of every value stays a finite float32 (the GPU's guided filter
/// sums squares in float32), and the no-fluid marker `EMPTY = 3e38` lies far beyond.
pub const MAX_VALUE: f64 = 1e19;

/// The one rule of `filter` and `analyze` for the values of an image (`width` pixels per
/// row, `per_pixel` values per pixel): NaN and ±∞ mark a pixel without fluid (without
/// data); a finite value of magnitude ≥ [`MAX_VALUE`] is refused, naming the pixel.
pub fn check_values(
    file: &std::path::Path,
    values: impl Iterator<Item = f64>,
    width: usize,
    per_pixel: usize,
) -> Result<(), Error> {
    for (i, v) in values.enumerate() {
        if v.is_finite() && v.abs() >= MAX_VALUE {
            let px = i / per_pixel.max(1);
            let (r, c) = (px / width.max(1), px % width.max(1));
            // A float32 value prints as float32 (3e38, not 3.0000000054977558e38).
            let shown = if (v as f32) as f64 == v {
                format!("{:e}", v as f32)
            } else {
                format!("{v:e}")
            };
            return Err(Error::Value {
                path: file.to_path_buf(),
                value: shown,
                row: r,
                column: c,
            });
        }
    }
    Ok(())
}

/// The cap of an iteration-count key of the analysis (`max_outer`, `max_theta_iters`,
/// `max_y_iters`), None for any other key.
pub fn iteration_cap(key: &str) -> Option<u32> {
    match key {
        "max_outer" => Some(MAX_OUTER),
        "max_theta_iters" | "max_y_iters" => Some(MAX_INNER_ITERS),
        _ => None,
    }
}

/// The error of a value the analysis parameters refused: `shown` is how the caller names
/// the key (`--set max_outer`, `analysis.max_outer`), `key` the parameter, `value` as given.
/// An iteration count beyond its cap says the cap.
pub fn bad_value(shown: &str, key: &str, value: &str) -> Error {
    if let (Some(max), Ok(n)) = (iteration_cap(key), value.trim().parse::<u64>()) {
        return Error::key_value(shown, n, format!("must be from 1 to {max}"));
    }
    Error::key(shown, format!("invalid value `{value}`"))
}

/// Refuses solver iteration counts beyond the limits; `prefix` is how the caller names
/// the keys (`--set `, `analysis.`).
pub fn check_solver(p: &AnalysisParams, prefix: &str) -> Result<(), Error> {
    let s = &p.solver;
    for (key, v, max) in [
        ("max_outer", s.max_outer, MAX_OUTER),
        ("max_theta_iters", s.max_theta_iters, MAX_INNER_ITERS),
        ("max_y_iters", s.max_y_iters, MAX_INNER_ITERS),
    ] {
        if !(1..=max).contains(&v) {
            return Err(Error::key_value(
                format!("{prefix}{key}"),
                v,
                format!("must be from 1 to {max}"),
            ));
        }
    }
    Ok(())
}

/// A frame rate for which 1/fps is a normal positive float32.
pub fn check_fps(key: &str, fps: f64) -> Result<(), Error> {
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
        // Whole numbers as written (`--fps 0`), others in exponent form (`1e-30`).
        let v = if fps == fps.trunc() && fps.abs() < 1e16 {
            format!("{fps}")
        } else {
            format!("{fps:e}")
        };
        let reason = format!("must be positive and at most {MAX_FPS:e}");
        return Err(if key.starts_with("--") {
            Error::Arg {
                arg: key.to_string(),
                value: v,
                reason,
            }
        } else {
            Error::key_value(key, v, reason)
        });
    }
    Ok(())
}

/// A scene name usable as the folder `out/NAME`: no path separator, not `.`/`..`.
pub fn check_name(name: &str) -> Result<(), Error> {
    let bad = name.is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
        || std::path::Path::new(name).is_absolute();
    if bad {
        return Err(Error::key_value(
            "name",
            format!("{name:?}"),
            "must be a plain folder name (the default output is out/NAME), without '/', '\\' or a bare '..'",
        ));
    }
    Ok(())
}

/// `diffuse.n_seed` within 1..=[`MAX_N_SEED`].
pub fn check_n_seed(n_seed: u32) -> Result<(), Error> {
    if !(1..=MAX_N_SEED).contains(&n_seed) {
        return Err(Error::key_value(
            "diffuse.n_seed",
            n_seed,
            format!("must be from 1 to {MAX_N_SEED}"),
        ));
    }
    Ok(())
}

/// The diffuse substeps of a frame of `frame_dt` seconds with the step bound `max_dt`
/// ([`spindrift_cpu::diffuse::DiffuseSystem::max_invariant_dt`]), refused beyond
/// [`MAX_SUBSTEPS`]; `why` describes the bound's inputs.
pub fn check_diffuse_substeps(frame_dt: f64, max_dt: f64, why: &str) -> Result<(), Error> {
    let n = (frame_dt / max_dt).ceil();
    if n.is_nan() || n > MAX_SUBSTEPS as f64 {
        return Err(Error::Limit {
            what: "diffuse".into(),
            reason: format!("a frame needs {n:.3e} substeps (1/fps = {frame_dt:.4e} s over n_seed·τ/(rate·max emission) = {max_dt:.3e} s; {why}), more than {MAX_SUBSTEPS}: lower diffuse.rate or diffuse.emission, raise diffuse.n_seed or the fps"),
        });
    }
    Ok(())
}

fn norm(v: [f32; 3]) -> f64 {
    v.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt()
}

/// The estimated FLIP substeps of one frame (see the module docs), and what sets it.
pub fn flip_substeps(s: &Scene) -> (f64, String) {
    let f = &s.flip;
    let dx = f.grid.dx as f64;
    let g = norm(f.gravity);
    let size = f.grid.size();
    let diag = norm(size);
    let mut speed = (0.0, "a fluid at rest".to_string());
    let mut faster = |v: f64, what: String| {
        if v > speed.0 {
            speed = (v, what);
        }
    };
    for (i, b) in s.fluid.iter().enumerate() {
        faster(
            norm(b.velocity),
            format!("fluid[{i}].velocity = {:?}", b.velocity),
        );
    }
    for (i, e) in s.emitters.iter().enumerate() {
        faster(
            norm(e.velocity),
            format!("emitter[{i}].velocity = {:?}", e.velocity),
        );
    }
    for (i, sd) in s.solids.iter().enumerate() {
        if let spindrift_cpu::flip::Solid::Sphere(m) = sd {
            let v = norm(m.amplitude) * std::f64::consts::TAU / m.period as f64;
            faster(v, format!("solid[{i}] moving at {v:.3e} m/s"));
        }
    }
    let fall = (2.0 * g * diag).sqrt() + (5.0 * dx * g).sqrt();
    let total = speed.0 + fall;
    let cfl_dt = f.cfl as f64 * dx / total;
    let frame_dt = 1.0 / s.fps;
    let (dt, why) = if (f.max_dt as f64) <= cfl_dt {
        (f.max_dt as f64, format!("time.max_dt = {:e} s", f.max_dt))
    } else {
        let what = if speed.0 >= fall {
            speed.1
        } else {
            format!(
                "domain.gravity = {:?} (free fall over the domain)",
                f.gravity
            )
        };
        (
            cfl_dt,
            format!(
                "time.cfl·dx/speed = {:e}·{dx:.3e} m / {total:.3e} m/s, the speed from {what}",
                f.cfl
            ),
        )
    };
    let n = (frame_dt / dt).ceil().max(1.0);
    (
        n,
        format!("1/fps = {frame_dt:.4e} s in steps of {dt:.3e} s: {why}"),
    )
}

/// The particles a scene starts with (its fluid boxes and one fill of its emitters).
fn initial_particles(s: &Scene) -> f64 {
    let f = &s.flip;
    let dx = f.grid.dx as f64;
    let ppc = (f.particles_per_axis as f64).powi(3);
    let cells = f.grid.cells().iter().map(|&c| c as f64).product::<f64>();
    let boxes = s
        .fluid
        .iter()
        .map(|b| (b.min, b.max))
        .chain(s.emitters.iter().map(|e| (e.min, e.max)));
    let n: f64 = boxes
        .map(|(lo, hi)| {
            (0..3)
                .map(|a| ((hi[a] - lo[a]) as f64 / dx).max(0.0))
                .product::<f64>()
        })
        .sum();
    n.min(cells) * ppc
}

/// Bytes of `pixels` depth pixels analysed over `layers` layers (measured: 120 bytes per
/// pixel for one layer, 72 more per further layer).
pub fn image_bytes(pixels: u64, layers: usize) -> f64 {
    pixels as f64 * (128.0 + 80.0 * (layers.max(1) - 1) as f64)
}

/// The bytes a scene needs (measured on the CPU backend: 128 per FLIP cell, 140 per
/// particle, [`image_bytes`] for the capture and analysis, 64 per diffuse pool slot).
pub fn scene_bytes(s: &Scene) -> f64 {
    let cells = s
        .flip
        .grid
        .cells()
        .iter()
        .map(|&c| c as f64)
        .product::<f64>();
    let pixels = s.capture.dims().len() as u64;
    let pool = if s.diffuse_enabled {
        s.diffuse.n_seed as f64 * pixels as f64 + s.diffuse.n_max as f64
    } else {
        0.0
    };
    8.0 * MIB
        + 128.0 * cells
        + 140.0 * initial_particles(s)
        + image_bytes(pixels, s.layers)
        + 64.0 * pool
}

const MIB: f64 = 1024.0 * 1024.0;

/// Every up-front check of a loaded scene: its name, the frame rate, the diffuse slots,
/// the solver iterations, the FLIP substeps per frame and the memory.
pub fn check_scene(s: &Scene) -> Result<(), Error> {
    check_name(&s.name)?;
    check_fps("time.fps", s.fps)?;
    if s.diffuse_enabled {
        check_n_seed(s.diffuse.n_seed)?;
    }
    check_solver(&s.params, "analysis.")?;
    let (n, why) = flip_substeps(s);
    if n.is_nan() || n > MAX_SUBSTEPS as f64 {
        return Err(Error::Limit {
            what: "time".into(),
            reason: format!("a frame needs about {n:.3e} FLIP substeps ({why}), more than {MAX_SUBSTEPS}: raise time.max_dt, time.cfl or time.fps, or lower the speeds"),
        });
    }
    let c = s.flip.grid.cells();
    check_memory(
        scene_bytes(s),
        &format!(
            "domain.cells = [{}, {}, {}] with a {}×{} depth image and {} layers",
            c[0], c[1], c[2], s.capture.width, s.capture.height, s.layers
        ),
    )
}

/// The checks of an [`crate::EnhancerConfig`] (what `run` and `enhance` share):
/// the frame rate, the solver iterations, the diffuse slots and substeps, and the memory
/// of the depth layers and the diffuse pool.
pub fn check_enhancer(c: &crate::EnhancerConfig) -> Result<(), Error> {
    check_fps("fps", c.fps)?;
    check_solver(&c.params, "analysis.")?;
    let pixels = c.capture.dims().len() as u64;
    let mut bytes = image_bytes(pixels, c.layers);
    if let Some((d, g)) = &c.diffuse {
        let sp = &d.seeding;
        check_n_seed(sp.n_seed)?;
        let gm = d.gravity.length();
        let max_dt = sp.max_invariant_dt(g.particle_diameter, gm) as f64;
        let tau = (g.particle_diameter as f64 / gm as f64).sqrt();
        check_diffuse_substeps(
            1.0 / c.fps,
            max_dt,
            &format!(
                "n_seed = {}, rate = {:e}, emission = {:?}, τ = √(d_p/|g|) = {tau:.3e} s with |g| = {gm:e}",
                sp.n_seed, sp.rate, sp.emission_scale
            ),
        )?;
        bytes += 64.0 * (sp.n_seed as f64 * pixels as f64 + d.n_max as f64);
    }
    check_memory(
        bytes,
        &format!(
            "a {}×{} depth image with {} layers",
            c.capture.width, c.capture.height, c.layers
        ),
    )
}

static BUDGET: OnceLock<u64> = OnceLock::new();

/// Sets the memory budget (`--max-memory`) for the rest of the process (the first call
/// wins).
pub fn set_memory_budget(bytes: u64) {
    let _ = BUDGET.set(bytes);
}

/// The budget and where it comes from: `--max-memory`, else the machine's free memory
/// (None: nothing could be read).
pub fn memory_budget() -> Option<(u64, &'static str)> {
    if let Some(&b) = BUDGET.get() {
        return Some((b, "--max-memory"));
    }
    crate::memory::available()
}

/// Refuses `need` bytes beyond the budget; `what` names the input that sets the size.
pub fn check_memory(need: f64, what: &str) -> Result<(), Error> {
    let Some((have, from)) = memory_budget() else {
        return Ok(());
    };
    if need > have as f64 {
        return Err(Error::Memory {
            what: what.to_string(),
            need,
            have,
            from,
        });
    }
    Ok(())
}

/// `1.5 GiB`-style sizes.
pub fn human(b: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_pass_every_check_with_room_to_spare() {
        for (name, _) in crate::scene::PRESETS {
            let s = crate::scene::load(name, &[]).unwrap();
            check_scene(&s).unwrap();
            let (n, why) = flip_substeps(&s);
            assert!(n * 20.0 <= MAX_SUBSTEPS as f64, "{name}: {n} ({why})");
            assert!(scene_bytes(&s) < 2e9, "{name}: {}", human(scene_bytes(&s)));
        }
    }

    #[test]
    fn names_that_escape_the_output_folder_are_refused() {
        for bad in ["../x", "/tmp/x", "a/b", "..", ".", "", "a\\b"] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
        for good in ["dam-break", "my scene", "v1.2", "..x"] {
            check_name(good).unwrap();
        }
    }
}
