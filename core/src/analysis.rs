//! The per-frame analysis (Algorithm 1) written once against the kernel traits.
//!
//! Per frame: [`Analyzer::set_layer`] for each captured layer, then
//! [`Analyzer::analyze_layer`] for each (space + time–space analysis, "AN"), then
//! [`Analyzer::analyze_levels`] (level analysis and the ω-blend, "ANL"; skipped when
//! #D = 1), then read the final criterion per layer with [`Analyzer::y`], then
//! [`Analyzer::end_frame`]. A stage the input does not need is not run: no velocity, no x3;
//! one layer, no level analysis.

use crate::error::CoreError;
use crate::image::{normalise_depth, Dims, EMPTY};
use crate::level::{LevelScales, MAX_LAYERS};
use crate::params::{AnalysisParams, SceneScales};
use crate::regression::{RegressionState, SolveReport};
use crate::surface::{FeatureScales, FEATURE_CHANNELS, VELOCITY_CHANNELS};
use crate::traits::AnalysisBackend;

/// One layer's buffers and the state it carries between frames.
struct Layer<B: AnalysisBackend> {
    depth: B::Buffer,
    /// q_2, the finest guided-filter output: what the level analysis differentiates.
    smooth: B::Buffer,
    vel: B::Buffer,
    prev_vel: B::Buffer,
    y1: B::Buffer,
    y1_prev: B::Buffer,
    y2: B::Buffer,
    y2_prev: B::Buffer,
    level: B::Buffer,
    y: B::Buffer,
    state1: RegressionState,
    state2: RegressionState,
    has_vel: bool,
    has_prev_vel: bool,
    report1: SolveReport,
    report2: SolveReport,
}

/// The analysis of a sequence of frames of up to [`MAX_LAYERS`] depth layers.
pub struct Analyzer<B: AnalysisBackend> {
    dims: Dims,
    params: AnalysisParams,
    scales: SceneScales,
    layers: heapless::Vec<Layer<B>, MAX_LAYERS>,
    q: [B::Buffer; 3],
    features: B::Buffer,
    active: usize,
}

impl<B: AnalysisBackend> Analyzer<B> {
    /// An analyzer for `n_layers` layers (#D) of `dims` pixels.
    pub fn new(
        backend: &B,
        dims: Dims,
        n_layers: usize,
        params: AnalysisParams,
        scales: SceneScales,
    ) -> Result<Self, B::Error> {
        params.validate()?;
        scales.validate()?;
        if n_layers == 0 || n_layers > MAX_LAYERS {
            return Err(CoreError::InvalidParameter {
                name: "layers",
                value: n_layers as f64,
            }
            .into());
        }
        let n = dims.len();
        let mut layers = heapless::Vec::new();
        for _ in 0..n_layers {
            let mut depth = backend.alloc(n)?;
            backend.fill(&mut depth, EMPTY)?;
            let mut smooth = backend.alloc(n)?;
            backend.fill(&mut smooth, EMPTY)?;
            let layer = Layer {
                depth,
                smooth,
                vel: backend.alloc(n * VELOCITY_CHANNELS)?,
                prev_vel: backend.alloc(n * VELOCITY_CHANNELS)?,
                y1: backend.alloc(n)?,
                y1_prev: backend.alloc(n)?,
                y2: backend.alloc(n)?,
                y2_prev: backend.alloc(n)?,
                level: backend.alloc(n * FEATURE_CHANNELS)?,
                y: backend.alloc(n)?,
                state1: RegressionState::new(&params.solver),
                state2: RegressionState::new(&params.solver),
                has_vel: false,
                has_prev_vel: false,
                report1: SolveReport::default(),
                report2: SolveReport::default(),
            };
            // Capacity equals MAX_LAYERS and n_layers ≤ MAX_LAYERS.
            let _ = layers.push(layer);
        }
        Ok(Self {
            dims,
            params,
            scales,
            layers,
            q: [backend.alloc(n)?, backend.alloc(n)?, backend.alloc(n)?],
            features: backend.alloc(n * FEATURE_CHANNELS)?,
            active: n_layers,
        })
    }

    fn check_layer(&self, l: usize) -> Result<(), CoreError> {
        if l < self.layers.len() {
            Ok(())
        } else {
            Err(CoreError::InvalidParameter {
                name: "layer",
                value: l as f64,
            })
        }
    }

    /// Image size.
    pub fn dims(&self) -> Dims {
        self.dims
    }
    /// Number of layers (#D).
    pub fn layers(&self) -> usize {
        self.layers.len()
    }
    /// The parameters in force.
    pub fn params(&self) -> &AnalysisParams {
        &self.params
    }
    /// The scene scales in force.
    pub fn scales(&self) -> &SceneScales {
        &self.scales
    }

    /// Uploads layer `l` from host data: world-unit depth (non-finite = no fluid) and an
    /// optional velocity with 3 floats per pixel. `scratch` must hold `dims.len() * 4`
    /// floats (a host staging area the caller owns, so this needs no allocation).
    pub fn set_layer(
        &mut self,
        backend: &B,
        l: usize,
        depth_world: &[f32],
        velocity: Option<&[f32]>,
        scratch: &mut [f32],
    ) -> Result<(), B::Error> {
        let n = self.dims.len();
        self.check_layer(l)?;
        crate::error::check_len("depth", n, depth_world.len())?;
        crate::error::check_len("scratch", n * 4, scratch.len())?;
        let (norm, _) = scratch.split_at_mut(n);
        normalise_depth(depth_world, self.scales.depth_scale, norm);
        let layer = &mut self.layers[l];
        backend.upload(&mut layer.depth, norm)?;
        match velocity {
            Some(v) => {
                crate::error::check_len("velocity", n * 3, v.len())?;
                for i in 0..n {
                    let d = depth_world[i];
                    let (a, b, c) = (v[3 * i], v[3 * i + 1], v[3 * i + 2]);
                    let ok = d.is_finite() && a.is_finite() && b.is_finite() && c.is_finite();
                    let o = &mut scratch[4 * i..4 * i + 4];
                    if ok {
                        o.copy_from_slice(&[a, b, c, 1.0]);
                    } else {
                        o.copy_from_slice(&[0.0; 4]);
                    }
                }
                backend.upload(&mut self.layers[l].vel, scratch)?;
                self.layers[l].has_vel = true;
            }
            None => self.layers[l].has_vel = false,
        }
        Ok(())
    }

    /// Sets layer `l` from buffers already on the backend (a GPU capture): normalised depth
    /// and an optional 4-channel velocity.
    pub fn set_layer_buffers(
        &mut self,
        backend: &B,
        l: usize,
        depth: &B::Buffer,
        velocity: Option<&B::Buffer>,
    ) -> Result<(), B::Error> {
        self.check_layer(l)?;
        let layer = &mut self.layers[l];
        backend.copy(depth, &mut layer.depth)?;
        if let Some(v) = velocity {
            backend.copy(v, &mut layer.vel)?;
        }
        layer.has_vel = velocity.is_some();
        Ok(())
    }

    /// Space and time–space analysis of layer `l` (Algorithm 1 lines 3–12).
    pub fn analyze_layer(&mut self, backend: &B, l: usize) -> Result<SolveReport, B::Error> {
        self.check_layer(l)?;
        let dims = self.dims;
        let p = self.params;
        let multi = self.layers.len() > 1;
        let [q0, q1, q2] = &mut self.q;
        let layer = &mut self.layers[l];
        // With level analysis q_2 is kept per layer (`smooth`): filter straight into it.
        let q0: &mut B::Buffer = if multi { &mut layer.smooth } else { q0 };
        backend.guided_filter(dims, &layer.depth, p.radii[0], p.eps, q0)?;
        backend.guided_filter(dims, &layer.depth, p.radii[1], p.eps, q1)?;
        backend.guided_filter(dims, &layer.depth, p.radii[2], p.eps, q2)?;
        let vel = if layer.has_vel && layer.has_prev_vel {
            Some((&layer.vel, &layer.prev_vel))
        } else {
            None
        };
        backend.surface_features(
            dims,
            &layer.depth,
            [&*q0, &*q1, &*q2],
            vel,
            &FeatureScales::from(&self.scales),
            &mut self.features,
        )?;
        // With #D > 1, q_2 stays in `smooth` for the level analysis: differences across
        // peels of the raw buffers are dominated by the particle sampling (a peel's surface
        // is the tops of whichever particles remain); q_2 keeps real gaps and drops that
        // noise.
        let rep = backend.regress(
            dims,
            &self.features,
            &layer.y1_prev,
            &mut layer.y1,
            &mut layer.state1,
            &p,
        )?;
        layer.report1 = rep;
        if self.layers.len() == 1 {
            // No level term: y = y1 (blend is a clamp, already satisfied).
            let layer = &mut self.layers[l];
            backend.copy(&layer.y1, &mut layer.y)?;
        }
        Ok(rep)
    }

    /// Level analysis of layers 1.. and the final blend of every layer (lines 14–23).
    /// Does nothing for #D = 1.
    pub fn analyze_levels(&mut self, backend: &B) -> Result<(), B::Error> {
        let n = self.layers.len();
        if n == 1 {
            return Ok(());
        }
        let dims = self.dims;
        let p = self.params;
        let ls = LevelScales {
            depth_scale: self.scales.depth_scale,
            particle_diameter: self.scales.particle_diameter,
            lambda: self.scales.lambda,
            inv_v_ref: 1.0 / self.scales.v_ref,
        };
        let all_vel = self.layers.iter().all(|l| l.has_vel);
        for l in 1..n {
            {
                let depths: heapless::Vec<&B::Buffer, MAX_LAYERS> =
                    self.layers.iter().map(|x| &x.smooth).collect();
                let vels: heapless::Vec<&B::Buffer, MAX_LAYERS> =
                    self.layers.iter().map(|x| &x.vel).collect();
                backend.level_features(
                    dims,
                    l,
                    &depths,
                    if all_vel { Some(&vels) } else { None },
                    &ls,
                    &mut self.features,
                )?;
            }
            let layer = &mut self.layers[l];
            layer.report2 = backend.regress(
                dims,
                &self.features,
                &layer.y2_prev,
                &mut layer.y2,
                &mut layer.state2,
                &p,
            )?;
            // Keep this layer's level features for the blend without a copy.
            core::mem::swap(&mut self.features, &mut layer.level);
        }
        for l in 0..n {
            let layer = &mut self.layers[l];
            let level = if l == 0 {
                None
            } else {
                Some((&layer.y2, &layer.level))
            };
            backend.blend(
                dims,
                l,
                &layer.y1,
                level,
                [p.omega1, p.omega2],
                &mut layer.y,
            )?;
        }
        Ok(())
    }

    /// The final criterion of layer `l` (after [`Self::analyze_layer`] and, for #D > 1,
    /// [`Self::analyze_levels`]). The accessors below panic for `l ≥ layers()`, like
    /// slice indexing: the layer count is the caller's own constant.
    pub fn y(&self, l: usize) -> &B::Buffer {
        &self.layers[l].y
    }
    /// The surface regression result y1 of layer `l`.
    pub fn y1(&self, l: usize) -> &B::Buffer {
        &self.layers[l].y1
    }
    /// The normalised depth of layer `l`.
    pub fn depth(&self, l: usize) -> &B::Buffer {
        &self.layers[l].depth
    }
    /// The surface features of the last layer analysed (4 channels), valid after
    /// [`Self::analyze_layer`] and until [`Self::analyze_levels`] (which reuses the buffer).
    pub fn last_features(&self) -> &B::Buffer {
        &self.features
    }
    /// θ of the surface regression of layer `l`.
    pub fn theta(&self, l: usize) -> [f64; 4] {
        self.layers[l].state1.theta
    }
    /// The solve reports of layer `l`: (surface, level).
    pub fn reports(&self, l: usize) -> (SolveReport, SolveReport) {
        (self.layers[l].report1, self.layers[l].report2)
    }
    /// Number of layers analysed this frame.
    pub fn active(&self) -> usize {
        self.active
    }

    /// Ends the frame: this frame's y and velocity become the previous frame's.
    pub fn end_frame(&mut self, backend: &B) -> Result<(), B::Error> {
        for layer in self.layers.iter_mut() {
            core::mem::swap(&mut layer.y1, &mut layer.y1_prev);
            core::mem::swap(&mut layer.y2, &mut layer.y2_prev);
            if layer.has_vel {
                core::mem::swap(&mut layer.vel, &mut layer.prev_vel);
                layer.has_prev_vel = true;
            } else {
                layer.has_prev_vel = false;
            }
        }
        let _ = backend;
        Ok(())
    }
}
