//! Depth capture and peeling on the CPU (twin of `core::capture`): each particle is splatted
//! into the pixels of its footprint, never tested against every pixel.
//!
//! Particles are binned by the pixel row of their centre (a stable counting sort). The
//! image is cut into bands of [`BAND`] rows processed in parallel; a band visits the
//! particles of its rows and of the rows within the footprint reach around it, in bin
//! order (row, then particle index), and applies the core's per-pixel functions:
//! * depth: the minimum of [`sphere_depth`] (exact in any order);
//! * velocity: `Σ W·v / Σ W` with [`velocity_weight`], summed in bin order.
//!
//! Peeling maps [`peel_test`] over the particles. [`capture_frame`] runs the whole
//! sequence of `#D` layers.

use crate::{CpuBackend, CpuError};
use rayon::prelude::*;
use spindrift_core::capture::{
    check_capture_buffers, distance2, particle_depth, peel_test, sphere_depth, surface_point,
    velocity_weight, Capture, CaptureParams,
};
use spindrift_core::{is_fluid, EMPTY};

/// Rows per parallel band.
pub const BAND: usize = 16;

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

/// Scratch of the capture: the row bins (reused across the layers of a frame).
#[derive(Clone, Debug, Default)]
pub struct CaptureScratch {
    order: Vec<u32>,
    row_start: Vec<u32>,
}

impl CaptureScratch {
    /// Bins `n` particles by the pixel row of their centre (stable counting sort).
    pub fn bin(&mut self, p: &CaptureParams, n: usize, pos: impl Fn(usize) -> [f32; 3] + Sync) {
        let h = p.height as usize;
        let rows: Vec<u32> = (0..n)
            .into_par_iter()
            .map(|i| {
                let c = pos(i);
                p.pixel_of(c[0], c[2]).1
            })
            .collect();
        self.row_start.clear();
        self.row_start.resize(h + 1, 0);
        for &r in &rows {
            self.row_start[r as usize + 1] += 1;
        }
        for r in 0..h {
            self.row_start[r + 1] += self.row_start[r];
        }
        let mut cursor = self.row_start[..h].to_vec();
        self.order.resize(n, 0);
        for (i, &r) in rows.iter().enumerate() {
            let c = &mut cursor[r as usize];
            self.order[*c as usize] = i as u32;
            *c += 1;
        }
    }

    /// Particle indices (in bin order) whose centre row is in `[r0, r1)`.
    fn rows(&self, r0: usize, r1: usize) -> &[u32] {
        let h = self.row_start.len() - 1;
        let (r0, r1) = (r0.min(h), r1.min(h));
        &self.order[self.row_start[r0] as usize..self.row_start[r1] as usize]
    }
}

/// Rows of reach around a band.
#[inline]
fn reach_rows(p: &CaptureParams, reach: f32) -> usize {
    (reach / p.pixel_size).ceil() as usize + 1
}

/// Depth pass over binned particles: `depth` gets the minimum sphere depth, `empty` where
/// no sphere covers the pixel centre.
pub fn capture_depth(
    p: &CaptureParams,
    bins: &CaptureScratch,
    pos: impl Fn(usize) -> [f32; 3] + Sync,
    active: impl Fn(usize) -> bool + Sync,
    empty: f32,
    depth: &mut [f32],
) {
    let w = p.width as usize;
    let rr = reach_rows(p, p.radius);
    depth
        .par_chunks_mut(BAND * w)
        .enumerate()
        .for_each(|(b, band)| {
            band.fill(empty);
            let z0 = b * BAND;
            let z1 = z0 + band.len() / w;
            for &i in bins.rows(z0.saturating_sub(rr), z1 + rr) {
                let i = i as usize;
                if !active(i) {
                    continue;
                }
                let c = pos(i);
                let Some(f) = p.footprint(c[0], c[2], p.radius) else {
                    continue;
                };
                let (zlo, zhi) = ((f[2] as usize).max(z0), (f[3] as usize).min(z1 - 1));
                if zlo > zhi {
                    continue;
                }
                for z in zlo..=zhi {
                    for x in f[0]..=f[1] {
                        let (px, pz) = p.pixel_centre(x, z as u32);
                        if let Some(d) = sphere_depth(p.camera_y, px, pz, c, p.radius) {
                            let o = &mut band[(z - z0) * w + x as usize];
                            if d < *o {
                                *o = d;
                            }
                        }
                    }
                }
            }
        });
}

/// Velocity pass: the kernel-weighted mean velocity at each fluid pixel's surface point
/// (3 floats per pixel, 0 where no fluid).
pub fn capture_velocity(
    p: &CaptureParams,
    bins: &CaptureScratch,
    pos: impl Fn(usize) -> [f32; 3] + Sync,
    vel: impl Fn(usize) -> [f32; 3] + Sync,
    active: impl Fn(usize) -> bool + Sync,
    depth: &[f32],
    velocity: &mut [f32],
) {
    let w = p.width as usize;
    let h = p.kernel_radius;
    let rr = reach_rows(p, h);
    let dmax = max_filter(p, depth, rr + 1);
    velocity
        .par_chunks_mut(BAND * w * 3)
        .enumerate()
        .for_each(|(b, band)| {
            band.fill(0.0);
            let z0 = b * BAND;
            let z1 = z0 + band.len() / (3 * w);
            let mut wsum = vec![0.0f32; (z1 - z0) * w];
            for &i in bins.rows(z0.saturating_sub(rr), z1 + rr) {
                let i = i as usize;
                if !active(i) {
                    continue;
                }
                let c = pos(i);
                // Skip a particle lying more than h below every surface pixel in reach: it
                // has weight 0 everywhere (the result is the same without this test). The
                // gap is formed first: at depths whose ulp exceeds h, `depth − h` rounds back
                // to `depth` and would skip particles that do carry weight.
                let (ox, oz) = p.pixel_of(c[0], c[2]);
                if (p.camera_y - c[1]) - dmax[oz as usize * w + ox as usize] >= h {
                    continue;
                }
                let Some(f) = p.footprint(c[0], c[2], h) else {
                    continue;
                };
                let (zlo, zhi) = ((f[2] as usize).max(z0), (f[3] as usize).min(z1 - 1));
                if zlo > zhi {
                    continue;
                }
                let v = vel(i);
                let h2 = h * h;
                for z in zlo..=zhi {
                    for x in f[0]..=f[1] {
                        let (px, pz) = p.pixel_centre(x, z as u32);
                        // Outside the kernel's disc no surface point is within h: skip the
                        // depth read (an early out; the weight below would be 0).
                        let (ex, ez) = (px - c[0], pz - c[2]);
                        if ex * ex + ez * ez >= h2 {
                            continue;
                        }
                        let pix = z * w + x as usize;
                        let d = depth[pix];
                        if !is_fluid(d) {
                            continue;
                        }
                        let s = surface_point(p.camera_y, px, pz, d);
                        let wt = velocity_weight(distance2(c, s), h);
                        if wt > 0.0 {
                            let l = (z - z0) * w + x as usize;
                            band[3 * l] += wt * v[0];
                            band[3 * l + 1] += wt * v[1];
                            band[3 * l + 2] += wt * v[2];
                            wsum[l] += wt;
                        }
                    }
                }
            }
            for (l, &ws) in wsum.iter().enumerate() {
                if ws > 0.0 {
                    let inv = 1.0 / ws;
                    for k in 0..3 {
                        band[3 * l + k] *= inv;
                    }
                }
            }
        });
}

/// The largest fluid depth within `r` pixels (a square window, clipped) of each pixel;
/// −∞ where the window holds no fluid. Separable: rows, then columns.
fn max_filter(p: &CaptureParams, depth: &[f32], r: usize) -> Vec<f32> {
    let (w, h) = (p.width as usize, p.height as usize);
    let mut rows = vec![f32::NEG_INFINITY; w * h];
    rows.par_chunks_mut(w).enumerate().for_each(|(z, out)| {
        let src = &depth[z * w..(z + 1) * w];
        for (x, o) in out.iter_mut().enumerate() {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            *o = src[a..=b]
                .iter()
                .filter(|d| is_fluid(**d))
                .fold(f32::NEG_INFINITY, |m, &d| m.max(d));
        }
    });
    let mut out = vec![f32::NEG_INFINITY; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(z, o)| {
        let (a, b) = (z.saturating_sub(r), (z + r).min(h - 1));
        for zz in a..=b {
            for (x, v) in o.iter_mut().enumerate() {
                *v = v.max(rows[zz * w + x]);
            }
        }
    });
    out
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
    /// Binning and the depth and velocity passes of every layer.
    pub capture: f64,
    /// The peeling passes.
    pub peel: f64,
}

/// Captures `layers` (#D) depth layers of the particles: layer 0 from all of them, layer
/// i + 1 after peeling the particles within `lambda` (world units) below layer i. `#D = 1`
/// peels nothing. `active` is resized and left holding the flags after the last peel.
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
    scratch.bin(p, n, |i| pos[i]);
    t.capture += clock.elapsed().as_secs_f64();
    active.clear();
    active.resize(n, true);
    let mut out = Vec::with_capacity(layers);
    for l in 0..layers {
        let clock = std::time::Instant::now();
        let mut layer = LayerCapture {
            depth: vec![0.0; npx],
            velocity: vec![0.0; 3 * npx],
            particles: active.iter().filter(|&&a| a).count(),
        };
        let act = &*active;
        capture_depth(
            p,
            scratch,
            |i| pos[i],
            |i| act[i],
            f32::INFINITY,
            &mut layer.depth,
        );
        capture_velocity(
            p,
            scratch,
            |i| pos[i],
            |i| vel[i],
            |i| act[i],
            &layer.depth,
            &mut layer.velocity,
        );
        t.capture += clock.elapsed().as_secs_f64();
        if l + 1 < layers {
            let clock = std::time::Instant::now();
            peel(p, &pos[..n], &layer.depth, lambda, active);
            t.peel += clock.elapsed().as_secs_f64();
        }
        out.push(layer);
    }
    (out, t)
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
        let act = |i: usize| active[i] > 0.5;
        let mut bins = CaptureScratch::default();
        bins.bin(params, n, pos);
        capture_depth(params, &bins, pos, act, EMPTY, depth);
        capture_velocity(params, &bins, pos, vel, act, depth, velocity);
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
}
