//! Depth capture and peeling on the CPU (twin of `core::capture`): every pixel looks only at
//! the particles that can reach it, and a layer touches only the particles near its surface.
//!
//! ## The cells
//! Particles are binned by the pixel containing their centre (a stable counting sort by
//! row, then each row's by column, so each cell in index order), and each pixel's "cell" is
//! sorted by `g = camera_y − y`, the depth of the centre below the camera (top first). The
//! active particles of a cell are the tail `[live, end)` of its list; peeling moves `live`
//! past the peeled ones, which are the tail's first (below).
//!
//! ## Depth (a min-reduction, exact in any order)
//! Each block of four pixels of a row visits the cells within `⌊½ + r/s + slack⌋` of any of
//! them, applying [`sphere_depth`](spindrift_core::capture::sphere_depth) in all four lanes
//! at once (a particle out of a pixel's reach misses its centre): first to the top particle
//! of every cell (tests that do not wait on each other), then, in each cell, to the
//! particles below from the top down. A sphere's depth at any pixel is at least `g − √(r·r)`
//! (in floating point too: `√(r² − ρ²) ≤ √(r²)`), so a cell's scan stops at the first
//! particle with `g − √(r·r) ≥` the best depth so far of every pixel of the block it
//! reaches (`capture/depth.rs`).
//!
//! ## Velocity (`Σ W·v / Σ W`, summed in row order, then particle index)
//! A particle more than `h` below every surface point within the kernel's reach of its
//! cell has weight 0 everywhere; in a cell sorted by `g` those form the tail, so only the
//! heads of the cells take part (the cut is at the deepest surface in reach, with the
//! rounding margin). Each row's heads are tagged at their places in the row's list of its
//! particles in index order (a cell entry holds its place there), then picked by reading
//! that list in order; each band of pixel rows then splats the rows of heads that reach
//! it, top to bottom, into its pixels with
//! [`velocity_weight`](spindrift_core::capture::velocity_weight): every pixel sums the
//! same terms in the same order as a splat of all active particles in (row, index) order
//! would, without a sort per pixel. A head's terms go into blocks of pixels, a line of
//! blocks per row (or pair of rows) of them, every line as long as the longest that the
//! kernel's reach can touch, so that no branch in the splat follows a head's column.
//!
//! ## Peeling
//! [`peel_test`] against the layer at the particle's own pixel, which is its cell's pixel.
//! The test is monotone in `g` (rounding is), so in a cell sorted by `g` the peeled
//! particles are the first active ones: a peel tests them and the first one it keeps.
//! [`Capture::capture_frame`] on [`CpuBackend`] runs the whole sequence of `#D` layers over
//! one binning (what the pipeline calls); [`capture_frame`] is its host twin over slices;
//! [`peel`] is the peel test over a flat list of particles.
//!
//! The cells and their binning are in `capture/cells.rs`, the velocity pass (the heads and
//! their splat) in `capture/velocity.rs`, the splat's vector lanes in `capture/lanes.rs`.

mod cells;
mod depth;
mod lanes;
mod velocity;

use crate::{CpuBackend, CpuError};
use depth::capture_depth;
use rayon::prelude::*;
use spindrift_core::capture::{
    check_capture_buffers, check_frame_buffers, particle_depth, peel_test, Capture, CaptureParams,
    FOOTPRINT_SLACK,
};
use spindrift_core::EMPTY;
use velocity::capture_velocity;

pub use cells::CaptureScratch;
use cells::Slot;
pub use velocity::SplatLanes;

/// One captured layer on the host: world-unit depth (`f32::INFINITY` where no fluid) and
/// 3 floats of velocity per pixel (0 where no fluid) — what
/// `spindrift_core::analysis::Analyzer::set_layer` takes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LayerCapture {
    /// Depth below the camera plane, world units.
    pub depth: Vec<f32>,
    /// Kernel-weighted mean velocity at each pixel's surface point.
    pub velocity: Vec<f32>,
    /// Active particles this layer was captured from.
    pub particles: usize,
}

impl LayerCapture {
    /// The fluid mask: true where the layer has fluid.
    pub fn mask(&self) -> Vec<bool> {
        self.depth.iter().map(|&d| d.is_finite()).collect()
    }
    /// Number of fluid pixels.
    pub fn fluid_pixels(&self) -> usize {
        self.depth.iter().filter(|d| d.is_finite()).count()
    }
}

/// The column of the pixel containing world x (clamped), as [`CaptureParams::pixel_of`].
#[inline]
fn column_of(p: &CaptureParams, x: f32) -> u32 {
    p.pixel_of(x, 0.0).0
}

/// Cells within reach of a pixel: a particle whose disc of radius `reach` covers a pixel
/// centre has its own centre at most `⌊½ + reach/s⌋` cells away (the slack covers the
/// rounding of `x / s`, as in [`CaptureParams::footprint`]).
#[inline]
fn reach_cells(p: &CaptureParams, reach: f32) -> usize {
    (0.5 + reach / p.pixel_size + FOOTPRINT_SLACK).floor() as usize
}

/// Peels the binned particles against the layer `depth`; returns how many were peeled.
///
/// A cell's active particles are sorted by `g = camera_y − y` (top first), and
/// [`peel_test`] peels those with `(g − r) − d ≤ λ` at the cell's pixel: rounding is
/// monotone, so `g − r` and then `(g − r) − d` never decrease along the cell, and the peeled
/// ones are its first active particles (NaN, last in a cell, fails the test; a pixel
/// without fluid peels the whole cell). The peel moves `live` past them, in order.
fn peel_cells(p: &CaptureParams, bins: &mut CaptureScratch, depth: &[f32], lambda: f32) -> usize {
    let w = p.width as usize;
    let (cam, r) = (p.camera_y, p.radius);
    let (start, slots, live) = (&bins.start, &bins.slots, &mut bins.live);
    live.par_chunks_mut(w)
        .enumerate()
        .map(|(z, lv)| {
            let mut peeled = 0usize;
            for (x, l) in lv.iter_mut().enumerate() {
                let c = z * w + x;
                let d = depth[c];
                let peels = |s: &&Slot| peel_test(particle_depth(cam, s.pos[1], r), d, lambda);
                let cell = &slots[*l as usize..start[c + 1] as usize];
                let n = cell.iter().take_while(peels).count();
                debug_assert!(!cell[n..].iter().any(|s| peels(&s)));
                *l += n as u32;
                peeled += n;
            }
            peeled
        })
        .sum()
}

/// Peels (clears `active`) every active particle that [`peel_test`] peels against the
/// layer `depth`; returns how many.
pub fn peel(
    p: &CaptureParams,
    pos: &[[f32; 3]],
    depth: &[f32],
    lambda: f32,
    active: &mut [bool],
) -> usize {
    let w = p.width as usize;
    active
        .par_iter_mut()
        .zip(pos.par_iter())
        .map(|(a, c)| {
            if !*a {
                return 0usize;
            }
            let (x, z) = p.pixel_of(c[0], c[2]);
            let d = depth[z as usize * w + x as usize];
            if peel_test(particle_depth(p.camera_y, c[1], p.radius), d, lambda) {
                *a = false;
                1
            } else {
                0
            }
        })
        .sum()
}

/// Timings of one frame's capture (seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CaptureTimings {
    /// Binning and the depth and velocity passes of every layer (`bin + depth + velocity`
    /// where those are measured).
    pub capture: f64,
    /// The peeling passes.
    pub peel: f64,
    /// Of `capture`: the binning of the particles into cells (0 where not measured).
    pub bin: f64,
    /// Of `capture`: the depth passes (0 where not measured).
    pub depth: f64,
    /// Of `capture`: the velocity passes (0 where not measured).
    pub velocity: f64,
}

/// Captures `layers` (#D) depth layers of the particles: layer 0 from all of them, layer
/// i + 1 after peeling the particles within `lambda` (world units) below layer i. `#D = 1`
/// peels nothing. `active` is resized and left holding the flags after the last peel.
/// The host twin of [`Capture::capture_frame`] on [`CpuBackend`] (the same loop, with
/// `f32::INFINITY` for "no fluid" and the capture and peel times apart).
pub fn capture_frame(
    p: &CaptureParams,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    layers: usize,
    lambda: f32,
    scratch: &mut CaptureScratch,
    active: &mut Vec<bool>,
) -> (Vec<LayerCapture>, CaptureTimings) {
    let n = pos.len().min(vel.len());
    let npx = p.dims().len();
    let mut t = CaptureTimings::default();
    let clock = std::time::Instant::now();
    scratch.bin(p, n, |i| pos[i], |_| true);
    t.bin = clock.elapsed().as_secs_f64();
    t.capture += t.bin;
    let mut out: Vec<LayerCapture> = (0..layers)
        .map(|_| LayerCapture {
            depth: vec![0.0; npx],
            velocity: vec![0.0; 3 * npx],
            particles: 0,
        })
        .collect();
    let mut peeled = vec![0usize; layers];
    let views = out
        .iter_mut()
        .map(|l| (&mut l.depth[..], &mut l.velocity[..]));
    capture_layers(
        p,
        scratch,
        |i| pos[i],
        |i| vel[i],
        f32::INFINITY,
        lambda,
        views,
        &mut peeled,
        &mut t,
    );
    let mut particles = n;
    for (layer, k) in out.iter_mut().zip(&peeled) {
        layer.particles = particles;
        particles -= k;
    }
    debug_assert_eq!(particles, scratch.active_count());
    active.clear();
    active.resize(n, true);
    scratch.for_each_peeled(|i| active[i] = false);
    (out, t)
}

/// The layers of a frame from binned particles: depth and velocity of each layer (`empty`
/// where no fluid), then the peel against it but after the last; `peeled[l]` the number
/// peeled after layer `l`. Adds the times of the passes to `t`.
#[allow(clippy::too_many_arguments)]
fn capture_layers<'a>(
    p: &CaptureParams,
    bins: &mut CaptureScratch,
    pos: impl Fn(usize) -> [f32; 3] + Sync,
    vel: impl Fn(usize) -> [f32; 3] + Sync,
    empty: f32,
    lambda: f32,
    layers: impl ExactSizeIterator<Item = (&'a mut [f32], &'a mut [f32])>,
    peeled: &mut [usize],
    t: &mut CaptureTimings,
) {
    let last = layers.len().saturating_sub(1);
    // The velocity pass reads the cells and writes its own arrays: taken out for the frame.
    let mut scratch = core::mem::take(&mut bins.velocity);
    for (l, ((depth, velocity), k)) in layers.zip(peeled.iter_mut()).enumerate() {
        let clock = std::time::Instant::now();
        capture_depth(p, bins, empty, depth);
        let d = clock.elapsed().as_secs_f64();
        capture_velocity(p, bins, &pos, &vel, depth, velocity, &mut scratch);
        let v = clock.elapsed().as_secs_f64() - d;
        t.depth += d;
        t.velocity += v;
        t.capture += d + v;
        *k = 0;
        if l < last {
            let clock = std::time::Instant::now();
            *k = peel_cells(p, bins, depth, lambda);
            t.peel += clock.elapsed().as_secs_f64();
        }
    }
    bins.velocity = scratch;
}

impl CpuBackend {
    /// Runs `f` on the backend's kept capture scratch, or, where another call holds it, on
    /// a scratch of this call's own.
    fn with_capture_scratch<R>(&self, f: impl FnOnce(&mut CaptureScratch) -> R) -> R {
        match self.capture.try_lock() {
            Ok(mut kept) => f(&mut kept),
            Err(_) => f(&mut CaptureScratch::default()),
        }
    }
}

impl Capture for CpuBackend {
    fn capture_layer(
        &self,
        params: &CaptureParams,
        positions: &Vec<f32>,
        velocities: &Vec<f32>,
        active: &Vec<f32>,
        depth: &mut Vec<f32>,
        velocity: &mut Vec<f32>,
    ) -> Result<(), CpuError> {
        let n = check_capture_buffers(
            params,
            positions.len(),
            velocities.len(),
            active.len(),
            depth.len(),
            velocity.len(),
        )?;
        let pos = |i: usize| [positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]];
        let vel = |i: usize| {
            [
                velocities[3 * i],
                velocities[3 * i + 1],
                velocities[3 * i + 2],
            ]
        };
        // Only the active particles are binned: the others take part in nothing. One layer
        // of the frame's loop (no peel after the last).
        self.with_capture_scratch(|bins| {
            bins.bin(params, n, pos, |i| active[i] > 0.5);
            let layer = core::iter::once((&mut depth[..], &mut velocity[..]));
            let mut t = CaptureTimings::default();
            capture_layers(params, bins, pos, vel, EMPTY, 0.0, layer, &mut [0], &mut t);
        });
        Ok(())
    }

    fn peel(
        &self,
        params: &CaptureParams,
        positions: &Vec<f32>,
        depth: &Vec<f32>,
        lambda: f32,
        active: &mut Vec<f32>,
    ) -> Result<usize, CpuError> {
        let n = active.len();
        check_capture_buffers(
            params,
            positions.len(),
            positions.len(),
            n,
            depth.len(),
            3 * depth.len(),
        )?;
        let pos: Vec<[f32; 3]> = positions
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let mut flags: Vec<bool> = active.iter().map(|&a| a > 0.5).collect();
        let k = peel(params, &pos, depth, lambda, &mut flags);
        for (a, f) in active.iter_mut().zip(flags) {
            *a = if f { 1.0 } else { 0.0 };
        }
        Ok(k)
    }

    fn capture_frame(
        &self,
        params: &CaptureParams,
        positions: &[f32],
        velocities: &[f32],
        lambda: f32,
        active: &mut Vec<f32>,
        depths: &mut [Vec<f32>],
        velocity: &mut [Vec<f32>],
        peeled: &mut [usize],
    ) -> Result<(), CpuError> {
        check_frame_buffers(depths.len(), velocity.len(), peeled.len())?;
        let px = params.dims().len();
        let lens = |d: usize, v: usize| {
            let (p, q) = (positions.len(), velocities.len());
            check_capture_buffers(params, p, q, active.len(), d, v)
        };
        let n = lens(px, 3 * px)?;
        for (d, v) in depths.iter().zip(velocity.iter()) {
            lens(d.len(), v.len())?;
        }
        if depths.is_empty() {
            return Ok(());
        }
        // The caller's slices in place, as triples (the lengths are checked multiples of
        // 3): one bounds check a gather.
        let (p3, v3): (&[[f32; 3]], &[[f32; 3]]) = (
            bytemuck::cast_slice(&positions[..3 * n]),
            bytemuck::cast_slice(&velocities[..3 * n]),
        );
        let (pos, vel) = (|i: usize| p3[i], |i: usize| v3[i]);
        // Binned once for the frame, the active particles only.
        self.with_capture_scratch(|bins| {
            let flags = &*active;
            bins.bin(params, n, pos, |i| flags[i] > 0.5);
            let views = depths
                .iter_mut()
                .zip(velocity.iter_mut())
                .map(|(d, v)| (&mut d[..], &mut v[..]));
            let mut t = CaptureTimings::default();
            capture_layers(params, bins, pos, vel, EMPTY, lambda, views, peeled, &mut t);
            bins.for_each_peeled(|i| active[i] = 0.0);
        });
        Ok(())
    }
}
