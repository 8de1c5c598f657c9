//! Scene files (TOML) and the presets of docs/DESIGN.md §5.
//!
//! A scene is parsed into a [`toml::Table`], `--set section.key=VALUE` overrides are
//! applied to that table (VALUE in TOML syntax; a bare word that is not TOML is taken as a
//! string; `fluid.0.max` indexes an array of tables), then it is deserialised with unknown
//! keys rejected and validated. Every error names the key (`domain.cells[1]`, …).
//!
//! Keys (lengths in metres, times in seconds; defaults in brackets):
//! * `name`, `description` — free text.
//! * `[domain]` `size` = \[Lx, Ly, Lz\], `cells` = \[nx, ny, nz\] (cubic: Lx/nx = Ly/ny =
//!   Lz/nz within 1e-6 relative), `open` = sides fluid may leave through, from
//!   `"x-" "x+" "y-" "y+" "z-" "z+"` \[none\], `gravity` \[\[0, −9.81, 0\]\].
//! * `[time]` `frames`, `fps`, `max_dt` \[1/(2·fps)\], `cfl` \[1\].
//! * `[particles]` `per_cell` (1, 8, 27 or 64) \[8\], `seed` \[1\], `jitter` (0..1) \[1\],
//!   `diameter` d_p \[(6/π·dx³/per_cell)^(1/3), the volume-equivalent sphere: 0.62·dx\].
//! * `[flip]` `blend` (a of eq. 3) \[0.95\], `preconditioner` (`mic0`, `block-mic0`,
//!   `jacobi`, `none`) \[mic0\], `pressure_tol` \[1e-6\], `max_iterations` \[1000\],
//!   `extrapolation_layers` \[0 = auto\], `separating` \[true: walls push, never pull\].
//! * `[column]` `width`, `height`, `depth` \[Lz\]: the dam-break column against the x = 0
//!   wall (a fluid box from the origin).
//! * `[[fluid]]` `min`, `max`, `velocity` \[0\].
//! * `[[emitter]]` `min`, `max`, `velocity`, `start` \[0\], `end` \[for ever\].
//! * `[[solid]]` `type = "box"` with `min`, `max`; `type = "sphere"` with `center`,
//!   `radius`, `amplitude` \[0\], `period` \[1\], `phase` \[0\] (`c(t) = center +
//!   amplitude·sin(2πt/period + phase)`); `type = "terrain"` with `heights`, rows along z of
//!   samples along x spanning the floor corner to corner.
//! * `[capture]` `pixel_size` \[dx/3: three pixels per cell, as Table 1\], `kernel_radius` in
//!   d_p \[2\].
//! * `[analysis]` `layers` (#D, 1..8) \[1\], `lambda` (λ in d_p) \[3\], `v_ref` (m/s)
//!   \[√(g·d_p)\], and any analysis parameter by the paper's name (`eps`, `r`, `mu`,
//!   `alpha1`, `alpha2`, `omega1`, `omega2`, `solver`, …: `AnalysisParams::KEYS`).
//! * `[diffuse]` `enabled` \[true\].
//! * `[output]` `ply` \[true\], `fluid_ply` \[true; false: whitewater only\], `up` \["y";
//!   "z" for Blender\], `ply_every` \[1\], `heatmap_every` \[30, 0 = never\],
//!   `heatmap_frames` \[\[\]\].
//! * `[render]` `enabled` \[false\], `eye`, `target`, `fov`, `width`, `height`, `mesh`,
//!   `pov`, `movie`, `every`, `[render.look]` (`spindrift_render::config`).
//!
//! The stages: [`presets`] (the compiled-in TOML), `keys` (`--set` on the raw table,
//! `domain.open`, the key checks), `sections` (the serde form of each section, with
//! [`DiffuseDef`] and [`OutputDef`]) and `validate` (the table to a [`Scene`]).

mod keys;
pub mod presets;
mod sections;
mod validate;

pub use keys::{apply_set, open_sides};
pub use presets::{preset, PRESETS};
pub use sections::{DiffuseDef, OutputDef, Up};
pub use validate::{analysis_keys, check_render, AnalysisKeys};

use crate::Error;
use spindrift_core::capture::CaptureParams;
use spindrift_core::{AnalysisParams, SceneScales};
use spindrift_cpu::flip::{Emitter, FlipConfig, FluidBox, Solid};
use std::path::Path;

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
pub fn load(scene: &str, sets: &[String]) -> Result<Scene, Error> {
    let (text, default_name) = if Path::new(scene).is_file() {
        let t = std::fs::read_to_string(scene).map_err(|e| Error::Io {
            action: "cannot read scene file",
            path: scene.into(),
            source: e,
        })?;
        let stem = Path::new(scene)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        (t, stem)
    } else if let Ok(t) = preset(scene) {
        (t.to_string(), scene.to_string())
    } else if scene.ends_with(".toml") || scene.contains('/') {
        return Err(Error::SceneNotFound {
            path: scene.to_string(),
        });
    } else {
        return Err(preset(scene).unwrap_err());
    };
    parse(&text, scene, &default_name, sets)
}

/// A scene from TOML text (a preset's, or one an engine builds), `--set` overrides
/// applied, validated; `name` names it in errors and is its `name` unless the text gives
/// one.
pub fn from_toml(text: &str, name: &str, sets: &[String]) -> Result<Scene, Error> {
    parse(text, name, name, sets)
}

fn parse(text: &str, scene: &str, default_name: &str, sets: &[String]) -> Result<Scene, Error> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|sp| text[..sp.start.min(text.len())].lines().count().max(1))
            .unwrap_or(0);
        let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
        Error::Toml {
            scene: scene.to_string(),
            line,
            message: msg,
        }
    })?;
    for s in sets {
        apply_set(&mut table, s)?;
    }
    validate::from_table(table, default_name).map_err(|e| Error::Scene {
        scene: scene.to_string(),
        source: Box::new(e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_cpu::flip::Preconditioner;

    #[test]
    fn presets_parse_at_the_papers_sizes() {
        for (name, _) in PRESETS {
            let s = load(name, &[]).unwrap_or_else(|e| panic!("{name}: {}", e.one_line()));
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
