//! Diffuse-particle stages (paper §5.2, §6.4, §6.5; docs/DESIGN.md §4): the particle record every
//! backend stores, the per-particle math it maps over its pool, the [`Collider`] trait for
//! solids, and the kernel trait [`ParticleStages`].
//! (Over 600 lines: the pool record, the per-particle laws and the `ParticleStages` trait
//! with its implementor notes are the one spec the CPU and WGSL stages follow; the tests are
//! in `particles/tests.rs`.)
//!
//! ## One step of the diffuse system
//! 1. [`ParticleStages::bin_fluid`] — a uniform-grid spatial hash of the fluid particles
//!    ([`HashGridSpec`], a counting sort by cell, particles of a cell in input order; the
//!    backend picks the cell sides).
//! 2. [`ParticleStages::seed`] — per projected-grid node, up to `n_seed` candidates
//!    ([`crate::seeding`]), classified at birth, appended to the pool; seeds that do not fit
//!    are dropped and counted.
//! 3. [`ParticleStages::classify`] — per particle: the number of fluid particles within the
//!    radius ([`crate::diffuse::classify`]) and the kernel-weighted fluid velocity
//!    ([`kernel_weight`], paper §6.5).
//! 4. [`ParticleStages::advect`] — the class's force law ([`advect_particle`], eq. 15 with
//!    the corrected drag), solids ([`collide_solid`]), walls ([`collide_walls`]), the foam
//!    lifetime.
//! 5. [`ParticleStages::compact`] — the paper's partition: living particles (`t_life > 0`)
//!    move to the front, *in their relative order*, so a seeded run repeats exactly.
//!
//! ## For users
//! The CPU backend wraps the five stages in one `DiffuseSystem::step`; use that.
//!
//! ## For implementors
//! A GPU backend stores [`DiffuseParticle`] as is (32 bytes, the layout of a WGSL
//! `struct { position: vec3<f32>, lifetime: f32, velocity: vec3<f32>, class: u32 }`),
//! appends seeds with an atomic counter (or, to repeat the CPU order bit for bit, a prefix
//! sum over the per-node seed counts in node order), compacts by a prefix sum over the
//! alive flags, and evaluates the pure functions of this module and of
//! [`crate::seeding`] line for line. [`Collider`] is a host trait: a GPU backend samples it
//! into a signed-distance grid once per step, or runs `advect` for the particles near
//! solids on the host.
//!
//! (Over 600 lines: three stages that share the particle type (classification, advection,
//! compaction), ~720 lines, then their unit tests; splitting per stage is issue 13's work.)

use crate::diffuse::{
    bubble_velocity_exact, bubble_velocity_step, foam_step, spray_step, Class, ClassThresholds,
};
use crate::error::CoreError;
use crate::seeding::{SeedContext, SeedLayer};
use crate::traits::Backend;
use glam::Vec3;

/// Sprite diameters of spray, foam and bubbles, in particle diameters d_p: the renderer's
/// default `look.diffuse_size`, and half of it times d_p is the `pscale` (radius) the
/// diffuse PLY files carry for instancing in Blender or Houdini.
pub const SPRITE_DIAMETER: [f32; 3] = [0.55, 1.6, 0.6];

/// One diffuse particle: the record every backend stores (`#[repr(C)]`, 32 bytes, no
/// padding, the layout of the WGSL struct of the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[repr(C)]
pub struct DiffuseParticle {
    /// Position, world units.
    pub position: [f32; 3],
    /// Remaining lifetime `t_life`, seconds; removed at the next compaction once `≤ 0`.
    pub lifetime: f32,
    /// Velocity, world units per second.
    pub velocity: [f32; 3],
    /// [`Class`] code (0 spray, 1 foam, 2 bubble).
    pub class: u32,
}

const _: () = assert!(core::mem::size_of::<DiffuseParticle>() == 32);
const _: () = assert!(core::mem::align_of::<DiffuseParticle>() == 4);

impl DiffuseParticle {
    /// A particle of the given class.
    pub fn new(position: Vec3, velocity: Vec3, lifetime: f32, class: Class) -> Self {
        Self {
            position: position.to_array(),
            lifetime,
            velocity: velocity.to_array(),
            class: class as u32,
        }
    }
    /// Position as a vector.
    #[inline]
    pub fn pos(&self) -> Vec3 {
        Vec3::from_array(self.position)
    }
    /// Velocity as a vector.
    #[inline]
    pub fn vel(&self) -> Vec3 {
        Vec3::from_array(self.velocity)
    }
    /// The class; a code outside 0..=2 (only from foreign data) reads as spray.
    #[inline]
    pub fn class(&self) -> Class {
        Class::from_code(self.class as u8)
            .filter(|_| self.class <= 2)
            .unwrap_or(Class::Spray)
    }
    /// True while `t_life > 0` (NaN counts as dead).
    #[inline]
    pub fn is_alive(&self) -> bool {
        self.lifetime > 0.0
    }
    /// The eight 32-bit words of the record, in memory order: what a bit-exact comparison
    /// or an upload to a device compares or copies.
    pub fn to_words(&self) -> [u32; 8] {
        let [x, y, z] = self.position;
        let [u, v, w] = self.velocity;
        [
            x.to_bits(),
            y.to_bits(),
            z.to_bits(),
            self.lifetime.to_bits(),
            u.to_bits(),
            v.to_bits(),
            w.to_bits(),
            self.class,
        ]
    }
    /// The record from its eight words (inverse of [`Self::to_words`]).
    pub fn from_words(w: [u32; 8]) -> Self {
        let f = f32::from_bits;
        Self {
            position: [f(w[0]), f(w[1]), f(w[2])],
            lifetime: f(w[3]),
            velocity: [f(w[4]), f(w[5]), f(w[6])],
            class: w[7],
        }
    }
}

/// An axis-aligned box: the simulation domain (its walls) and the extent of the hash grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// A box from its corners.
    pub const fn new(min: Vec3, max: Vec3) -> Self {
        Self { min, max }
    }
    /// Finite corners with `min < max` on every axis.
    pub fn validate(&self) -> Result<(), CoreError> {
        for a in 0..3 {
            let (lo, hi) = (self.min[a], self.max[a]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(CoreError::InvalidParameter {
                    name: "domain",
                    value: (hi - lo) as f64,
                });
            }
        }
        Ok(())
    }
    /// True if `p` lies in the closed box.
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// Counts of living particles per class.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClassCounts {
    /// Spray particles.
    pub spray: u32,
    /// Foam particles.
    pub foam: u32,
    /// Bubble particles.
    pub bubble: u32,
}

impl ClassCounts {
    /// Adds one particle of class `c`.
    #[inline]
    pub fn add(&mut self, c: Class) {
        match c {
            Class::Spray => self.spray += 1,
            Class::Foam => self.foam += 1,
            Class::Bubble => self.bubble += 1,
        }
    }
    /// The count of one class.
    pub fn get(&self, c: Class) -> u32 {
        match c {
            Class::Spray => self.spray,
            Class::Foam => self.foam,
            Class::Bubble => self.bubble,
        }
    }
    /// All classes together.
    pub fn total(&self) -> u32 {
        self.spray + self.foam + self.bubble
    }
    /// Element-wise sum (an exact, order-independent reduction).
    pub fn merged(self, o: Self) -> Self {
        Self {
            spray: self.spray + o.spray,
            foam: self.foam + o.foam,
            bubble: self.bubble + o.bubble,
        }
    }
}

/// What one seeding pass did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeedReport {
    /// Seeds written into the pool.
    pub seeded: u32,
    /// Accepted seeds that did not fit into the pool (paper §6.4's capacity).
    pub dropped: u32,
    /// Candidate slots whose acceptance probability reached 1: while this is non-zero the
    /// step is too long for the rate, and the emitted amount no longer grows with `dt`
    /// ([`crate::seeding::SeedParams::max_invariant_dt`]).
    pub saturated: u32,
    /// Seeds per class at birth.
    pub per_class: ClassCounts,
}

// ---------------------------------------------------------------------------------------
// The spatial hash of the fluid particles.

/// A uniform grid over a box: cells of sides `cell` (per axis), `dims` cells per axis, the
/// flat index `x + nx·(y + ny·z)` (x fastest, so consecutive cells of one row are
/// contiguous in a grid sorted by cell). Points outside the box fall into the nearest
/// border cell; clamping is 1-Lipschitz in cell units, so two points closer than a cell
/// side along an axis still lie in neighbouring cells along it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HashGridSpec {
    /// Corner of cell (0, 0, 0).
    pub origin: Vec3,
    /// Cell sides per axis, world units.
    pub cell: Vec3,
    /// Cells per axis.
    pub dims: [u32; 3],
}

/// The most cells a hash grid may have (a 256 MiB table of `u32` cell starts).
pub const MAX_HASH_CELLS: usize = 1 << 26;

impl HashGridSpec {
    /// The grid of cubes of side `cell` covering `domain` (at least one cell per axis):
    /// with `cell` at least the search radius, a 3×3×3 search finds every neighbour.
    pub fn covering(domain: &Aabb, cell: f32) -> Result<Self, CoreError> {
        domain.validate()?;
        if !(cell.is_finite() && cell > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "classify_radius",
                value: cell as f64,
            });
        }
        let ext = domain.max - domain.min;
        let mut dims = [1u32; 3];
        let mut total = 1usize;
        for a in 0..3 {
            let n = libm::ceilf(ext[a] / cell).max(1.0);
            if n > (MAX_HASH_CELLS as f32) {
                return Err(CoreError::Capacity {
                    what: "diffuse hash grid cells",
                    capacity: MAX_HASH_CELLS,
                });
            }
            dims[a] = n as u32;
            total = total.saturating_mul(n as usize);
        }
        if total > MAX_HASH_CELLS {
            return Err(CoreError::Capacity {
                what: "diffuse hash grid cells",
                capacity: MAX_HASH_CELLS,
            });
        }
        Ok(Self {
            origin: domain.min,
            cell: Vec3::splat(cell),
            dims,
        })
    }
    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.dims[0] as usize * self.dims[1] as usize * self.dims[2] as usize
    }
    /// True for a grid without cells (never produced by [`Self::covering`]).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Cell coordinates of `p`, clamped to the grid (NaN maps to cell 0).
    #[inline]
    pub fn coords(&self, p: Vec3) -> [u32; 3] {
        self.coords_inv(p, self.cell.recip())
    }

    /// [`Self::coords`] with the reciprocal cell sides precomputed (a hot loop's form).
    #[inline(always)]
    pub fn coords_inv(&self, p: Vec3, inv_cell: Vec3) -> [u32; 3] {
        let q = (p - self.origin) * inv_cell;
        let c = |v: f32, n: u32| -> u32 {
            // Truncation equals floor wherever the clamp keeps the value (v ≥ 0), and
            // −1 < v < 0 truncates to 0 like the clamped floor; `as` saturates (NaN → 0).
            // No floorf: the libm one is a software routine on the hot path.
            let i = v as i32;
            i.clamp(0, n as i32 - 1) as u32
        };
        [
            c(q.x, self.dims[0]),
            c(q.y, self.dims[1]),
            c(q.z, self.dims[2]),
        ]
    }
    /// Flat index of cell coordinates.
    #[inline(always)]
    pub fn index(&self, c: [u32; 3]) -> usize {
        c[0] as usize
            + self.dims[0] as usize * (c[1] as usize + self.dims[1] as usize * c[2] as usize)
    }
    /// Flat index of the cell holding `p`.
    #[inline]
    pub fn cell_of(&self, p: Vec3) -> usize {
        self.index(self.coords(p))
    }
}

/// The smoothing kernel of the fluid velocity at a diffuse particle (paper §6.5): the
/// poly6 shape `(1 − d²/h²)³` inside the radius, 0 outside (and for NaN), evaluated as
/// `t = (h² − d²)·(1/h²)`, `t³` — the form every backend uses (the CPU's SIMD loop and a
/// WGSL twin alike); `t > 0` wherever `d² < h²`. Only ratios of weights are used, so it
/// needs no normalisation constant.
#[inline]
pub fn kernel_weight(d2: f32, h2: f32) -> f32 {
    if d2 < h2 {
        let t = (h2 - d2) * (1.0 / h2);
        t * t * t
    } else {
        0.0
    }
}

/// Number of fluid particles a bulk fluid of `number_density` (particles per unit volume)
/// has within `radius`: `(4/3)·π·r³·n` — the `bulk_count` of [`ClassThresholds`] for a
/// FLIP simulation with `ppc` particles per cell of side `dx` (`n = ppc / dx³`).
pub fn bulk_count(radius: f32, number_density: f32) -> f32 {
    (4.0 / 3.0) * core::f32::consts::PI * radius * radius * radius * number_density
}

/// Classification parameters in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassifyParams {
    /// Neighbour radius, world units: fluid particles with `|x_f − x| < radius` count, and
    /// the velocity kernel has this support.
    pub radius: f32,
    /// Thresholds as fractions of the bulk count.
    pub thresholds: ClassThresholds,
}

/// The result of the neighbour search of one diffuse particle.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FluidSample {
    /// Fluid particles strictly within the radius.
    pub neighbours: u32,
    /// Kernel-weighted mean velocity of those particles, or `None` where every weight is 0.
    pub velocity: Option<Vec3>,
}

impl FluidSample {
    /// From the sums of the search: count, `Σ w·v`, `Σ w`.
    #[inline]
    pub fn from_sums(neighbours: u32, wv: Vec3, w: f32) -> Self {
        Self {
            neighbours,
            velocity: if w > 0.0 { Some(wv / w) } else { None },
        }
    }
    /// The fluid velocity at the particle, or `fallback` (the particle's own velocity:
    /// nothing pulls it) where no fluid is near.
    #[inline]
    pub fn velocity_or(&self, fallback: Vec3) -> Vec3 {
        self.velocity.unwrap_or(fallback)
    }
    /// The 4-float encoding of a samples buffer: `[v_f.x, v_f.y, v_f.z, neighbours]`, with
    /// `neighbours` negated (−n − 1) where there is no fluid velocity. Counts below 2²⁴
    /// are exact in `f32`.
    #[inline]
    pub fn encode(&self) -> [f32; 4] {
        match self.velocity {
            Some(v) => [v.x, v.y, v.z, self.neighbours as f32],
            None => [0.0, 0.0, 0.0, -(self.neighbours as f32) - 1.0],
        }
    }
    /// Inverse of [`Self::encode`].
    #[inline]
    pub fn decode(s: [f32; 4]) -> Self {
        if s[3] >= 0.0 {
            Self {
                neighbours: s[3] as u32,
                velocity: Some(Vec3::new(s[0], s[1], s[2])),
            }
        } else {
            Self {
                neighbours: (-s[3] - 1.0) as u32,
                velocity: None,
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Advection.

/// The bubble drag law (docs/DESIGN.md §4.2: drag pulls toward the fluid velocity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DragModel {
    /// Ihmsen's per-step form `v + dt·(−k_b·g) + k_d·(v_f − v)` with `k_d ∈ [0, 2)`
    /// (`k_d = 1`, the paper's choice, snaps to the fluid velocity). The relaxation is per
    /// step, so the motion depends on the step size.
    PerStep {
        /// k_d, dimensionless.
        k_d: f32,
    },
    /// The rate form `dv/dt = −k_b·g + c_d·(v_f − v)` integrated exactly: stable for any
    /// step and independent of it. `c_d` is given in units of `1/τ` (τ = √(d_p/|g|)), so
    /// the same number describes a scene at any size; the terminal velocity relative to the
    /// fluid is `−k_b·g/c_d`, i.e. `(k_b/c_d)·√(|g|·d_p)` upward.
    Rate {
        /// c_d · τ, dimensionless.
        c_d: f32,
    },
}

/// Everything the per-particle advection needs, in world units (a GPU uniform block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdvectParams {
    /// Gravity, world units per s².
    pub gravity: Vec3,
    /// Buoyancy coefficient k_b of eq. 15: the bubble feels `−k_b·g`.
    pub k_b: f32,
    /// Drag law with `c_d` already in 1/s (see [`Self::new`]).
    pub drag: DragModel,
    /// The walls.
    pub domain: Aabb,
    /// Restitution of walls and solids: 0 removes the velocity into the wall, 1 reflects it.
    pub restitution: f32,
    /// Open sides of the domain (bit k: side k in the order x−, x+, y−, y+, z−, z+; 0: a
    /// closed box): a particle that crosses one gets `t_life = 0` (the next compaction
    /// removes it), as the fluid that leaves there is removed.
    pub open: u32,
}

impl AdvectParams {
    /// The same parameters with the `open` sides (x−, x+, y−, y+, z−, z+) as a bit mask.
    pub fn with_open_sides(mut self, open: [bool; 6]) -> Self {
        self.open = open
            .iter()
            .enumerate()
            .fold(0, |m, (k, &o)| m | ((o as u32) << k));
        self
    }

    /// Converts a drag law given in scene units (`c_d` per τ) to world units.
    pub fn new(
        gravity: Vec3,
        k_b: f32,
        drag: DragModel,
        tau: f32,
        domain: Aabb,
        restitution: f32,
    ) -> Self {
        let drag = match drag {
            DragModel::Rate { c_d } => DragModel::Rate { c_d: c_d / tau },
            d => d,
        };
        Self {
            gravity,
            k_b,
            drag,
            domain,
            restitution,
            open: 0,
        }
    }
}

/// One step of the particle's force law (eq. 15 and §5.2), for its current class and the
/// fluid velocity `v_f` at it:
/// * spray: exact ballistic step under gravity;
/// * foam: carried by the fluid, and it alone loses lifetime (`t_life −= dt`, paper §5.1);
/// * bubble: buoyancy and drag (per-step or exact rate form), then `x += v·dt`
///   (semi-implicit Euler: the new velocity moves the particle).
///
/// Collisions are separate ([`collide_solid`], [`collide_walls`]).
#[inline]
pub fn advect_particle(
    p: DiffuseParticle,
    v_f: Vec3,
    a: &AdvectParams,
    dt: f32,
) -> DiffuseParticle {
    let (x, v) = (p.pos(), p.vel());
    let g = a.gravity;
    let mut life = p.lifetime;
    let (x, v) = match p.class() {
        Class::Spray => spray_step(x, v, g, dt),
        Class::Foam => {
            life -= dt;
            foam_step(x, v_f, dt)
        }
        Class::Bubble => {
            let v = match a.drag {
                DragModel::PerStep { k_d } => bubble_velocity_step(v, v_f, g, a.k_b, k_d, dt), // eq. 15
                DragModel::Rate { c_d } => bubble_velocity_exact(v, v_f, g, a.k_b, c_d, dt),
            };
            (x + v * dt, v)
        }
    };
    DiffuseParticle {
        position: x.to_array(),
        lifetime: life,
        velocity: v.to_array(),
        class: p.class,
    }
}

/// Keeps a particle inside the closed domain box: per axis, a coordinate on or past a wall
/// is clamped onto it and a velocity component into that wall becomes `−e·v` (0 for
/// `e = 0`: the particle slides along the wall).
#[inline]
pub fn collide_walls(x: Vec3, v: Vec3, domain: &Aabb, e: f32) -> (Vec3, Vec3) {
    let (mut x, mut v) = (x, v);
    for a in 0..3 {
        // On the wall counts as touching it: a particle that lands exactly on a wall
        // loses its velocity into it too.
        if x[a] <= domain.min[a] {
            x[a] = domain.min[a];
            if v[a] < 0.0 {
                v[a] *= -e;
            }
        } else if x[a] >= domain.max[a] {
            x[a] = domain.max[a];
            if v[a] > 0.0 {
                v[a] *= -e;
            }
        }
    }
    (x, v)
}

/// Whether `x` lies beyond one of the `open` sides of `domain` (bit k: side k in the order
/// x−, x+, y−, y+, z−, z+); on the side itself is still inside.
#[inline]
pub fn leaves_open_side(x: Vec3, domain: &Aabb, open: u32) -> bool {
    (0..3).any(|a| {
        (open >> (2 * a) & 1 == 1 && x[a] < domain.min[a])
            || (open >> (2 * a + 1) & 1 == 1 && x[a] > domain.max[a])
    })
}

/// A solid the diffuse particles collide with. Implemented by the simulation's solids.
pub trait Collider: Sync {
    /// Signed distance to the surface, world units: negative inside the solid.
    fn sdf(&self, p: Vec3) -> f32;
    /// Outward unit normal near `p`. The default is the normalised central difference of
    /// [`Self::sdf`] with a step of `1e-4` world units; implementors with a closed-form
    /// normal or another natural length should override it.
    fn normal(&self, p: Vec3) -> Vec3 {
        let h = 1e-4;
        let d = |e: Vec3| self.sdf(p + e) - self.sdf(p - e);
        Vec3::new(
            d(Vec3::new(h, 0.0, 0.0)),
            d(Vec3::new(0.0, h, 0.0)),
            d(Vec3::new(0.0, 0.0, h)),
        )
        .normalize_or_zero()
    }
    /// Velocity of the solid's surface at `p` (moving solids push particles); 0 by default.
    fn velocity(&self, _p: Vec3) -> Vec3 {
        Vec3::ZERO
    }
    /// True for a collider without any solid ([`NoSolids`]): a backend may then skip the
    /// solid pass of [`ParticleStages::advect`] (false by default).
    fn is_empty(&self) -> bool {
        false
    }
}

/// No solids: every point is outside.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoSolids;

impl Collider for NoSolids {
    #[inline]
    fn sdf(&self, _p: Vec3) -> f32 {
        f32::INFINITY
    }
    #[inline]
    fn normal(&self, _p: Vec3) -> Vec3 {
        Vec3::Y
    }
    fn is_empty(&self) -> bool {
        true
    }
}

/// A solid sphere, optionally moving (the interaction scene's ball).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereCollider {
    /// Centre, world units.
    pub center: Vec3,
    /// Radius, world units.
    pub radius: f32,
    /// Velocity of the sphere, world units per second.
    pub velocity: Vec3,
}

impl Collider for SphereCollider {
    #[inline]
    fn sdf(&self, p: Vec3) -> f32 {
        (p - self.center).length() - self.radius
    }
    #[inline]
    fn normal(&self, p: Vec3) -> Vec3 {
        let n = (p - self.center).normalize_or_zero();
        if n == Vec3::ZERO {
            Vec3::Y
        } else {
            n
        }
    }
    #[inline]
    fn velocity(&self, _p: Vec3) -> Vec3 {
        self.velocity
    }
}

/// Collision with a solid (the "coupling force" of §5.2 as an impulse): a particle inside
/// (`sdf < 0`) is moved out along the normal onto the surface, and the part of its
/// velocity relative to the solid that points into it becomes `−e` times itself.
#[inline]
pub fn collide_solid<C: Collider + ?Sized>(x: Vec3, v: Vec3, solid: &C, e: f32) -> (Vec3, Vec3) {
    let d = solid.sdf(x);
    // Outside, on the surface, or NaN: nothing to do.
    if d.is_nan() || d >= 0.0 {
        return (x, v);
    }
    let n = solid.normal(x);
    let n2 = n.length_squared();
    if n2.is_nan() || n2 <= 0.0 {
        return (x, v);
    }
    let x = x - n * d;
    let vs = solid.velocity(x);
    let vn = (v - vs).dot(n);
    let v = if vn < 0.0 {
        v - n * ((1.0 + e) * vn)
    } else {
        v
    };
    (x, v)
}

/// The whole per-particle step of the advect stage: force law, solid, walls (last, so the
/// particle always ends inside the domain). A particle whose state is no longer finite
/// (non-finite input velocities, a collider returning NaN) gets `t_life = 0`, so the next
/// compaction removes it; the second value says so (the stage counts these).
#[inline]
pub fn advect_and_collide<C: Collider + ?Sized>(
    p: DiffuseParticle,
    v_f: Vec3,
    a: &AdvectParams,
    dt: f32,
    solid: &C,
) -> (DiffuseParticle, bool) {
    let mut q = advect_particle(p, v_f, a, dt);
    let (x, v) = collide_solid(q.pos(), q.vel(), solid, a.restitution);
    let left = leaves_open_side(x, &a.domain, a.open);
    let (x, v) = collide_walls(x, v, &a.domain, a.restitution);
    q.position = x.to_array();
    q.velocity = v.to_array();
    if left {
        q.lifetime = 0.0;
    }
    let finite = x.is_finite() && v.is_finite() && !q.lifetime.is_nan();
    if !finite {
        q.lifetime = 0.0;
        // Keep the record inside the box even so (its bytes are written out until removed).
        q.position = a.domain.min.to_array();
        q.velocity = [0.0; 3];
    }
    (q, !finite)
}

// ---------------------------------------------------------------------------------------
// The kernel trait.

/// The particle stages of the diffuse system. See the module docs for the order and what
/// each stage maps.
pub trait ParticleStages: Backend {
    /// The device pool of [`DiffuseParticle`]s: a fixed capacity and a live count.
    type Pool;
    /// The spatial hash of the fluid particles.
    type FluidGrid;

    /// A pool of fixed `capacity` (`n_seed·n_node + n_max`, paper §6.4), empty.
    fn alloc_pool(&self, capacity: usize) -> Result<Self::Pool, Self::Error>;
    /// Number of living particles (the paper's `n_now`).
    fn pool_len(&self, pool: &Self::Pool) -> usize;
    /// Copies the living particles to the host (`dst.len()` must equal [`Self::pool_len`]).
    fn download_pool(
        &self,
        pool: &Self::Pool,
        dst: &mut [DiffuseParticle],
    ) -> Result<(), Self::Error>;
    /// Appends particles by hand (a custom emitter, a restart), as seeds are appended:
    /// what does not fit is dropped. Returns `(added, dropped)`.
    fn append_pool(
        &self,
        pool: &mut Self::Pool,
        particles: &[DiffuseParticle],
    ) -> Result<(usize, usize), Self::Error>;
    /// The pool's particles when it lives in host memory (the CPU's), for the driver's
    /// bookkeeping without a download; `None` (the default) for a device pool.
    fn host_pool<'a>(&self, _pool: &'a Self::Pool) -> Option<&'a [DiffuseParticle]> {
        None
    }
    /// An empty spatial hash for searches of `radius` (world units) among fluid particles
    /// in (about) `domain`; the backend picks the cell layout ([`HashGridSpec`]).
    fn alloc_fluid_grid(&self, domain: &Aabb, radius: f32) -> Result<Self::FluidGrid, Self::Error>;

    /// Bins the fluid particles (3 floats per particle in each buffer) by cell: a counting
    /// sort, particles of one cell in input order. Non-finite velocities read as 0.
    fn bin_fluid(
        &self,
        positions: &Self::Buffer,
        velocities: &Self::Buffer,
        grid: &mut Self::FluidGrid,
    ) -> Result<(), Self::Error>;

    /// Seeds at every projected-grid node ([`crate::seeding::seed_slot`]), classifies each
    /// accepted candidate at birth (for the per-class emission and lifetime scales) and
    /// appends it; what does not fit is dropped and counted. Seeds are appended in node
    /// order, slot order within a node.
    fn seed(
        &self,
        ctx: &SeedContext,
        layers: &[SeedLayer<'_, Self::Buffer>],
        grid: &Self::FluidGrid,
        classify: &ClassifyParams,
        pool: &mut Self::Pool,
    ) -> Result<SeedReport, Self::Error>;

    /// Classifies every living particle by its fluid-neighbour count and writes its
    /// [`FluidSample`] ([`FluidSample::encode`], 4 floats per particle) into `samples`,
    /// which must hold at least `4·pool_len` floats. Returns the counts per class.
    fn classify(
        &self,
        grid: &Self::FluidGrid,
        params: &ClassifyParams,
        pool: &mut Self::Pool,
        samples: &mut Self::Buffer,
    ) -> Result<ClassCounts, Self::Error>;

    /// Advects every living particle ([`advect_and_collide`]) with the samples of the last
    /// [`Self::classify`]. Returns the number of particles killed for non-finite state.
    fn advect(
        &self,
        params: &AdvectParams,
        dt: f32,
        samples: &Self::Buffer,
        solid: &dyn Collider,
        pool: &mut Self::Pool,
    ) -> Result<u32, Self::Error>;

    /// Stable partition: particles with `t_life > 0` to the front in their relative order;
    /// returns how many were removed.
    fn compact(&self, pool: &mut Self::Pool) -> Result<u32, Self::Error>;
}

#[cfg(test)]
mod tests;
