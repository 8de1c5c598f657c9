//! The capture and peeling cases: seeded particle clouds over cameras of every shape, and
//! the extreme ones (empty, single pixel, non-finite input, peel thresholds).

use crate::cases::Rng;
use spindrift_core::capture::CaptureParams;

/// One capture case: a camera and a particle cloud.
#[derive(Clone, Debug)]
pub struct CaptureCase {
    /// What it exercises.
    pub name: String,
    /// The camera.
    pub params: CaptureParams,
    /// 3 floats per particle.
    pub positions: Vec<f32>,
    /// 3 floats per particle.
    pub velocities: Vec<f32>,
    /// 1.0 active, 0.0 peeled.
    pub active: Vec<f32>,
    /// λ of the peeling chain, world units.
    pub lambda: f32,
    /// Layers of the peeling chain.
    pub layers: usize,
    /// Velocity not compared: where float32 cannot resolve the kernel radius against the
    /// depth (ulp(depth) ≳ h), every surface point is a rounding artefact, and the CPU's
    /// early out (`(camera_y − y) − h ≥` the deepest depth in reach) drops particles that
    /// the float64 sum keeps.
    pub depth_only: bool,
}

impl CaptureCase {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.active.len()
    }
    /// True without particles.
    pub fn is_empty(&self) -> bool {
        self.active.is_empty()
    }
}

fn params(
    w: u32,
    h: u32,
    pixel_size: f32,
    camera_y: f32,
    radius: f32,
    kernel_radius: f32,
) -> CaptureParams {
    CaptureParams {
        width: w,
        height: h,
        pixel_size,
        camera_y,
        radius,
        kernel_radius,
    }
}

/// A random cloud: `n` particles uniform in `lo..hi` (per axis), velocities uniform in
/// ±`speed`, a fraction `active` of them active.
#[allow(clippy::too_many_arguments)]
fn cloud(
    name: &str,
    p: CaptureParams,
    n: usize,
    lo: [f32; 3],
    hi: [f32; 3],
    speed: f32,
    active: f32,
    seed: u32,
) -> CaptureCase {
    let mut r = Rng::new(seed, 40);
    let mut positions = Vec::with_capacity(3 * n);
    let mut velocities = Vec::with_capacity(3 * n);
    let mut flags = Vec::with_capacity(n);
    for _ in 0..n {
        for a in 0..3 {
            positions.push(r.range(lo[a], hi[a]));
        }
        for _ in 0..3 {
            velocities.push(r.range(-speed, speed));
        }
        flags.push(if r.u() < active { 1.0 } else { 0.0 });
    }
    CaptureCase {
        name: name.to_string(),
        params: p,
        positions,
        velocities,
        active: flags,
        lambda: 2.0 * p.radius,
        layers: 3,
        depth_only: false,
    }
}

/// Fluid-like: a jittered lattice of spacing 1.5·d_p under a wavy surface, with a sheet of
/// spray above it; the velocity a smooth field plus noise.
pub fn fluid(name: &str, p: CaptureParams, seed: u32) -> CaptureCase {
    let dp = 2.0 * p.radius;
    let sp = 1.5 * dp;
    let lx = p.width as f32 * p.pixel_size;
    let lz = p.height as f32 * p.pixel_size;
    let floor = p.camera_y - 0.6 * lx;
    let mut r = Rng::new(seed, 41);
    let (mut positions, mut velocities) = (Vec::new(), Vec::new());
    let nx = (lx / sp) as usize;
    let nz = (lz / sp) as usize;
    for k in 0..nz {
        for i in 0..nx {
            let (x, z) = ((i as f32 + 0.5) * sp, (k as f32 + 0.5) * sp);
            let top = floor + 0.25 * lx * (1.0 + 0.3 * (7.0 * x / lx).sin() * (5.0 * z / lz).cos());
            let mut y = floor;
            while y < top {
                let j = |r: &mut Rng| r.range(-0.2, 0.2) * sp;
                positions.extend_from_slice(&[x + j(&mut r), y + j(&mut r), z + j(&mut r)]);
                velocities.extend_from_slice(&[
                    (3.0 * z / lz).sin() + 0.1 * r.range(-1.0, 1.0),
                    -0.5 * (y - floor) / lx + 0.1 * r.range(-1.0, 1.0),
                    (4.0 * x / lx).cos() + 0.1 * r.range(-1.0, 1.0),
                ]);
                y += sp;
            }
        }
    }
    // Spray: sparse drops above the surface.
    for _ in 0..(nx * nz / 20) {
        positions.extend_from_slice(&[
            r.range(0.0, lx),
            r.range(floor + 0.4 * lx, p.camera_y - dp),
            r.range(0.0, lz),
        ]);
        velocities.extend_from_slice(&[r.range(-3.0, 3.0), r.range(0.0, 4.0), r.range(-3.0, 3.0)]);
    }
    CaptureCase {
        name: name.to_string(),
        params: p,
        active: vec![1.0; positions.len() / 3],
        positions,
        velocities,
        lambda: 2.0 * dp,
        layers: 4,
        depth_only: false,
    }
}

/// Peeling at the threshold: stacks of three particles, the second placed so that its peel
/// test `pd − ld ≤ λ` holds with equality in real arithmetic (decided by rounding alone),
/// the third 1.5 λ below it.
fn threshold_case() -> CaptureCase {
    let p = params(32, 16, 0.01, 1.0, 0.005, 0.02);
    let lambda = 0.013f32;
    let mut r = Rng::new(15, 42);
    let (mut positions, mut velocities) = (Vec::new(), Vec::new());
    let rad = p.radius as f64;
    for z in 0..p.height {
        for x in 0..p.width {
            let (px, pz) = p.pixel_centre(x, z);
            // Off the pixel centre (within 0.3 s, so no neighbour's sphere covers it): the
            // layer depth (1 − y0) − √(r² − ρ²) gets random low bits.
            let (cx, cz) = (px + r.range(-0.003, 0.003), pz + r.range(-0.003, 0.003));
            let rho2 = (px as f64 - cx as f64).powi(2) + (pz as f64 - cz as f64).powi(2);
            // y < camera_y/2, so that camera_y − y rounds (Sterbenz keeps it exact above).
            let y0 = 0.3 + 0.14 * r.u();
            // pd − ld = λ exactly in real arithmetic, before the rounding of y1.
            let y1 = (y0 as f64 - lambda as f64 - rad + (rad * rad - rho2).sqrt()) as f32;
            for y in [y0, y1, y1 - 1.5 * lambda] {
                positions.extend_from_slice(&[cx, y, cz]);
                velocities.extend_from_slice(&[r.range(-1.0, 1.0), 0.0, r.range(-1.0, 1.0)]);
            }
        }
    }
    CaptureCase {
        name: "peel at the threshold".into(),
        params: p,
        active: vec![1.0; positions.len() / 3],
        positions,
        velocities,
        lambda,
        layers: 3,
        depth_only: false,
    }
}

/// Every capture case: seeded clouds and the extreme cases (no particles, all peeled,
/// all outside the image, depths near 1e6 and 1e30 and near 1e-5, negative depths, a
/// kernel ten pixels wide, still fluid with one fast particle, zero velocity).
pub fn capture_cases() -> Vec<CaptureCase> {
    let base = params(64, 40, 0.01, 1.0, 0.005, 0.02);
    let mut v = vec![
        fluid("fluid 64x40 d_p = s", base, 1),
        fluid(
            "fluid 37x23 d_p = 2s",
            params(37, 23, 0.01, 1.0, 0.01, 0.04),
            2,
        ),
        cloud(
            "random cloud, 15% peeled, some outside",
            base,
            3000,
            [-0.05, 0.2, -0.05],
            [0.69, 0.8, 0.45],
            2.0,
            0.85,
            3,
        ),
        cloud(
            "1x1 image",
            params(1, 1, 0.01, 1.0, 0.005, 0.02),
            50,
            [-0.01, 0.3, -0.01],
            [0.02, 0.9, 0.02],
            1.0,
            1.0,
            4,
        ),
        cloud(
            "1xN image, big spheres",
            params(1, 57, 0.01, 1.0, 0.05, 0.08),
            200,
            [-0.05, 0.3, -0.05],
            [0.06, 0.9, 0.6],
            1.0,
            1.0,
            5,
        ),
    ];
    let mut none = cloud("no particles", base, 0, [0.0; 3], [1.0; 3], 1.0, 1.0, 6);
    none.layers = 2;
    v.push(none);
    v.push(cloud(
        "all peeled",
        base,
        500,
        [0.0, 0.2, 0.0],
        [0.64, 0.8, 0.4],
        1.0,
        0.0,
        7,
    ));
    v.push(cloud(
        "all outside the image",
        base,
        500,
        [0.7, 0.2, -0.5],
        [2.0, 0.8, -0.1],
        1.0,
        1.0,
        8,
    ));
    v.push(cloud(
        "scene size 1e6",
        params(48, 32, 2.0e4, 1.0e6, 1.0e4, 4.0e4),
        2000,
        [0.0, 1.0e5, 0.0],
        [9.6e5, 6.0e5, 6.4e5],
        1.0e3,
        1.0,
        9,
    ));
    let mut far = cloud(
        "depths near 1e30",
        params(32, 32, 0.01, 1.0e30, 0.005, 0.02),
        1000,
        [0.0, -1.0, 0.0],
        [0.32, 1.0, 0.32],
        1.0,
        1.0,
        10,
    );
    far.depth_only = true;
    v.push(far);
    v.push(cloud(
        "tiny scene 1e-6, negative depths",
        params(40, 24, 1.0e-6, 1.0e-5, 5.0e-7, 2.0e-6),
        1500,
        [0.0, 0.0, 0.0],
        [4.0e-5, 1.2e-5, 2.4e-5],
        1.0e-3,
        1.0,
        11,
    ));
    v.push(cloud(
        "kernel ten pixels wide",
        params(40, 24, 0.01, 1.0, 0.02, 0.1),
        1500,
        [0.0, 0.3, 0.0],
        [0.4, 0.7, 0.24],
        1.0,
        1.0,
        12,
    ));
    let mut still = fluid("still fluid, one particle at 1e4", base, 13);
    for x in &mut still.velocities {
        *x *= 1e-3;
    }
    still.velocities[3 * 17] = 1.0e4;
    v.push(still);
    v.push(threshold_case());
    let mut zero = fluid("zero velocity", params(30, 20, 0.01, 1.0, 0.005, 0.02), 14);
    zero.velocities.iter_mut().for_each(|x| *x = 0.0);
    v.push(zero);
    v
}
