//! The settings `enhance --set section.key=VALUE` can change ([`Settings`]), read with the
//! scene reader's parsers where the keys are the scene file's, each error naming its key.

use crate::scene::{analysis_keys, apply_set, check_render, open_sides, DiffuseDef, OutputDef};
use crate::Error;
use glam::Vec3;
use spindrift_core::AnalysisParams;

/// `analysis.layers` unless `--set` changes it: four, as the dam break and pouring presets
/// (paper Table 1). A sequence from elsewhere may hold plunging jets, and their bubbles are
/// seeded in the layers below the surface: one layer made 852 bubbles where `run`'s four
/// made 18,439 on the same dam break.
pub const DEFAULT_LAYERS: usize = 4;

/// The settings of an enhance run (`--set section.key=VALUE`, [`Settings::from_sets`]).
#[derive(Clone, Debug)]
pub struct Settings {
    /// `analysis.*`: the analysis parameters.
    pub params: AnalysisParams,
    /// `analysis.layers` ([`DEFAULT_LAYERS`]).
    pub layers: usize,
    /// `analysis.lambda`, in particle diameters (3).
    pub lambda_dp: f32,
    /// `analysis.v_ref`, when set.
    pub v_ref: Option<f32>,
    /// `capture.kernel_radius`, in particle diameters (2).
    pub kernel_radius_dp: f32,
    /// `diffuse.*`.
    pub diffuse: DiffuseDef,
    /// `diffuse.bulk_count`, when set (else estimated from the first non-empty frame).
    pub bulk_count: Option<f32>,
    /// `output.*`.
    pub output: OutputDef,
    /// `domain.gravity`.
    pub gravity: Vec3,
    /// `domain.open`: sides diffuse particles leave through (run's open sides).
    pub open: [bool; 6],
    /// `render.*`: shaded frames of the output over the input particles, after the run.
    pub render: spindrift_render::RenderSection,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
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
        }
    }
}

impl Settings {
    /// The defaults with the `section.key=VALUE` overrides `sets` applied: `analysis.*`,
    /// `capture.kernel_radius`, `diffuse.*` plus `diffuse.bulk_count`, `output.*`,
    /// `domain.gravity`, `domain.open` and `render.*`.
    pub fn from_sets(sets: &[String]) -> Result<Self, Error> {
        let mut table = toml::Table::new();
        for s in sets {
            apply_set(&mut table, s)?;
        }
        let mut st = Settings::default();
        for (section, v) in table {
            let toml::Value::Table(t) = v else {
                return Err(Error::SetPath {
                    path: section,
                    reason: "expected section.key=VALUE".into(),
                });
            };
            match section.as_str() {
                "analysis" => st.analysis(&t)?,
                "capture" => st.capture(t)?,
                "diffuse" => {
                    let mut t = t;
                    if let Some(v) = t.remove("bulk_count") {
                        let b = num("diffuse.bulk_count", &v)?;
                        if !(b.is_finite() && b > 0.0) {
                            return Err(Error::key_value(
                                "diffuse.bulk_count",
                                b,
                                "must be positive",
                            ));
                        }
                        st.bulk_count = Some(b as f32);
                    }
                    st.diffuse = deserialize("diffuse", t)?;
                }
                "output" => st.output = deserialize("output", t)?,
                "render" => {
                    st.render = deserialize("render", t)?;
                    check_render(&st.render)?;
                }
                "domain" => st.domain(t)?,
                other => {
                    return Err(Error::SetPath {
                        path: format!("{other}.…"),
                        reason:
                            "unknown section (analysis, capture, diffuse, output, domain, render)"
                                .into(),
                    })
                }
            }
        }
        if st.output.ply_every == 0 {
            return Err(Error::must("output.ply_every", "be at least 1"));
        }
        if st.render.enabled && !st.output.ply {
            return Err(Error::Conflict("render.enabled = true needs output.ply = true: enhance renders the diffuse files it wrote over the input particles, after the run".into()));
        }
        if st.render.enabled && st.output.up.is_z() {
            return Err(Error::Conflict("render.enabled = true needs output.up = \"y\": enhance renders the diffuse files it wrote over the input particles, in their axes".into()));
        }
        Ok(st)
    }

    fn analysis(&mut self, t: &toml::Table) -> Result<(), Error> {
        // The scene reader's own parser: the same keys, values and messages.
        let ak = analysis_keys(t)?;
        self.params = ak.params;
        if let Some(n) = ak.layers {
            self.layers = n;
        }
        if let Some(l) = ak.lambda {
            self.lambda_dp = l as f32;
        }
        if let Some(r) = ak.v_ref {
            self.v_ref = Some(r as f32);
        }
        Ok(())
    }

    fn capture(&mut self, t: toml::Table) -> Result<(), Error> {
        for (k, v) in t {
            let key = format!("capture.{k}");
            match k.as_str() {
                "kernel_radius" => {
                    let r = num(&key, &v)?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(Error::key_value(
                            key,
                            r,
                            "must be positive (particle diameters)",
                        ));
                    }
                    self.kernel_radius_dp = r as f32;
                }
                "pixel_size" => return Err(Error::key(key, "use --pixel-size")),
                _ => return Err(Error::key(key, "unknown key (known: kernel_radius)")),
            }
        }
        Ok(())
    }

    fn domain(&mut self, t: toml::Table) -> Result<(), Error> {
        for (k, v) in t {
            if k == "open" {
                let sides: Vec<String> = v.clone().try_into().map_err(|_| {
                    Error::key("domain.open", format!("expected a list of sides, got {v}"))
                })?;
                self.open = open_sides(&sides)?;
                continue;
            }
            if k != "gravity" {
                return Err(Error::key(
                    format!("domain.{k}"),
                    "unknown key (known: gravity, open; the box is --domain)",
                ));
            }
            let g: [f64; 3] = v.clone().try_into().map_err(|_| {
                Error::key("domain.gravity", format!("expected [x, y, z], got {v}"))
            })?;
            let g = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32);
            if !(g.length().is_finite() && g.length() > 0.0) {
                return Err(Error::key_value(
                    "domain.gravity",
                    v,
                    "must be non-zero, its magnitude a finite float32",
                ));
            }
            self.gravity = g;
        }
        Ok(())
    }
}

/// A number (float or integer) of the key `key`.
fn num(key: &str, v: &toml::Value) -> Result<f64, Error> {
    v.as_float()
        .or_else(|| v.as_integer().map(|i| i as f64))
        .ok_or_else(|| Error::key(key, format!("expected a number, got {v}")))
}

/// A section's table as `T`, the error naming the key (`diffuse.n_max: …`).
fn deserialize<T: serde::de::DeserializeOwned>(section: &str, t: toml::Table) -> Result<T, Error> {
    serde_path_to_error::deserialize(toml::Value::Table(t)).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let inner = inner.lines().next().unwrap_or("").trim().to_string();
        let key = if path == "." || path.is_empty() {
            section.to_string()
        } else {
            format!("{section}.{path}")
        };
        Error::Schema {
            key: Some(key),
            message: inner,
        }
    })
}
