//! Diffuse-particle stages (paper §5.2, §6.4, §6.5; docs/DESIGN.md §4): the particle record every
//! backend stores, the per-particle math it maps over its pool, the [`Collider`] trait for
//! solids, and the kernel trait [`ParticleStages`].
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
//! The stages' own math is in their files: [`crate::bin`] (the fluid hash),
//! [`crate::classify`], [`crate::advect`]; this module holds the particle record, the
//! counts and the trait, and re-exports the stages' items under `particles::`.

pub use crate::advect::*;
pub use crate::bin::*;
pub use crate::classify::*;

use crate::diffuse::Class;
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
