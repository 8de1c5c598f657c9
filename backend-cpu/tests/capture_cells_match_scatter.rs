//! The cell capture (`capture_frame`) against the plain splat it replaced, bit for bit:
//! every active particle splatted into its footprint in (row, index) order for the
//! velocity, a min over the footprints for the depth. The splat is kept here as the
//! reference of the summation order, on random, dense, sparse and extreme inputs, with
//! the velocity splat on each of its widths.

use rayon::prelude::*;
use spindrift_core::capture::{
    distance2, particle_depth, peel_test, sphere_depth, surface_point, velocity_weight,
    CaptureParams,
};
use spindrift_core::is_fluid;
use spindrift_core::rng::{uniform, Counter};
use spindrift_cpu::capture::{capture_frame, CaptureScratch, SplatLanes};

fn draw(seed: u32, i: u32, k: u32) -> f32 {
    uniform(Counter {
        seed,
        frame: 7,
        node: i,
        index: k,
    })
}

/// The splat: particles in (row, index) order, each into the pixels of its footprint.
fn splat_layer(
    p: &CaptureParams,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    active: &[bool],
) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (p.width as usize, p.height as usize);
    let mut order: Vec<usize> = (0..pos.len()).filter(|&i| active[i]).collect();
    order.sort_by_key(|&i| (p.pixel_of(pos[i][0], pos[i][2]).1, i));
    let mut depth = vec![f32::INFINITY; w * h];
    for &i in &order {
        let c = pos[i];
        let Some(f) = p.footprint(c[0], c[2], p.radius) else {
            continue;
        };
        for z in f[2]..=f[3] {
            for x in f[0]..=f[1] {
                let (px, pz) = p.pixel_centre(x, z);
                if let Some(d) = sphere_depth(p.camera_y, px, pz, c, p.radius) {
                    let o = &mut depth[z as usize * w + x as usize];
                    if d < *o {
                        *o = d;
                    }
                }
            }
        }
    }
    let hk = p.kernel_radius;
    let mut acc = vec![0.0f32; 3 * w * h];
    let mut ws = vec![0.0f32; w * h];
    for &i in &order {
        let c = pos[i];
        let Some(f) = p.footprint(c[0], c[2], hk) else {
            continue;
        };
        for z in f[2]..=f[3] {
            for x in f[0]..=f[1] {
                let (px, pz) = p.pixel_centre(x, z);
                let l = z as usize * w + x as usize;
                if !is_fluid(depth[l]) {
                    continue;
                }
                let s = surface_point(p.camera_y, px, pz, depth[l]);
                let wt = velocity_weight(distance2(c, s), hk);
                if wt > 0.0 {
                    for k in 0..3 {
                        acc[3 * l + k] += wt * vel[i][k];
                    }
                    ws[l] += wt;
                }
            }
        }
    }
    for (l, &s) in ws.iter().enumerate() {
        if s > 0.0 {
            let inv = 1.0 / s;
            for k in 0..3 {
                acc[3 * l + k] *= inv;
            }
        }
    }
    (depth, acc)
}

/// Runs `capture_frame` with the velocity splat on each choice of lanes (eight and four
/// where the CPU has AVX2) and the splat with the same peeling, and asserts equal bits.
fn check(
    name: &str,
    p: &CaptureParams,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    layers: usize,
    lambda: f32,
) {
    for lanes in [SplatLanes::Best, SplatLanes::Portable] {
        let name = format!("{name}, {} lanes", lanes.width());
        check_lanes(&name, (p, pos, vel), layers, lambda, lanes);
    }
}

fn check_lanes(
    name: &str,
    (p, pos, vel): (&CaptureParams, &[[f32; 3]], &[[f32; 3]]),
    layers: usize,
    lambda: f32,
    lanes: SplatLanes,
) {
    let mut scratch = CaptureScratch::default();
    scratch.set_splat_lanes(lanes);
    let mut active = Vec::new();
    let (caps, _) = capture_frame(p, pos, vel, layers, lambda, &mut scratch, &mut active);
    let mut flags = vec![true; pos.len()];
    let w = p.width as usize;
    let mut fluid = 0;
    for (l, cap) in caps.iter().enumerate() {
        let (d, v) = splat_layer(p, pos, vel, &flags);
        assert_eq!(
            cap.particles,
            flags.iter().filter(|a| **a).count(),
            "{name} layer {l}: count"
        );
        for (k, (a, b)) in d.iter().zip(&cap.depth).enumerate() {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "{name} layer {l}: depth at pixel {k}: {a} vs {b}"
            );
        }
        for (k, (a, b)) in v.iter().zip(&cap.velocity).enumerate() {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "{name} layer {l}: velocity [{k}]: {a} vs {b}"
            );
        }
        fluid += cap.fluid_pixels();
        if l + 1 < layers {
            flags.par_iter_mut().zip(pos.par_iter()).for_each(|(a, c)| {
                if *a {
                    let (x, z) = p.pixel_of(c[0], c[2]);
                    let dl = d[z as usize * w + x as usize];
                    if peel_test(particle_depth(p.camera_y, c[1], p.radius), dl, lambda) {
                        *a = false;
                    }
                }
            });
        }
    }
    assert_eq!(active, flags, "{name}: flags after the last peel");
    println!(
        "{name}: {} particles, {layers} layers, {fluid} fluid pixels in all, bit-identical",
        pos.len()
    );
}

/// A rough slab of water with spray above it, velocities in [−1, 1]³.
fn slab(seed: u32, n: u32, lx: f32, lz: f32) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    for i in 0..n {
        let x = lx * draw(seed, i, 0);
        let z = lz * draw(seed, i, 2);
        let y = if i % 7 == 0 {
            0.6 * draw(seed, i, 1)
        } else {
            0.3 * draw(seed, i, 1) + 0.05 * (9.0 * x).sin() * (6.0 * z).cos()
        };
        pos.push([x, y, z]);
        vel.push([0, 3, 4].map(|k| 2.0 * draw(seed, i, k) - 1.0));
    }
    (pos, vel)
}

#[test]
fn capture_cells_match_the_splat_on_random_scenes() {
    // Pixel-to-radius ratios around the preset's (r = s/2, h = 2s), and off them.
    for (seed, n, dp, s, h) in [
        (1u32, 20_000u32, 0.01f32, 0.01f32, 0.02f32),
        (2, 8_000, 0.02, 0.013, 0.05),
        (3, 5_000, 0.015, 0.03, 0.031),
        (4, 12_000, 0.01, 0.0071, 0.0083),
        (5, 300, 0.05, 0.01, 0.11),
        // The presets': d_p = 0.62·dx, three pixels per cell, h = 2·d_p (r/s = 0.93, h/s = 3.7).
        (6, 15_000, 0.0097, 0.0052, 0.0194),
        // Kernels whose lines of blocks are one block (h/s = 0.4) and four (h/s = 5.2).
        (7, 6_000, 0.01, 0.02, 0.008),
        (8, 6_000, 0.01, 0.01, 0.052),
    ] {
        let p = CaptureParams::new(1.0, 0.7, 0.65, dp, s, h).unwrap();
        let (pos, vel) = slab(seed, n, 1.0, 0.7);
        for (layers, lambda) in [(1, dp), (4, 3.0 * dp), (3, 0.0)] {
            check(
                &format!("seed {seed} λ {lambda}"),
                &p,
                &pos,
                &vel,
                layers,
                lambda,
            );
        }
    }
}

#[test]
fn capture_cells_match_the_splat_on_a_dense_lattice() {
    // A regular lattice (ties in depth, centres on pixel edges and corners).
    let dp = 0.02;
    let p = CaptureParams::new(0.4, 0.3, 0.5, dp, dp, 2.0 * dp).unwrap();
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    for k in 0..12 {
        for j in 0..30 {
            for i in 0..40 {
                pos.push([i as f32 * 0.01, k as f32 * 0.01, j as f32 * 0.01]);
                vel.push([i as f32 * 0.1, -(k as f32), j as f32 * 0.01]);
            }
        }
    }
    check("lattice", &p, &pos, &vel, 4, dp);
    check("lattice, λ = 0", &p, &pos, &vel, 5, 0.0);
}

#[test]
fn capture_cells_match_the_splat_on_extreme_input() {
    let dp = 0.02;
    let p = CaptureParams::new(0.5, 0.5, 1.0, dp, dp, 2.0 * dp).unwrap();
    let (mut pos, mut vel) = slab(9, 3000, 0.5, 0.5);
    // Outside the image on every side, on its edges, far away, non-finite.
    let odd = [
        [-0.005, 0.2, 0.1],
        [0.505, 0.2, 0.1],
        [0.1, 0.2, -0.009],
        [0.1, 0.2, 0.5099],
        [-50.0, 0.1, 0.2],
        [1e30, 0.1, 0.2],
        [0.2, f32::NAN, 0.2],
        [f32::NAN, 0.1, 0.3],
        [0.3, f32::INFINITY, 0.3],
        [0.3, f32::NEG_INFINITY, 0.31],
        [0.25, 1e-30, 0.25],
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.5],
    ];
    for (k, o) in odd.iter().enumerate() {
        pos.insert(37 * k, *o);
        vel.insert(37 * k, [1.0, f32::MAX, -1e-38]);
    }
    // Non-finite and signed-zero velocities in the water: a pixel they reach has a NaN or
    // infinite mean, and the pixels around keep theirs (the splat's lanes without weight
    // must not take 0·∞); −0 everywhere else keeps the sums' +0.
    let nonfinite = [
        [f32::INFINITY, 0.5, -0.0],
        [f32::NAN, f32::NEG_INFINITY, 1.0],
        [-0.0, -0.0, -0.0],
        [f32::NEG_INFINITY, f32::INFINITY, f32::NAN],
    ];
    for (k, v) in nonfinite.iter().enumerate() {
        vel[500 + 301 * k] = *v;
    }
    for (layers, lambda) in [(4, dp), (3, f32::INFINITY), (3, -1.0), (2, f32::NAN)] {
        check(
            &format!("extreme λ {lambda}"),
            &p,
            &pos,
            &vel,
            layers,
            lambda,
        );
    }
    // A camera 1e8 above: every depth rounds to the same value.
    let far = CaptureParams::new(0.5, 0.5, 1.0e8, dp, dp, 2.0 * dp).unwrap();
    let (pos, vel) = slab(10, 2000, 0.5, 0.5);
    check("camera at 1e8", &far, &pos, &vel, 3, dp);
    // Tiny particles (r² underflows) and huge ones (many pixels per sphere).
    let tiny = CaptureParams::new(0.5, 0.5, 1.0, 1e-20, 0.01, 0.02).unwrap();
    check("r = 5e-21", &tiny, &pos, &vel, 2, dp);
    let huge = CaptureParams::new(0.5, 0.5, 1.0, 0.2, 0.01, 0.25).unwrap();
    check("r = 10 pixels", &huge, &pos[..400], &vel[..400], 3, 0.05);
    // Empty and single-particle scenes.
    check("empty", &p, &[], &[], 3, dp);
    check("one", &p, &[[0.25, 0.3, 0.25]], &[[1.0, 2.0, 3.0]], 2, dp);
}

/// The last y from `inside` towards `outside` (either side of it) at which a particle at
/// (x, ·, z) still gives the surface point `s` a weight: a bisection on the floats between.
fn edge_of_kernel(x: f32, z: f32, s: [f32; 3], h: f32, inside: f32, outside: f32) -> f32 {
    let weighs = |y: f32| velocity_weight(distance2([x, y, z], s), h) > 0.0;
    assert!(weighs(inside) && !weighs(outside));
    // Positive floats are ordered as their bits.
    let (mut a, mut b) = (inside.to_bits(), outside.to_bits());
    while a.abs_diff(b) > 1 {
        let m = if a < b {
            a + (b - a) / 2
        } else {
            b + (a - b) / 2
        };
        if weighs(f32::from_bits(m)) {
            a = m;
        } else {
            b = m;
        }
    }
    f32::from_bits(a)
}

#[test]
fn capture_cells_keep_the_terms_at_the_edge_of_the_kernel() {
    // A flat sheet of small spheres at rest, and probes below and above it, each at the
    // last float of y at which one pixel's surface point still takes a weight from it
    // (≈ 10⁻²⁰), in a row dz from the probe and in its column (dx = 0), with a velocity of
    // 10³⁰ so that the term shows in that pixel's mean. The splat's cuts (heads, rows too
    // far from every surface point) must keep every such term.
    let (r, s, h) = (0.003f32, 0.01f32, 0.0372f32);
    let p = CaptureParams::new(0.5, 0.5, 1.0, r, s, h).unwrap();
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    for j in 0..100 {
        for i in 0..100 {
            pos.push([0.05 + i as f32 * 0.004, 0.3, 0.05 + j as f32 * 0.004]);
            vel.push([0.0; 3]);
        }
    }
    let mut scratch = CaptureScratch::default();
    let (sheet, _) = capture_frame(&p, &pos, &vel, 1, r, &mut scratch, &mut Vec::new());
    let w = p.width as usize;
    let mut probes = 0;
    for (k, dz_h) in [0.0f32, 0.3, 0.6, 0.8, 0.95, 0.99].iter().enumerate() {
        for above in [false, true] {
            // The target pixel, and the probe in its column: below, at a row offset of
            // dz; above, half a pixel off the rows' centres (its sphere covers no pixel
            // centre, so the surface stays the sheet's).
            let (tx, tz) = (8 + 3 * k as u32 + if above { 20 } else { 0 }, 20u32);
            let (px, pz) = p.pixel_centre(tx, tz);
            let d = sheet[0].depth[tz as usize * w + tx as usize];
            assert!(d.is_finite(), "the sheet covers pixel ({tx}, {tz})");
            let sp = surface_point(p.camera_y, px, pz, d);
            let dz = if above {
                ((dz_h * h / s).floor() + 0.5) * s
            } else {
                dz_h * h
            };
            let z = pz + dz;
            let reach = (h * h - dz * dz).max(0.0).sqrt();
            let (inside, outside) = if above {
                (sp[1] + 0.5 * reach, sp[1] + 1.1 * reach + h)
            } else {
                (sp[1] - 0.5 * reach, sp[1] - 1.1 * reach - h)
            };
            if !velocity_weight(distance2([px, inside, z], sp), h).gt(&0.0) {
                continue;
            }
            let y = edge_of_kernel(px, z, sp, h, inside, outside);
            pos.push([px, y, z]);
            vel.push([1e30, -1e30, 1e30]);
            probes += 1;
        }
    }
    assert!(probes >= 10, "{probes} probes");
    // The probes show: the target pixels' means are huge.
    let (with, _) = capture_frame(&p, &pos, &vel, 1, r, &mut scratch, &mut Vec::new());
    let huge = with[0].velocity.chunks(3).filter(|v| v[0] > 1e6).count();
    assert!(huge >= probes, "{huge} pixels show the {probes} probes");
    check("edge of the kernel", &p, &pos, &vel, 1, r);
    check("edge of the kernel, 2 layers", &p, &pos, &vel, 2, r);
}
