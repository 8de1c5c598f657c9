//! Solids for FLIP, shared by every backend: signed distances (box, sphere, the terrain under
//! a height field), the periodic sphere motion, and the open fraction of a face that weights
//! the variational pressure solve (Batty, Bertails & Bridson 2007). Re-exported by
//! `core::flip`.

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
