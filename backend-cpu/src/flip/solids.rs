//! Solids of a scene: static boxes, height-field terrains and kinematic spheres, as signed
//! distances (core `flip`), voxelised into the open fractions θ of the MAC faces and the
//! solid velocity on each face (the velocity boundary condition of the pressure solve).

use super::FlipError;
use rayon::prelude::*;
use spindrift_core::flip::{
    box_sdf, face_open_fraction, height_field_sdf, sphere_sdf, MacGrid, SphereMotion,
};

/// A height field spanning the whole domain floor: `nx × nz` samples (x fastest), corner
/// to corner over `[0, Lx] × [0, Lz]`, bilinear in between; solid below the surface.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightField {
    /// Samples along x (≥ 2).
    pub nx: u32,
    /// Samples along z (≥ 2).
    pub nz: u32,
    /// Heights (world units), `nx·nz` of them.
    pub heights: Vec<f32>,
}

/// One solid obstacle.
#[derive(Clone, Debug, PartialEq)]
pub enum Solid {
    /// A static axis-aligned box.
    Box {
        /// Lower corner.
        min: [f32; 3],
        /// Upper corner.
        max: [f32; 3],
    },
    /// A kinematic sphere with a periodic motion (velocity boundary condition only: the
    /// fluid does not push it).
    Sphere(SphereMotion),
    /// A static height-field terrain.
    Terrain(HeightField),
}

impl Solid {
    /// Checks the solid's parameters; `what` names it in errors.
    pub fn validate(&self) -> Result<(), FlipError> {
        let fin = |name: &'static str, v: &[f32]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(FlipError::InvalidParameter {
                    name,
                    value: f64::NAN,
                })
            }
        };
        match self {
            Solid::Box { min, max } => {
                fin("solid box corners", min)?;
                fin("solid box corners", max)?;
                for a in 0..3 {
                    if max[a] <= min[a] {
                        return Err(FlipError::InvalidParameter {
                            name: "solid box max (must exceed min)",
                            value: max[a] as f64,
                        });
                    }
                }
            }
            Solid::Sphere(m) => {
                fin("sphere centre", &m.centre)?;
                fin("sphere amplitude", &m.amplitude)?;
                if !(m.radius.is_finite() && m.radius > 0.0) {
                    return Err(FlipError::InvalidParameter {
                        name: "sphere radius",
                        value: m.radius as f64,
                    });
                }
                if !(m.period.is_finite() && m.period > 0.0) {
                    return Err(FlipError::InvalidParameter {
                        name: "sphere period",
                        value: m.period as f64,
                    });
                }
                fin("sphere phase", &[m.phase])?;
            }
            Solid::Terrain(h) => {
                if h.nx < 2 || h.nz < 2 || h.heights.len() != (h.nx * h.nz) as usize {
                    return Err(FlipError::InvalidParameter {
                        name: "terrain heights (need ≥ 2×2 samples, rows of equal length)",
                        value: h.heights.len() as f64,
                    });
                }
                fin("terrain heights", &h.heights)?;
            }
        }
        Ok(())
    }

    fn is_moving(&self) -> bool {
        matches!(self, Solid::Sphere(m) if m.amplitude.iter().any(|&a| a != 0.0))
    }
}

/// The solids of a scene, with the domain size the terrains span.
#[derive(Clone, Debug)]
pub(crate) struct SolidSet {
    pub solids: Vec<Solid>,
    pub size: [f32; 3],
    /// Finite-difference step of gradients.
    pub step: f32,
}

impl SolidSet {
    pub fn new(solids: Vec<Solid>, grid: &MacGrid) -> Self {
        Self {
            solids,
            size: grid.size(),
            step: 0.05 * grid.dx,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.solids.is_empty()
    }

    pub fn has_moving(&self) -> bool {
        self.solids.iter().any(Solid::is_moving)
    }

    /// Signed distance of one solid at time `t`.
    #[inline]
    fn sdf_one(&self, s: &Solid, p: [f32; 3], t: f32) -> f32 {
        match s {
            Solid::Box { min, max } => box_sdf(p, *min, *max),
            Solid::Sphere(m) => sphere_sdf(p, m.centre_at(t), m.radius),
            Solid::Terrain(h) => height_field_sdf(
                &h.heights,
                h.nx,
                h.nz,
                self.size[0],
                self.size[2],
                self.step,
                p,
            ),
        }
    }

    /// Distance to the nearest solid and that solid's velocity (∞ and 0 without solids).
    #[inline]
    pub fn sdf(&self, p: [f32; 3], t: f32) -> (f32, [f32; 3]) {
        let mut best = (f32::INFINITY, [0.0; 3]);
        for s in &self.solids {
            let d = self.sdf_one(s, p, t);
            if d < best.0 {
                let v = match s {
                    Solid::Sphere(m) => m.velocity_at(t),
                    _ => [0.0; 3],
                };
                best = (d, v);
            }
        }
        best
    }

    /// Distance to the static solids only.
    #[inline]
    pub fn static_sdf(&self, p: [f32; 3]) -> f32 {
        self.solids
            .iter()
            .filter(|s| !s.is_moving())
            .map(|s| self.sdf_one(s, p, 0.0))
            .fold(f32::INFINITY, f32::min)
    }

    /// Unit outward normal (central differences of the combined distance).
    pub fn normal(&self, p: [f32; 3], t: f32) -> [f32; 3] {
        let h = self.step;
        let mut n = [0.0f32; 3];
        for a in 0..3 {
            let (mut q0, mut q1) = (p, p);
            q0[a] -= h;
            q1[a] += h;
            n[a] = self.sdf(q1, t).0 - self.sdf(q0, t).0;
        }
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l > 0.0 && l.is_finite() {
            [n[0] / l, n[1] / l, n[2] / l]
        } else {
            [0.0, 1.0, 0.0]
        }
    }

    /// The moving spheres' bounding boxes in node index ranges at time `t` (one cell of
    /// slack), as `[lo, hi)` per axis.
    pub fn moving_node_boxes(&self, grid: &MacGrid, t: f32) -> Vec<[[u32; 2]; 3]> {
        let nd = grid.node_dims();
        self.solids
            .iter()
            .filter(|s| s.is_moving())
            .filter_map(|s| match s {
                Solid::Sphere(m) => {
                    let c = m.centre_at(t);
                    let mut r = [[0u32; 2]; 3];
                    for a in 0..3 {
                        let lo = ((c[a] - m.radius) / grid.dx).floor() - 2.0;
                        let hi = ((c[a] + m.radius) / grid.dx).ceil() + 3.0;
                        let lo = lo.clamp(0.0, nd[a] as f32) as u32;
                        let hi = hi.clamp(0.0, nd[a] as f32) as u32;
                        if lo >= hi {
                            return None;
                        }
                        r[a] = [lo, hi];
                    }
                    Some(r)
                }
                _ => None,
            })
            .collect()
    }
}

/// Node distances of the static solids (∞ where there are none).
pub(crate) fn static_node_phi(grid: &MacGrid, solids: &SolidSet, out: &mut Vec<f32>) {
    let nd = grid.node_dims();
    out.resize(grid.node_count(), f32::INFINITY);
    if solids.is_empty() {
        out.fill(f32::INFINITY);
        return;
    }
    let plane = (nd[0] * nd[1]) as usize;
    out.par_chunks_mut(plane).enumerate().for_each(|(k, sl)| {
        for j in 0..nd[1] {
            for i in 0..nd[0] {
                let p = [i as f32 * grid.dx, j as f32 * grid.dx, k as f32 * grid.dx];
                sl[(i + nd[0] * j) as usize] = solids.static_sdf(p);
            }
        }
    });
}

/// Corner node indices of face (i, j, k) of component `axis`, in cyclic order.
#[inline]
pub(crate) fn face_corners(grid: &MacGrid, axis: usize, i: u32, j: u32, k: u32) -> [usize; 4] {
    let n = |a: u32, b: u32, c: u32| grid.node_index(a, b, c);
    match axis {
        0 => [
            n(i, j, k),
            n(i, j + 1, k),
            n(i, j + 1, k + 1),
            n(i, j, k + 1),
        ],
        1 => [
            n(i, j, k),
            n(i + 1, j, k),
            n(i + 1, j, k + 1),
            n(i, j, k + 1),
        ],
        _ => [
            n(i, j, k),
            n(i + 1, j, k),
            n(i + 1, j + 1, k),
            n(i, j + 1, k),
        ],
    }
}

/// Open fractions θ of every face of component `axis` from node distances, with the
/// domain walls closed (θ = 0) unless `open` says that side lets fluid out.
pub(crate) fn face_fractions(
    grid: &MacGrid,
    axis: usize,
    node_phi: &[f32],
    open: &[bool; 6],
    out: &mut Vec<f32>,
) {
    let d = grid.face_dims(axis);
    out.resize(grid.face_count(axis), 1.0);
    let plane = (d[0] * d[1]) as usize;
    out.par_chunks_mut(plane).enumerate().for_each(|(k, sl)| {
        let k = k as u32;
        for j in 0..d[1] {
            for i in 0..d[0] {
                sl[(i + d[0] * j) as usize] = face_theta(grid, axis, i, j, k, node_phi, open);
            }
        }
    });
}

#[inline]
pub(crate) fn face_theta(
    grid: &MacGrid,
    axis: usize,
    i: u32,
    j: u32,
    k: u32,
    node_phi: &[f32],
    open: &[bool; 6],
) -> f32 {
    let idx = [i, j, k][axis];
    let n = grid.cells()[axis];
    if (idx == 0 && !open[2 * axis]) || (idx == n && !open[2 * axis + 1]) {
        return 0.0;
    }
    let c = face_corners(grid, axis, i, j, k);
    face_open_fraction([
        node_phi[c[0]],
        node_phi[c[1]],
        node_phi[c[2]],
        node_phi[c[3]],
    ])
}

/// The solids of a solver at one time (see [`super::FlipSolver::solids_now`]).
#[derive(Clone, Debug)]
pub struct SolidsAt {
    set: SolidSet,
    time: f32,
}

impl SolidsAt {
    pub(super) fn new(set: SolidSet, time: f32) -> Self {
        Self { set, time }
    }
    /// Signed distance to the nearest solid (∞ without solids), as the solver's
    /// `solid_distance` at that time.
    pub fn distance(&self, p: [f32; 3]) -> f32 {
        self.set.sdf(p, self.time).0
    }
    /// Whether there are no solids.
    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }
}
