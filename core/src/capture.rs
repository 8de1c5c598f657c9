//! Depth capture and depth peeling (paper §4.1 and §4.4, docs/DESIGN.md §3.1), as pure
//! per-pixel and per-particle functions that every backend maps over its buffers.
//!
//! ## The camera
//! Orthographic, in the plane `y = camera_y` (the top of the domain), looking down −y.
//! Pixel (x, z) covers `[x·s, (x+1)·s] × [z·s, (z+1)·s]` of the x–z plane (`s` the pixel
//! side) and is sampled at its centre; its flat index is `z·width + x` ([`crate::Dims`]).
//! By default `s = d_p`, one pixel per particle diameter (paper §7).
//!
//! ## Depth
//! Particles are spheres of radius `r = d_p/2`. A pixel's depth is the distance from the
//! camera plane to the first sphere surface met by the ray through its centre
//! ([`sphere_depth`]): the minimum over the particles whose disc covers the centre. The
//! minimum is exact in any order, so every backend gets the same bits.
//!
//! ## Velocity ("projected grid node", paper §4.3)
//! The surface point of a pixel is `S = (x_c, camera_y − depth, z_c)`. Its velocity is the
//! kernel-weighted mean `Σ W·v / Σ W` over the (active) particles, with the kernel
//! [`velocity_weight`]: `W(d) = (1 − d²/h²)³` for `d = |x_p − S| < h`, 0 beyond (the
//! smooth, compactly supported "poly6" profile of Müller et al. 2003, without its
//! normalisation, which cancels in the mean). `h` defaults to `2·d_p`. The particle that
//! sets the depth is at distance `r < h` from `S`, so every fluid pixel has a velocity.
//!
//! ## Peeling (paper §4.4)
//! After layer i is captured, an active particle is peeled (flagged out, never deleted) if
//! the top of its sphere lies within λ below layer i's surface at the pixel containing its
//! centre ([`peel_test`]), or if that pixel holds no fluid (nothing lies above the particle
//! there, so it belongs to the surface). The next layer is captured from the particles that
//! remain. `#D = 1` captures once and peels nothing.
//!
//! ## Buffers of the [`Capture`] trait
//! Positions and velocities: 3 floats per particle. Active flags: 1.0 active, 0.0 peeled.
//! Depth: world units, [`crate::EMPTY`] where no fluid (a finite sentinel, because WGSL
//! promises nothing for ∞). Velocity: 3 floats per pixel, 0 where no fluid. Host APIs may
//! present "no fluid" as `f32::INFINITY`; [`crate::is_fluid`] accepts both.

use crate::error::{check_len, CoreError};
use crate::image::{is_fluid, Dims, EMPTY};
use crate::traits::Backend;

/// Everything a capture kernel needs: the camera, the image and the particle size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaptureParams {
    /// Pixels along x.
    pub width: u32,
    /// Pixels along z.
    pub height: u32,
    /// Pixel side, world units.
    pub pixel_size: f32,
    /// Height of the camera plane (the domain's top, `Ly`).
    pub camera_y: f32,
    /// Sphere radius `d_p / 2`.
    pub radius: f32,
    /// Support `h` of the velocity kernel.
    pub kernel_radius: f32,
}

impl CaptureParams {
    /// A camera over a domain of horizontal size `lx × lz` with its plane at `camera_y`:
    /// `ceil(lx / s) × ceil(lz / s)` pixels (a relative slack of 1e-4 keeps 1.5 / (1.5/288)
    /// at 288). Errors name the offending parameter.
    pub fn new(
        lx: f32,
        lz: f32,
        camera_y: f32,
        particle_diameter: f32,
        pixel_size: f32,
        kernel_radius: f32,
    ) -> Result<Self, CoreError> {
        let pos = crate::error::check_positive;
        pos("domain width", lx)?;
        pos("domain depth", lz)?;
        pos("particle_diameter", particle_diameter)?;
        pos("pixel_size", pixel_size)?;
        pos("kernel_radius", kernel_radius)?;
        if !camera_y.is_finite() {
            return Err(CoreError::InvalidParameter {
                name: "camera_y",
                value: camera_y as f64,
            });
        }
        let count = |l: f32| libm::ceilf(l / pixel_size * (1.0 - 1e-4));
        let (w, h) = (count(lx), count(lz));
        if !(1.0..=65_536.0).contains(&w) || !(1.0..=65_536.0).contains(&h) {
            return Err(CoreError::InvalidParameter {
                name: "pixel_size",
                value: pixel_size as f64,
            });
        }
        Ok(Self {
            width: w as u32,
            height: h as u32,
            pixel_size,
            camera_y,
            radius: 0.5 * particle_diameter,
            kernel_radius,
        })
    }

    /// Image dimensions.
    #[inline]
    pub fn dims(&self) -> Dims {
        Dims::new(self.width, self.height)
    }

    /// World (x, z) of the centre of pixel (x, z).
    #[inline]
    pub fn pixel_centre(&self, x: u32, z: u32) -> (f32, f32) {
        (
            (x as f32 + 0.5) * self.pixel_size,
            (z as f32 + 0.5) * self.pixel_size,
        )
    }

    /// The pixel containing world (x, z), clamped to the image.
    #[inline]
    pub fn pixel_of(&self, x: f32, z: f32) -> (u32, u32) {
        let c = |v: f32, n: u32| {
            let g = crate::math::floorf(v / self.pixel_size);
            if g <= 0.0 {
                0
            } else if g >= (n - 1) as f32 {
                n - 1
            } else {
                g as u32
            }
        };
        (c(x, self.width), c(z, self.height))
    }

    /// The inclusive pixel range `[x0, x1] × [z0, z1]` whose centres may lie within `reach`
    /// of world (x, z) horizontally; `None` when it misses the image. A slack of
    /// [`FOOTPRINT_SLACK`] pixel each side covers the rounding of this computation: the
    /// per-pixel test decides, so the range only has to be a superset.
    #[inline]
    pub fn footprint(&self, x: f32, z: f32, reach: f32) -> Option<[u32; 4]> {
        let lo =
            |v: f32| crate::math::floorf((v - reach) / self.pixel_size - 0.5 - FOOTPRINT_SLACK);
        let hi = |v: f32| libm::ceilf((v + reach) / self.pixel_size - 0.5 + FOOTPRINT_SLACK);
        let (x0, x1, z0, z1) = (lo(x), hi(x), lo(z), hi(z));
        let (w, h) = (self.width as f32, self.height as f32);
        if !(x1 >= 0.0 && z1 >= 0.0 && x0 < w && z0 < h) {
            return None;
        }
        Some([
            x0.max(0.0) as u32,
            x1.min(w - 1.0) as u32,
            z0.max(0.0) as u32,
            z1.min(h - 1.0) as u32,
        ])
    }
}

/// Slack of [`CaptureParams::footprint`] in pixels: far above the float rounding of pixel
/// coordinates (≈ 1e-7 relative), far below a pixel.
pub const FOOTPRINT_SLACK: f32 = 1.0e-3;

/// Depth of a sphere (`centre`, `radius`) at the pixel centre `(px, pz)`: the distance from
/// the camera plane `camera_y` down to the sphere's upper surface along the ray, or `None`
/// where the ray misses it. The single definition of captured depth.
#[inline]
pub fn sphere_depth(camera_y: f32, px: f32, pz: f32, centre: [f32; 3], radius: f32) -> Option<f32> {
    let dx = px - centre[0];
    let dz = pz - centre[2];
    let rho2 = dx * dx + dz * dz;
    let r2 = radius * radius;
    if rho2 <= r2 {
        Some((camera_y - centre[1]) - libm::sqrtf(r2 - rho2))
    } else {
        None
    }
}

/// The surface point `S` of a pixel with centre `(px, pz)` and world depth `depth`.
#[inline]
pub fn surface_point(camera_y: f32, px: f32, pz: f32, depth: f32) -> [f32; 3] {
    [px, camera_y - depth, pz]
}

/// Velocity kernel weight of a particle at squared distance `d2` from a surface point, for
/// support `h`: `(1 − d²/h²)³` inside, 0 outside (see the module docs).
#[inline]
pub fn velocity_weight(d2: f32, h: f32) -> f32 {
    let q = 1.0 - d2 / (h * h);
    if q > 0.0 {
        q * q * q
    } else {
        0.0
    }
}

/// Squared distance between a particle centre and a surface point.
#[inline]
pub fn distance2(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// The depth a particle is peeled by: that of the top of its sphere, `camera_y − y − r`.
#[inline]
pub fn particle_depth(camera_y: f32, y: f32, radius: f32) -> f32 {
    (camera_y - y) - radius
}

/// The peel test: true when a particle at `particle_depth` ([`particle_depth`]) lies within
/// `lambda` below the layer's `layer_depth` at its pixel, or when that pixel has no fluid.
#[inline]
pub fn peel_test(particle_depth: f32, layer_depth: f32, lambda: f32) -> bool {
    !is_fluid(layer_depth) || particle_depth - layer_depth <= lambda
}

/// The depth-peeling capture stages a backend implements (buffers as in the module docs).
///
/// ## For implementors
/// Map [`sphere_depth`] (a min-reduction per pixel), [`velocity_weight`] (a weighted mean
/// per pixel, summed in an order the backend documents) and [`peel_test`] (per particle)
/// over the buffers; never loop over every particle for every pixel. The CPU backend
/// bins the particles by pixel and gathers from the cells each pixel can reach.
/// [`Capture::capture_frame`] has a default; override it only to go faster.
pub trait Capture: Backend {
    /// Captures one layer from the active particles: `depth` (one float per pixel) and
    /// `velocity` (three per pixel).
    #[allow(clippy::too_many_arguments)]
    fn capture_layer(
        &self,
        params: &CaptureParams,
        positions: &Self::Buffer,
        velocities: &Self::Buffer,
        active: &Self::Buffer,
        depth: &mut Self::Buffer,
        velocity: &mut Self::Buffer,
    ) -> Result<(), Self::Error>;

    /// Clears the flag of every active particle that [`peel_test`] peels against `depth`
    /// (the layer just captured); returns how many were peeled.
    fn peel(
        &self,
        params: &CaptureParams,
        positions: &Self::Buffer,
        depth: &Self::Buffer,
        lambda: f32,
        active: &mut Self::Buffer,
    ) -> Result<usize, Self::Error>;

    /// Captures one frame of `depths.len()` layers (#D) of the particles given on the host
    /// (`positions` and `velocities`, 3 floats per particle): layer 0 from the particles
    /// flagged in `active`, layer i + 1 after [`Self::peel`] with `lambda` against layer i.
    /// `peeled[i]` gets the number peeled after layer i (0 for the last layer); `active` is
    /// left holding the flags after the last peel. `depths`, `velocity` and `peeled` have
    /// one entry per layer ([`check_frame_buffers`]).
    ///
    /// This is what a pipeline calls. A pipeline's particles are on the host (a
    /// simulator's arrays, files), so they come as slices: a host backend reads them in
    /// place (no copy of the frame), a device backend uploads them into buffers of its own.
    /// The default uploads them into new buffers and chains [`Self::capture_layer`] and
    /// [`Self::peel`]; a backend overrides it only with a route that gives the same bits
    /// (the CPU bins the particles once per frame, the GPU records the frame in one
    /// submission).
    #[allow(clippy::too_many_arguments)]
    fn capture_frame(
        &self,
        params: &CaptureParams,
        positions: &[f32],
        velocities: &[f32],
        lambda: f32,
        active: &mut Self::Buffer,
        depths: &mut [Self::Buffer],
        velocity: &mut [Self::Buffer],
        peeled: &mut [usize],
    ) -> Result<(), Self::Error> {
        check_frame_buffers(depths.len(), velocity.len(), peeled.len())?;
        let mut pos = self.alloc(positions.len())?;
        self.upload(&mut pos, positions)?;
        let mut vel = self.alloc(velocities.len())?;
        self.upload(&mut vel, velocities)?;
        let layers = depths.len();
        for (l, (d, v)) in depths.iter_mut().zip(velocity.iter_mut()).enumerate() {
            self.capture_layer(params, &pos, &vel, active, d, v)?;
            peeled[l] = if l + 1 < layers {
                self.peel(params, &pos, d, lambda, active)?
            } else {
                0
            };
        }
        Ok(())
    }
}

/// Checks that a frame's layer lists ([`Capture::capture_frame`]) have one entry per layer:
/// `depths` depth buffers, as many velocity buffers and peel counts.
pub fn check_frame_buffers(
    depths: usize,
    velocities: usize,
    peeled: usize,
) -> Result<(), CoreError> {
    check_len("velocity layers", depths, velocities)?;
    check_len("peel counts", depths, peeled)
}

/// Checks the buffer lengths of a capture call: `n` particles, the image of `params`.
pub fn check_capture_buffers(
    params: &CaptureParams,
    positions: usize,
    velocities: usize,
    active: usize,
    depth: usize,
    velocity: usize,
) -> Result<usize, CoreError> {
    if !positions.is_multiple_of(3) {
        return Err(CoreError::Shape {
            what: "positions (3 per particle)",
            expected: positions - positions % 3,
            actual: positions,
        });
    }
    let n = positions / 3;
    check_len("velocities", 3 * n, velocities)?;
    check_len("active flags", n, active)?;
    let px = params.dims().len();
    check_len("depth", px, depth)?;
    check_len("pixel velocity", 3 * px, velocity)?;
    Ok(n)
}

/// The "no fluid" value of a depth buffer on a device ([`EMPTY`]).
pub const NO_FLUID: f32 = EMPTY;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_of_the_dam_break_is_288_by_144() {
        let dx = 1.5 / 96.0;
        let dp = dx / 3.0;
        let c = CaptureParams::new(1.5, 0.75, 1.0, dp, dp, 2.0 * dp).unwrap();
        assert_eq!((c.width, c.height), (288, 144));
        assert_eq!(c.pixel_of(1.4999, 0.0), (287, 0));
        assert!(CaptureParams::new(1.5, 0.75, 1.0, dp, -1.0, dp).is_err());
    }

    #[test]
    fn sphere_depth_is_the_upper_surface() {
        // Centre 0.3 below the camera, radius 0.1: the top is at depth 0.2.
        let d = sphere_depth(1.0, 0.5, 0.5, [0.5, 0.7, 0.5], 0.1).unwrap();
        assert!((d - 0.2).abs() < 1e-6);
        assert!(sphere_depth(1.0, 0.61, 0.5, [0.5, 0.7, 0.5], 0.1).is_none());
        let d = sphere_depth(1.0, 0.56, 0.5, [0.5, 0.7, 0.5], 0.1).unwrap();
        assert!((d - (0.3 - 0.08)).abs() < 1e-6);
    }

    #[test]
    fn footprint_covers_every_hit() {
        let c = CaptureParams::new(1.0, 1.0, 1.0, 0.1, 0.05, 0.2).unwrap();
        let centre = [0.337, 0.5, 0.612];
        let f = c.footprint(centre[0], centre[2], c.radius).unwrap();
        for z in 0..c.height {
            for x in 0..c.width {
                let (px, pz) = c.pixel_centre(x, z);
                if sphere_depth(1.0, px, pz, centre, c.radius).is_some() {
                    assert!(x >= f[0] && x <= f[1] && z >= f[2] && z <= f[3]);
                }
            }
        }
        assert!(c.footprint(-1.0, 0.5, 0.1).is_none());
    }

    #[test]
    fn kernel_and_peel() {
        assert_eq!(velocity_weight(0.0, 1.0), 1.0);
        assert_eq!(velocity_weight(1.0, 1.0), 0.0);
        assert!((velocity_weight(0.25, 1.0) - 0.421875).abs() < 1e-7);
        assert!(peel_test(0.5, 0.3, 0.2));
        assert!(!peel_test(0.51, 0.3, 0.2));
        assert!(peel_test(5.0, f32::INFINITY, 0.2));
        assert!(peel_test(5.0, EMPTY, 0.2));
    }
}
