//! Seeding of diffuse particles at the projected-grid nodes (paper §5.1, §6.4; docs/DESIGN.md §4.1):
//! the per-node, per-slot math every backend evaluates identically.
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
//! This file holds the per-node and per-slot functions of the stage; `seeding/params.rs`
//! its controls and their per-frame constants ([`ProjectedGrid`], [`SeedParams`],
//! [`SeedContext`]); `seeding/tests.rs` the unit tests of the emission law, the node
//! weight, the kinetic gate and the air-gap rule.

use crate::diffuse::{initial_lifetime, Class};
use crate::error::CoreError;
use crate::image::is_fluid;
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

mod params;

pub use params::{ProjectedGrid, SeedContext, SeedParams};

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
