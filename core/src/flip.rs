//! FLIP math shared by every backend (paper §3.1; Zhu & Bridson 2005; Bridson, *Fluid
//! Simulation for Computer Graphics*, 2nd ed. 2015; Batty, Bertails & Bridson 2007).
//!
//! Everything here is a small pure function of a particle, a face or a cell, so that a GPU
//! backend's kernels read line for line like the CPU's loops:
//!
//! * [`MacGrid`] — the staggered (MAC) grid: pressure at cell centres, velocity component
//!   `a` on the faces normal to axis `a`; flat indices with x fastest.
//! * [`stencil`], [`interpolate`] — trilinear ("hat") weights of a staggered sample, used by
//!   particle-to-grid, grid-to-particle and advection alike.
//! * [`blend`] — the PIC/FLIP blend of eq. 3 with [`PIC_FLIP_BLEND`] = 0.95.
//! * [`cfl_dt`], [`split_substep`], [`cfl_speed`] — CFL-limited substeps inside a frame.
//! * [`rk2`] — midpoint (RK2) particle advection through a velocity sampler.
//! * [`jittered_position`] — particle seeding (n³ per cell, jittered, counter-based random
//!   numbers from [`crate::rng`], so every backend seeds the same particles).
//! * Solids as signed distances ([`box_sdf`], [`sphere_sdf`], [`height_field_sdf`]), the
//!   periodic sphere motion ([`SphereMotion`]) and the open fraction of a face
//!   ([`face_open_fraction`]) that weights the variational pressure solve (Batty 2007).
//!
//! Units: world units (metres) and seconds. A signed distance is negative inside a solid.
//!
//! (Its unit tests are in `flip/tests.rs`.)

use crate::rng::{uniform, Counter};

/// The PIC/FLIP blending factor `a` of eq. 3 (the paper's value in all its experiments).
pub const PIC_FLIP_BLEND: f32 = 0.95;

/// Eq. 3: `v = a·v_FLIP + (1 − a)·v_PIC`, per component.
#[inline]
pub fn blend(v_flip: f32, v_pic: f32, a: f32) -> f32 {
    a * v_flip + (1.0 - a) * v_pic
}

/// A MAC grid of `nx × ny × nz` cubic cells of side `dx`, with its origin at the world
/// origin (the domain is `[0, nx·dx] × [0, ny·dx] × [0, nz·dx]`, y up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MacGrid {
    /// Cells along x.
    pub nx: u32,
    /// Cells along y (up).
    pub ny: u32,
    /// Cells along z.
    pub nz: u32,
    /// Cell side.
    pub dx: f32,
}

impl MacGrid {
    /// Cells along each axis.
    #[inline]
    pub const fn cells(&self) -> [u32; 3] {
        [self.nx, self.ny, self.nz]
    }
    /// Number of cells.
    #[inline]
    pub const fn cell_count(&self) -> usize {
        self.nx as usize * self.ny as usize * self.nz as usize
    }
    /// Flat index of cell (i, j, k), x fastest.
    #[inline]
    pub const fn cell_index(&self, i: u32, j: u32, k: u32) -> usize {
        i as usize + self.nx as usize * (j as usize + self.ny as usize * k as usize)
    }
    /// Size of the array of velocity component `axis` (faces normal to `axis`): one more
    /// than the cell count along `axis`.
    #[inline]
    pub const fn face_dims(&self, axis: usize) -> [u32; 3] {
        let mut d = self.cells();
        d[axis] += 1;
        d
    }
    /// Number of faces normal to `axis`.
    #[inline]
    pub const fn face_count(&self, axis: usize) -> usize {
        let d = self.face_dims(axis);
        d[0] as usize * d[1] as usize * d[2] as usize
    }
    /// Flat index of face (i, j, k) of component `axis`, x fastest.
    #[inline]
    pub const fn face_index(&self, axis: usize, i: u32, j: u32, k: u32) -> usize {
        let d = self.face_dims(axis);
        i as usize + d[0] as usize * (j as usize + d[1] as usize * k as usize)
    }
    /// World position of face (i, j, k) of component `axis`: `i·dx` along `axis`, cell
    /// centres `(i + ½)·dx` along the other two.
    #[inline]
    pub fn face_position(&self, axis: usize, i: u32, j: u32, k: u32) -> [f32; 3] {
        let mut p = [
            (i as f32 + 0.5) * self.dx,
            (j as f32 + 0.5) * self.dx,
            (k as f32 + 0.5) * self.dx,
        ];
        p[axis] -= 0.5 * self.dx;
        p
    }
    /// Grid nodes (cell corners) along each axis.
    #[inline]
    pub const fn node_dims(&self) -> [u32; 3] {
        [self.nx + 1, self.ny + 1, self.nz + 1]
    }
    /// Number of nodes.
    #[inline]
    pub const fn node_count(&self) -> usize {
        let d = self.node_dims();
        d[0] as usize * d[1] as usize * d[2] as usize
    }
    /// Flat index of node (i, j, k).
    #[inline]
    pub const fn node_index(&self, i: u32, j: u32, k: u32) -> usize {
        let d = self.node_dims();
        i as usize + d[0] as usize * (j as usize + d[1] as usize * k as usize)
    }
    /// World size of the domain.
    #[inline]
    pub fn size(&self) -> [f32; 3] {
        [
            self.nx as f32 * self.dx,
            self.ny as f32 * self.dx,
            self.nz as f32 * self.dx,
        ]
    }
    /// The cell that contains `p`, clamped to the grid.
    #[inline]
    pub fn cell_of(&self, p: [f32; 3]) -> [u32; 3] {
        let n = self.cells();
        let mut c = [0u32; 3];
        for a in 0..3 {
            let g = crate::math::floorf(p[a] / self.dx);
            c[a] = if g <= 0.0 {
                0
            } else if g >= (n[a] - 1) as f32 {
                n[a] - 1
            } else {
                g as u32
            };
        }
        c
    }
}

/// The trilinear stencil of one staggered sample: along each axis the two face indices and
/// their weights (`idx[a][1]` equals `idx[a][0]` where the array is one sample wide).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stencil {
    /// Indices along x, y, z.
    pub idx: [[u32; 2]; 3],
    /// Weights along x, y, z; each pair sums to 1.
    pub w: [[f32; 2]; 3],
}

impl Stencil {
    /// The weight of corner `(a, b, c)` (each 0 or 1): the product of the axis weights.
    #[inline]
    pub fn weight(&self, a: usize, b: usize, c: usize) -> f32 {
        self.w[0][a] * self.w[1][b] * self.w[2][c]
    }

    /// The flat indices of the eight corners in an array of dims `d` (x fastest, as
    /// [`MacGrid::face_index`]), corner `(a, b, c)` at `4c + 2b + a`: the order every
    /// interpolation and particle-to-grid sums in.
    #[inline(always)]
    pub fn corners(&self, d: [u32; 3]) -> [usize; 8] {
        let (d0, d1) = (d[0] as usize, d[1] as usize);
        let mut out = [0usize; 8];
        for c in 0..2 {
            for b in 0..2 {
                let row = d0 * (self.idx[1][b] as usize + d1 * self.idx[2][c] as usize);
                for a in 0..2 {
                    out[4 * c + 2 * b + a] = self.idx[0][a] as usize + row;
                }
            }
        }
        out
    }
}

/// One axis of a stencil: the sample coordinate `x` (in face units) clamped to an array
/// `n` samples wide, its two indices and their weights (`[0, 0]`, `[1, 0]` where `n ≤ 1`).
#[inline(always)]
fn axis_stencil(x: f32, n: u32) -> ([u32; 2], [f32; 2]) {
    if n <= 1 {
        return ([0, 0], [1.0, 0.0]);
    }
    let g = x.clamp(0.0, (n - 1) as f32);
    // `g` is in [0, n − 1] (or NaN, which converts to 0 as its floor does): truncation is
    // its floor.
    let mut b = g as u32;
    if b > n - 2 {
        b = n - 2;
    }
    let f = g - b as f32;
    ([b, b + 1], [1.0 - f, f])
}

/// Trilinear stencil of velocity component `axis` at world position `p`. The sample
/// coordinate is clamped to the array, so a position outside the grid takes the nearest
/// face values (constant extension).
#[inline(always)]
pub fn stencil(grid: &MacGrid, axis: usize, p: [f32; 3]) -> Stencil {
    let d = grid.face_dims(axis);
    let inv = 1.0 / grid.dx;
    let mut idx = [[0u32; 2]; 3];
    let mut w = [[1.0f32, 0.0]; 3];
    for a in 0..3 {
        // Component `axis` sits at integer coordinates along `axis`, half-integers elsewhere.
        let off = if a == axis { 0.0 } else { 0.5 };
        (idx[a], w[a]) = axis_stencil(p[a] * inv - off, d[a]);
    }
    Stencil { idx, w }
}

/// The stencils of the three components at `p`, bit for bit `[stencil(grid, 0, p),
/// stencil(grid, 1, p), stencil(grid, 2, p)]`: each axis has two sample coordinates (the
/// faces normal to it and the cell centres), looked up once each instead of three times.
#[inline(always)]
pub fn stencils(grid: &MacGrid, p: [f32; 3]) -> [Stencil; 3] {
    let inv = 1.0 / grid.dx;
    let n = grid.cells();
    let mut out = [Stencil {
        idx: [[0; 2]; 3],
        w: [[1.0, 0.0]; 3],
    }; 3];
    for a in 0..3 {
        let x = p[a] * inv;
        let faces = axis_stencil(x - 0.0, n[a] + 1);
        let centres = axis_stencil(x - 0.5, n[a]);
        for (c, s) in out.iter_mut().enumerate() {
            (s.idx[a], s.w[a]) = if c == a { faces } else { centres };
        }
    }
    out
}

/// [`interpolate`] with the stencil already known: component `axis` of `field`.
#[inline(always)]
pub fn interpolate_at(grid: &MacGrid, axis: usize, s: &Stencil, field: &[f32]) -> f32 {
    let i = s.corners(grid.face_dims(axis));
    let mut acc = 0.0f32;
    for c in 0..2 {
        for b in 0..2 {
            for a in 0..2 {
                acc += s.weight(a, b, c) * field[i[4 * c + 2 * b + a]];
            }
        }
    }
    acc
}

/// [`interpolate2`] with the stencil already known.
#[inline(always)]
pub fn interpolate2_at(grid: &MacGrid, axis: usize, s: &Stencil, f: &[f32], g: &[f32]) -> [f32; 2] {
    let i = s.corners(grid.face_dims(axis));
    let mut acc = [0.0f32; 2];
    for c in 0..2 {
        for b in 0..2 {
            for a in 0..2 {
                let k = i[4 * c + 2 * b + a];
                let w = s.weight(a, b, c);
                acc[0] += w * f[k];
                acc[1] += w * g[k];
            }
        }
    }
    acc
}

/// Trilinear interpolation of component `axis` (array `field`, laid out by
/// [`MacGrid::face_index`]) at `p`. `field` must hold [`MacGrid::face_count`] values.
#[inline(always)]
pub fn interpolate(grid: &MacGrid, axis: usize, field: &[f32], p: [f32; 3]) -> f32 {
    interpolate_at(grid, axis, &stencil(grid, axis, p), field)
}

/// Trilinear interpolation of two fields of component `axis` with one stencil (the grid
/// velocity and its change over a step, for the PIC and FLIP parts of eq. 3).
#[inline(always)]
pub fn interpolate2(grid: &MacGrid, axis: usize, f: &[f32], g: &[f32], p: [f32; 3]) -> [f32; 2] {
    interpolate2_at(grid, axis, &stencil(grid, axis, p), f, g)
}

/// The grid velocity at `p` from the three component arrays.
#[inline]
pub fn interpolate_velocity(grid: &MacGrid, u: [&[f32]; 3], p: [f32; 3]) -> [f32; 3] {
    let s = stencils(grid, p);
    [
        interpolate_at(grid, 0, &s[0], u[0]),
        interpolate_at(grid, 1, &s[1], u[1]),
        interpolate_at(grid, 2, &s[2], u[2]),
    ]
}

/// The mean of the grid velocity before and after a step's forces at `p`: `u − ½·du`, `u`
/// the velocity after them and `du` its change (one stencil per component for both).
#[inline]
pub fn interpolate_mean_velocity(
    grid: &MacGrid,
    u: [&[f32]; 3],
    du: [&[f32]; 3],
    p: [f32; 3],
) -> [f32; 3] {
    let s = stencils(grid, p);
    let mut out = [0.0f32; 3];
    for (a, o) in out.iter_mut().enumerate() {
        let [ui, di] = interpolate2_at(grid, a, &s[a], u[a], du[a]);
        *o = ui - 0.5 * di;
    }
    out
}

/// Midpoint (RK2) step of `p` through the velocity field `vel` over `dt`:
/// `p + dt·v(p + ½dt·v(p))` (Bridson 2015 §3.1).
#[inline]
pub fn rk2(p: [f32; 3], dt: f32, vel: impl Fn([f32; 3]) -> [f32; 3]) -> [f32; 3] {
    rk2_from(p, dt, vel(p), vel)
}

/// [`rk2`] with its first stage `k1 = v(p)` already known (grid-to-particle samples it).
#[inline]
pub fn rk2_from(
    p: [f32; 3],
    dt: f32,
    k1: [f32; 3],
    vel: impl Fn([f32; 3]) -> [f32; 3],
) -> [f32; 3] {
    let mid = [
        p[0] + 0.5 * dt * k1[0],
        p[1] + 0.5 * dt * k1[1],
        p[2] + 0.5 * dt * k1[2],
    ];
    let k2 = vel(mid);
    [p[0] + dt * k2[0], p[1] + dt * k2[1], p[2] + dt * k2[2]]
}

/// The most sub-steps [`advection_substeps`] splits one particle's path into.
pub const MAX_ADVECTION_SUBSTEPS: u32 = 16;

/// Sub-steps of one particle's advection over a step `dt` so that each moves it at most
/// one cell through the (frozen) grid velocity: `⌈|k1|·dt/dx⌉`, `k1` its grid velocity at
/// the start. 1 for a particle slower than a cell per step (then the path is one RK2
/// step); with a CFL number above one the fast particles follow the flow's curvature and
/// meet the walls and solids cell by cell. Capped at [`MAX_ADVECTION_SUBSTEPS`]; 1 for a
/// non-finite input.
#[inline]
pub fn advection_substeps(k1: [f32; 3], dt: f32, dx: f32) -> u32 {
    let cells = libm::sqrtf(k1[0] * k1[0] + k1[1] * k1[1] + k1[2] * k1[2]) * dt / dx;
    if cells > 1.0 {
        (libm::ceilf(cells.min(MAX_ADVECTION_SUBSTEPS as f32)) as u32).max(1)
    } else {
        1
    }
}

/// A speed bound for the CFL condition: the largest particle speed plus `√(5·dx·|g|)`, the
/// speed gravity can add over a step of CFL number one (Bridson 2015 §3.3).
#[inline]
pub fn cfl_speed(max_particle_speed: f32, dx: f32, gravity: f32) -> f32 {
    max_particle_speed + libm::sqrtf(5.0 * dx * libm::fabsf(gravity))
}

/// The CFL-limited step `cfl·dx / speed`, capped at `max_dt` (`max_dt` for a fluid at rest).
#[inline]
pub fn cfl_dt(speed: f32, dx: f32, cfl: f32, max_dt: f32) -> f32 {
    if speed > 0.0 && speed.is_finite() {
        let dt = cfl * dx / speed;
        if dt < max_dt {
            return dt;
        }
    }
    max_dt
}

/// The next substep of a frame with `remaining` time left, given the allowed step `dt`:
/// all of it if it fits, half of it if two steps would (no sliver of a last step), else
/// `dt`.
#[inline]
pub fn split_substep(remaining: f32, dt: f32) -> f32 {
    if dt >= remaining {
        remaining
    } else if 2.0 * dt >= remaining {
        0.5 * remaining
    } else {
        dt
    }
}

/// The seeding position of sub-cell `sub` (of `n³`, x fastest) in cell `cell`: the
/// sub-cell's corner plus `jitter ∈ [0, 1]` times a uniform offset inside the sub-cell.
/// `stream` separates seeding passes (0 for the initial fluid, one per emission step).
#[inline]
pub fn jittered_position(
    grid: &MacGrid,
    cell: [u32; 3],
    n: u32,
    sub: u32,
    jitter: f32,
    seed: u32,
    stream: u32,
) -> [f32; 3] {
    let s = [sub % n, (sub / n) % n, sub / (n * n)];
    let h = grid.dx / n as f32;
    let node = grid.cell_index(cell[0], cell[1], cell[2]) as u32;
    let mut p = [0.0f32; 3];
    for a in 0..3 {
        let r = uniform(Counter {
            seed,
            frame: stream,
            node,
            index: sub * 3 + a as u32,
        });
        let t = 0.5 + jitter * (r - 0.5);
        p[a] = cell[a] as f32 * grid.dx + (s[a] as f32 + t) * h;
    }
    p
}

mod solids;
pub use solids::*;

#[cfg(test)]
mod tests;
