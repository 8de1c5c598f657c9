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
//! files; an engine with its own particles calls it the same way. The files both commands
//! write are [`crate::ply`], [`crate::preview`] and [`crate::io::StatsLog`].
//!
//! Where the capture runs is a [`FrameCapture`]; both are the one driver [`BackendCapture`]
//! over a backend's `Capture::capture_frame`, which takes the frame's particles as host
//! slices: [`CpuCapture`] (the default of [`Enhancer::with_backend`]; it reads them in
//! place) or, with the `wgpu` feature, `WgpuCapture` (`Enhancer::use_gpu_capture`: one
//! upload and one submission per frame). The GPU's depths are the CPU's
//! bit for bit (`capture_depth` and `peel` in the conformance table); its velocities are
//! exact fixed-point sums, within 7·10⁻⁸ of the CPU's float32 sums, so the analysis and the
//! diffuse particles that follow may differ in their last bits.
//!
//! Where the diffuse stage runs is a [`DiffuseStage`]; both are [`BackendDiffuse`], the
//! core's one driver `spindrift_core::diffuse_system::DiffuseSystem` on a backend:
//! [`CpuDiffuse`] (the default) or, with the `wgpu` feature, `WgpuDiffuse`
//! (`Enhancer::use_gpu_diffuse`: the pool on the device, read back once per frame for the
//! files and the counts). Both split a frame into the same substeps and draw the same
//! random numbers; the GPU's seeding decisions and pool order are the CPU's, its
//! classification velocity a few roundings apart (`spindrift_wgpu::diffuse`).
//!
//! The stages: `capture` ([`FrameCapture`]), `diffuse` ([`DiffuseStage`]); the analysis is
//! the core's `Analyzer`.

mod capture;
mod diffuse;

#[cfg(feature = "wgpu")]
pub use capture::WgpuCapture;
pub use capture::{BackendCapture, CpuCapture, FrameCapture};
#[cfg(feature = "wgpu")]
pub use diffuse::WgpuDiffuse;
pub use diffuse::{
    diffuse_substeps, BackendDiffuse, CpuDiffuse, DiffuseFrame, DiffuseFrameStats, DiffuseStage,
};

use crate::Error;
use serde::Serialize;
use spindrift_core::analysis::Analyzer;
use spindrift_core::capture::CaptureParams;
use spindrift_core::seeding::SeedLayer;
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{AnalysisParams, SceneScales};
use spindrift_cpu::capture::LayerCapture;
use spindrift_cpu::diffuse::{
    Collider, DiffuseConfig, DiffuseParticle, DiffuseTags, SceneGeometry,
};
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
    pub fn use_gpu_diffuse(&mut self) -> Result<(), Error> {
        if self.frame > 0 {
            return Err(Error::Usage(format!(
                "use_gpu_diffuse after frame {}",
                self.frame
            )));
        }
        if let Some((c, geo)) = self.config.diffuse {
            let cpu = CpuDiffuse::from_config(c, geo).map_err(|e| e.within("diffuse"))?;
            let gpu = WgpuDiffuse::from_cpu(&self.backend, &cpu)
                .map_err(|e| e.within("diffuse (wgpu)"))?;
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
    pub fn with_backend(config: EnhancerConfig, backend: B) -> Result<Self, Error> {
        let dims = config.capture.dims();
        let analyzer = Analyzer::new(&backend, dims, config.layers, config.params, config.scales)
            .map_err(|e| Error::backend(e).within("analysis"))?;
        if !(config.fps.is_finite() && config.fps > 0.0) {
            return Err(Error::key_value("fps", config.fps, "must be positive"));
        }
        crate::limits::check_enhancer(&config)?;
        let diffuse = match config.diffuse {
            Some((c, g)) => Some(Box::new(
                CpuDiffuse::from_config(c, g).map_err(|e| e.within("diffuse"))?,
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

    /// Ids and ages of [`Self::diffuse`], in the same order (None when the stage is off).
    pub fn diffuse_tags(&self) -> Option<&DiffuseTags> {
        self.diffuse.as_ref().map(|d| d.tags())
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
    ) -> Result<Enhanced, Error> {
        let c = &self.config;
        let b = &self.backend;
        let (layers, ct) = self
            .capture
            .capture_frame(b, &c.capture, pos, vel, c.layers, c.scales.lambda)
            .map_err(|e| e.within("capture").in_frame(self.frame))?;
        let multi = c.layers > 1;
        let mut t = StageTimes {
            capture: 1e3 * ct.capture,
            peel: 1e3 * ct.peel,
            ..StageTimes::default()
        };
        for (l, layer) in layers.iter().enumerate() {
            let clock = Instant::now();
            self.analyzer
                .set_layer(b, l, &layer.depth, Some(&layer.velocity), &mut self.scratch)
                .map_err(Error::backend)?;
            self.analyzer.analyze_layer(b, l).map_err(Error::backend)?;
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
        self.analyzer.analyze_levels(b).map_err(Error::backend)?;
        t.anl = if multi { ms(clock) } else { 0.0 };
        let npx = c.capture.dims().len();
        let mut y = Vec::with_capacity(layers.len());
        for l in 0..layers.len() {
            let mut v = vec![0.0f32; npx];
            b.download(self.analyzer.y(l), &mut v)
                .map_err(Error::backend)?;
            y.push(v);
        }
        self.analyzer.end_frame(b).map_err(Error::backend)?;
        // Diffuse materials (paper §5): seeded from y_All, classified, advected. The frame
        // is split into diffuse steps short enough for the emission to stay linear in dt.
        let (mut counts, mut dropped) = (DiffuseCounts::default(), 0u64);
        let mut born = DiffuseCounts::default();
        let mut born_centroid = None;
        if let Some(sys) = self.diffuse.as_mut() {
            let clock = Instant::now();
            let views: Vec<SeedLayer<'_, Vec<f32>>> = layers
                .iter()
                .zip(&y)
                .map(|(l, y)| SeedLayer {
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
                .map_err(|e| e.within("diffuse").in_frame(self.frame))?;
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
