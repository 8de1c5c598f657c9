//! The raw table of a scene file, after `--set`, as a validated [`Scene`]: every section
//! deserialised (unknown keys refused), then every value checked; each error names its key.

use super::keys::{box_in_domain, finite3, key_err, must_exceed, open_sides, positive};
use super::sections::{SceneFile, SolidDef};
use super::Scene;
use crate::Error;
use spindrift_core::capture::CaptureParams;
use spindrift_core::flip::{MacGrid, SphereMotion};
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::params::SetError;
use spindrift_core::{AnalysisParams, SceneScales};
use spindrift_cpu::flip::{
    Emitter, FlipConfig, FluidBox, HeightField, Preconditioner, PressureConfig, Solid,
};

/// Checks a scene's `[render]` section (the scene loader and `enhance --set render.*`).
pub fn check_render(sec: &spindrift_render::RenderSection) -> Result<(), Error> {
    sec.validate().map_err(Error::Render)
}

/// The raw table (after `--set`) as a validated [`Scene`]; `default_name` names it when
/// the file does not.
pub(super) fn from_table(table: toml::Table, default_name: &str) -> Result<Scene, Error> {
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
            Error::Schema {
                key: (path != "." && !path.is_empty()).then_some(path),
                message: inner,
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
            return Err(Error::key_value(
                format!("domain.cells[{a}]"),
                n,
                "must be an integer from 1 to 4096",
            ));
        }
        cells[a] = n as u32;
    }
    let dx = size[0] / cells[0] as f64;
    for a in 1..3 {
        let d = size[a] / cells[a] as f64;
        if ((d - dx) / dx).abs() > 1e-6 {
            return Err(key_err(
                "domain.cells",
                format!("cells must be cubic, but domain.size[0]/domain.cells[0] = {dx} and domain.size[{a}]/domain.cells[{a}] = {d}"),
            ));
        }
    }
    let total = cells.iter().map(|&c| c as u64).product::<u64>();
    if total > 1 << 28 {
        return Err(Error::Limit {
            what: "domain.cells".into(),
            reason: format!("{total} cells is more than this tool allows (2^28)"),
        });
    }
    let open = open_sides(&f.domain.open)?;
    let gravity = finite3(
        "domain.gravity",
        f.domain.gravity.unwrap_or([0.0, -9.81, 0.0]),
    )?;
    // Time.
    if !(1..=1_000_000).contains(&f.time.frames) {
        return Err(Error::key_value(
            "time.frames",
            f.time.frames,
            "must be from 1 to 1000000",
        ));
    }
    let fps = positive("time.fps", f.time.fps)?;
    let max_dt = positive("time.max_dt", f.time.max_dt.unwrap_or(0.5 / fps))?;
    let cfl = positive("time.cfl", f.time.cfl.unwrap_or(1.0))?;
    if cfl > 10.0 {
        return Err(Error::key_value("time.cfl", cfl, "at most 10"));
    }
    // Particles.
    let per_axis = match f.particles.per_cell {
        1 => 1,
        8 => 2,
        27 => 3,
        64 => 4,
        n => {
            return Err(Error::key_value(
                "particles.per_cell",
                n,
                "must be 1, 8, 27 or 64 (n³ per cell)",
            ))
        }
    };
    if !(0..=u32::MAX as i64).contains(&f.particles.seed) {
        return Err(Error::key_value(
            "particles.seed",
            f.particles.seed,
            "must be from 0 to 2^32 − 1",
        ));
    }
    if !(0.0..=1.0).contains(&f.particles.jitter) {
        return Err(Error::key_value(
            "particles.jitter",
            f.particles.jitter,
            "must be in 0..=1",
        ));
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
        return Err(Error::key_value(
            "flip.blend",
            f.flip.blend,
            "must be in 0..=1",
        ));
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
        return Err(Error::key_value(
            "flip.pressure_tol",
            tol,
            "must be in (0, 1)",
        ));
    }
    if !(1..=1_000_000).contains(&f.flip.max_iterations) {
        return Err(Error::key_value(
            "flip.max_iterations",
            f.flip.max_iterations,
            "must be from 1 to 1000000",
        ));
    }
    if !(0..=64).contains(&f.flip.extrapolation_layers) {
        return Err(Error::key_value(
            "flip.extrapolation_layers",
            f.flip.extrapolation_layers,
            "must be from 0 to 64",
        ));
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
    flip.validate()?;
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
            return Err(key_err(
                &key,
                format!("the box covers no cell centre; make it at least one cell (dx = {dx}) wide on each axis"),
            ));
        }
        let end = e.end.unwrap_or(f64::INFINITY);
        if e.start.is_nan() || end.is_nan() || end < e.start {
            return Err(Error::KeyOrder {
                key: format!("{key}.end"),
                value: end.to_string(),
                relation: "not precede",
                other: format!("{key}.start"),
                other_value: e.start.to_string(),
            });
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
                        return Err(must_exceed(&key, a, mx[a], mn[a]));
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
                    return Err(Error::must(format!("{key}.phase"), "be finite"));
                },
            }),
            SolidDef::Terrain { heights } => {
                let nz = heights.len();
                let nx = heights.first().map_or(0, |r| r.len());
                if nz < 2 || nx < 2 {
                    return Err(key_err(
                        &format!("{key}.heights"),
                        "need at least 2 rows of at least 2 samples",
                    ));
                }
                let mut h = Vec::with_capacity(nx * nz);
                for (k, row) in heights.iter().enumerate() {
                    if row.len() != nx {
                        return Err(key_err(
                            &format!("{key}.heights[{k}]"),
                            format!("{} samples, the first row has {nx}", row.len()),
                        ));
                    }
                    for (j, &v) in row.iter().enumerate() {
                        if !v.is_finite() {
                            return Err(Error::must(
                                format!("{key}.heights[{k}][{j}]"),
                                "be finite",
                            ));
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
        s.validate().map_err(Error::Solid)?;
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
    .map_err(|e| Error::Core(e).within("capture.pixel_size"))?;
    if capture.dims().len() > 1 << 24 {
        return Err(Error::key_value(
            "capture.pixel_size",
            pixel,
            format!("{} pixels is too many", capture.dims().len()),
        ));
    }
    // Analysis.
    let ak = analysis_keys(&f.analysis)?;
    let (params, layers, lambda, v_ref) = (
        ak.params,
        ak.layers.unwrap_or(1),
        ak.lambda.unwrap_or(3.0),
        ak.v_ref,
    );
    let mut scales = SceneScales::new(dp as f32, pixel as f32, size[1] as f32)
        .with_scene_width(size[0].max(size[2]) as f32);
    scales.lambda = (lambda * dp) as f32;
    if let Some(v) = v_ref {
        scales.v_ref = v as f32;
    }
    scales
        .validate()
        .map_err(|e| Error::Core(e).within("analysis"))?;
    if f.output.ply_every == 0 {
        return Err(Error::must("output.ply_every", "be at least 1"));
    }
    check_render(&f.render)?;
    if f.render.enabled && !f.output.ply {
        return Err(Error::Conflict("render.enabled = true needs output.ply = true: run renders the fluid and diffuse files it wrote, after the simulation".into()));
    }
    if f.render.enabled && !f.output.fluid_ply {
        return Err(Error::Conflict("render.enabled = true needs output.fluid_ply = true: run renders the fluid and diffuse files it wrote, after the simulation".into()));
    }
    if f.render.enabled && f.output.up.is_z() {
        return Err(Error::Conflict("render.enabled = true needs output.up = \"y\": the renderer reads the files run wrote in the simulation's y-up axes".into()));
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
        params,
        scales,
        diffuse_enabled: f.diffuse.enabled,
        diffuse: f.diffuse.clone(),
        output: f.output,
        render: f.render,
    })
}

/// The `[analysis]` keys of a scene file, or of `enhance --set analysis.*`: `layers`,
/// `lambda` (particle diameters), `v_ref` and the keys of [`AnalysisParams`] (`…KEYS`). The
/// one reader of them, so the scene and `enhance` accept and refuse the same values.
#[derive(Clone, Debug, Default)]
pub struct AnalysisKeys {
    /// The parameters, from their defaults with the table's keys applied.
    pub params: AnalysisParams,
    /// `layers` (#D), when given.
    pub layers: Option<usize>,
    /// `lambda` in particle diameters, when given.
    pub lambda: Option<f64>,
    /// `v_ref`, when given.
    pub v_ref: Option<f64>,
}

/// Reads the `[analysis]` table (see [`AnalysisKeys`]); an unknown key or a bad value is an
/// error naming `analysis.KEY`.
pub fn analysis_keys(table: &toml::Table) -> Result<AnalysisKeys, Error> {
    let mut out = AnalysisKeys::default();
    for (k, v) in table {
        let key = format!("analysis.{k}");
        let num = || -> Result<f64, Error> {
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
                    return Err(Error::key_value(
                        &key,
                        n,
                        format!("must be from 1 to {MAX_LAYERS}"),
                    ));
                }
                out.layers = Some(n as usize);
            }
            "lambda" => {
                let lambda = num()?;
                out.lambda = Some(lambda);
                if !(lambda.is_finite() && lambda >= 0.0) {
                    return Err(Error::key_value(
                        &key,
                        lambda,
                        "must be a finite number ≥ 0 (particle diameters)",
                    ));
                }
            }
            "v_ref" => out.v_ref = Some(positive(&key, num()?)?),
            _ => {
                let s = match v {
                    toml::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                match out.params.set(k, &s) {
                    Ok(()) => {}
                    Err(SetError::UnknownKey) => {
                        return Err(key_err(
                            &key,
                            format!(
                                "unknown key (known: layers, lambda, v_ref, {})",
                                AnalysisParams::KEYS.join(", ")
                            ),
                        ))
                    }
                    Err(SetError::BadValue) => return Err(crate::limits::bad_value(&key, k, &s)),
                }
            }
        }
    }
    Ok(out)
}
