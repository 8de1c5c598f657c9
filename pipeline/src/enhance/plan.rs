//! The first pass of `enhance` ([`Plan::new`]): every file read and checked, then the
//! domain, the camera, the image, the analysis scales and the diffuse configuration.

use super::input::{
    check_velocity_sources, estimate_bulk_count, index_mismatch, load, parse_domain,
    particle_files, FrameInfo,
};
use super::{Domain, EnhanceOptions, Settings};
use crate::ply::ParticleFrame;
use crate::{EnhancerConfig, Error};
use glam::Vec3;
use serde::Serialize;
use spindrift_core::capture::CaptureParams;
use spindrift_core::{Dims, SceneScales};
use spindrift_cpu::diffuse::{Aabb, ProjectedGrid, SceneGeometry};
use std::path::PathBuf;

/// The summary written to `enhance.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Number of frames (files).
    pub frames: usize,
    /// The domain's min corner (world).
    pub domain_min: [f32; 3],
    /// The domain's max corner (world).
    pub domain_max: [f32; 3],
    /// `--domain` or `bounding box`.
    pub domain_from: &'static str,
    /// The depth image's width and height.
    pub image: [u32; 2],
    /// Pixel side (world units).
    pub pixel_size: f32,
    /// Particle diameter d_p.
    pub particle_diameter: f32,
    /// Layers of the analysis.
    pub layers: usize,
    /// The classification's bulk count.
    pub bulk_count: f32,
    /// Where the bulk count comes from.
    pub bulk_count_from: &'static str,
    /// Frames per second.
    pub fps: f64,
    /// Seed of the diffuse stage.
    pub seed: u32,
}

/// Everything decided before the first output is written: the files, the domain, the
/// enhancer's configuration and the settings.
#[derive(Clone, Debug)]
pub struct Plan {
    pub(super) paths: Vec<PathBuf>,
    pub(super) domain: Aabb,
    pub(super) config: EnhancerConfig,
    pub(super) settings: Settings,
    pub(super) summary: Summary,
}

impl Plan {
    /// The particle files, in order.
    pub fn paths(&self) -> &[PathBuf] {
        &self.paths
    }

    /// The domain box (world coordinates).
    pub fn domain(&self) -> Aabb {
        self.domain
    }

    /// The configuration of the [`crate::Enhancer`] to run ([`Plan::write_frames`]).
    pub fn config(&self) -> &EnhancerConfig {
        &self.config
    }

    /// The settings after the overrides.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// What `enhance.json` says.
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// Reads and checks every file of `opts.particles` and decides the domain, the
    /// camera, the image and the bulk count (module docs of [`crate::enhance`]). Nothing is
    /// written.
    pub fn new(opts: &EnhanceOptions) -> Result<Plan, Error> {
        let dp = opts.particle_diameter;
        if !(dp.is_finite() && dp > 0.0) {
            return Err(positive("--particle-diameter", dp));
        }
        crate::limits::check_fps("--fps", opts.fps)?;
        let pixel = opts.pixel_size.unwrap_or(dp);
        if !(pixel.is_finite() && pixel > 0.0) {
            return Err(positive("--pixel-size", pixel));
        }
        let st = Settings::from_sets(&opts.sets)?;
        let given = match &opts.domain {
            Domain::FromParticles => None,
            Domain::Text(s) => Some(parse_domain(s)?),
            Domain::Given(b) => {
                b.validate().map_err(|_| Error::Arg {
                    arg: "domain".into(),
                    value: format!("{:?} … {:?}", b.min.to_array(), b.max.to_array()),
                    reason: "every max must exceed its min, all finite".into(),
                })?;
                Some(*b)
            }
        };
        let paths = particle_files(&opts.particles)?;
        if st.render.enabled {
            let not_ply =
                |f: &&PathBuf| !f.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply"));
            if let Some(bad) = paths.iter().find(not_ply) {
                return Err(Error::Conflict(format!(
                    "render.enabled = true needs .ply particle files (the renderer reads PLY): {}",
                    bad.display()
                )));
            }
        }
        let (info, bounds, bulk_frame) = first_pass(&paths, dp, given, st.bulk_count.is_none())?;
        check_velocity_sources(&paths, &info)?;
        let domain = match given {
            Some(d) => d,
            None => {
                let (lo, hi) = bounds;
                if lo.x > hi.x {
                    return Err(Error::NoParticles);
                }
                // Sides: the image edge on the outermost centres (module docs); at least
                // d_p wide so a single particle still has a domain.
                let (lo, hi) = (lo.min(hi - Vec3::splat(dp)), hi);
                let top = (0.5 * (hi.y - lo.y)).max(4.0 * dp);
                Aabb::new(
                    lo - Vec3::new(0.0, 0.5 * dp, 0.0),
                    hi + Vec3::new(0.0, top, 0.0),
                )
            }
        };
        let size = domain.max - domain.min;
        let max_side = crate::limits::MAX_EXTENT_DP * dp;
        if size.max_element().is_nan() || size.max_element() > max_side {
            let from = if given.is_some() {
                "--domain"
            } else {
                "the particles' bounding box"
            };
            return Err(Error::Limit {
                what: from.into(),
                reason: format!(
                    "a side of {:e} is more than 2^20 particle diameters ({max_side:e}); give a smaller --domain (particles outside it are left out) or check the positions",
                    size.max_element()
                ),
            });
        }
        let max_count = info.iter().map(|i| i.count).max().unwrap_or(0);
        // Three frames in memory (positions, velocities, ids) and the fluid grid: 256 bytes
        // a particle.
        crate::limits::check_memory(
            256.0 * max_count as f64,
            &format!("{max_count} particles in a frame"),
        )?;
        let capture =
            CaptureParams::new(size.x, size.z, size.y, dp, pixel, st.kernel_radius_dp * dp)
                .map_err(|e| Error::from(e).within("capture"))?;
        if capture.dims().len() > 1 << 24 {
            return Err(Error::Arg {
                arg: "--pixel-size".into(),
                value: pixel.to_string(),
                reason: format!("{}×{} pixels is too many", capture.width, capture.height),
            });
        }
        let mut scales = SceneScales::new(dp, pixel, size.y).with_scene_width(size.x.max(size.z));
        scales.lambda = st.lambda_dp * dp;
        if let Some(v) = st.v_ref {
            scales.v_ref = v;
        }
        scales
            .validate()
            .map_err(|e| Error::from(e).within("analysis"))?;
        let mut c = st.diffuse.to_config(opts.seed, st.gravity)?;
        c.seeding = c
            .seeding
            .for_scene(pixel, dp, size.x, size.z)
            .map_err(|e| Error::from(e).within("diffuse"))?;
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
        c.validate().map_err(|e| Error::from(e).within("diffuse"))?;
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
            params: st.params,
            scales,
            fps: opts.fps,
            diffuse: st.diffuse.enabled.then_some((c, geometry)),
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
            fps: opts.fps,
            seed: opts.seed,
        };
        Ok(Plan {
            paths,
            domain,
            config,
            settings: st,
            summary,
        })
    }
}

/// `ARG VALUE: must be positive`.
fn positive(arg: &str, v: f32) -> Error {
    Error::Arg {
        arg: arg.into(),
        value: v.to_string(),
        reason: "must be positive".into(),
    }
}

/// The frames' facts, the bounding box of their centres.
type FirstPass = (Vec<FrameInfo>, (Vec3, Vec3), Option<ParticleFrame>);

/// Pass 1: every frame read and checked; the bounding box of the centres and, when
/// `want_bulk`, the first non-empty frame (its particles inside `given`) for the bulk
/// count.
fn first_pass(
    paths: &[PathBuf],
    dp: f32,
    given: Option<Aabb>,
    want_bulk: bool,
) -> Result<FirstPass, Error> {
    let mut info = Vec::with_capacity(paths.len());
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut bulk_frame = None;
    let mut last: Option<ParticleFrame> = None;
    for p in paths {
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
        if bulk_frame.is_none() && !f.positions.is_empty() && want_bulk {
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
    Ok((info, (lo, hi), bulk_frame))
}
