//! Scene files (TOML) and the presets of docs/DESIGN.md §5, and `spindrift presets`.
//!
//! A scene is parsed into a [`toml::Table`], `--set section.key=VALUE` overrides are
//! applied to that table (VALUE in TOML syntax; a bare word that is not TOML is taken as a
//! string; `fluid.0.max` indexes an array of tables), then it is deserialised with unknown
//! keys rejected and validated. Every error names the key (`domain.cells[1]`, …).
//!
//! Keys (lengths in metres, times in seconds; defaults in brackets):
//! * `name`, `description` — free text.
//! * `[domain]` `size` = [Lx, Ly, Lz], `cells` = [nx, ny, nz] (cubic: Lx/nx = Ly/ny =
//!   Lz/nz within 1e-6 relative), `open` = sides fluid may leave through, from
//!   `"x-" "x+" "y-" "y+" "z-" "z+"` [none], `gravity` [[0, −9.81, 0]].
//! * `[time]` `frames`, `fps`, `max_dt` [1/(2·fps)], `cfl` [1].
//! * `[particles]` `per_cell` (1, 8, 27 or 64) [8], `seed` [1], `jitter` (0..1) [1],
//!   `diameter` d_p [(6/π·dx³/per_cell)^(1/3), the volume-equivalent sphere: 0.62·dx].
//! * `[flip]` `blend` (a of eq. 3) [0.95], `preconditioner` (`mic0`, `block-mic0`,
//!   `jacobi`, `none`) [mic0], `pressure_tol` [1e-6], `max_iterations` [1000],
//!   `extrapolation_layers` [0 = auto], `separating` [true: walls push, never pull].
//! * `[column]` `width`, `height`, `depth` [Lz]: the dam-break column against the x = 0
//!   wall (a fluid box from the origin).
//! * `[[fluid]]` `min`, `max`, `velocity` [0].
//! * `[[emitter]]` `min`, `max`, `velocity`, `start` [0], `end` [for ever].
//! * `[[solid]]` `type = "box"` with `min`, `max`; `type = "sphere"` with `center`,
//!   `radius`, `amplitude` [0], `period` [1], `phase` [0] (`c(t) = center +
//!   amplitude·sin(2πt/period + phase)`); `type = "terrain"` with `heights`, rows along z of
//!   samples along x spanning the floor corner to corner.
//! * `[capture]` `pixel_size` [dx/3: three pixels per cell, as Table 1], `kernel_radius` in
//!   d_p [2].
//! * `[analysis]` `layers` (#D, 1..8) [1], `lambda` (λ in d_p) [3], `v_ref` (m/s)
//!   [√(g·d_p)], and any analysis parameter by the paper's name (`eps`, `r`, `mu`,
//!   `alpha1`, `alpha2`, `omega1`, `omega2`, `solver`, …: `AnalysisParams::KEYS`).
//! * `[diffuse]` `enabled` [true].
//! * `[output]` `ply` [true], `ply_every` [1], `heatmap_every` [30, 0 = never],
//!   `heatmap_frames` [[]].
//! * `[render]` `enabled` [false], `eye`, `target`, `fov`, `width`, `height`, `mesh`,
//!   `pov`, `movie`, `every`, `[render.look]` (`spindrift_render::config`).
//!
//! (Over 600 lines: the scene file format (every section and key, with one-line errors),
//! ~950 lines, then its unit tests; splitting per section is issue 13's work.)

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;
use spindrift_core::capture::CaptureParams;
use spindrift_core::flip::{MacGrid, SphereMotion};
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::params::SetError;
use spindrift_core::{AnalysisParams, SceneScales};
use spindrift_cpu::diffuse::{DiffuseConfig, DragModel};
use spindrift_cpu::flip::{
    Emitter, FlipConfig, FluidBox, HeightField, Preconditioner, PressureConfig, Solid,
};
use std::path::Path;

/// The presets (docs/DESIGN.md §5): name and TOML.
pub const PRESETS: [(&str, &str); 4] = [
    ("dam-break", include_str!("../presets/dam-break.toml")),
    ("interaction", include_str!("../presets/interaction.toml")),
    ("pouring", include_str!("../presets/pouring.toml")),
    ("waterfall", include_str!("../presets/waterfall.toml")),
];

/// Arguments of `spindrift presets`.
#[derive(clap::Args)]
pub struct PresetsArgs {
    #[command(subcommand)]
    pub what: Option<PresetsCmd>,
}

/// `spindrift presets show NAME`.
#[derive(clap::Subcommand)]
pub enum PresetsCmd {
    /// Print a preset as TOML.
    Show {
        /// Preset name (see `spindrift presets`).
        name: String,
    },
}

pub fn presets_main(a: PresetsArgs) -> Result<()> {
    match a.what {
        None => {
            for (name, text) in PRESETS {
                let desc = toml::from_str::<toml::Table>(text)
                    .ok()
                    .and_then(|t| {
                        t.get("description")
                            .and_then(|d| d.as_str().map(String::from))
                    })
                    .unwrap_or_default();
                println!("{name:<12} {desc}");
            }
            Ok(())
        }
        Some(PresetsCmd::Show { name }) => {
            print!("{}", preset(&name)?);
            Ok(())
        }
    }
}

/// A preset's TOML by name.
pub fn preset(name: &str) -> Result<&'static str> {
    PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            anyhow!(
                "no preset `{name}` (presets: {})",
                PRESETS.map(|p| p.0).join(", ")
            )
        })
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    name: Option<String>,
    #[allow(dead_code)]
    description: Option<String>,
    domain: DomainDef,
    time: TimeDef,
    #[serde(default)]
    particles: ParticlesDef,
    #[serde(default)]
    flip: FlipDef,
    column: Option<ColumnDef>,
    #[serde(default)]
    fluid: Vec<FluidDef>,
    #[serde(default)]
    emitter: Vec<EmitterDef>,
    #[serde(default)]
    solid: Vec<SolidDef>,
    #[serde(default)]
    capture: CaptureDef,
    #[serde(default)]
    analysis: toml::Table,
    #[serde(default)]
    diffuse: DiffuseDef,
    #[serde(default)]
    output: OutputDef,
    #[serde(default)]
    render: spindrift_render::RenderSection,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct DomainDef {
    size: [f64; 3],
    cells: [i64; 3],
    #[serde(default)]
    open: Vec<String>,
    gravity: Option<[f64; 3]>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct TimeDef {
    frames: i64,
    fps: f64,
    max_dt: Option<f64>,
    cfl: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct ParticlesDef {
    per_cell: i64,
    seed: i64,
    jitter: f64,
    diameter: Option<f64>,
}
impl Default for ParticlesDef {
    fn default() -> Self {
        Self {
            per_cell: 8,
            seed: 1,
            jitter: 1.0,
            diameter: None,
        }
    }
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct FlipDef {
    blend: f64,
    preconditioner: String,
    pressure_tol: f64,
    max_iterations: i64,
    extrapolation_layers: i64,
    separating: bool,
}
impl Default for FlipDef {
    fn default() -> Self {
        Self {
            blend: spindrift_core::flip::PIC_FLIP_BLEND as f64,
            preconditioner: "mic0".into(),
            pressure_tol: 1e-6,
            max_iterations: 1000,
            extrapolation_layers: 0,
            separating: true,
        }
    }
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct ColumnDef {
    width: f64,
    height: f64,
    depth: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct FluidDef {
    min: [f64; 3],
    max: [f64; 3],
    #[serde(default)]
    velocity: [f64; 3],
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct EmitterDef {
    min: [f64; 3],
    max: [f64; 3],
    velocity: [f64; 3],
    #[serde(default)]
    start: f64,
    end: Option<f64>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum SolidDef {
    Box {
        min: [f64; 3],
        max: [f64; 3],
    },
    Sphere {
        center: [f64; 3],
        radius: f64,
        #[serde(default)]
        amplitude: [f64; 3],
        #[serde(default = "one")]
        period: f64,
        #[serde(default)]
        phase: f64,
    },
    Terrain {
        heights: Vec<Vec<f64>>,
    },
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct CaptureDef {
    pixel_size: Option<f64>,
    kernel_radius: f64,
}
impl Default for CaptureDef {
    fn default() -> Self {
        Self {
            pixel_size: None,
            kernel_radius: 2.0,
        }
    }
}

/// `[diffuse]`: spray, foam and bubbles (defaults: `spindrift_cpu::diffuse::DiffuseConfig`).
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DiffuseDef {
    /// Run the diffuse stage at all.
    pub enabled: bool,
    /// Expected seeds per node per unit of the scene time scale τ = √(d_p/g) at y = 1.
    pub rate: f32,
    /// Candidate slots per node per step (the paper's n_seed).
    pub n_seed: u32,
    /// Criterion below which nothing is emitted.
    pub y_min: f32,
    /// Pool room beyond one full step of seeds (the paper's n_max).
    pub n_max: usize,
    /// Emission scale per class [spray, foam, bubble].
    pub emission: [f32; 3],
    /// Lifetime scale per class [spray, foam, bubble] (t_life = L·|v_f|/g).
    pub lifetime: [f32; 3],
    /// Buoyancy coefficient k_b.
    pub buoyancy: f32,
    /// Bubble drag: "exact" (rate form, c_d per τ) or "per-step" (Ihmsen's k_d).
    pub drag: String,
    /// c_d (per τ) for "exact", k_d for "per-step".
    pub drag_coefficient: f32,
    /// Kinetic gate: no emission below this fluid speed, in units of √(g·ℓ), ℓ = the scene's
    /// width / 192 (the particle spacing at the presets' 96 cells across; the same m/s at
    /// every resolution).
    pub speed_min: f32,
    /// Kinetic gate fully open at this speed (same units); 0: no gate.
    pub speed_max: f32,
    /// No emission in gaps between layers wider than this (particle diameters).
    pub max_gap: f32,
    /// Classification radius in particle diameters (3; 0.5 to 10): spray has fewer than
    /// 1/5 of the bulk's fluid neighbours within it, bubbles more than 2/3.
    pub classify_radius: f32,
}

impl DiffuseDef {
    /// The diffuse system's configuration of these keys (the classification's bulk count
    /// is left at its default: `run` derives it from the FLIP density, `enhance` from the
    /// particles). Not validated: the caller sets the bulk count first.
    pub fn to_config(&self, seed: u32, gravity: glam::Vec3) -> Result<DiffuseConfig> {
        let mut c = DiffuseConfig {
            seed,
            n_max: self.n_max,
            k_b: self.buoyancy,
            gravity,
            ..DiffuseConfig::default()
        };
        c.seeding.rate = self.rate;
        c.seeding.n_seed = self.n_seed;
        c.seeding.y_min = self.y_min;
        c.seeding.emission_scale = self.emission;
        c.seeding.lifetime_scale = self.lifetime;
        c.seeding.speed_min = self.speed_min;
        c.seeding.speed_max = self.speed_max;
        c.seeding.max_gap = self.max_gap;
        if !(0.5..=10.0).contains(&self.classify_radius) {
            bail!(
                "diffuse.classify_radius = {}: must be from 0.5 to 10 (particle diameters)",
                self.classify_radius
            );
        }
        c.classify_radius = self.classify_radius;
        c.drag = match self.drag.as_str() {
            "exact" => DragModel::Rate {
                c_d: self.drag_coefficient,
            },
            "per-step" => DragModel::PerStep {
                k_d: self.drag_coefficient,
            },
            other => bail!("diffuse.drag: expected \"exact\" or \"per-step\", got \"{other}\""),
        };
        Ok(c)
    }
}
impl Default for DiffuseDef {
    fn default() -> Self {
        let c = spindrift_cpu::diffuse::DiffuseConfig::default();
        Self {
            enabled: true,
            rate: c.seeding.rate,
            n_seed: c.seeding.n_seed,
            y_min: c.seeding.y_min,
            n_max: c.n_max,
            emission: c.seeding.emission_scale,
            lifetime: c.seeding.lifetime_scale,
            buoyancy: c.k_b,
            drag: "exact".into(),
            drag_coefficient: 0.5,
            speed_min: c.seeding.speed_min,
            speed_max: c.seeding.speed_max,
            max_gap: c.seeding.max_gap,
            classify_radius: c.classify_radius,
        }
    }
}

/// `[output]`: what `spindrift run` writes.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputDef {
    /// Write `fluid_NNNN.ply`.
    pub ply: bool,
    /// Every how many frames a PLY is written.
    pub ply_every: u32,
    /// Heat maps every this many frames (0: never).
    pub heatmap_every: u32,
    /// Heat maps at these frames too.
    pub heatmap_frames: Vec<u32>,
    /// Write `preview_NNNN.png` (front view, diffuse particles by class) every frame.
    pub preview: bool,
}
impl Default for OutputDef {
    fn default() -> Self {
        Self {
            ply: true,
            ply_every: 1,
            heatmap_every: 30,
            heatmap_frames: Vec::new(),
            preview: true,
        }
    }
}

impl OutputDef {
    /// Whether frame `f` gets heat maps.
    pub fn heatmaps_at(&self, f: u32) -> bool {
        (self.heatmap_every > 0 && f.is_multiple_of(self.heatmap_every))
            || self.heatmap_frames.contains(&f)
    }
}

/// A validated scene: everything the run needs.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Name (preset name or file stem unless the file says).
    pub name: String,
    /// Solver settings.
    pub flip: FlipConfig,
    /// Solids.
    pub solids: Vec<Solid>,
    /// Emitters.
    pub emitters: Vec<Emitter>,
    /// Initial fluid.
    pub fluid: Vec<FluidBox>,
    /// Frames to run.
    pub frames: u32,
    /// Frames per second.
    pub fps: f64,
    /// Particle diameter d_p.
    pub particle_diameter: f32,
    /// The depth camera.
    pub capture: CaptureParams,
    /// #D.
    pub layers: usize,
    /// λ in world units.
    pub lambda: f32,
    /// Analysis parameters.
    pub params: AnalysisParams,
    /// Analysis scales.
    pub scales: SceneScales,
    /// Whether diffuse materials are wanted.
    pub diffuse_enabled: bool,
    /// The `[diffuse]` controls.
    pub diffuse: DiffuseDef,
    /// Outputs.
    pub output: OutputDef,
    /// `[render]`: shaded frames while running (`spindrift_render::config`).
    pub render: spindrift_render::RenderSection,
}

/// Loads `SCENE` (a path to a TOML file, or a preset name), applies `--set` overrides and
/// validates it.
pub fn load(scene: &str, sets: &[String]) -> Result<Scene> {
    let (text, default_name) = if Path::new(scene).is_file() {
        let t = std::fs::read_to_string(scene)
            .with_context(|| format!("cannot read scene file {scene}"))?;
        let stem = Path::new(scene)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        (t, stem)
    } else if let Ok(t) = preset(scene) {
        (t.to_string(), scene.to_string())
    } else if scene.ends_with(".toml") || scene.contains('/') {
        bail!("scene file {scene} not found");
    } else {
        return Err(preset(scene).unwrap_err());
    };
    let mut table: toml::Table = toml::from_str(&text).map_err(|e| {
        let line = e
            .span()
            .map(|sp| text[..sp.start.min(text.len())].lines().count().max(1))
            .unwrap_or(0);
        let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
        anyhow!("{scene}: invalid TOML at line {line}: {msg}")
    })?;
    for s in sets {
        apply_set(&mut table, s)?;
    }
    from_table(table, &default_name).with_context(|| format!("scene {scene}"))
}

/// Applies one `section.key=VALUE` override to the raw table.
pub fn apply_set(table: &mut toml::Table, s: &str) -> Result<()> {
    let (path, value) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--set expects section.key=VALUE, got `{s}`"))?;
    let path = path.trim();
    let value = value.trim();
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
        Err(_) => toml::Value::String(value.trim_matches('"').into()),
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        bail!("--set {path}: empty key segment");
    }
    let mut cur: &mut toml::Value = table
        .entry(parts[0].to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if parts.len() == 1 {
        *cur = parsed;
        return Ok(());
    }
    for (n, part) in parts[1..].iter().enumerate() {
        let last = n + 2 == parts.len();
        let here = parts[..n + 1].join(".");
        cur = match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), parsed);
                    return Ok(());
                }
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let i: usize = part.parse().map_err(|_| {
                    anyhow!("--set {path}: `{here}` is an array; index it with a number")
                })?;
                let len = a.len();
                let slot = a
                    .get_mut(i)
                    .ok_or_else(|| anyhow!("--set {path}: `{here}` has {len} entries"))?;
                if last {
                    *slot = parsed;
                    return Ok(());
                }
                slot
            }
            _ => bail!("--set {path}: `{here}` is not a table"),
        };
    }
    Ok(())
}

/// The `domain.open` list (`x-`, `x+`, `y-`, `y+`, `z-`, `z+`) as the solver's flags, in
/// that order; `run` and `enhance` both read it here.
pub fn open_sides<S: AsRef<str>>(sides: &[S]) -> Result<[bool; 6]> {
    let mut open = [false; 6];
    for (i, s) in sides.iter().enumerate() {
        let s = s.as_ref();
        let k = ["x-", "x+", "y-", "y+", "z-", "z+"]
            .iter()
            .position(|n| *n == s)
            .ok_or_else(|| {
                key_err(
                    &format!("domain.open[{i}]"),
                    format!("`{s}` is not a side (x-, x+, y-, y+, z-, z+)"),
                )
            })?;
        open[k] = true;
    }
    Ok(open)
}

fn key_err(key: &str, msg: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("{key}: {msg}")
}

fn positive(key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(key_err(
            key,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

fn finite3(key: &str, v: [f64; 3]) -> Result<[f32; 3]> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(key_err(
                &format!("{key}[{i}]"),
                format!("must be finite, got {x}"),
            ));
        }
    }
    Ok(v.map(|x| x as f32))
}

/// A box `[min, max]` that must lie in the domain and have positive extent.
fn box_in_domain(key: &str, min: [f64; 3], max: [f64; 3], size: [f64; 3]) -> Result<()> {
    finite3(&format!("{key}.min"), min)?;
    finite3(&format!("{key}.max"), max)?;
    let tol = 1e-6 * size.iter().cloned().fold(0.0, f64::max);
    for a in 0..3 {
        if max[a] <= min[a] {
            bail!(
                "{key}.max[{a}] = {} must exceed {key}.min[{a}] = {}",
                max[a],
                min[a]
            );
        }
        if min[a] < -tol || min[a] > size[a] + tol {
            bail!(
                "{key}.min[{a}] = {} is outside the domain (0 ..= {})",
                min[a],
                size[a]
            );
        }
        if max[a] > size[a] + tol || max[a] < -tol {
            bail!(
                "{key}.max[{a}] = {} is outside the domain (0 ..= {})",
                max[a],
                size[a]
            );
        }
    }
    Ok(())
}

fn from_table(table: toml::Table, default_name: &str) -> Result<Scene> {
    let f: SceneFile =
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let path = e.path().to_string();
            // toml's messages end with "in `table`" on a line of their own: the path says it.
            let inner = e.into_inner().to_string();
            let inner = inner
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("in `"))
                .collect::<Vec<_>>()
                .join(" ");
            if path == "." || path.is_empty() {
                anyhow!("{inner}")
            } else {
                anyhow!("{path}: {inner}")
            }
        })?;
    // Domain.
    let size = f.domain.size;
    for (a, &s) in size.iter().enumerate() {
        positive(&format!("domain.size[{a}]"), s)?;
    }
    let mut cells = [0u32; 3];
    for (a, &n) in f.domain.cells.iter().enumerate() {
        if !(1..=4096).contains(&n) {
            bail!("domain.cells[{a}] = {n}: must be an integer from 1 to 4096");
        }
        cells[a] = n as u32;
    }
    let dx = size[0] / cells[0] as f64;
    for a in 1..3 {
        let d = size[a] / cells[a] as f64;
        if ((d - dx) / dx).abs() > 1e-6 {
            bail!(
                "domain.cells: cells must be cubic, but domain.size[0]/domain.cells[0] = {dx} and domain.size[{a}]/domain.cells[{a}] = {d}"
            );
        }
    }
    let total = cells.iter().map(|&c| c as u64).product::<u64>();
    if total > 1 << 28 {
        bail!("domain.cells: {total} cells is more than this tool allows (2^28)");
    }
    let open = open_sides(&f.domain.open)?;
    let gravity = finite3(
        "domain.gravity",
        f.domain.gravity.unwrap_or([0.0, -9.81, 0.0]),
    )?;
    // Time.
    if !(1..=1_000_000).contains(&f.time.frames) {
        bail!("time.frames = {}: must be from 1 to 1000000", f.time.frames);
    }
    let fps = positive("time.fps", f.time.fps)?;
    let max_dt = positive("time.max_dt", f.time.max_dt.unwrap_or(0.5 / fps))?;
    let cfl = positive("time.cfl", f.time.cfl.unwrap_or(1.0))?;
    if cfl > 10.0 {
        bail!("time.cfl = {cfl}: at most 10");
    }
    // Particles.
    let per_axis = match f.particles.per_cell {
        1 => 1,
        8 => 2,
        27 => 3,
        64 => 4,
        n => bail!("particles.per_cell = {n}: must be 1, 8, 27 or 64 (n³ per cell)"),
    };
    if !(0..=u32::MAX as i64).contains(&f.particles.seed) {
        bail!(
            "particles.seed = {}: must be from 0 to 2^32 − 1",
            f.particles.seed
        );
    }
    if !(0.0..=1.0).contains(&f.particles.jitter) {
        bail!(
            "particles.jitter = {}: must be in 0..=1",
            f.particles.jitter
        );
    }
    // d_p defaults to the diameter of the sphere with a particle's share of its cell's
    // volume, (6/π · dx³/n)^(1/3): 0.62·dx at 8 per cell. Spheres that small still
    // overlap their neighbours (spacing dx/2), so the captured surface has no holes; with
    // d_p = dx/3 the depth buffer showed the layer below through every gap, and that
    // sampling noise read as "detail" everywhere on still water.
    let default_dp = (6.0 / std::f64::consts::PI * dx * dx * dx / (per_axis as f64).powi(3)).cbrt();
    let dp = positive(
        "particles.diameter",
        f.particles.diameter.unwrap_or(default_dp),
    )?;
    // FLIP.
    if !(0.0..=1.0).contains(&f.flip.blend) {
        bail!("flip.blend = {}: must be in 0..=1", f.flip.blend);
    }
    let preconditioner = Preconditioner::parse(&f.flip.preconditioner).ok_or_else(|| {
        key_err(
            "flip.preconditioner",
            format!(
                "`{}`: use mic0, block-mic0, jacobi or none",
                f.flip.preconditioner
            ),
        )
    })?;
    let tol = f.flip.pressure_tol;
    if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
        bail!("flip.pressure_tol = {tol}: must be in (0, 1)");
    }
    if !(1..=1_000_000).contains(&f.flip.max_iterations) {
        bail!(
            "flip.max_iterations = {}: must be from 1 to 1000000",
            f.flip.max_iterations
        );
    }
    if !(0..=64).contains(&f.flip.extrapolation_layers) {
        bail!(
            "flip.extrapolation_layers = {}: must be from 0 to 64",
            f.flip.extrapolation_layers
        );
    }
    let grid = MacGrid {
        nx: cells[0],
        ny: cells[1],
        nz: cells[2],
        dx: dx as f32,
    };
    let flip = FlipConfig {
        grid,
        gravity,
        blend: f.flip.blend as f32,
        blend_step: spindrift_cpu::flip::blend_step_for(dx as f32, gravity),
        cfl: cfl as f32,
        max_dt: max_dt as f32,
        particles_per_axis: per_axis,
        jitter: f.particles.jitter as f32,
        seed: f.particles.seed as u32,
        open,
        pressure: PressureConfig {
            preconditioner,
            tolerance: tol,
            max_iterations: f.flip.max_iterations as u32,
            separating: f.flip.separating,
        },
        extrapolation_layers: f.flip.extrapolation_layers as u32,
        mean_velocity_advection: true,
    };
    flip.validate().map_err(|e| anyhow!("{e}"))?;
    // Fluid.
    let mut fluid = Vec::new();
    if let Some(c) = &f.column {
        let depth = c.depth.unwrap_or(size[2]);
        positive("column.width", c.width)?;
        positive("column.height", c.height)?;
        positive("column.depth", depth)?;
        box_in_domain("column", [0.0; 3], [c.width, c.height, depth], size)?;
        fluid.push(FluidBox {
            min: [0.0; 3],
            max: [c.width as f32, c.height as f32, depth as f32],
            velocity: [0.0; 3],
        });
    }
    for (i, b) in f.fluid.iter().enumerate() {
        let key = format!("fluid[{i}]");
        box_in_domain(&key, b.min, b.max, size)?;
        fluid.push(FluidBox {
            min: b.min.map(|v| v as f32),
            max: b.max.map(|v| v as f32),
            velocity: finite3(&format!("{key}.velocity"), b.velocity)?,
        });
    }
    // Emitters.
    let mut emitters = Vec::new();
    for (i, e) in f.emitter.iter().enumerate() {
        let key = format!("emitter[{i}]");
        box_in_domain(&key, e.min, e.max, size)?;
        // Some cell centre (i + ½)·dx must lie in [min, max) on every axis.
        let covers = (0..3).all(|a| {
            let i = (e.min[a] / dx - 0.5).ceil().max(0.0);
            i < cells[a] as f64 && (i + 0.5) * dx < e.max[a]
        });
        if !covers {
            bail!("{key}: the box covers no cell centre; make it at least one cell (dx = {dx}) wide on each axis");
        }
        let end = e.end.unwrap_or(f64::INFINITY);
        if e.start.is_nan() || end.is_nan() || end < e.start {
            bail!(
                "{key}.end = {end} must not precede {key}.start = {}",
                e.start
            );
        }
        emitters.push(Emitter {
            min: e.min.map(|v| v as f32),
            max: e.max.map(|v| v as f32),
            velocity: finite3(&format!("{key}.velocity"), e.velocity)?,
            start: e.start as f32,
            end: end as f32,
        });
    }
    // Solids.
    let mut solids = Vec::new();
    for (i, s) in f.solid.iter().enumerate() {
        let key = format!("solid[{i}]");
        solids.push(match s {
            SolidDef::Box { min, max } => {
                let (mn, mx) = (
                    finite3(&format!("{key}.min"), *min)?,
                    finite3(&format!("{key}.max"), *max)?,
                );
                for a in 0..3 {
                    if mx[a] <= mn[a] {
                        bail!(
                            "{key}.max[{a}] = {} must exceed {key}.min[{a}] = {}",
                            mx[a],
                            mn[a]
                        );
                    }
                }
                Solid::Box { min: mn, max: mx }
            }
            SolidDef::Sphere {
                center,
                radius,
                amplitude,
                period,
                phase,
            } => Solid::Sphere(SphereMotion {
                centre: finite3(&format!("{key}.center"), *center)?,
                radius: positive(&format!("{key}.radius"), *radius)? as f32,
                amplitude: finite3(&format!("{key}.amplitude"), *amplitude)?,
                period: positive(&format!("{key}.period"), *period)? as f32,
                phase: if phase.is_finite() {
                    *phase as f32
                } else {
                    bail!("{key}.phase must be finite")
                },
            }),
            SolidDef::Terrain { heights } => {
                let nz = heights.len();
                let nx = heights.first().map_or(0, |r| r.len());
                if nz < 2 || nx < 2 {
                    bail!("{key}.heights: need at least 2 rows of at least 2 samples");
                }
                let mut h = Vec::with_capacity(nx * nz);
                for (k, row) in heights.iter().enumerate() {
                    if row.len() != nx {
                        bail!(
                            "{key}.heights[{k}]: {} samples, the first row has {nx}",
                            row.len()
                        );
                    }
                    for (j, &v) in row.iter().enumerate() {
                        if !v.is_finite() {
                            bail!("{key}.heights[{k}][{j}] must be finite");
                        }
                        h.push(v as f32);
                    }
                }
                Solid::Terrain(HeightField {
                    nx: nx as u32,
                    nz: nz as u32,
                    heights: h,
                })
            }
        });
    }
    for s in &solids {
        s.validate().map_err(|e| anyhow!("solid: {e}"))?;
    }
    // Capture.
    // Three pixels per cell, as Table 1's depth buffers (288×144 for 96×48 cells).
    let pixel = positive(
        "capture.pixel_size",
        f.capture.pixel_size.unwrap_or(dx / 3.0),
    )?;
    let kr = positive("capture.kernel_radius", f.capture.kernel_radius)?;
    let capture = CaptureParams::new(
        size[0] as f32,
        size[2] as f32,
        size[1] as f32,
        dp as f32,
        pixel as f32,
        (kr * dp) as f32,
    )
    .map_err(|e| key_err("capture.pixel_size", e))?;
    if capture.dims().len() > 1 << 24 {
        bail!(
            "capture.pixel_size = {pixel}: {} pixels is too many",
            capture.dims().len()
        );
    }
    // Analysis.
    let mut params = AnalysisParams::default();
    let mut layers = 1usize;
    let mut lambda = 3.0f64;
    let mut v_ref = None;
    for (k, v) in &f.analysis {
        let key = format!("analysis.{k}");
        let num = || -> Result<f64> {
            v.as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .ok_or_else(|| key_err(&key, format!("expected a number, got {v}")))
        };
        match k.as_str() {
            "layers" => {
                let n = v
                    .as_integer()
                    .ok_or_else(|| key_err(&key, format!("expected an integer, got {v}")))?;
                if !(1..=MAX_LAYERS as i64).contains(&n) {
                    bail!("{key} = {n}: must be from 1 to {MAX_LAYERS}");
                }
                layers = n as usize;
            }
            "lambda" => {
                lambda = num()?;
                if !(lambda.is_finite() && lambda >= 0.0) {
                    bail!("{key} = {lambda}: must be a finite number ≥ 0 (particle diameters)");
                }
            }
            "v_ref" => v_ref = Some(positive(&key, num()?)?),
            _ => {
                let s = match v {
                    toml::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                match params.set(k, &s) {
                    Ok(()) => {}
                    Err(SetError::UnknownKey) => bail!(
                        "{key}: unknown key (known: layers, lambda, v_ref, {})",
                        AnalysisParams::KEYS.join(", ")
                    ),
                    Err(SetError::BadValue) => return Err(crate::limits::bad_value(&key, k, &s)),
                }
            }
        }
    }
    let mut scales = SceneScales::new(dp as f32, pixel as f32, size[1] as f32)
        .with_scene_width(size[0].max(size[2]) as f32);
    scales.lambda = (lambda * dp) as f32;
    if let Some(v) = v_ref {
        scales.v_ref = v as f32;
    }
    scales.validate().map_err(|e| anyhow!("analysis: {e}"))?;
    if f.output.ply_every == 0 {
        bail!("output.ply_every must be at least 1");
    }
    crate::render::check(&f.render)?;
    if f.render.enabled && !f.output.ply {
        bail!("render.enabled = true needs output.ply = true: run renders the fluid and diffuse files it wrote, after the simulation");
    }
    Ok(Scene {
        name: f.name.unwrap_or_else(|| default_name.to_string()),
        flip,
        solids,
        emitters,
        fluid,
        frames: f.time.frames as u32,
        fps,
        particle_diameter: dp as f32,
        capture,
        layers,
        lambda: (lambda * dp) as f32,
        params,
        scales,
        diffuse_enabled: f.diffuse.enabled,
        diffuse: f.diffuse.clone(),
        output: f.output,
        render: f.render,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_at_the_papers_sizes() {
        for (name, _) in PRESETS {
            let s = load(name, &[]).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert_eq!(s.name, name);
            assert!(s.frames > 0);
        }
        let d = load("dam-break", &[]).unwrap();
        assert_eq!(d.flip.grid.cells(), [96, 64, 48]);
        // Open at the top only (x-, x+, y-, y+, z-, z+): the wall jets leave, nothing else.
        assert_eq!(d.flip.open, [false, false, false, true, false, false]);
        assert_eq!((d.capture.width, d.capture.height), (288, 144));
        assert_eq!(d.layers, 4);
        let w = load("waterfall", &[]).unwrap();
        assert_eq!((w.capture.width, w.capture.height), (192, 192));
        assert_eq!(w.layers, 1);
        let p = load("pouring", &[]).unwrap();
        assert_eq!((p.capture.width, p.capture.height), (288, 192));
    }

    #[test]
    fn set_overrides_nested_keys() {
        let s = load(
            "dam-break",
            &[
                "column.width=0.25".into(),
                "analysis.eps=0.02".into(),
                "flip.preconditioner=jacobi".into(),
                "domain.cells=[24, 16, 12]".into(),
            ],
        )
        .unwrap();
        assert_eq!(s.fluid[0].max[0], 0.25);
        assert_eq!(s.params.eps, 0.02);
        assert_eq!(s.flip.pressure.preconditioner, Preconditioner::Jacobi);
        assert_eq!(s.flip.grid.cells(), [24, 16, 12]);
    }
}
