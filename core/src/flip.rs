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
//! (Over 600 lines: the shared FLIP math is ~555 lines; the rest is its unit tests (line
//! 557 on).)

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

/// Signed distance to an axis-aligned box (exact, negative inside).
#[inline]
pub fn box_sdf(p: [f32; 3], min: [f32; 3], max: [f32; 3]) -> f32 {
    let mut out2 = 0.0f32;
    let mut inside = f32::NEG_INFINITY;
    for a in 0..3 {
        let c = 0.5 * (min[a] + max[a]);
        let h = 0.5 * (max[a] - min[a]);
        let q = libm::fabsf(p[a] - c) - h;
        if q > 0.0 {
            out2 += q * q;
        }
        inside = inside.max(q);
    }
    if out2 > 0.0 {
        libm::sqrtf(out2)
    } else {
        inside
    }
}

/// Signed distance to a sphere.
#[inline]
pub fn sphere_sdf(p: [f32; 3], centre: [f32; 3], radius: f32) -> f32 {
    let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
    libm::sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) - radius
}

/// Periodic motion of a kinematic sphere: `c(t) = c0 + A·sin(2π·t/T + φ)` along the
/// amplitude vector `A`, so its velocity is `A·(2π/T)·cos(2π·t/T + φ)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereMotion {
    /// Centre at the middle of the stroke.
    pub centre: [f32; 3],
    /// Radius.
    pub radius: f32,
    /// Amplitude vector A (zero for a static sphere).
    pub amplitude: [f32; 3],
    /// Period T in seconds (> 0).
    pub period: f32,
    /// Phase φ in radians.
    pub phase: f32,
}

impl SphereMotion {
    /// Centre at time `t`.
    #[inline]
    pub fn centre_at(&self, t: f32) -> [f32; 3] {
        let s = libm::sinf(core::f32::consts::TAU * t / self.period + self.phase);
        [
            self.centre[0] + self.amplitude[0] * s,
            self.centre[1] + self.amplitude[1] * s,
            self.centre[2] + self.amplitude[2] * s,
        ]
    }
    /// Velocity at time `t`.
    #[inline]
    pub fn velocity_at(&self, t: f32) -> [f32; 3] {
        let w = core::f32::consts::TAU / self.period;
        let c = w * libm::cosf(w * t + self.phase);
        [
            self.amplitude[0] * c,
            self.amplitude[1] * c,
            self.amplitude[2] * c,
        ]
    }
}

/// Bilinear height of a height field at (x, z). `heights` holds `nxh × nzh` samples
/// (x fastest) spanning `[0, lx] × [0, lz]` corner to corner; outside, the edge value.
#[inline]
pub fn height_field_height(
    heights: &[f32],
    nxh: u32,
    nzh: u32,
    lx: f32,
    lz: f32,
    x: f32,
    z: f32,
) -> f32 {
    let (gx, fx, gx1) = hf_axis(x, lx, nxh);
    let (gz, fz, gz1) = hf_axis(z, lz, nzh);
    let at = |i: u32, k: u32| heights[i as usize + nxh as usize * k as usize];
    let h0 = at(gx, gz) * (1.0 - fx) + at(gx1, gz) * fx;
    let h1 = at(gx, gz1) * (1.0 - fx) + at(gx1, gz1) * fx;
    h0 * (1.0 - fz) + h1 * fz
}

#[inline]
fn hf_axis(x: f32, l: f32, n: u32) -> (u32, f32, u32) {
    if n <= 1 || l <= 0.0 {
        return (0, 0.0, 0);
    }
    let g = (x / l * (n - 1) as f32).clamp(0.0, (n - 1) as f32);
    let mut b = crate::math::floorf(g) as u32;
    if b > n - 2 {
        b = n - 2;
    }
    (b, g - b as f32, b + 1)
}

/// Approximate signed distance to the terrain under a height field: the vertical gap
/// `y − h(x, z)` divided by `√(1 + |∇h|²)` (exact for a plane; negative below the ground).
/// The gradient is a central difference over `step`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn height_field_sdf(
    heights: &[f32],
    nxh: u32,
    nzh: u32,
    lx: f32,
    lz: f32,
    step: f32,
    p: [f32; 3],
) -> f32 {
    let h = |x: f32, z: f32| height_field_height(heights, nxh, nzh, lx, lz, x, z);
    let hx = (h(p[0] + step, p[2]) - h(p[0] - step, p[2])) / (2.0 * step);
    let hz = (h(p[0], p[2] + step) - h(p[0], p[2] - step)) / (2.0 * step);
    (p[1] - h(p[0], p[2])) / libm::sqrtf(1.0 + hx * hx + hz * hz)
}

/// Fraction of the segment between two signed distances that lies inside (φ < 0), by
/// linear interpolation.
#[inline]
pub fn fraction_inside_segment(phi_a: f32, phi_b: f32) -> f32 {
    match (phi_a < 0.0, phi_b < 0.0) {
        (true, true) => 1.0,
        (true, false) => phi_a / (phi_a - phi_b),
        (false, true) => phi_b / (phi_b - phi_a),
        (false, false) => 0.0,
    }
}

/// Fraction of a square face inside a solid from the signed distances at its corners, in
/// cyclic order (`[bottom-left, bottom-right, top-right, top-left]`), with the
/// marching-squares case analysis of Batty's variational solver: corners' signs pick the
/// case, edges are cut by linear interpolation, the ambiguous diagonal case is settled by
/// the mean of the corners.
pub fn fraction_inside_square(phi: [f32; 4]) -> f32 {
    let inside = phi.iter().filter(|&&v| v < 0.0).count();
    // Rotates `l` left until `ok(l)`; at most 4 tries (the case analysis guarantees one).
    let rotate_until = |mut l: [f32; 4], ok: &dyn Fn(&[f32; 4]) -> bool| {
        for _ in 0..4 {
            if ok(&l) {
                break;
            }
            l.rotate_left(1);
        }
        l
    };
    let f = fraction_inside_segment;
    match inside {
        4 => 1.0,
        0 => 0.0,
        3 => {
            let l = rotate_until(phi, &|l| l[0] >= 0.0);
            let s0 = 1.0 - f(l[0], l[3]);
            let s1 = 1.0 - f(l[0], l[1]);
            1.0 - 0.5 * s0 * s1
        }
        1 => {
            let l = rotate_until(phi, &|l| l[0] < 0.0);
            0.5 * f(l[0], l[3]) * f(l[0], l[1])
        }
        _ => {
            let l = rotate_until(phi, &|l| l[0] < 0.0 && (l[1] < 0.0 || l[2] < 0.0));
            if l[1] < 0.0 {
                // Adjacent inside corners: a band across the square.
                0.5 * (f(l[0], l[3]) + f(l[1], l[2]))
            } else if 0.25 * (l[0] + l[1] + l[2] + l[3]) < 0.0 {
                // Diagonal, centre inside: everything but two outside corner triangles.
                let a = 0.5 * (1.0 - f(l[0], l[3])) * (1.0 - f(l[2], l[3]))
                    + 0.5 * (1.0 - f(l[0], l[1])) * (1.0 - f(l[2], l[1]));
                1.0 - a
            } else {
                // Diagonal, centre outside: two inside corner triangles.
                0.5 * f(l[0], l[1]) * f(l[0], l[3]) + 0.5 * f(l[2], l[1]) * f(l[2], l[3])
            }
        }
    }
}

/// Open fractions below this are closed: a face that is almost all solid would make the
/// pressure matrix nearly singular for no visible gain.
pub const MIN_OPEN_FRACTION: f32 = 1.0e-3;

/// The open (fluid-side) fraction θ of a face from its corner distances (cyclic order, as
/// in [`fraction_inside_square`]), snapped to 0 below [`MIN_OPEN_FRACTION`] and to `[0, 1]`.
/// θ weighs the face in the variational pressure solve (Batty et al. 2007).
#[inline]
pub fn face_open_fraction(phi: [f32; 4]) -> f32 {
    let t = (1.0 - fraction_inside_square(phi)).clamp(0.0, 1.0);
    if t < MIN_OPEN_FRACTION {
        0.0
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn advection_substeps_move_at_most_a_cell() {
        let dx = 0.1;
        assert_eq!(advection_substeps([0.0; 3], 0.01, dx), 1);
        assert_eq!(advection_substeps([10.0, 0.0, 0.0], 0.01, dx), 1); // exactly one cell
        assert_eq!(advection_substeps([10.5, 0.0, 0.0], 0.01, dx), 2);
        assert_eq!(advection_substeps([0.0, -30.0, 40.0], 0.01, dx), 5);
        assert_eq!(
            advection_substeps([1e9, 0.0, 0.0], 0.01, dx),
            MAX_ADVECTION_SUBSTEPS
        );
        assert_eq!(advection_substeps([f32::NAN, 0.0, 0.0], 0.01, dx), 1);
        assert_eq!(
            advection_substeps([f32::INFINITY, 0.0, 0.0], 0.01, dx),
            MAX_ADVECTION_SUBSTEPS
        );
        for k in 1..200 {
            let v = [0.37 * k as f32, 0.0, 0.0];
            let n = advection_substeps(v, 0.01, dx);
            assert!(v[0] * 0.01 / n as f32 <= dx * (1.0 + 1e-6), "{k}: {n}");
        }
    }

    use super::*;

    #[cfg(feature = "alloc")]
    /// The stencil and interpolation as they were written before the lookups were shared:
    /// per corner, `face_index` and the product of the axis weights.
    fn interpolate2_by_corner(
        g: &MacGrid,
        axis: usize,
        f: &[f32],
        h: &[f32],
        p: [f32; 3],
    ) -> [f32; 2] {
        let s = stencil(g, axis, p);
        let mut acc = [0.0f32; 2];
        for c in 0..2 {
            for b in 0..2 {
                for a in 0..2 {
                    let i = g.face_index(axis, s.idx[0][a], s.idx[1][b], s.idx[2][c]);
                    let w = s.w[0][a] * s.w[1][b] * s.w[2][c];
                    acc[0] += w * f[i];
                    acc[1] += w * h[i];
                }
            }
        }
        acc
    }

    #[cfg(feature = "alloc")]
    /// The stencil as first written: per component and axis, a clamped coordinate and
    /// its floor.
    fn stencil_by_floor(g: &MacGrid, axis: usize, p: [f32; 3]) -> Stencil {
        let d = g.face_dims(axis);
        let mut s = Stencil {
            idx: [[0; 2]; 3],
            w: [[1.0, 0.0]; 3],
        };
        for a in 0..3 {
            let off = if a == axis { 0.0 } else { 0.5 };
            let n = d[a];
            if n <= 1 {
                continue;
            }
            let x = (p[a] * (1.0 / g.dx) - off).clamp(0.0, (n - 1) as f32);
            let b = (libm::floorf(x) as u32).min(n - 2);
            let f = x - b as f32;
            s.idx[a] = [b, b + 1];
            s.w[a] = [1.0 - f, f];
        }
        s
    }

    #[cfg(feature = "alloc")]
    #[test]
    fn shared_stencils_are_the_per_component_ones_bit_for_bit() {
        let bits = |s: &Stencil| (s.idx, s.w.map(|p| p.map(f32::to_bits)));
        let r = |i: u32, k: u32| {
            uniform(Counter {
                seed: 41,
                frame: k,
                node: i,
                index: 0,
            })
        };
        // Grids with one-cell axes (a component one sample wide there), and a cubic one.
        for (gi, g) in [
            MacGrid {
                nx: 7,
                ny: 5,
                nz: 3,
                dx: 0.13,
            },
            MacGrid {
                nx: 1,
                ny: 4,
                nz: 1,
                dx: 1.0,
            },
            MacGrid {
                nx: 2,
                ny: 1,
                nz: 6,
                dx: 3e-4,
            },
        ]
        .into_iter()
        .enumerate()
        {
            let size = g.size();
            let fields: [[alloc::vec::Vec<f32>; 2]; 3] = core::array::from_fn(|a| {
                core::array::from_fn(|j| {
                    (0..g.face_count(a))
                        .map(|i| r(i as u32, 100 + (a * 2 + j) as u32) * 20.0 - 10.0)
                        .collect()
                })
            });
            let mut points: alloc::vec::Vec<[f32; 3]> = (0..4000u32)
                .map(|i| core::array::from_fn(|a| (r(i, a as u32) * 1.4 - 0.2) * size[a]))
                .collect();
            // Faces, cell centres, the walls, outside, huge and non-finite coordinates.
            for v in [
                0.0,
                -0.0,
                0.5 * g.dx,
                g.dx,
                size[0],
                -1e30,
                1e30,
                f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
            ] {
                points.push([v, 0.25 * size[1], v]);
                points.push([0.5 * size[0], v, 0.5 * size[2]]);
            }
            for p in points {
                let all = stencils(&g, p);
                for a in 0..3 {
                    let one = stencil(&g, a, p);
                    assert_eq!(bits(&all[a]), bits(&one), "grid {gi}, axis {a}, {p:?}");
                    let first = stencil_by_floor(&g, a, p);
                    assert_eq!(bits(&one), bits(&first), "grid {gi}, axis {a}, {p:?}");
                    let [f, h] = &fields[a];
                    let want = interpolate2_by_corner(&g, a, f, h, p).map(f32::to_bits);
                    assert_eq!(
                        interpolate2_at(&g, a, &all[a], f, h).map(f32::to_bits),
                        want
                    );
                    assert_eq!(interpolate(&g, a, f, p).to_bits(), {
                        let s = stencil(&g, a, p);
                        let mut acc = 0.0f32;
                        for c in 0..2 {
                            for b in 0..2 {
                                for x in 0..2 {
                                    let i = g.face_index(a, s.idx[0][x], s.idx[1][b], s.idx[2][c]);
                                    acc += s.w[0][x] * s.w[1][b] * s.w[2][c] * f[i];
                                }
                            }
                        }
                        acc.to_bits()
                    });
                }
                let u = [&fields[0][0][..], &fields[1][0][..], &fields[2][0][..]];
                let du = [&fields[0][1][..], &fields[1][1][..], &fields[2][1][..]];
                let mean = interpolate_mean_velocity(&g, u, du, p);
                for a in 0..3 {
                    let [ui, di] = interpolate2_by_corner(&g, a, u[a], du[a], p);
                    assert_eq!(mean[a].to_bits(), (ui - 0.5 * di).to_bits());
                    assert_eq!(
                        interpolate_velocity(&g, u, p)[a].to_bits(),
                        interpolate(&g, a, u[a], p).to_bits()
                    );
                }
            }
        }
    }

    const G: MacGrid = MacGrid {
        nx: 4,
        ny: 3,
        nz: 2,
        dx: 0.5,
    };

    #[test]
    fn blend_is_eq3() {
        assert_eq!(blend(2.0, 1.0, 1.0), 2.0);
        assert_eq!(blend(2.0, 1.0, 0.0), 1.0);
        assert!((blend(2.0, 1.0, PIC_FLIP_BLEND) - 1.95).abs() < 1e-6);
    }

    #[test]
    fn interpolation_reproduces_linear_fields_and_face_values() {
        for axis in 0..3 {
            let d = G.face_dims(axis);
            let mut f = [0.0f32; 64];
            for k in 0..d[2] {
                for j in 0..d[1] {
                    for i in 0..d[0] {
                        let p = G.face_position(axis, i, j, k);
                        f[G.face_index(axis, i, j, k)] = 1.0 + 2.0 * p[0] - p[1] + 0.5 * p[2];
                    }
                }
            }
            let n = G.face_count(axis);
            // A point well inside: linear fields are reproduced exactly (to rounding).
            let p = [1.1, 0.8, 0.6];
            let v = interpolate(&G, axis, &f[..n], p);
            let exact = 1.0 + 2.0 * p[0] - p[1] + 0.5 * p[2];
            assert!((v - exact).abs() < 1e-5, "axis {axis}: {v} vs {exact}");
            // At a face position the stencil picks that face.
            let q = G.face_position(axis, 1, 1, 1);
            let s = stencil(&G, axis, q);
            let total: f32 = (0..8).map(|c| s.weight(c & 1, (c >> 1) & 1, c >> 2)).sum();
            assert!((total - 1.0).abs() < 1e-6);
            assert!(
                (interpolate(&G, axis, &f[..n], q) - f[G.face_index(axis, 1, 1, 1)]).abs() < 1e-5
            );
        }
    }

    #[test]
    fn cfl_and_substeps() {
        assert_eq!(cfl_dt(0.0, 0.1, 1.0, 0.01), 0.01);
        assert!((cfl_dt(100.0, 0.1, 1.0, 0.01) - 0.001).abs() < 1e-9);
        assert_eq!(split_substep(1.0, 2.0), 1.0);
        assert_eq!(split_substep(1.0, 0.6), 0.5);
        assert_eq!(split_substep(1.0, 0.3), 0.3);
        assert!(cfl_speed(0.0, 0.1, -9.81) > 2.2);
    }

    #[test]
    fn jitter_stays_in_its_sub_cell_and_repeats() {
        for sub in 0..8 {
            let p = jittered_position(&G, [1, 2, 0], 2, sub, 1.0, 7, 0);
            let s = [sub % 2, (sub / 2) % 2, sub / 4];
            let c = [1, 2, 0];
            for a in 0..3 {
                let lo = c[a] as f32 * G.dx + s[a] as f32 * 0.25;
                assert!(p[a] >= lo && p[a] <= lo + 0.25, "{p:?}");
            }
            assert_eq!(p, jittered_position(&G, [1, 2, 0], 2, sub, 1.0, 7, 0));
        }
        // No jitter: sub-cell centres.
        let p = jittered_position(&G, [0, 0, 0], 2, 0, 0.0, 7, 0);
        assert_eq!(p, [0.125, 0.125, 0.125]);
    }

    #[test]
    fn distances() {
        assert_eq!(box_sdf([0.5, 0.5, 0.5], [0.0; 3], [1.0; 3]), -0.5);
        assert!((box_sdf([2.0, 0.5, 0.5], [0.0; 3], [1.0; 3]) - 1.0).abs() < 1e-6);
        assert!((sphere_sdf([3.0, 0.0, 0.0], [0.0; 3], 1.0) - 2.0).abs() < 1e-6);
        // A plane tilted 45° along x: h = x; distance of (0, 1, 0) is 1/√2.
        let hf = [0.0, 1.0, 0.0, 1.0];
        let d = height_field_sdf(&hf, 2, 2, 1.0, 1.0, 1e-3, [0.5, 1.5, 0.5]);
        assert!((d - 1.0 / 2.0f32.sqrt()).abs() < 1e-4, "{d}");
    }

    #[test]
    fn sphere_motion_velocity_is_the_derivative() {
        let m = SphereMotion {
            centre: [1.0, 0.5, 0.2],
            radius: 0.1,
            amplitude: [0.3, 0.1, 0.0],
            period: 2.0,
            phase: 0.4,
        };
        let (t, h) = (0.7f32, 1e-3f32);
        let (a, b) = (m.centre_at(t + h), m.centre_at(t - h));
        let v = m.velocity_at(t);
        for i in 0..3 {
            assert!(((a[i] - b[i]) / (2.0 * h) - v[i]).abs() < 2e-3);
        }
    }

    #[test]
    fn square_fractions() {
        assert_eq!(fraction_inside_square([-1.0; 4]), 1.0);
        assert_eq!(fraction_inside_square([1.0; 4]), 0.0);
        // A straight cut through the middle, from either side.
        assert!((fraction_inside_square([-1.0, -1.0, 1.0, 1.0]) - 0.5).abs() < 1e-6);
        assert!((fraction_inside_square([1.0, -1.0, -1.0, 1.0]) - 0.5).abs() < 1e-6);
        // One corner, cut at the edge midpoints: 1/8.
        assert!((fraction_inside_square([-1.0, 1.0, 3.0, 1.0]) - 0.125).abs() < 1e-6);
        assert!((fraction_inside_square([1.0, -1.0, -3.0, -1.0]) - 0.875).abs() < 1e-6);
        assert_eq!(face_open_fraction([-1.0, -1.0, -1.0, 1e-4]), 0.0);
        assert!((face_open_fraction([-1.0, -1.0, -1.0, 1e4]) - 0.5).abs() < 1e-3);
    }
}
