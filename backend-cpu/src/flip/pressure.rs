//! Free-surface pressure projection: the variational (face-fraction weighted) Poisson
//! system of Batty, Bertails & Bridson 2007, solved by preconditioned conjugate gradients
//! (Bridson 2015, ch. 5) in float64.
//!
//! Unknowns are the fluid cells with at least one open face, in grid order (x fastest):
//! the order the incomplete-Cholesky preconditioner is factored in. The scaled pressure
//! `q = p·Δt/(ρ·Δx)` has units of velocity, so that a face update is `u −= q₊ − q₋`. Air
//! cells (and the outside of an open side) hold `q = 0` (first-order free surface). For a
//! cell c with faces f of open fraction θ_f and outward sign s_f:
//!
//! `Σ_f θ_f (q_c − q_n) = −Σ_f s_f [θ_f u*_f + (1 − θ_f) u_solid,f]`
//!
//! which is symmetric positive (semi-)definite. Every reduction sums fixed chunks in order,
//! so the result does not depend on the number of threads.
//!
//! The modified incomplete-Cholesky preconditioners (MIC(0), block-MIC(0)) are in
//! `pressure/mic.rs`.

use rayon::prelude::*;
use spindrift_core::flip::MacGrid;

mod mic;

/// Cell types of the projection.
pub(crate) const AIR: u8 = 0;
/// A cell holding fluid particles.
pub(crate) const FLUID: u8 = 1;
/// A cell inside an active emitter (a velocity source, not an unknown).
pub(crate) const EMITTER: u8 = 2;

const NONE: u32 = u32::MAX;
/// Cells per chunk of every reduction (fixed: determinism across thread counts).
const CHUNK: usize = 2048;
/// z-slices per block of the block-MIC(0) variant.
const BLOCK_SLICES: u32 = 12;

/// The preconditioner of the conjugate-gradient solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preconditioner {
    /// Plain conjugate gradients.
    None,
    /// Diagonal scaling (parallel).
    Jacobi,
    /// Modified incomplete Cholesky, level 0, over the whole grid (sequential triangular
    /// solves; the fewest iterations).
    Mic0,
    /// MIC(0) on independent blocks of z-slices (couplings between blocks dropped from the
    /// preconditioner only): the triangular solves run in parallel, at the cost of a few
    /// more iterations. The blocks depend on the grid, not on the thread count.
    BlockMic0,
}

impl Preconditioner {
    /// Parses `none`, `jacobi`, `mic0`, `block-mic0`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "none" => Some(Self::None),
            "jacobi" => Some(Self::Jacobi),
            "mic0" => Some(Self::Mic0),
            "block-mic0" => Some(Self::BlockMic0),
            _ => None,
        }
    }
    /// The name [`Self::parse`] accepts.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Jacobi => "jacobi",
            Self::Mic0 => "mic0",
            Self::BlockMic0 => "block-mic0",
        }
    }
}

/// Settings of the pressure solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PressureConfig {
    /// Preconditioner.
    pub preconditioner: Preconditioner,
    /// Stop when `‖r‖∞ ≤ tolerance · ‖b‖∞` (the divergence left, relative to the one
    /// removed).
    pub tolerance: f64,
    /// Iteration cap.
    pub max_iterations: u32,
    /// Separating walls: a solid pushes the liquid but never pulls it. After the solve, a
    /// fluid cell with a closed or partly closed face whose pressure is negative (beyond the
    /// solve's tolerance) is released to air and the system solved again, up to
    /// `SEPARATION_PASSES` times (an active-set step of `p ≥ 0` at the walls). Without it
    /// a stream running off a cliff edge is held against the cliff face by suction.
    pub separating: bool,
}

/// Re-solves of the separating-wall rule per step at most.
pub const SEPARATION_PASSES: u32 = 2;

impl Default for PressureConfig {
    fn default() -> Self {
        Self {
            preconditioner: Preconditioner::Mic0,
            tolerance: 1e-6,
            max_iterations: 1000,
            separating: true,
        }
    }
}

/// What one pressure solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PressureReport {
    /// Unknowns (fluid cells with an open face).
    pub cells: u32,
    /// CG iterations.
    pub iterations: u32,
    /// Final `‖r‖∞ / ‖b‖∞` (0 when `b = 0`).
    pub residual: f64,
    /// `‖b‖∞`, the largest cell divergence before projection (velocity units).
    pub initial: f64,
    /// Whether the tolerance was met within the cap.
    pub converged: bool,
    /// Cells released to air by the separating-wall rule ([`PressureConfig::separating`]).
    pub released: u32,
    /// Solves run (1, plus one per separating pass that released cells).
    pub solves: u32,
}

/// The assembled system and the solver's work vectors (kept between steps).
#[derive(Default)]
pub(crate) struct PressureSolver {
    /// Grid cell → unknown (NONE where not an unknown).
    pub index: Vec<u32>,
    /// Unknown → grid cell.
    cells: Vec<u32>,
    diag: Vec<f64>,
    /// Coupling (θ of the shared face) to the −x, +x, −y, +y, −z, +z neighbours that are
    /// unknowns, 0 to the others: each row holds its own, so a sweep reads one row.
    coef: Vec<[f64; 6]>,
    /// Unknown indices of the −x, +x, −y, +y, −z, +z neighbours.
    nbr: Vec<[u32; 6]>,
    /// Forward-solve factors: coupling to the −a neighbour m times precon[m] (0 outside
    /// the block).
    lower: Vec<[f64; 3]>,
    /// Backward-solve factors: coupling to the +a neighbour times precon[c] (0 outside the
    /// block).
    upper: Vec<[f64; 3]>,
    b: Vec<f64>,
    /// The solution q.
    pub x: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    s: Vec<f64>,
    precon: Vec<f64>,
    /// Unknown index where each block of the block preconditioner starts.
    blocks: Vec<usize>,
}

/// Faces of cell (i, j, k): (axis, face index, neighbour cell or None, outward sign).
#[inline]
fn cell_faces(g: &MacGrid, i: u32, j: u32, k: u32) -> [(usize, usize, Option<usize>, f64); 6] {
    let n = g.cells();
    let c = [i, j, k];
    let mut out = [(0usize, 0usize, None, 0.0f64); 6];
    for a in 0..3 {
        let mut lo = c;
        let mut hi = c;
        hi[a] += 1;
        let f_lo = g.face_index(a, lo[0], lo[1], lo[2]);
        let f_hi = g.face_index(a, hi[0], hi[1], hi[2]);
        let n_lo = if c[a] > 0 {
            lo[a] -= 1;
            Some(g.cell_index(lo[0], lo[1], lo[2]))
        } else {
            None
        };
        let n_hi = if c[a] + 1 < n[a] {
            Some(g.cell_index(hi[0], hi[1], hi[2]))
        } else {
            None
        };
        out[2 * a] = (a, f_lo, n_lo, -1.0);
        out[2 * a + 1] = (a, f_hi, n_hi, 1.0);
    }
    out
}

/// Systems smaller than this run the CG vector operations on one thread: each is a few
/// tens of microseconds, less than the cost of waking the pool (and far less than waiting
/// for a descheduled worker on a busy machine). Either way the chunked sums below add the
/// same chunk partials in the same order, so the result is bit-identical.
const PARALLEL_MIN: usize = 1 << 17;

/// Sum of `f(chunk)` over fixed chunks of `0..n`, combined in chunk order.
fn chunked_sum(n: usize, f: impl Fn(core::ops::Range<usize>) -> f64 + Sync) -> f64 {
    let chunk = |c: usize| f(c * CHUNK..((c + 1) * CHUNK).min(n));
    let chunks = n.div_ceil(CHUNK);
    if n < PARALLEL_MIN {
        return (0..chunks).map(chunk).fold(0.0, |a, b| a + b);
    }
    let parts: Vec<f64> = (0..chunks).into_par_iter().map(chunk).collect();
    parts.iter().fold(0.0, |a, b| a + b)
}

/// `‖v‖∞` (a max: exact in any order).
fn max_abs(v: &[f64]) -> f64 {
    let m = |c: &[f64]| c.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if v.len() < PARALLEL_MIN {
        return m(v);
    }
    v.par_chunks(CHUNK).map(m).reduce(|| 0.0, f64::max)
}

/// `f(i, &mut v[i])` for every element, in parallel only for large systems.
fn for_each_mut(v: &mut [f64], f: impl Fn(usize, &mut f64) + Sync) {
    if v.len() < PARALLEL_MIN {
        v.iter_mut().enumerate().for_each(|(i, x)| f(i, x));
    } else {
        v.par_iter_mut().enumerate().for_each(|(i, x)| f(i, x));
    }
}

impl PressureSolver {
    /// Assembles the system from the cell types, open fractions θ, the velocities `u*` and
    /// the solid velocities.
    pub fn assemble(
        &mut self,
        g: &MacGrid,
        cell_type: &[u8],
        theta: [&[f32]; 3],
        u: [&[f32]; 3],
        u_solid: [&[f32]; 3],
    ) {
        let nc = g.cell_count();
        self.index.clear();
        self.index.resize(nc, NONE);
        self.cells.clear();
        let n = g.cells();
        // Unknowns in grid order: fluid cells with an open face.
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = g.cell_index(i, j, k);
                    if cell_type[c] != FLUID {
                        continue;
                    }
                    let open = cell_faces(g, i, j, k)
                        .iter()
                        .any(|&(a, f, _, _)| theta[a][f] > 0.0);
                    if open {
                        self.index[c] = self.cells.len() as u32;
                        self.cells.push(c as u32);
                    }
                }
            }
        }
        let m = self.cells.len();
        let index = &self.index;
        // Each row written in place (no per-step temporary: fresh pages cost a fault each).
        self.diag.resize(m, 0.0);
        self.coef.resize(m, [0.0; 6]);
        self.nbr.resize(m, [NONE; 6]);
        self.b.resize(m, 0.0);
        (
            &mut self.diag,
            &mut self.coef,
            &mut self.nbr,
            &mut self.b,
            &self.cells,
        )
            .into_par_iter()
            .for_each(|(od, oc, on, ob, &c)| {
                let c = c as usize;
                let i = (c % n[0] as usize) as u32;
                let j = ((c / n[0] as usize) % n[1] as usize) as u32;
                let k = (c / (n[0] as usize * n[1] as usize)) as u32;
                let mut diag = 0.0f64;
                let mut cf = [0.0f64; 6];
                let mut nb = [NONE; 6];
                let mut rhs = 0.0f64;
                for (slot, &(a, f, nbr, sign)) in cell_faces(g, i, j, k).iter().enumerate() {
                    let th = theta[a][f] as f64;
                    rhs -= sign * (th * u[a][f] as f64 + (1.0 - th) * u_solid[a][f] as f64);
                    if th <= 0.0 {
                        continue;
                    }
                    diag += th;
                    if let Some(nc) = nbr {
                        let ni = index[nc];
                        if ni != NONE {
                            nb[slot] = ni;
                            cf[slot] = th;
                        }
                    }
                }
                (*od, *oc, *on, *ob) = (diag, cf, nb, rhs);
            });
        for v in [
            &mut self.x,
            &mut self.r,
            &mut self.z,
            &mut self.s,
            &mut self.precon,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        // Blocks of the block preconditioner: unknowns of BLOCK_SLICES z-slices each.
        self.blocks.clear();
        let slice_cells = (n[0] * n[1]) as usize;
        let mut next_k = 0u32;
        for (u_i, &c) in self.cells.iter().enumerate() {
            let k = (c as usize / slice_cells) as u32;
            if k >= next_k {
                self.blocks.push(u_i);
                next_k = (k / BLOCK_SLICES + 1) * BLOCK_SLICES;
            }
        }
        self.blocks.push(m);
    }

    /// `y = A·x`.
    fn matvec(&self, x: &[f64], y: &mut [f64]) {
        let (diag, coef, nbr) = (&self.diag, &self.coef, &self.nbr);
        for_each_mut(y, |c, yo| {
            let (nb, cf) = (&nbr[c], &coef[c]);
            let mut acc = diag[c] * x[c];
            for slot in 0..6 {
                if nb[slot] != NONE {
                    acc -= cf[slot] * x[nb[slot] as usize];
                }
            }
            *yo = acc;
        });
    }

    fn precondition(&mut self, kind: Preconditioner) {
        let (r, mut z) = (core::mem::take(&mut self.r), core::mem::take(&mut self.z));
        match kind {
            Preconditioner::None => z.copy_from_slice(&r),
            Preconditioner::Jacobi => {
                let d = &self.diag;
                for_each_mut(&mut z, |i, zi| *zi = r[i] / d[i]);
            }
            Preconditioner::Mic0 | Preconditioner::BlockMic0 => self.apply_mic(kind, &r, &mut z),
        }
        self.r = r;
        self.z = z;
    }

    /// Solves `A q = b` by PCG (Bridson 2015, Fig. 5.1) from `q = 0`.
    pub fn solve(&mut self, cfg: &PressureConfig) -> PressureReport {
        let m = self.diag.len();
        let mut rep = PressureReport {
            cells: m as u32,
            converged: true,
            solves: 1,
            ..Default::default()
        };
        self.x.fill(0.0);
        if m == 0 {
            return rep;
        }
        self.r.copy_from_slice(&self.b);
        let bnorm = max_abs(&self.r);
        rep.initial = bnorm;
        if bnorm == 0.0 || !bnorm.is_finite() {
            rep.converged = bnorm == 0.0;
            return rep;
        }
        let kind = cfg.preconditioner;
        if matches!(kind, Preconditioner::Mic0 | Preconditioner::BlockMic0) {
            self.factor_mic(kind);
        }
        let tol = cfg.tolerance * bnorm;
        self.precondition(kind);
        self.s.copy_from_slice(&self.z);
        let mut sigma = chunked_sum(m, |rg| rg.map(|i| self.r[i] * self.z[i]).sum());
        let mut resid = bnorm;
        rep.converged = false;
        for it in 0..cfg.max_iterations {
            let (s, mut z) = (core::mem::take(&mut self.s), core::mem::take(&mut self.z));
            self.matvec(&s, &mut z);
            let sz = chunked_sum(m, |rg| rg.map(|i| s[i] * z[i]).sum());
            // A breakdown (sᵀAs ≤ 0 or NaN) ends the iteration: the system is singular here.
            if sz.is_nan() || sz <= 0.0 {
                self.s = s;
                self.z = z;
                rep.iterations = it;
                break;
            }
            let alpha = sigma / sz;
            for_each_mut(&mut self.x, |i, x| *x += alpha * s[i]);
            for_each_mut(&mut self.r, |i, r| *r -= alpha * z[i]);
            self.s = s;
            self.z = z;
            resid = max_abs(&self.r);
            rep.iterations = it + 1;
            if resid <= tol {
                rep.converged = true;
                break;
            }
            self.precondition(kind);
            let sigma_new = chunked_sum(m, |rg| rg.map(|i| self.r[i] * self.z[i]).sum());
            let beta = sigma_new / sigma;
            sigma = sigma_new;
            let z = &self.z;
            for_each_mut(&mut self.s, |i, s| *s = z[i] + beta * *s);
        }
        rep.residual = resid / bnorm;
        rep
    }

    /// q of grid cell `c` (0 for air, emitters and cells outside the system).
    #[inline]
    pub fn q(&self, c: usize) -> f64 {
        let i = self.index[c];
        if i == NONE {
            0.0
        } else {
            self.x[i as usize]
        }
    }

    /// True if grid cell `c` is an unknown.
    #[inline]
    pub fn is_unknown(&self, c: usize) -> bool {
        self.index[c] != NONE
    }

    /// The unknowns under tension at a wall: `q < −threshold` with a face of open fraction
    /// below 1 (a solid or a closed side of the domain), as grid cells in grid order.
    pub fn wall_tension_cells(&self, g: &MacGrid, theta: [&[f32]; 3], threshold: f64) -> Vec<u32> {
        let n = g.cells();
        self.cells
            .par_iter()
            .zip(self.x.par_iter())
            .filter_map(|(&c, &q)| {
                if q >= -threshold {
                    return None;
                }
                let cu = c as usize;
                let i = (cu % n[0] as usize) as u32;
                let j = ((cu / n[0] as usize) % n[1] as usize) as u32;
                let k = (cu / (n[0] as usize * n[1] as usize)) as u32;
                cell_faces(g, i, j, k)
                    .iter()
                    .any(|&(a, f, _, _)| theta[a][f] < 1.0)
                    .then_some(c)
            })
            .collect()
    }
}

/// Applies the pressure update to component `axis`: `u −= q₊ − q₋` on open faces next to
/// an unknown; marks valid those faces and the closed (θ = 0) ones, which hold the solid
/// velocity.
pub(crate) fn apply_pressure(
    g: &MacGrid,
    axis: usize,
    ps: &PressureSolver,
    theta: &[f32],
    u: &mut [f32],
    valid: &mut [u8],
) {
    let d = g.face_dims(axis);
    let n = g.cells();
    let plane = (d[0] * d[1]) as usize;
    u.par_chunks_mut(plane)
        .zip(valid.par_chunks_mut(plane))
        .enumerate()
        .for_each(|(k, (us, vs))| {
            let k = k as u32;
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let l = (i + d[0] * j) as usize;
                    let f = l + plane * k as usize;
                    let th = theta[f];
                    if th <= 0.0 {
                        vs[l] = 1;
                        continue;
                    }
                    let c = [i, j, k];
                    let hi = (c[axis] < n[axis]).then(|| g.cell_index(c[0], c[1], c[2]));
                    let lo = (c[axis] > 0).then(|| {
                        let mut m = c;
                        m[axis] -= 1;
                        g.cell_index(m[0], m[1], m[2])
                    });
                    let known_hi = hi.is_some_and(|c| ps.is_unknown(c));
                    let known_lo = lo.is_some_and(|c| ps.is_unknown(c));
                    if known_hi || known_lo {
                        let qh = hi.map_or(0.0, |c| ps.q(c));
                        let ql = lo.map_or(0.0, |c| ps.q(c));
                        us[l] -= (qh - ql) as f32;
                        vs[l] = 1;
                    } else {
                        vs[l] = 0;
                    }
                }
            }
        });
}
