//! [`render_folder`]: a folder of `run`/`enhance` outputs to rendered frames and a movie.

use crate::camera::Camera;
use crate::scene::{Domain, Frame, Solid};
use crate::sequence::{
    estimate_diameter, read_diffuse, read_fluid, FluidInput, FolderOptions, FolderReport,
    FrameWriter,
};
use crate::RenderError;
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RenderError + '_ {
    move |source| RenderError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Files of `dir` named `prefix` + digits + `suffix`, by number.
fn numbered(dir: &Path, prefix: &str, suffix: &str) -> Result<BTreeMap<u64, PathBuf>, RenderError> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).map_err(io(dir))? {
        let e = e.map_err(io(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(mid) = name
            .strip_prefix(prefix)
            .and_then(|r| r.strip_suffix(suffix))
        {
            if !mid.is_empty() && mid.bytes().all(|b| b.is_ascii_digit()) {
                if let Ok(n) = mid.parse::<u64>() {
                    out.insert(n, e.path());
                }
            }
        }
    }
    Ok(out)
}

/// Files matching `pattern` (one `*` in the file name), ordered by the number in the `*`
/// part (then by name).
fn pattern_files(pattern: &str) -> Result<Vec<PathBuf>, RenderError> {
    let p = Path::new(pattern);
    let dir = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let Some((pre, suf)) = name.split_once('*') else {
        return Ok(if p.is_file() {
            vec![p.to_path_buf()]
        } else {
            Vec::new()
        });
    };
    let mut v: Vec<(u64, String, PathBuf)> = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io(dir))? {
        let e = e.map_err(io(dir))?;
        let n = e.file_name().to_string_lossy().into_owned();
        if let Some(mid) = n.strip_prefix(pre).and_then(|r| r.strip_suffix(suf)) {
            let num = mid
                .chars()
                .filter(char::is_ascii_digit)
                .collect::<String>()
                .parse()
                .unwrap_or(u64::MAX);
            v.push((num, n.clone(), e.path()));
        }
    }
    v.sort();
    Ok(v.into_iter().map(|t| t.2).collect())
}

/// `frame → time` from `stats.jsonl` (missing or unreadable: empty).
fn stats_times(dir: &Path) -> BTreeMap<u64, f64> {
    let mut out = BTreeMap::new();
    if let Ok(text) = std::fs::read_to_string(dir.join("stats.jsonl")) {
        for l in text.lines() {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(l) {
                if let (Some(f), Some(t)) = (v["frame"].as_u64(), v["time"].as_f64()) {
                    out.insert(f, t);
                }
            }
        }
    }
    out
}

/// Domain, d_p and fps from `enhance.json`, where present.
fn enhance_json(dir: &Path) -> Option<(Vec3, Vec3, f32, f64)> {
    let text = std::fs::read_to_string(dir.join("enhance.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let vec = |k: &str| -> Option<Vec3> {
        let a = v[k].as_array()?;
        Some(Vec3::new(
            a.first()?.as_f64()? as f32,
            a.get(1)?.as_f64()? as f32,
            a.get(2)?.as_f64()? as f32,
        ))
    };
    Some((
        vec("domain_min")?,
        vec("domain_max")?,
        v["particle_diameter"].as_f64()? as f32,
        v["fps"].as_f64().unwrap_or(0.0),
    ))
}

/// Renders every frame of `dir` into `opts.outputs.dir`.
pub fn render_folder(dir: &Path, opts: &FolderOptions) -> Result<FolderReport, RenderError> {
    let diffuse = numbered(dir, "diffuse_", ".ply")?;
    let listed = match &opts.fluid {
        FluidInput::Folder => None,
        FluidInput::Pattern(pat) => Some((pat.clone(), pattern_files(pat)?)),
        FluidInput::Files(f) => Some(("the fluid files".to_string(), f.clone())),
    };
    let frames: Vec<(u64, Option<PathBuf>, Option<PathBuf>)> = match listed {
        None => {
            let fluid = numbered(dir, "fluid_", ".ply")?;
            let keys: std::collections::BTreeSet<u64> =
                fluid.keys().chain(diffuse.keys()).copied().collect();
            keys.into_iter()
                .map(|k| (k, fluid.get(&k).cloned(), diffuse.get(&k).cloned()))
                .collect()
        }
        Some((pat, fluid)) => {
            let dnums: Vec<u64> = diffuse.keys().copied().collect();
            if !dnums.is_empty() && dnums.len() != fluid.len() {
                return Err(RenderError::Input {
                    path: pat,
                    msg: format!(
                        "{} fluid files for {} diffuse frames",
                        fluid.len(),
                        dnums.len()
                    ),
                });
            }
            fluid
                .into_iter()
                .enumerate()
                .map(|(i, f)| {
                    let n = dnums.get(i).copied().unwrap_or(i as u64);
                    (n, Some(f), diffuse.get(&n).cloned())
                })
                .collect()
        }
    };
    let every = u64::from(opts.every.max(1));
    let frames: Vec<_> = frames.into_iter().filter(|f| f.0 % every == 0).collect();
    if frames.is_empty() {
        return Err(RenderError::Input {
            path: dir.display().to_string(),
            msg: "no fluid_NNNN.ply or diffuse_NNNN.ply files".into(),
        });
    }
    let times = stats_times(dir);
    let ej = enhance_json(dir);
    let mut rep = FolderReport::default();
    // d_p: options, enhance.json, else estimated from the first frame with fluid.
    let d_p = if let Some(d) = opts.particle_diameter {
        rep.diameter_from = "options";
        d
    } else if let Some((_, _, d, _)) = ej {
        rep.diameter_from = "enhance.json";
        d
    } else {
        rep.diameter_from = "estimated";
        let mut est = None;
        for (_, f, _) in &frames {
            if let Some(f) = f {
                est = estimate_diameter(&read_fluid(f)?);
                if est.is_some() {
                    break;
                }
            }
        }
        est.ok_or_else(|| RenderError::Input {
            path: dir.display().to_string(),
            msg: "too few fluid particles to estimate d_p: pass the particle diameter".into(),
        })?
    };
    let (min, max) = if let Some(d) = opts.domain {
        rep.domain_from = "options";
        d
    } else if let Some((a, b, _, _)) = ej {
        rep.domain_from = "enhance.json";
        (a, b)
    } else {
        rep.domain_from = "bounding box";
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for (_, f, d) in &frames {
            if let Some(f) = f {
                for p in read_fluid(f)? {
                    let p = Vec3::from_array(p);
                    if p.is_finite() {
                        (lo, hi) = (lo.min(p), hi.max(p));
                    }
                }
            } else if let Some(d) = d {
                for p in read_diffuse(d)? {
                    let p = Vec3::from_array(p.position);
                    (lo, hi) = (lo.min(p), hi.max(p));
                }
            }
        }
        if !lo.is_finite() {
            return Err(RenderError::Input {
                path: dir.display().to_string(),
                msg: "every frame is empty: pass the domain".into(),
            });
        }
        (lo - Vec3::splat(0.5 * d_p), hi + Vec3::splat(0.5 * d_p))
    };
    let domain = Domain {
        min,
        max,
        particle_diameter: d_p,
    };
    rep.domain = Some(domain);
    let mut out = opts.outputs.clone();
    if out.fps.is_nan() || out.fps <= 0.0 {
        let dts: Vec<f64> = times
            .values()
            .zip(times.values().skip(1))
            .map(|(a, b)| b - a)
            .filter(|d| *d > 0.0)
            .collect();
        out.fps = match (dts.is_empty(), ej) {
            (false, _) => dts.len() as f64 / dts.iter().sum::<f64>(),
            (true, Some((_, _, _, f))) if f > 0.0 => f,
            _ => 30.0,
        };
    }
    let mut cam = Camera::three_quarter(min, max, opts.size[0], opts.size[1]);
    if let Some(e) = opts.eye {
        cam.eye = e;
    }
    if let Some(t) = opts.target {
        cam.target = t;
    }
    if let Some(f) = opts.fov {
        cam.fov_deg = f;
    }
    let fps = out.fps;
    let make = opts.renderer.unwrap_or(crate::renderer::cpu_renderer);
    let mut w = FrameWriter::with_renderer(make, cam, opts.look.clone(), domain, out)?;
    rep.backend = w.renderer().backend_name();
    for (n, f, d) in &frames {
        let fluid = match f {
            Some(f) => read_fluid(f)?,
            None => Vec::new(),
        };
        let diffuse = match d {
            Some(d) => read_diffuse(d)?,
            None => Vec::new(),
        };
        let t = times.get(n).copied().unwrap_or((*n + 1) as f64 / fps);
        let solids: Vec<Solid> = opts.solids.iter().map(|s| s.at(t)).collect();
        let r = w.write_frame(
            u32::try_from(*n).unwrap_or(u32::MAX),
            &Frame {
                fluid: &fluid,
                diffuse: &diffuse,
                solids: &solids,
            },
        )?;
        let p = &mut rep.passes;
        p.background += r.passes.background;
        p.splat += r.passes.splat;
        p.smooth += r.passes.smooth;
        p.shade += r.passes.shade;
        p.whitewater += r.passes.whitewater;
        p.composite += r.passes.composite;
        rep.mesh_ms += r.mesh_ms;
        rep.frames += 1;
    }
    let k = 1.0 / rep.frames.max(1) as f64;
    let p = &mut rep.passes;
    for x in [
        &mut p.background,
        &mut p.splat,
        &mut p.smooth,
        &mut p.shade,
        &mut p.whitewater,
        &mut p.composite,
    ] {
        *x *= k;
    }
    rep.mesh_ms *= k;
    rep.movie = w.finish()?;
    Ok(rep)
}
