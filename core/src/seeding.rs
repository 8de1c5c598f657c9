//! Seeding of diffuse particles at the projected-grid nodes (paper §5.1, §6.4; docs/DESIGN.md §4.1):
//! the per-node, per-slot math every backend evaluates identically.
//! (Over 600 lines by a few: the emission law, the per-slot draws and their documented
//! index layout are one contract every backend mirrors; the tests are in `seeding/tests.rs`.)
//!
//! ## The emission law
//! Let `τ = √(d_p/|g|)` be the scene's time scale and `ρ(y) = clamp((y − y_min)/(1 − y_min),
//! 0, 1)` the emission ramp of the criterion (0 up to `y_min`: still water, whose criterion
//! is ≈ 0, emits nothing). Each node (pixel with fluid in its surface layer) has `n_seed`
//! candidate slots per step. Slot k draws a depth `d_k` uniformly along the node's column,
//! from the surface layer to the deepest fluid layer plus `column_pad·d_p` (so a single
//! layer still has the thickness of a particle), evaluates `y_All(d_k)` by
//! [`crate::level::interpolate_column`], and is accepted with probability
//!
//! `p_k = min(1, rate · w · e_c · ρ(y_All(d_k)) · κ(v_f(d_k)) · (dt/τ) / n_seed)`
//!
//! (0 where `d_k` lies more than `max_gap` below the layer above it: a gap wider than the
//! peel thickness is air), with `κ` the kinetic gate ([`kinetic_gate`]): linear in the fluid's kinetic energy
//! `|v_f|²` between `speed_min` and `speed_max` (in units of `√(|g|·ℓ)`, defaults 2 and
//! 4; ℓ = [`SeedParams::speed_length`], the scene's width / 192, or d_p), so water at rest or barely moving emits nothing, whatever its sampling pattern
//! makes the image features read (Ihmsen et al. 2012 gate their potentials the same way).
//!
//! where `rate` is the emission rate per node of weight 1 per unit τ at full criterion,
//! `w` the node weight ([`SeedParams::node_weight`]) and `e_c` the emission scale of the
//! class `c` the seed has at birth. One uniform `u_k` decides:
//! accepted iff `u_k < p_k`. Hence at most `n_seed` seeds per node per step, and the
//! expected number of class-c seeds of a node in one step is
//!
//! `E = rate · w · e_c · (dt/τ) · ⟨ρ·κ⟩_column`   (⟨·⟩: mean along the column).
//!
//! **Node weight: the amount per fluid particle.** Front ends set `w` =
//! [`crate::params::node_weight`]: `(s/d_p)²·(L/d_p)/32`, the d_p-cubes of fluid in a
//! column of the node's footprint `s²` and depth `L = √(Lx·Lz)` (the side of the captured
//! area), in units of that count at the presets' resolution (96 cells across, three pixels a
//! cell: ≈ 32). With `w = 1` a finer grid of the same scene has more fluid particles (×8
//! for twice the cells) but only ×4 the nodes, so the diffuse count per fluid particle fell
//! as 1/resolution; with `w` it does not, and a change of pixel size alone (×4 the nodes,
//! ¼ the weight) leaves the amount as it was.
//!
//! **Step invariance.** E is proportional to dt, so over a fixed simulated time T the
//! expected amount is `rate · w · e_c · ⟨ρ⟩ · T/τ` for any step size — as long as no `p_k`
//! reaches 1, i.e. `dt ≤ n_seed·τ/(rate·w·max e_c)` ([`SeedParams::max_invariant_dt`]);
//! saturated slots are counted so a caller sees when that bound is broken.
//!
//! **Scale invariance.** At equal dimensionless time `T̂ = T·√(|g|/L)`, `T/τ =
//! T̂·√(L/d_p)`, and `L/d_p` is fixed when a scene is scaled with the same cell count
//! (d_p and the pixels scale with L, so `w` is unchanged). So the same number of nodes
//! emits the same amount.
//!
//! ## Position, velocity, lifetime
//! * Position: uniform in the node's footprint (the pixel square in x, z) at depth `d_k`:
//!   `y = camera_y − d_k` (the camera looks down −y).
//! * Velocity `v_dp = v_f + v_random`: `v_f` interpolated along the column like `y_All`
//!   from the layers' velocity images; `v_random` uniform in the cube `[−j, j]³` with
//!   `j = jitter·√(|g|·d_p)`, so it scales with the scene's speeds (Froude scaling).
//! * Lifetime `t_life = |v_f| · L_c/|g|` with `L_c` the dimensionless lifetime scale of the
//!   class at birth ([`crate::diffuse::initial_lifetime`] with scale `L_c/|g|`). In scene
//!   units `t_life/τ = L_c·|v_f|/√(|g|·d_p)`: a dimensionless speed times a dimensionless
//!   scale, so lifetimes scale like every other time. `L_c ≈ 9.81` reproduces the paper's
//!   literal `t_life = |v_f|` (SI units, g = 9.81).
//!
//! ## Random numbers
//! Every draw is [`crate::rng::uniform`] of the counter `(seed, step, node, slot·8 + k)`
//! with `k` = [`draw`]`::*`, so any backend and any thread count draws the same numbers.
//!
//! (Over 600 lines: the stage, with the derivation of its law in these docs, runs to line
//! ~640; the unit tests of the emission law, the node weight, the kinetic gate and the
//! air-gap rule follow. Splitting the tests out is left to the file-split work of issue 13.)

use crate::diffuse::{initial_lifetime, Class};
use crate::error::CoreError;
use crate::image::{is_fluid, Dims};
use crate::level::{interpolate_column, MAX_LAYERS};
use crate::math::clamp01;
use crate::particles::DiffuseParticle;
use crate::rng::{uniform, Counter};
use glam::Vec3;

/// The scene's time scale `τ = √(d_p/|g|)`.
#[inline]
pub fn time_scale(particle_diameter: f32, g: f32) -> f32 {
    libm::sqrtf(particle_diameter / g)
}

/// The scene's speed scale `√(|g|·d_p)` (= d_p/τ).
#[inline]
pub fn speed_scale(particle_diameter: f32, g: f32) -> f32 {
    libm::sqrtf(g * particle_diameter)
}

/// The emission ramp `ρ(y) = clamp((y − y_min)/(1 − y_min), 0, 1)`; 0 for NaN.
#[inline]
pub fn emission_ramp(y: f32, y_min: f32) -> f32 {
    clamp01((y - y_min) / (1.0 - y_min))
}

/// The kinetic gate of a slot (after Ihmsen et al. 2012's kinetic-energy factor): linear
/// in the fluid's kinetic energy `|v_f|²` from 0 at `lo2` to 1 at `lo2 + 1/inv_span`;
/// `inv_span = 0` means no gate (1). Water at rest — whatever its sampling pattern reads
/// as — emits nothing, and a slow free surface (a column starting to fall) neither.
#[inline]
pub fn kinetic_gate(v: Vec3, lo2: f32, inv_span: f32) -> f32 {
    if !(inv_span > 0.0) {
        return 1.0;
    }
    let v2 = v.x * v.x + v.y * v.y + v.z * v.z;
    clamp01((v2 - lo2) * inv_span)
}

/// A slot's acceptance probability per unit class scale at depth `d` of `col`:
/// `p_unit·ρ(y_All(d))·κ(v_f(d))`, and 0 where `d` lies more than `max_gap` below the layer
/// above it (air between two layers).
#[inline]
pub fn slot_probability(ctx: &SeedContext, col: &Column, d: f32) -> f32 {
    let above = col.lerp_weights(d).0;
    if d - col.depth[above] > ctx.max_gap {
        return 0.0;
    }
    ctx.p_unit
        * emission_ramp(col.y_at(d), ctx.y_min)
        * kinetic_gate(col.velocity_at(d), ctx.gate_lo2, ctx.gate_inv_span)
}

/// Which draw of a slot a counter index names: `index = slot·SLOT_STRIDE + k`.
pub mod draw {
    /// Counter indices per slot.
    pub const SLOT_STRIDE: u32 = 8;
    /// The acceptance uniform u.
    pub const ACCEPT: u32 = 0;
    /// Depth along the column.
    pub const DEPTH: u32 = 1;
    /// x within the footprint.
    pub const FOOT_X: u32 = 2;
    /// z within the footprint.
    pub const FOOT_Z: u32 = 3;
    /// First of three components of v_random.
    pub const JITTER: u32 = 4;
}

/// The counter of draw `k` of slot `slot` at `node` in step `step`.
#[inline]
pub fn slot_counter(seed: u32, step: u32, node: u32, slot: u32, k: u32) -> Counter {
    Counter {
        seed,
        frame: step,
        node,
        index: slot.wrapping_mul(draw::SLOT_STRIDE).wrapping_add(k),
    }
}

/// The orthographic camera's pixel grid in the world: pixel (i, j) covers
/// `x ∈ [origin_x + i·s, origin_x + (i+1)·s)`, `z ∈ [origin_z + j·s, origin_z + (j+1)·s)`
/// (`s` = pixel size), and a depth `d` (world units, distance below the camera plane) is
/// the height `y = camera_y − d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedGrid {
    /// Pixels (nodes) per row and rows.
    pub dims: Dims,
    /// World x of the left edge of column 0.
    pub origin_x: f32,
    /// World z of the edge of row 0.
    pub origin_z: f32,
    /// Pixel side, world units.
    pub pixel_size: f32,
    /// World height of the camera plane.
    pub camera_y: f32,
}

impl ProjectedGrid {
    /// Finite values and a positive pixel size.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(self.pixel_size.is_finite() && self.pixel_size > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "pixel_size",
                value: self.pixel_size as f64,
            });
        }
        for (name, v) in [
            ("origin_x", self.origin_x),
            ("origin_z", self.origin_z),
            ("camera_y", self.camera_y),
        ] {
            if !v.is_finite() {
                return Err(CoreError::InvalidParameter {
                    name,
                    value: v as f64,
                });
            }
        }
        Ok(())
    }
}

/// The seeding controls, all in scene units (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeedParams {
    /// Candidate slots per node per step (the paper's `n_seed`).
    pub n_seed: u32,
    /// Expected seeds per node of weight 1 per unit τ at full criterion and emission scale 1.
    pub rate: f32,
    /// The node's weight `w`: every node's emission is multiplied by it. Front ends set
    /// [`crate::params::node_weight`] of the pixel size, d_p and the captured area, the
    /// node's share of the fluid (∝ pixel²/d_p³), so the amount per fluid particle does not
    /// depend on the resolution; 1 (the default) is the plain per-node law.
    pub node_weight: f32,
    /// Criterion below which nothing is emitted, in [0, 1).
    pub y_min: f32,
    /// Emission scale `e_c` per class, indexed by the class code (spray, foam, bubble).
    pub emission_scale: [f32; 3],
    /// Lifetime scale `L_c` per class (dimensionless; `t_life = L_c·|v_f|/|g|`).
    pub lifetime_scale: [f32; 3],
    /// Extra depth below the deepest layer, in particle diameters.
    pub column_pad: f32,
    /// Half-width of the v_random cube, in units of `√(|g|·d_p)`.
    pub jitter: f32,
    /// The kinetic gate ([`kinetic_gate`]): below this fluid speed, in units of
    /// `√(|g|·ℓ)` (ℓ = [`SeedParams::speed_length`]), a slot emits nothing.
    pub speed_min: f32,
    /// At and above this speed (same units) the gate is open; 0 turns the gate off.
    pub speed_max: f32,
    /// The length ℓ (world units) of the gate's speed unit `√(|g|·ℓ)`; 0 means ℓ = d_p.
    /// Front ends set [`crate::params::speed_length`] of the scene's width, so the gate
    /// opens at the same speed in m/s at every resolution of a scene (with ℓ = d_p a finer
    /// grid would gate less); scaling the scene scales ℓ with it.
    pub speed_length: f32,
    /// Air between layers: a slot whose depth lies more than this many particle diameters
    /// below the layer above it emits nothing (a gap larger than the peel thickness λ is
    /// air, not liquid). The default 4 is λ = 3 d_p with one d_p to spare.
    pub max_gap: f32,
}

impl Default for SeedParams {
    fn default() -> Self {
        Self {
            n_seed: 4,
            rate: 3.0,
            node_weight: 1.0,
            y_min: 0.1,
            emission_scale: [1.0; 3],
            lifetime_scale: [10.0; 3],
            column_pad: 0.5,
            jitter: 0.25,
            speed_min: 2.0,
            speed_max: 4.0,
            speed_length: 0.0,
            max_gap: 4.0,
        }
    }
}

impl SeedParams {
    /// Finite, non-negative controls and `y_min ∈ [0, 1)`.
    pub fn validate(&self) -> Result<(), CoreError> {
        let nonneg = crate::error::check_nonneg;
        nonneg("rate", self.rate)?;
        nonneg("node_weight", self.node_weight)?;
        nonneg("column_pad", self.column_pad)?;
        nonneg("jitter", self.jitter)?;
        nonneg("speed_min", self.speed_min)?;
        nonneg("speed_max", self.speed_max)?;
        nonneg("speed_length", self.speed_length)?;
        nonneg("max_gap", self.max_gap)?;
        if self.speed_max > 0.0 && self.speed_max <= self.speed_min {
            return Err(CoreError::InvalidParameter {
                name: "speed_max",
                value: self.speed_max as f64,
            });
        }
        for &e in &self.emission_scale {
            nonneg("emission_scale", e)?;
        }
        for &l in &self.lifetime_scale {
            nonneg("lifetime_scale", l)?;
        }
        if !(self.y_min.is_finite() && (0.0..1.0).contains(&self.y_min)) {
            return Err(CoreError::InvalidParameter {
                name: "y_min",
                value: self.y_min as f64,
            });
        }
        Ok(())
    }

    /// The same controls for a scene captured with pixels of `pixel_size` over an area
    /// `width × depth` (world units, x and z) with particles of diameter `particle_diameter`:
    /// the kinetic gate's length ℓ = [`crate::params::speed_length`] of the larger side and
    /// the [`crate::params::node_weight`], as `spindrift run` and `enhance` set them.
    pub fn for_scene(
        mut self,
        pixel_size: f32,
        particle_diameter: f32,
        width: f32,
        depth: f32,
    ) -> Result<Self, CoreError> {
        self.node_weight = crate::params::node_weight(pixel_size, particle_diameter, width, depth)?;
        self.speed_length = crate::params::speed_length(width.max(depth));
        Ok(self)
    }

    /// The largest emission scale.
    pub fn max_emission_scale(&self) -> f32 {
        self.emission_scale.iter().fold(0.0f32, |a, &b| a.max(b))
    }

    /// The longest step for which no slot saturates (`p_k < 1` everywhere), so that the
    /// emitted amount is exactly proportional to dt: `n_seed·τ/(rate·w·max e_c)` (∞ without
    /// emission).
    pub fn max_invariant_dt(&self, particle_diameter: f32, g: f32) -> f32 {
        let r = self.rate * self.node_weight * self.max_emission_scale();
        if r > 0.0 {
            self.n_seed as f32 * time_scale(particle_diameter, g) / r
        } else {
            f32::INFINITY
        }
    }
}

/// Everything the seeding kernel needs for one step, in world units (a GPU uniform block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeedContext {
    /// The run's seed.
    pub seed: u32,
    /// The step number (the counter's frame word).
    pub step: u32,
    /// The projected grid.
    pub grid: ProjectedGrid,
    /// Slots per node.
    pub n_seed: u32,
    /// `rate·w·(dt/τ)/n_seed`: a slot's acceptance probability per unit ramp and class scale.
    pub p_unit: f32,
    /// The ramp's threshold.
    pub y_min: f32,
    /// `e_c` per class code.
    pub emission_scale: [f32; 3],
    /// `max e_c`: candidates with `u ≥ p_unit·ρ·max e_c` are rejected before classification.
    pub max_emission_scale: f32,
    /// `L_c/|g|` per class code, s²/m.
    pub lifetime_per_speed: [f32; 3],
    /// `column_pad·d_p`, world units.
    pub pad: f32,
    /// `jitter·√(|g|·d_p)`, world units per second.
    pub jitter: f32,
    /// `(speed_min·√(|g|·d_p))²`, (m/s)².
    pub gate_lo2: f32,
    /// `1/((speed_max² − speed_min²)·|g|·d_p)`, or 0 without a gate.
    pub gate_inv_span: f32,
    /// `max_gap·d_p`, world units.
    pub max_gap: f32,
}

impl SeedContext {
    /// The context of step `step` of length `dt` (seconds, finite, ≥ 0) for a scene with
    /// particle diameter `d_p` and gravity magnitude `g`.
    pub fn new(
        params: &SeedParams,
        grid: &ProjectedGrid,
        particle_diameter: f32,
        g: f32,
        seed: u32,
        step: u32,
        dt: f32,
    ) -> Result<Self, CoreError> {
        params.validate()?;
        grid.validate()?;
        if !(particle_diameter.is_finite() && particle_diameter > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "particle_diameter",
                value: particle_diameter as f64,
            });
        }
        if !(g.is_finite() && g > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "gravity",
                value: g as f64,
            });
        }
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "dt",
                value: dt as f64,
            });
        }
        let tau = time_scale(particle_diameter, g);
        let p_unit = if params.n_seed == 0 {
            0.0
        } else {
            params.rate * params.node_weight * (dt / tau) / params.n_seed as f32
        };
        let l = params.lifetime_scale;
        let gate_gl = g * if params.speed_length > 0.0 {
            params.speed_length
        } else {
            particle_diameter
        };
        Ok(Self {
            seed,
            step,
            grid: *grid,
            n_seed: params.n_seed,
            p_unit,
            y_min: params.y_min,
            emission_scale: params.emission_scale,
            max_emission_scale: params.max_emission_scale(),
            lifetime_per_speed: [l[0] / g, l[1] / g, l[2] / g],
            pad: params.column_pad * particle_diameter,
            jitter: params.jitter * speed_scale(particle_diameter, g),
            gate_lo2: params.speed_min * params.speed_min * gate_gl,
            gate_inv_span: if params.speed_max > 0.0 {
                1.0 / ((params.speed_max * params.speed_max - params.speed_min * params.speed_min)
                    * gate_gl)
            } else {
                0.0
            },
            max_gap: params.max_gap * particle_diameter,
        })
    }
}

/// One layer as the seeding stage reads it: world-unit depth per pixel (non-finite, or at
/// least [`crate::image::EMPTY_THRESHOLD`], where the layer has no fluid), velocity with 3
/// floats per pixel, and the final criterion y of the layer per pixel.
#[derive(Debug)]
pub struct SeedLayer<'a, B: ?Sized> {
    /// Depth below the camera plane, world units.
    pub depth_world: &'a B,
    /// Velocity, 3 floats per pixel, world units per second.
    pub velocity: &'a B,
    /// The layer's criterion y ∈ [0, 1].
    pub y: &'a B,
}

// Manual impls: derives would demand `B: Clone`, which `[f32]` is not.
impl<B: ?Sized> Clone for SeedLayer<'_, B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<B: ?Sized> Copy for SeedLayer<'_, B> {}

/// A layer on host slices (what `DiffuseSystem::step` takes).
pub type LayerView<'a> = SeedLayer<'a, [f32]>;

/// Checks one layer's lengths against `n` pixels.
pub fn check_layer(l: &LayerView<'_>, n: usize) -> Result<(), CoreError> {
    crate::error::check_len("layer depth_world", n, l.depth_world.len())?;
    crate::error::check_len("layer velocity", 3 * n, l.velocity.len())?;
    crate::error::check_len("layer y", n, l.y.len())
}

/// [`Column::may_emit`] read straight from the layers (depth and y only): the cheap test
/// that lets a backend skip a still-water node before gathering its column.
#[inline]
pub fn column_may_emit(node: usize, layers: &[LayerView<'_>], y_min: f32) -> bool {
    for l in layers.iter().take(MAX_LAYERS) {
        let (Some(&d), Some(&y)) = (l.depth_world.get(node), l.y.get(node)) else {
            return false;
        };
        if !is_fluid(d) || l.velocity.len() < 3 * node + 3 {
            return false;
        }
        if y.is_finite() && clamp01(y) > y_min {
            return true;
        }
    }
    false
}

/// One node's column: the layers that hold fluid there, from the surface down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Column {
    /// World depth per layer.
    pub depth: [f32; MAX_LAYERS],
    /// Criterion per layer (non-finite read as 0, clamped to [0, 1]).
    pub y: [f32; MAX_LAYERS],
    /// Velocity per layer (non-finite read as 0).
    pub velocity: [Vec3; MAX_LAYERS],
    /// Consecutive layers with fluid from the surface (0: the node emits nothing).
    pub layers: usize,
}

impl Column {
    /// Gathers pixel `node` of up to [`MAX_LAYERS`] layers (lengths checked by the caller
    /// with [`check_layer`]; a short layer ends the column).
    pub fn gather(node: usize, layers: &[LayerView<'_>]) -> Self {
        let mut c = Column {
            depth: [0.0; MAX_LAYERS],
            y: [0.0; MAX_LAYERS],
            velocity: [Vec3::ZERO; MAX_LAYERS],
            layers: 0,
        };
        for l in layers.iter().take(MAX_LAYERS) {
            let (Some(&d), Some(&y), Some(v)) = (
                l.depth_world.get(node),
                l.y.get(node),
                l.velocity.get(3 * node..3 * node + 3),
            ) else {
                break;
            };
            if !is_fluid(d) {
                break;
            }
            let k = c.layers;
            c.depth[k] = d;
            c.y[k] = if y.is_finite() { clamp01(y) } else { 0.0 };
            let v = Vec3::new(v[0], v[1], v[2]);
            c.velocity[k] = if v.is_finite() { v } else { Vec3::ZERO };
            c.layers += 1;
        }
        c
    }

    /// True if some layer's criterion exceeds `y_min`. Otherwise the interpolated
    /// criterion is at most `y_min` everywhere along the column (linear interpolation
    /// stays between its ends), so no slot can be accepted and the node can be skipped.
    #[inline]
    pub fn may_emit(&self, y_min: f32) -> bool {
        self.y[..self.layers].iter().any(|&y| y > y_min)
    }

    /// The interpolation of the layers' values at depth `d` by the rule of
    /// [`interpolate_column`]: `(i0, i1, t)` with value `(1 − t)·a[i0] + t·a[i1]`.
    /// Requires `layers ≥ 1`.
    #[inline]
    pub fn lerp_weights(&self, d: f32) -> (usize, usize, f32) {
        let n = self.layers;
        if d <= self.depth[0] {
            return (0, 0, 0.0);
        }
        for l in 1..n {
            if d <= self.depth[l] {
                let span = self.depth[l] - self.depth[l - 1];
                let t = if span > 0.0 {
                    (d - self.depth[l - 1]) / span
                } else {
                    1.0
                };
                return (l - 1, l, t.clamp(0.0, 1.0));
            }
        }
        (n - 1, n - 1, 0.0)
    }

    /// The fluid velocity at depth `d`, interpolated like `y_All`.
    #[inline]
    pub fn velocity_at(&self, d: f32) -> Vec3 {
        let (a, b, t) = self.lerp_weights(d);
        self.velocity[a] + (self.velocity[b] - self.velocity[a]) * t
    }

    /// `y_All` at depth `d` ([`interpolate_column`]).
    #[inline]
    pub fn y_at(&self, d: f32) -> f32 {
        interpolate_column(d, &self.depth[..self.layers], &self.y[..self.layers])
    }
}

/// A slot that passed the cheap acceptance test against the largest emission scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Position in the world.
    pub position: Vec3,
    /// Initial velocity `v_f + v_random`.
    pub velocity: Vec3,
    /// The fluid velocity `v_f` (the lifetime's speed).
    pub fluid_velocity: Vec3,
    /// The acceptance uniform.
    pub u: f32,
    /// `p_unit·ρ(y_All(d))`: the acceptance probability per unit class scale (unclamped).
    pub p: f32,
}

impl Candidate {
    /// Accepted for a seed of emission scale `e`: `u < p·e` (eq. of the module docs; `u <
    /// 1` always, so `p·e ≥ 1` accepts surely — the `min(1, ·)`).
    #[inline]
    pub fn accepts(&self, e: f32) -> bool {
        self.u < self.p * e
    }
}

/// Slot `slot` of node `node` (flat pixel index): the depth and acceptance draws, and for a
/// slot that passes `u < p·max e_c` the position and velocity draws. `None` where the node
/// has no fluid or the slot is rejected. Also returns whether the slot is saturated
/// (`p·max e_c ≥ 1`).
#[inline]
pub fn seed_slot(
    ctx: &SeedContext,
    node: u32,
    col: &Column,
    slot: u32,
) -> (Option<Candidate>, bool) {
    if col.layers == 0 {
        return (None, false);
    }
    let r = |k| uniform(slot_counter(ctx.seed, ctx.step, node, slot, k));
    let u = r(draw::ACCEPT);
    let top = col.depth[0];
    let bottom = col.depth[col.layers - 1] + ctx.pad;
    let d = top + (bottom - top) * r(draw::DEPTH);
    let p = slot_probability(ctx, col, d);
    let pm = p * ctx.max_emission_scale;
    let saturated = pm >= 1.0;
    if pm.is_nan() || u >= pm {
        return (None, saturated);
    }
    let w = ctx.grid.dims.width.max(1);
    let (i, j) = ((node % w) as f32, (node / w) as f32);
    let s = ctx.grid.pixel_size;
    let position = Vec3::new(
        ctx.grid.origin_x + (i + r(draw::FOOT_X)) * s,
        ctx.grid.camera_y - d,
        ctx.grid.origin_z + (j + r(draw::FOOT_Z)) * s,
    );
    let v_f = col.velocity_at(d);
    let jit = |k| ctx.jitter * (2.0 * r(draw::JITTER + k) - 1.0);
    let velocity = v_f + Vec3::new(jit(0), jit(1), jit(2)); // v_dp = v_f + v_random (§5.1)
    (
        Some(Candidate {
            position,
            velocity,
            fluid_velocity: v_f,
            u,
            p,
        }),
        saturated,
    )
}

/// The seed a candidate accepted as class `class` becomes: `t_life = |v_f|·L_c/|g|`
/// (paper §5.1).
#[inline]
pub fn seed_particle(c: &Candidate, class: Class, ctx: &SeedContext) -> DiffuseParticle {
    let life = initial_lifetime(c.fluid_velocity, ctx.lifetime_per_speed[class as usize]);
    DiffuseParticle::new(c.position, c.velocity, life, class)
}

#[cfg(test)]
mod tests;
