//! Bin: the spatial hash of the fluid particles (the grid every backend bins the fluid
//! into for the classification's neighbour search; `backend-cpu/src/bin.rs`,
//! `backend-wgpu/src/bin.rs` + `shaders/bin.wgsl`).

use crate::error::CoreError;
use crate::particles::Aabb;
use glam::Vec3;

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
