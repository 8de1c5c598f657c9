//! The second pass of `enhance` ([`Plan::write_frames`]): every frame through an
//! [`Enhancer`], the outputs written as `run` writes them.

use super::input::{differences, load};
use super::Plan;
use crate::io::{write_atomic, StatsLog};
use crate::ply::{diffuse_ply_options, write_diffuse_ply, ParticleFrame};
use crate::preview::{write_frame_preview, write_heat_maps};
use crate::{DiffuseCounts, Enhancer, Error};
use glam::Vec3;
use serde::Serialize;
use spindrift_core::traits::AnalysisBackend;
use spindrift_cpu::diffuse::{ply_file_name, Aabb};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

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

impl Plan {
    /// Every frame through `e` (built from [`Plan::config`]), written into the existing
    /// folder `out`: `enhance.json`, then per frame the diffuse PLY, the preview, the heat
    /// maps and a line of `stats.jsonl`, as the settings' `output.*` ask. `on_frame(k)`
    /// is called after frame `k` is written (progress). `e` is dropped before this
    /// returns. Files already written stay when a frame fails: the caller decides.
    pub fn write_frames<B: AnalysisBackend>(
        &self,
        mut e: Enhancer<B>,
        out: &Path,
        mut on_frame: impl FnMut(u32),
    ) -> Result<(), Error>
    where
        B::Error: std::error::Error + Send + Sync + 'static,
    {
        write_atomic(&out.join("enhance.json"), |f| {
            serde_json::to_writer_pretty(&mut *f, &self.summary)?;
            Ok(f.write_all(b"\n")?)
        })?;
        let cfg = *e.config();
        let offset = self.domain.min;
        let size = (self.domain.max - self.domain.min).to_array();
        let local = Aabb::new(Vec3::ZERO, Vec3::from_array(size));
        let fps = cfg.fps as f32;
        let dp = cfg.scales.particle_diameter;
        let o = &self.settings.output;
        let mut log = StatsLog::new(out);
        // A window of three frames: the previous, this and the next (for differences).
        // Each frame carries the milliseconds its reading took.
        let read = |k: usize| -> Result<Option<(ParticleFrame, f64)>, Error> {
            match self.paths.get(k) {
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
        for (k, path) in self.paths.iter().enumerate() {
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
                    let opt = diffuse_ply_options(self.settings.render.look.diffuse_size, dp, o.up);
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
            on_frame(f_idx);
        }
        Ok(())
    }
}
