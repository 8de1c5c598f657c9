//! Depth capture and peeling ([`spindrift_core::capture::Capture`]): seeded particle clouds
//! and the extreme cases, the float64 brute force (every particle against every pixel), and
//! the suite functions [`capture`] and [`peel`].
//!
//! ## The oracle
//! * Depth: per pixel, the minimum over the active particles of the sphere depth evaluated
//!   in float64 from the float32 inputs (pixel centre as the core computes it, centre,
//!   radius). Which spheres cover a pixel centre is the core's float32 predicate
//!   ([`sphere_depth`]`.is_some()`), so that a centre within rounding of a rim does not turn
//!   into a sentinel mismatch; the value is float64. The error is measured in units of the
//!   depth's conditioning `|camera_y − y| + r + r²/√(r² − ρ²)` (the square root's argument
//!   cancels at the rim), the larger of the float64 and the float32 winner's.
//! * Velocity: per fluid pixel of the backend's own depth, `Σ W·v / Σ W` in float64 over
//!   every active particle. Error in units of `(Σ (W + 1)·‖v‖∞ + 2^−15·k·v_max) / Σ W`
//!   (k contributors): the `+ 1` carries the absolute float32 error of each weight (its
//!   `1 − d²/h²` cancels at the kernel's edge), the last term the GPU's fixed-point
//!   rounding (`backend-wgpu/src/capture.rs`).
//! * Peel: the test in float64 at the float64 pixel of the centre. A decision within
//!   rounding of the threshold (or a centre within rounding of a pixel edge) is ambiguous:
//!   it is counted and reported, not compared. Against the CPU every flag and the count
//!   must be equal.
//!
//! (Over 600 lines: capture and peeling cases, their float64 references and their
//! tolerances; one stage, left whole.)

use crate::cases::Rng;
use crate::compare::{compare, Want};
use crate::suite::{CaseAcc, SuiteError, SuiteResult};
use crate::{tolerance, U32};
use spindrift_core::capture::{sphere_depth, Capture, CaptureParams};
use spindrift_core::image::is_fluid;
use spindrift_core::traits::Backend;
use spindrift_cpu::CpuBackend;
use std::fmt::Display;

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

/// Float64 brute-force depth of a case with `active` flags, and each pixel's conditioning
/// (see the module docs). NaN depth where no fluid.
pub fn reference_depth(c: &CaptureCase, active: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let p = &c.params;
    let (w, h) = (p.width as usize, p.height as usize);
    let mut depth = vec![f64::NAN; w * h];
    let mut cond = vec![1.0f64; w * h];
    let r = p.radius as f64;
    for z in 0..h {
        for x in 0..w {
            let (px, pz) = p.pixel_centre(x as u32, z as u32);
            let (mut best64, mut cond64) = (f64::INFINITY, 0.0);
            let (mut best32, mut cond32) = (f32::INFINITY, 0.0);
            for (i, &a) in active.iter().enumerate() {
                if a <= 0.5 {
                    continue;
                }
                let cp = [
                    c.positions[3 * i],
                    c.positions[3 * i + 1],
                    c.positions[3 * i + 2],
                ];
                let Some(d32) = sphere_depth(p.camera_y, px, pz, cp, p.radius) else {
                    continue;
                };
                let (dx, dz) = (px as f64 - cp[0] as f64, pz as f64 - cp[2] as f64);
                let arg = (r * r - (dx * dx + dz * dz)).max(0.0);
                let top = p.camera_y as f64 - cp[1] as f64;
                let d = top - arg.sqrt();
                let k = top.abs() + r + r * r / arg.max(U32 * r * r).sqrt();
                if d < best64 {
                    (best64, cond64) = (d, k);
                }
                if d32 < best32 {
                    (best32, cond32) = (d32, k);
                }
            }
            if best64.is_finite() {
                depth[z * w + x] = best64;
                cond[z * w + x] = f64::max(cond64, cond32);
            }
        }
    }
    (depth, cond)
}

/// Float64 brute-force velocity at the surface points of `depth` (f32, the backend's), and
/// each element's error scale (see the module docs).
pub fn reference_velocity(c: &CaptureCase, active: &[f32], depth: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let p = &c.params;
    let (w, h) = (p.width as usize, p.height as usize);
    let hk = p.kernel_radius as f64;
    let vmax = active
        .iter()
        .enumerate()
        .filter(|(_, &a)| a > 0.5)
        .flat_map(|(i, _)| c.velocities[3 * i..3 * i + 3].iter())
        .fold(0.0f64, |m, &v| m.max((v as f64).abs()));
    let mut out = vec![0.0f64; 3 * w * h];
    let mut scale = vec![1.0f64; 3 * w * h];
    for z in 0..h {
        for x in 0..w {
            let pix = z * w + x;
            let d = depth[pix];
            if !is_fluid(d) {
                continue;
            }
            let (px, pz) = p.pixel_centre(x as u32, z as u32);
            let s = [px as f64, p.camera_y as f64 - d as f64, pz as f64];
            let (mut ws, mut wv, mut sz, mut k) = (0.0f64, [0.0f64; 3], 0.0f64, 0.0f64);
            for (i, &a) in active.iter().enumerate() {
                if a <= 0.5 {
                    continue;
                }
                let cp = &c.positions[3 * i..3 * i + 3];
                let d2: f64 = (0..3).map(|a| (cp[a] as f64 - s[a]).powi(2)).sum();
                let q = 1.0 - d2 / (hk * hk);
                if q <= 0.0 {
                    continue;
                }
                let wt = q * q * q;
                let v = &c.velocities[3 * i..3 * i + 3];
                let vn = v.iter().fold(0.0f64, |m, &x| m.max((x as f64).abs()));
                ws += wt;
                for a in 0..3 {
                    wv[a] += wt * v[a] as f64;
                }
                sz += (wt + 1.0) * vn;
                k += 1.0;
            }
            if ws > 0.0 {
                for a in 0..3 {
                    out[3 * pix + a] = wv[a] / ws;
                    scale[3 * pix + a] = (sz + k * vmax / 32768.0) / ws;
                }
            }
        }
    }
    (out, scale)
}

fn err<E: Display>(stage: &'static str) -> impl Fn(E) -> SuiteError {
    move |e| SuiteError(format!("{stage}: {e}"))
}

pub(crate) fn upload<B: Backend>(b: &B, data: &[f32]) -> Result<B::Buffer, B::Error> {
    let mut buf = b.alloc(data.len())?;
    b.upload(&mut buf, data)?;
    Ok(buf)
}

pub(crate) fn download<B: Backend>(b: &B, buf: &B::Buffer) -> Result<Vec<f32>, B::Error> {
    let mut v = vec![0.0; b.len(buf)];
    b.download(buf, &mut v)?;
    Ok(v)
}

/// One layer captured on a backend: (depth, velocity).
pub fn run_capture<B: Capture>(
    b: &B,
    c: &CaptureCase,
    active: &[f32],
) -> Result<(Vec<f32>, Vec<f32>), B::Error> {
    let px = c.params.dims().len();
    let pos = upload(b, &c.positions)?;
    let vel = upload(b, &c.velocities)?;
    let act = upload(b, active)?;
    let mut depth = b.alloc(px)?;
    let mut velocity = b.alloc(3 * px)?;
    b.capture_layer(&c.params, &pos, &vel, &act, &mut depth, &mut velocity)?;
    Ok((download(b, &depth)?, download(b, &velocity)?))
}

/// One peel on a backend: (flags after, count).
pub fn run_peel<B: Capture>(
    b: &B,
    c: &CaptureCase,
    depth: &[f32],
    active: &[f32],
) -> Result<(Vec<f32>, usize), B::Error> {
    let pos = upload(b, &c.positions)?;
    let d = upload(b, depth)?;
    let mut act = upload(b, active)?;
    let k = b.peel(&c.params, &pos, &d, c.lambda, &mut act)?;
    Ok((download(b, &act)?, k))
}

/// The flags of each layer of a case's peeling chain, on the CPU backend (the inputs the
/// capture check uses): layer 0 from the case's flags.
fn chain_flags(cpu: &CpuBackend, c: &CaptureCase) -> Result<Vec<Vec<f32>>, SuiteError> {
    let mut flags = vec![c.active.clone()];
    for _ in 1..c.layers {
        let last = flags.last().cloned().unwrap_or_default();
        let (d, _) =
            run_capture(cpu, c, &last).map_err(err::<spindrift_cpu::CpuError>("capture"))?;
        let (next, _) =
            run_peel(cpu, c, &d, &last).map_err(err::<spindrift_cpu::CpuError>("capture"))?;
        flags.push(next);
    }
    Ok(flags)
}

fn depth_wants<'a>(d: &'a [f64], cond: &'a [f64]) -> impl Iterator<Item = Want> + 'a {
    d.iter().zip(cond).map(|(&v, &scale)| {
        if v.is_nan() {
            Want::Empty
        } else {
            Want::Value { v, scale }
        }
    })
}

pub(crate) fn exact32(v: &[f32]) -> impl Iterator<Item = Want> + '_ {
    v.iter().map(|&v| {
        if is_fluid(v) {
            Want::Value {
                v: v as f64,
                scale: 1.0,
            }
        } else {
            Want::Empty
        }
    })
}

/// Counts of bit-level differences from the CPU, reported with the outcome.
#[derive(Default)]
struct Bits {
    compared: usize,
    differ: usize,
}

impl Bits {
    fn add(&mut self, a: &[f32], b: &[f32]) {
        self.compared += a.len();
        self.differ += a
            .iter()
            .zip(b)
            .filter(|(x, y)| x.to_bits() != y.to_bits())
            .count();
    }
    fn note(&self) -> String {
        format!(
            "{} of {} values differ in their bits from the cpu",
            self.differ, self.compared
        )
    }
}

/// `capture`: depth (`capture_depth`) and velocity (`capture_velocity`) of every layer of
/// every case of [`capture_cases`] (the flags of layer i from the CPU's peeling chain),
/// against the float64 brute force and, when given, the CPU backend.
pub fn capture<B: Capture>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "capture";
    let (td, tv) = (tolerance("capture_depth"), tolerance("capture_velocity"));
    let (mut dref, mut vref, mut dcpu, mut vcpu) = (
        CaseAcc::default(),
        CaseAcc::default(),
        CaseAcc::default(),
        CaseAcc::default(),
    );
    let (mut dbits, mut vbits) = (Bits::default(), Bits::default());
    let oracle = crate::cpu();
    for c in capture_cases() {
        for (l, flags) in chain_flags(oracle, &c)?.iter().enumerate() {
            let name = format!("{} layer {l}", c.name);
            let (d, v) = run_capture(b, &c, flags).map_err(err::<B::Error>(STAGE))?;
            let (want, cond) = reference_depth(&c, flags);
            dref.add(compare(&d, depth_wants(&want, &cond), &td), &name);
            let (vwant, vscale) = reference_velocity(&c, flags, &d);
            if !c.depth_only {
                let vw = vwant
                    .iter()
                    .zip(&vscale)
                    .map(|(&v, &scale)| Want::Value { v, scale });
                vref.add(compare(&v, vw, &tv), &name);
            }
            if let Some(cpu) = cpu {
                let (cd, cv) =
                    run_capture(cpu, &c, flags).map_err(err::<spindrift_cpu::CpuError>(STAGE))?;
                dcpu.add(compare(&d, exact32(&cd), &td), &name);
                dbits.add(&d, &cd);
                if !c.depth_only {
                    let vw = cv
                        .iter()
                        .zip(&vscale)
                        .map(|(&v, &scale)| Want::Value { v: v as f64, scale });
                    vcpu.add(compare(&v, vw, &tv), &name);
                    vbits.add(&v, &cv);
                }
            }
        }
    }
    let name = b.name().to_string();
    let mut out = vec![
        dref.outcome("capture_depth", &name, "reference", String::new()),
        vref.outcome("capture_velocity", &name, "reference", String::new()),
    ];
    if cpu.is_some() {
        out.push(dcpu.outcome("capture_depth", &name, "cpu", dbits.note()));
        out.push(vcpu.outcome("capture_velocity", &name, "cpu", vbits.note()));
    }
    Ok(out)
}

/// The float64 peel decision of particle `i` against `depth` (at the float64 pixel of its
/// centre), and whether it is ambiguous: within rounding of the threshold, or the centre
/// within rounding of a pixel edge.
pub fn reference_peel(c: &CaptureCase, depth: &[f32], i: usize) -> (bool, bool) {
    let p = &c.params;
    let (x, y, z) = (
        c.positions[3 * i] as f64,
        c.positions[3 * i + 1] as f64,
        c.positions[3 * i + 2] as f64,
    );
    let s = p.pixel_size as f64;
    let mut ambiguous = false;
    let mut axis = |v: f64, n: u32| -> u32 {
        let g = v / s;
        let f = g.floor();
        let inside = f >= 0.0 && f < (n - 1) as f64;
        if inside && (g - f).min(f + 1.0 - g) <= 4.0 * U32 * g.abs().max(1.0) {
            ambiguous = true;
        }
        f.clamp(0.0, (n - 1) as f64) as u32
    };
    let (px, pz) = (axis(x, p.width), axis(z, p.height));
    let ld = depth[(pz * p.width + px) as usize];
    if !is_fluid(ld) {
        return (true, ambiguous);
    }
    let pd = (p.camera_y as f64 - y) - p.radius as f64;
    let gap = pd - ld as f64 - c.lambda as f64;
    let size = (p.camera_y as f64).abs()
        + y.abs()
        + p.radius as f64
        + (ld as f64).abs()
        // λ = ∞ decides surely (gap = −∞): it adds no rounding.
        + if c.lambda.is_finite() { (c.lambda as f64).abs() } else { 0.0 };
    (gap <= 0.0, ambiguous || gap.abs() <= 4.0 * U32 * size)
}

/// `peel`: every step of every case's peeling chain on the backend (capture, then peel
/// with the backend's own depth and flags; a last step with λ = ∞ must peel everything),
/// the flags and the count against the float64 decision and against the CPU's peel of the
/// same inputs (every flag and the count equal). Decisions that differ from the float64
/// one are counted; those within rounding of the threshold or a pixel edge are allowed
/// (reported in the note), any other fails.
pub fn peel<B: Capture>(b: &B, cpu: Option<&CpuBackend>) -> SuiteResult {
    const STAGE: &str = "peel";
    let tol = tolerance(STAGE);
    let (mut sref, mut scpu) = (CaseAcc::default(), CaseAcc::default());
    let (mut decisions, mut peeled, mut ambiguous, mut differ) = (0usize, 0usize, 0usize, 0usize);
    let mut cpu_differ = 0usize;
    for c in capture_cases() {
        let mut flags = c.active.clone();
        for l in 0..=c.layers {
            let name = format!("{} layer {l}", c.name);
            let (d, _) = run_capture(b, &c, &flags).map_err(err::<B::Error>(STAGE))?;
            let lambda = if l == c.layers {
                f32::INFINITY
            } else {
                c.lambda
            };
            let case = CaptureCase {
                lambda,
                ..c.clone()
            };
            let (next, k) = run_peel(b, &case, &d, &flags).map_err(err::<B::Error>(STAGE))?;
            let mut want = Vec::with_capacity(next.len() + 1);
            let mut count = 0usize;
            for i in 0..case.len() {
                if flags[i] <= 0.5 {
                    want.push(Want::Value { v: 0.0, scale: 1.0 });
                    continue;
                }
                decisions += 1;
                let (peel64, amb) = reference_peel(&case, &d, i);
                let got_peel = next[i] <= 0.5;
                ambiguous += amb as usize;
                differ += (got_peel != peel64) as usize;
                // An ambiguous decision is the backend's to make.
                let p = if amb { got_peel } else { peel64 };
                count += p as usize;
                want.push(Want::Value {
                    v: if p { 0.0 } else { 1.0 },
                    scale: 1.0,
                });
            }
            want.push(Want::Value {
                v: count as f64,
                scale: 1.0,
            });
            let mut got = next.clone();
            got.push(k as f32);
            peeled += k;
            sref.add(compare(&got, want, &tol), &name);
            if l == c.layers && next.iter().any(|&a| a > 0.5) {
                return Err(SuiteError(format!(
                    "peel: `{name}`: λ = ∞ left particles active"
                )));
            }
            if let Some(cpu) = cpu {
                let (mut theirs, _) =
                    run_peel(cpu, &case, &d, &flags)
                        .map_err(err::<spindrift_cpu::CpuError>(STAGE))?;
                // A device whose division rounds differently may put a centre within
                // rounding of a pixel edge into the other pixel: an ambiguous decision is
                // the backend's here too (counted).
                for i in 0..case.len() {
                    if flags[i] > 0.5 && theirs[i] != next[i] {
                        cpu_differ += 1;
                        if reference_peel(&case, &d, i).1 {
                            theirs[i] = next[i];
                        }
                    }
                }
                let kc = theirs
                    .iter()
                    .zip(&flags)
                    .filter(|(t, f)| **f > 0.5 && **t <= 0.5)
                    .count();
                theirs.push(kc as f32);
                scpu.add(compare(&got, exact32(&theirs), &tol), &name);
            }
            flags = next;
        }
    }
    let name = b.name().to_string();
    let note = format!(
        "{decisions} decisions, {peeled} peeled; {differ} differ from float64 (allowed only \
         within rounding of the threshold or a pixel edge: {ambiguous} decisions lie that close)"
    );
    let mut out = vec![sref.outcome(STAGE, &name, "reference", note)];
    if cpu.is_some() {
        let note =
            format!("{cpu_differ} decisions differ from the cpu (allowed only where ambiguous)");
        out.push(scpu.outcome(STAGE, &name, "cpu", note));
    }
    Ok(out)
}
