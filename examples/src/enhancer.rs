//! The post-simulation half of the pipeline, shared by `spindrift run` and `spindrift
//! enhance`: depth capture of #D layers with peeling between them, the analysis through
//! `spindrift_core::analysis::Analyzer` (`set_layer`/`analyze_layer` per layer,
//! `analyze_levels`, `end_frame`), and the diffuse stage (seeding from y_All,
//! classification, advection) — everything that needs only the fluid particles of a frame,
//! never the solver that moved them (paper §5: "applicable for all particle-based
//! simulation methods").
//!
//! [`Enhancer::process`] takes one frame's particle positions and velocities; `run` calls
//! it after each FLIP frame with the solver's particles, `enhance` with particles read from
//! files. The output helpers below (diffuse PLY, preview, heat maps, `stats.jsonl`) are
//! the ones both commands write with, each file atomically.
//!
//! Where the capture runs is a [`FrameCapture`]: [`CpuCapture`] (the default of
//! [`Enhancer::with_backend`]) or, with the `wgpu` feature, [`WgpuCapture`]
//! ([`Enhancer::use_gpu_capture`]: `WgpuBackend::capture_frame`, one submission per frame).
//! The GPU's depths are the CPU's bit for bit (`capture_depth` and `peel` in the
//! conformance table); its velocities are exact fixed-point sums, within 7·10⁻⁸ of the
//! CPU's float32 sums, so the analysis and the diffuse particles that follow may differ in
//! their last bits.
//!
//! Where the diffuse stage runs is a [`DiffuseStage`]: the CPU's `DiffuseSystem` (the
//! default) or, with the `wgpu` feature, [`WgpuDiffuse`] ([`Enhancer::use_gpu_diffuse`]:
//! `spindrift_wgpu::diffuse::GpuDiffuse`, the pool on the device, read back once per frame
//! for the files and the counts). Both split a frame into the same substeps and draw the
//! same random numbers; the GPU's seeding decisions and pool order are the CPU's, its
//! classification velocity a few roundings apart (`spindrift_wgpu::diffuse`).
//!
//! (Over 600 lines: the shared post-simulation pipeline (capture, analysis, diffuse stage,
//! both backends); it is the seed of the pipeline library of issue 13, where it will be
//! split per stage.)

use crate::io::{finite_range, heat_map_png, write_atomic};
use crate::scene::OutputDef;
use anyhow::{anyhow, Result};
use glam::Vec3;
use serde::Serialize;
use spindrift_core::analysis::Analyzer;
use spindrift_core::capture::CaptureParams;
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{AnalysisParams, SceneScales};
use spindrift_cpu::capture::{capture_frame, CaptureScratch, CaptureTimings, LayerCapture};
use spindrift_cpu::diffuse::{
    ClassCounts, Collider, DiffuseConfig, DiffuseParticle, DiffuseSystem, LayerView, NoSolids,
    SceneGeometry, StepInput,
};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Diffuse particle counts per class (zeros while the diffuse stage is off).
#[derive(Serialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct DiffuseCounts {
    /// Spray.
    pub spray: u64,
    /// Foam.
    pub foam: u64,
    /// Bubbles.
    pub bubble: u64,
}

/// What the enhancer needs to know about the scene.
#[derive(Clone, Copy, Debug)]
pub struct EnhancerConfig {
    /// The depth camera (origin at world (0, 0, 0): callers translate their particles).
    pub capture: CaptureParams,
    /// #D.
    pub layers: usize,
    /// λ, world units.
    pub lambda: f32,
    /// Analysis parameters.
    pub params: AnalysisParams,
    /// Analysis scales.
    pub scales: SceneScales,
    /// Frames per second: one [`Enhancer::process`] advances the diffuse particles by 1/fps.
    pub fps: f64,
    /// The diffuse stage (None: capture and analysis only).
    pub diffuse: Option<(DiffuseConfig, SceneGeometry)>,
}

/// Milliseconds per stage of one frame, named as in Table 1 (0 for a stage not run).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Analysis of layer 0.
    pub an: f64,
    /// Analysis of all layers (0 for #D = 1).
    pub and_: f64,
    /// Level analysis (0 for #D = 1).
    pub anl: f64,
    /// The whole diffuse stage.
    pub dp: f64,
    /// The same when it seeds from peeled layers (0 for #D = 1).
    pub dpp: f64,
    /// Depth and velocity capture of all layers.
    pub capture: f64,
    /// Peeling.
    pub peel: f64,
}

/// What one frame produced.
pub struct Enhanced {
    /// The captured layers (depth, velocity).
    pub layers: Vec<LayerCapture>,
    /// The final criterion y per layer (0 where there is no fluid).
    pub y: Vec<Vec<f32>>,
    /// Living diffuse particles per class after the frame.
    pub diffuse: DiffuseCounts,
    /// Seeds dropped in the frame because the pool was full.
    pub dropped_seeds: u64,
    /// Seeds born in the frame, per class at birth.
    pub born: DiffuseCounts,
    /// Centroid of the frame's births (world units); None without births or where the
    /// stage does not report birth positions (the GPU stage).
    pub born_centroid: Option<[f32; 3]>,
    /// Where the diffuse stage ran ([`DiffuseStage::backend_name`]; None while it is off).
    pub diffuse_backend: Option<&'static str>,
    /// Stage timings.
    pub times: StageTimes,
}

/// Where the depth capture and peeling of a frame run (see the module docs).
pub trait FrameCapture<B>: Send {
    /// Captures `layers` (#D) layers of the particles, peeling with λ = `lambda` between
    /// them, as `spindrift_cpu::capture::capture_frame` does; `backend` is the enhancer's.
    fn capture_frame(
        &mut self,
        backend: &B,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings)>;
}

/// The capture on the CPU (`spindrift_cpu::capture::capture_frame`), whatever the backend.
#[derive(Debug, Default)]
pub struct CpuCapture {
    scratch: CaptureScratch,
    active: Vec<bool>,
}

impl<B> FrameCapture<B> for CpuCapture {
    fn capture_frame(
        &mut self,
        _backend: &B,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings)> {
        Ok(capture_frame(
            params,
            pos,
            vel,
            layers,
            lambda,
            &mut self.scratch,
            &mut self.active,
        ))
    }
}

/// The capture on the GPU: `WgpuBackend::capture_frame` (all layers and peels in one
/// submission), then the layers read back for the analysis' upload, the files and the
/// diffuse stage. Device buffers are kept between frames while the sizes stay.
#[cfg(feature = "wgpu")]
#[derive(Debug, Default)]
pub struct WgpuCapture {
    bufs: Option<WgpuCaptureBuffers>,
}

#[cfg(feature = "wgpu")]
#[derive(Debug)]
struct WgpuCaptureBuffers {
    particles: usize,
    pixels: usize,
    positions: spindrift_wgpu::WgpuBuffer,
    velocities: spindrift_wgpu::WgpuBuffer,
    active: spindrift_wgpu::WgpuBuffer,
    depths: Vec<spindrift_wgpu::WgpuBuffer>,
    velocity: Vec<spindrift_wgpu::WgpuBuffer>,
}

#[cfg(feature = "wgpu")]
impl FrameCapture<spindrift_wgpu::WgpuBackend> for WgpuCapture {
    fn capture_frame(
        &mut self,
        g: &spindrift_wgpu::WgpuBackend,
        params: &CaptureParams,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        layers: usize,
        lambda: f32,
    ) -> Result<(Vec<LayerCapture>, CaptureTimings)> {
        use spindrift_core::traits::Backend;
        let clock = Instant::now();
        let n = pos.len().min(vel.len());
        let npx = params.dims().len();
        let fits = self
            .bufs
            .as_ref()
            .is_some_and(|b| b.particles == n && b.pixels == npx && b.depths.len() == layers);
        if !fits {
            let alloc = |len| g.alloc(len);
            self.bufs = Some(WgpuCaptureBuffers {
                particles: n,
                pixels: npx,
                positions: alloc(3 * n)?,
                velocities: alloc(3 * n)?,
                active: alloc(n)?,
                depths: (0..layers).map(|_| alloc(npx)).collect::<Result<_, _>>()?,
                velocity: (0..layers)
                    .map(|_| alloc(3 * npx))
                    .collect::<Result<_, _>>()?,
            });
        }
        let b = self
            .bufs
            .as_mut()
            .ok_or_else(|| anyhow!("capture buffers missing"))?;
        g.upload(&mut b.positions, bytemuck::cast_slice(&pos[..n]))?;
        g.upload(&mut b.velocities, bytemuck::cast_slice(&vel[..n]))?;
        g.fill(&mut b.active, 1.0)?;
        let peeled = g.capture_frame(
            params,
            &b.positions,
            &b.velocities,
            lambda,
            &mut b.active,
            &mut b.depths,
            &mut b.velocity,
        )?;
        let mut out = Vec::with_capacity(layers);
        let mut active = n;
        for l in 0..layers {
            let mut layer = LayerCapture {
                depth: vec![0.0; npx],
                velocity: vec![0.0; 3 * npx],
                particles: active,
            };
            g.download(&b.depths[l], &mut layer.depth)?;
            g.download(&b.velocity[l], &mut layer.velocity)?;
            // The host convention (`LayerCapture`): +∞ and zero velocity where no fluid; the
            // device writes the finite sentinel `EMPTY`.
            for (d, v) in layer
                .depth
                .iter_mut()
                .zip(layer.velocity.chunks_exact_mut(3))
            {
                if !spindrift_core::is_fluid(*d) {
                    *d = f32::INFINITY;
                    v.fill(0.0);
                }
            }
            active -= peeled.get(l).copied().unwrap_or(0).min(active);
            out.push(layer);
        }
        // One submission: the peels are not timed apart from the capture.
        let t = CaptureTimings {
            capture: clock.elapsed().as_secs_f64(),
            peel: 0.0,
        };
        Ok((out, t))
    }
}

/// One frame of the diffuse stage: the fluid the particles sample, the analysed layers they
/// are seeded from, the frame's length and the solids.
#[derive(Clone, Copy)]
pub struct DiffuseFrame<'a> {
    /// Fluid particle positions, world units (the capture's frame).
    pub positions: &'a [[f32; 3]],
    /// Fluid particle velocities.
    pub velocities: &'a [[f32; 3]],
    /// The analysed layers, surface first.
    pub layers: &'a [LayerView<'a>],
    /// 1/fps, seconds.
    pub frame_dt: f32,
    /// The solids (None: none; the domain walls always bound the particles).
    pub solids: Option<&'a dyn Collider>,
}

/// What one frame of the diffuse stage did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DiffuseFrameStats {
    /// Living particles per class after the frame.
    pub counts: ClassCounts,
    /// Seeds dropped because the pool was full, summed over the substeps.
    pub dropped_seeds: u64,
    /// Seeds born per class at birth, summed over the substeps.
    pub born: ClassCounts,
    /// Sum of the seeds' birth positions (the CPU stage only; `None` on the GPU, which
    /// reads back the pool once a frame, after the seeds have moved).
    pub born_position_sum: Option<[f64; 3]>,
    /// Diffuse substeps run.
    pub steps: u32,
}

fn add_counts(a: ClassCounts, b: ClassCounts) -> ClassCounts {
    ClassCounts {
        spray: a.spray + b.spray,
        foam: a.foam + b.foam,
        bubble: a.bubble + b.bubble,
    }
}

impl From<ClassCounts> for DiffuseCounts {
    fn from(c: ClassCounts) -> Self {
        Self {
            spray: c.spray as u64,
            foam: c.foam as u64,
            bubble: c.bubble as u64,
        }
    }
}

/// The substeps of a frame: as many as keep each no longer than `max_dt` (the emission
/// stays linear in dt), at least one, all equal.
pub fn diffuse_substeps(frame_dt: f32, max_dt: f32) -> (u32, f32) {
    let n = (frame_dt / max_dt).ceil().max(1.0) as u32;
    (n, frame_dt / n as f32)
}

/// Where the diffuse stage runs (see the module docs); `backend` is the enhancer's.
pub trait DiffuseStage<B>: Send {
    /// Advances the particles over one frame (seeding, classification, advection,
    /// compaction per substep, [`diffuse_substeps`]).
    fn frame(&mut self, backend: &B, f: &DiffuseFrame<'_>) -> Result<DiffuseFrameStats>;
    /// The living particles after the last frame, in pool order.
    fn particles(&self) -> &[DiffuseParticle];
    /// `"cpu"` or `"wgpu"` (written to `stats.jsonl` as `diffuse_backend`).
    fn backend_name(&self) -> &'static str;
}

/// The diffuse stage on the CPU: `DiffuseSystem::step` per substep, whatever the backend.
impl<B> DiffuseStage<B> for DiffuseSystem {
    fn frame(&mut self, _backend: &B, f: &DiffuseFrame<'_>) -> Result<DiffuseFrameStats> {
        // Zero-copy views: [f32; 3] and glam's Vec3 are both 12-byte Pod.
        let fluid_positions: &[Vec3] = bytemuck::cast_slice(f.positions);
        let fluid_velocities: &[Vec3] = bytemuck::cast_slice(f.velocities);
        let (n, dt) = diffuse_substeps(f.frame_dt, self.max_invariant_dt());
        let mut out = DiffuseFrameStats {
            steps: n,
            ..DiffuseFrameStats::default()
        };
        for _ in 0..n {
            let r = self.step(&StepInput {
                fluid_positions,
                fluid_velocities,
                layers: f.layers,
                dt,
                collider: f.solids.unwrap_or(&NoSolids),
            })?;
            out.dropped_seeds += r.dropped_seeds as u64;
            out.born = add_counts(out.born, r.seeded_per_class);
            let sum = out.born_position_sum.get_or_insert([0.0; 3]);
            for (a, b) in sum.iter_mut().zip(r.seeded_position_sum) {
                *a += b;
            }
            out.counts = r.counts;
        }
        Ok(out)
    }
    fn particles(&self) -> &[DiffuseParticle] {
        DiffuseSystem::particles(self)
    }
    fn backend_name(&self) -> &'static str {
        "cpu"
    }
}

/// The diffuse stage on the GPU: `spindrift_wgpu::diffuse::GpuDiffuse` with the CPU
/// system's parameters (so the same pool capacity, step indices and substeps); per frame
/// one upload of the fluid and the layers (binned once), the substeps on the device, and
/// one read-back of the pool for the files and the counts.
#[cfg(feature = "wgpu")]
#[derive(Debug)]
pub struct WgpuDiffuse {
    sys: spindrift_wgpu::diffuse::GpuDiffuse,
}

#[cfg(feature = "wgpu")]
impl WgpuDiffuse {
    /// The GPU twin of `cpu`, starting from its state (particles and step index).
    pub fn from_cpu(g: &spindrift_wgpu::WgpuBackend, cpu: &DiffuseSystem) -> Result<Self> {
        let c = cpu.config();
        let geo = cpu.geometry();
        let settings = spindrift_wgpu::diffuse::GpuDiffuseSettings {
            seed: c.seed,
            seeding: c.seeding,
            grid: geo.grid,
            particle_diameter: geo.particle_diameter,
            classify: *cpu.classify_params(),
            advect: *cpu.advect_params(),
            capacity: cpu.capacity(),
        };
        let mut sys = spindrift_wgpu::diffuse::GpuDiffuse::new(g, settings)?;
        sys.insert(g, DiffuseSystem::particles(cpu))?;
        sys.set_step_index(cpu.step_index());
        sys.read_back(g)?;
        Ok(Self { sys })
    }
}

#[cfg(feature = "wgpu")]
impl DiffuseStage<spindrift_wgpu::WgpuBackend> for WgpuDiffuse {
    fn frame(
        &mut self,
        g: &spindrift_wgpu::WgpuBackend,
        f: &DiffuseFrame<'_>,
    ) -> Result<DiffuseFrameStats> {
        self.sys.set_frame(
            g,
            bytemuck::cast_slice(f.positions),
            bytemuck::cast_slice(f.velocities),
            f.layers,
        )?;
        let (n, dt) = diffuse_substeps(f.frame_dt, self.sys.max_invariant_dt());
        let mut out = DiffuseFrameStats {
            steps: n,
            ..DiffuseFrameStats::default()
        };
        for _ in 0..n {
            let r = self.sys.step(g, dt, f.solids)?;
            out.dropped_seeds += r.dropped_seeds as u64;
            out.born = add_counts(out.born, r.seeded_per_class);
        }
        out.counts = spindrift_cpu::diffuse::count_classes(self.sys.read_back(g)?);
        Ok(out)
    }
    fn particles(&self) -> &[DiffuseParticle] {
        self.sys.particles()
    }
    fn backend_name(&self) -> &'static str {
        "wgpu"
    }
}

/// Capture, peeling, analysis and the diffuse stage of a sequence of particle frames.
pub struct Enhancer<B: AnalysisBackend> {
    config: EnhancerConfig,
    backend: B,
    analyzer: Analyzer<B>,
    scratch: Vec<f32>,
    capture: Box<dyn FrameCapture<B>>,
    diffuse: Option<Box<dyn DiffuseStage<B>>>,
    frame: u32,
}

#[cfg(feature = "wgpu")]
impl Enhancer<spindrift_wgpu::WgpuBackend> {
    /// Captures and peels on the GPU from now on ([`WgpuCapture`]).
    pub fn use_gpu_capture(&mut self) {
        self.capture = Box::new(WgpuCapture::default());
    }

    /// Runs the diffuse stage on the GPU from now on ([`WgpuDiffuse`]; nothing when the
    /// stage is off). Before the first frame; later the CPU system's state is carried
    /// over, which `frame > 0` refuses rather than guess.
    pub fn use_gpu_diffuse(&mut self) -> Result<()> {
        if self.frame > 0 {
            return Err(anyhow!("use_gpu_diffuse after frame {}", self.frame));
        }
        if let Some((c, geo)) = self.config.diffuse {
            let cpu = DiffuseSystem::new(c, geo).map_err(|e| anyhow!("diffuse: {e}"))?;
            let gpu = WgpuDiffuse::from_cpu(&self.backend, &cpu)
                .map_err(|e| anyhow!("diffuse (wgpu): {e}"))?;
            self.diffuse = Some(Box::new(gpu));
        }
        Ok(())
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl<B: AnalysisBackend> Enhancer<B>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    /// Builds the analyzer on `backend` and the diffuse system (the diffuse stage runs on
    /// the CPU, unless `use_gpu_diffuse` says otherwise; the capture too, unless
    /// `use_gpu_capture` does).
    pub fn with_backend(config: EnhancerConfig, backend: B) -> Result<Self> {
        let dims = config.capture.dims();
        let analyzer = Analyzer::new(&backend, dims, config.layers, config.params, config.scales)
            .map_err(|e| anyhow!("analysis: {e}"))?;
        if !(config.fps.is_finite() && config.fps > 0.0) {
            return Err(anyhow!("fps = {}: must be positive", config.fps));
        }
        crate::limits::check_enhancer(&config)?;
        let diffuse = match config.diffuse {
            Some((c, g)) => Some(Box::new(
                DiffuseSystem::new(c, g).map_err(|e| anyhow!("diffuse: {e}"))?,
            ) as Box<dyn DiffuseStage<B>>),
            None => None,
        };
        Ok(Self {
            scratch: vec![0.0; 4 * dims.len()],
            config,
            backend,
            analyzer,
            capture: Box::new(CpuCapture::default()),
            diffuse,
            frame: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EnhancerConfig {
        &self.config
    }

    /// The living diffuse particles after the last frame, in pool order (None when the
    /// diffuse stage is off).
    pub fn diffuse(&self) -> Option<&[DiffuseParticle]> {
        self.diffuse.as_ref().map(|d| d.particles())
    }

    /// Where the diffuse stage runs: `"cpu"`, `"wgpu"` (None when it is off).
    pub fn diffuse_backend(&self) -> Option<&'static str> {
        self.diffuse.as_ref().map(|d| d.backend_name())
    }

    /// Frames processed so far.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// One frame: capture and peel `pos`/`vel` (world units, the capture's frame), analyse
    /// every layer, then seed, classify and advect the diffuse particles over 1/fps
    /// against the fluid `pos`/`vel` (whose velocity the diffuse particles sample) and
    /// `solids` (None: none; the domain walls always bound them).
    pub fn process(
        &mut self,
        pos: &[[f32; 3]],
        vel: &[[f32; 3]],
        solids: Option<&dyn Collider>,
    ) -> Result<Enhanced> {
        let c = &self.config;
        let b = &self.backend;
        let (layers, ct) = self
            .capture
            .capture_frame(b, &c.capture, pos, vel, c.layers, c.lambda)
            .map_err(|e| anyhow!("frame {}: capture: {e}", self.frame))?;
        let multi = c.layers > 1;
        let mut t = StageTimes {
            capture: 1e3 * ct.capture,
            peel: 1e3 * ct.peel,
            ..StageTimes::default()
        };
        for (l, layer) in layers.iter().enumerate() {
            let clock = Instant::now();
            self.analyzer.set_layer(
                b,
                l,
                &layer.depth,
                Some(&layer.velocity),
                &mut self.scratch,
            )?;
            self.analyzer.analyze_layer(b, l)?;
            let dt = ms(clock);
            if l == 0 {
                t.an = dt;
            }
            t.and_ += dt;
        }
        if !multi {
            t.and_ = 0.0;
        }
        let clock = Instant::now();
        self.analyzer.analyze_levels(b)?;
        t.anl = if multi { ms(clock) } else { 0.0 };
        let npx = c.capture.dims().len();
        let mut y = Vec::with_capacity(layers.len());
        for l in 0..layers.len() {
            let mut v = vec![0.0f32; npx];
            b.download(self.analyzer.y(l), &mut v)?;
            y.push(v);
        }
        self.analyzer.end_frame(b)?;
        // Diffuse materials (paper §5): seeded from y_All, classified, advected. The frame
        // is split into diffuse steps short enough for the emission to stay linear in dt.
        let (mut counts, mut dropped) = (DiffuseCounts::default(), 0u64);
        let mut born = DiffuseCounts::default();
        let mut born_centroid = None;
        if let Some(sys) = self.diffuse.as_mut() {
            let clock = Instant::now();
            let views: Vec<LayerView<'_>> = layers
                .iter()
                .zip(&y)
                .map(|(l, y)| LayerView {
                    depth_world: &l.depth,
                    velocity: &l.velocity,
                    y,
                })
                .collect();
            let r = sys
                .frame(
                    b,
                    &DiffuseFrame {
                        positions: pos,
                        velocities: vel,
                        layers: &views,
                        frame_dt: (1.0 / c.fps) as f32,
                        solids,
                    },
                )
                .map_err(|e| anyhow!("frame {}: diffuse: {e}", self.frame))?;
            dropped = r.dropped_seeds;
            counts = r.counts.into();
            born = r.born.into();
            let n = (r.born.spray + r.born.foam + r.born.bubble) as f64;
            born_centroid = r
                .born_position_sum
                .filter(|_| n > 0.0)
                .map(|s| s.map(|x| (x / n) as f32));
            t.dp = ms(clock);
            t.dpp = if multi { t.dp } else { 0.0 };
        }
        self.frame += 1;
        Ok(Enhanced {
            layers,
            y,
            diffuse: counts,
            dropped_seeds: dropped,
            born,
            born_centroid,
            diffuse_backend: self.diffuse_backend(),
            times: t,
        })
    }
}

/// Writes the living diffuse particles `sys` as `diffuse_NNNN.ply` content, moved by
/// `offset` (the capture frame's origin in the caller's world; zero for `run`).
pub fn write_diffuse_ply(path: &Path, sys: &[DiffuseParticle], offset: Vec3) -> Result<()> {
    write_atomic(path, |file| {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        if offset == Vec3::ZERO {
            spindrift_cpu::diffuse::write_ply(&mut w, sys)?;
        } else {
            let moved: Vec<DiffuseParticle> = sys
                .iter()
                .map(|p| DiffuseParticle {
                    position: (p.pos() + offset).to_array(),
                    ..*p
                })
                .collect();
            spindrift_cpu::diffuse::write_ply(&mut w, &moved)?;
        }
        w.flush()?;
        Ok(())
    })
}

/// Writes `preview_NNNN.png`: the fluid and the diffuse particles `sys` in a domain of
/// `size` (capture frame).
pub fn write_frame_preview(
    path: &Path,
    size: [f32; 3],
    fluid: &[[f32; 3]],
    sys: &[DiffuseParticle],
) -> Result<()> {
    crate::preview::write_preview(
        path,
        size,
        fluid,
        sys.iter().map(|p| (p.position, p.class())),
    )
}

/// Writes the heat maps of depth and y per layer (`depth_L{l}_NNNN.png`,
/// `y_L{l}_NNNN.png`) when `output` selects frame `f`.
pub fn write_heat_maps(
    dir: &Path,
    output: &OutputDef,
    capture: &CaptureParams,
    f: u32,
    layers: &[LayerCapture],
    y: &[Vec<f32>],
) -> Result<()> {
    if !output.heatmaps_at(f) {
        return Ok(());
    }
    let dims = capture.dims();
    let (w, h) = (dims.width as usize, dims.height as usize);
    for (l, layer) in layers.iter().enumerate() {
        let mask = |i: usize| layer.depth[i].is_finite();
        let (lo, hi) = finite_range(&layer.depth, &mask);
        heat_map_png(
            &dir.join(format!("depth_L{l}_{f:04}.png")),
            w,
            h,
            &layer.depth,
            &mask,
            lo,
            hi,
        )?;
        heat_map_png(
            &dir.join(format!("y_L{l}_{f:04}.png")),
            w,
            h,
            &y[l],
            &mask,
            0.0,
            1.0,
        )?;
    }
    Ok(())
}

/// `stats.jsonl`: one JSON object per frame, the whole file rewritten atomically after
/// each frame (a reader never sees a half line).
pub struct StatsLog {
    path: PathBuf,
    buf: Vec<u8>,
}

impl StatsLog {
    /// A log written to `dir/stats.jsonl`.
    pub fn new(dir: &Path) -> Self {
        Self {
            path: dir.join("stats.jsonl"),
            buf: Vec::new(),
        }
    }

    /// Appends one line and rewrites the file.
    pub fn push<T: Serialize>(&mut self, line: &T) -> Result<()> {
        serde_json::to_writer(&mut self.buf, line)?;
        self.buf.push(b'\n');
        let buf = &self.buf;
        write_atomic(&self.path, |file| Ok(file.write_all(buf)?))
    }
}
