//! Advect: the force laws of the three classes applied to a particle, the walls, open sides
//! and solids (`backend-cpu/src/advect.rs`, `backend-wgpu/src/advect.rs` +
//! `shaders/advect.wgsl`; the laws themselves are `crate::diffuse`'s).

use crate::diffuse::{bubble_velocity_exact, bubble_velocity_step, foam_step, spray_step, Class};
use crate::particles::{Aabb, DiffuseParticle};
use glam::Vec3;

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
    /// solid pass of [`crate::particles::ParticleStages::advect`] (false by default).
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
