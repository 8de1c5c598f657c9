//! Image dimensions and the no-fluid convention shared by every backend.

/// The value a depth buffer holds where there is no fluid. A finite sentinel, not NaN or
/// ∞, because WGSL gives no guarantees for non-finite arithmetic or comparisons.
pub const EMPTY: f32 = 3.0e38;

/// Depths at or above this are "no fluid".
pub const EMPTY_THRESHOLD: f32 = 1.0e38;

/// True where a normalised depth value belongs to fluid (false for [`EMPTY`] and NaN).
#[inline]
pub fn is_fluid(d: f32) -> bool {
    d < EMPTY_THRESHOLD
}

/// Width × height of a row-major image: pixel (x, z) is at `z * width + x`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Dims {
    /// Pixels per row (the x axis of the scene).
    pub width: u32,
    /// Rows (the z axis of the scene).
    pub height: u32,
}

impl Dims {
    /// New dimensions.
    pub const fn new(width: u32, height: u32) -> Self {
        Self { width, height }
    }
    /// Number of pixels.
    #[inline]
    pub const fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }
    /// True for a 0-pixel image.
    #[inline]
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Flat index of pixel (x, z).
    #[inline]
    pub const fn index(&self, x: u32, z: u32) -> usize {
        z as usize * self.width as usize + x as usize
    }
}

/// Maps world-unit depths (distance below the camera plane) to normalised depth:
/// `d / depth_scale`, with non-finite or negative-scale input mapped to [`EMPTY`].
/// Returns the number of fluid pixels.
pub fn normalise_depth(world: &[f32], depth_scale: f32, out: &mut [f32]) -> usize {
    let inv = 1.0 / depth_scale;
    let mut n = 0;
    for (o, &d) in out.iter_mut().zip(world) {
        if d.is_finite() && inv.is_finite() {
            let v = d * inv;
            if v.is_finite() && is_fluid(v) {
                *o = v;
                n += 1;
                continue;
            }
        }
        *o = EMPTY;
    }
    n
}
