//! Unit tests of `core::flip`: the stencils and interpolation (against the per-corner and
//! floor-based forms they replaced), substeps, CFL, seeding, solids and face fractions.

#[test]
fn advection_substeps_move_at_most_a_cell() {
    let dx = 0.1;
    assert_eq!(advection_substeps([0.0; 3], 0.01, dx), 1);
    assert_eq!(advection_substeps([10.0, 0.0, 0.0], 0.01, dx), 1); // exactly one cell
    assert_eq!(advection_substeps([10.5, 0.0, 0.0], 0.01, dx), 2);
    assert_eq!(advection_substeps([0.0, -30.0, 40.0], 0.01, dx), 5);
    assert_eq!(
        advection_substeps([1e9, 0.0, 0.0], 0.01, dx),
        MAX_ADVECTION_SUBSTEPS
    );
    assert_eq!(advection_substeps([f32::NAN, 0.0, 0.0], 0.01, dx), 1);
    assert_eq!(
        advection_substeps([f32::INFINITY, 0.0, 0.0], 0.01, dx),
        MAX_ADVECTION_SUBSTEPS
    );
    for k in 1..200 {
        let v = [0.37 * k as f32, 0.0, 0.0];
        let n = advection_substeps(v, 0.01, dx);
        assert!(v[0] * 0.01 / n as f32 <= dx * (1.0 + 1e-6), "{k}: {n}");
    }
}

use super::*;

#[cfg(feature = "alloc")]
/// The stencil and interpolation as they were written before the lookups were shared:
/// per corner, `face_index` and the product of the axis weights.
fn interpolate2_by_corner(g: &MacGrid, axis: usize, f: &[f32], h: &[f32], p: [f32; 3]) -> [f32; 2] {
    let s = stencil(g, axis, p);
    let mut acc = [0.0f32; 2];
    for c in 0..2 {
        for b in 0..2 {
            for a in 0..2 {
                let i = g.face_index(axis, s.idx[0][a], s.idx[1][b], s.idx[2][c]);
                let w = s.w[0][a] * s.w[1][b] * s.w[2][c];
                acc[0] += w * f[i];
                acc[1] += w * h[i];
            }
        }
    }
    acc
}

#[cfg(feature = "alloc")]
/// The stencil as first written: per component and axis, a clamped coordinate and
/// its floor.
fn stencil_by_floor(g: &MacGrid, axis: usize, p: [f32; 3]) -> Stencil {
    let d = g.face_dims(axis);
    let mut s = Stencil {
        idx: [[0; 2]; 3],
        w: [[1.0, 0.0]; 3],
    };
    for a in 0..3 {
        let off = if a == axis { 0.0 } else { 0.5 };
        let n = d[a];
        if n <= 1 {
            continue;
        }
        let x = (p[a] * (1.0 / g.dx) - off).clamp(0.0, (n - 1) as f32);
        let b = (libm::floorf(x) as u32).min(n - 2);
        let f = x - b as f32;
        s.idx[a] = [b, b + 1];
        s.w[a] = [1.0 - f, f];
    }
    s
}

#[cfg(feature = "alloc")]
#[test]
fn shared_stencils_are_the_per_component_ones_bit_for_bit() {
    let bits = |s: &Stencil| (s.idx, s.w.map(|p| p.map(f32::to_bits)));
    let r = |i: u32, k: u32| {
        uniform(Counter {
            seed: 41,
            frame: k,
            node: i,
            index: 0,
        })
    };
    // Grids with one-cell axes (a component one sample wide there), and a cubic one.
    for (gi, g) in [
        MacGrid {
            nx: 7,
            ny: 5,
            nz: 3,
            dx: 0.13,
        },
        MacGrid {
            nx: 1,
            ny: 4,
            nz: 1,
            dx: 1.0,
        },
        MacGrid {
            nx: 2,
            ny: 1,
            nz: 6,
            dx: 3e-4,
        },
    ]
    .into_iter()
    .enumerate()
    {
        let size = g.size();
        let fields: [[alloc::vec::Vec<f32>; 2]; 3] = core::array::from_fn(|a| {
            core::array::from_fn(|j| {
                (0..g.face_count(a))
                    .map(|i| r(i as u32, 100 + (a * 2 + j) as u32) * 20.0 - 10.0)
                    .collect()
            })
        });
        let mut points: alloc::vec::Vec<[f32; 3]> = (0..4000u32)
            .map(|i| core::array::from_fn(|a| (r(i, a as u32) * 1.4 - 0.2) * size[a]))
            .collect();
        // Faces, cell centres, the walls, outside, huge and non-finite coordinates.
        for v in [
            0.0,
            -0.0,
            0.5 * g.dx,
            g.dx,
            size[0],
            -1e30,
            1e30,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ] {
            points.push([v, 0.25 * size[1], v]);
            points.push([0.5 * size[0], v, 0.5 * size[2]]);
        }
        for p in points {
            let all = stencils(&g, p);
            for a in 0..3 {
                let one = stencil(&g, a, p);
                assert_eq!(bits(&all[a]), bits(&one), "grid {gi}, axis {a}, {p:?}");
                let first = stencil_by_floor(&g, a, p);
                assert_eq!(bits(&one), bits(&first), "grid {gi}, axis {a}, {p:?}");
                let [f, h] = &fields[a];
                let want = interpolate2_by_corner(&g, a, f, h, p).map(f32::to_bits);
                assert_eq!(
                    interpolate2_at(&g, a, &all[a], f, h).map(f32::to_bits),
                    want
                );
                assert_eq!(interpolate(&g, a, f, p).to_bits(), {
                    let s = stencil(&g, a, p);
                    let mut acc = 0.0f32;
                    for c in 0..2 {
                        for b in 0..2 {
                            for x in 0..2 {
                                let i = g.face_index(a, s.idx[0][x], s.idx[1][b], s.idx[2][c]);
                                acc += s.w[0][x] * s.w[1][b] * s.w[2][c] * f[i];
                            }
                        }
                    }
                    acc.to_bits()
                });
            }
            let u = [&fields[0][0][..], &fields[1][0][..], &fields[2][0][..]];
            let du = [&fields[0][1][..], &fields[1][1][..], &fields[2][1][..]];
            let mean = interpolate_mean_velocity(&g, u, du, p);
            for a in 0..3 {
                let [ui, di] = interpolate2_by_corner(&g, a, u[a], du[a], p);
                assert_eq!(mean[a].to_bits(), (ui - 0.5 * di).to_bits());
                assert_eq!(
                    interpolate_velocity(&g, u, p)[a].to_bits(),
                    interpolate(&g, a, u[a], p).to_bits()
                );
            }
        }
    }
}

const G: MacGrid = MacGrid {
    nx: 4,
    ny: 3,
    nz: 2,
    dx: 0.5,
};

#[test]
fn blend_is_eq3() {
    assert_eq!(blend(2.0, 1.0, 1.0), 2.0);
    assert_eq!(blend(2.0, 1.0, 0.0), 1.0);
    assert!((blend(2.0, 1.0, PIC_FLIP_BLEND) - 1.95).abs() < 1e-6);
}

#[test]
fn interpolation_reproduces_linear_fields_and_face_values() {
    for axis in 0..3 {
        let d = G.face_dims(axis);
        let mut f = [0.0f32; 64];
        for k in 0..d[2] {
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let p = G.face_position(axis, i, j, k);
                    f[G.face_index(axis, i, j, k)] = 1.0 + 2.0 * p[0] - p[1] + 0.5 * p[2];
                }
            }
        }
        let n = G.face_count(axis);
        // A point well inside: linear fields are reproduced exactly (to rounding).
        let p = [1.1, 0.8, 0.6];
        let v = interpolate(&G, axis, &f[..n], p);
        let exact = 1.0 + 2.0 * p[0] - p[1] + 0.5 * p[2];
        assert!((v - exact).abs() < 1e-5, "axis {axis}: {v} vs {exact}");
        // At a face position the stencil picks that face.
        let q = G.face_position(axis, 1, 1, 1);
        let s = stencil(&G, axis, q);
        let total: f32 = (0..8).map(|c| s.weight(c & 1, (c >> 1) & 1, c >> 2)).sum();
        assert!((total - 1.0).abs() < 1e-6);
        assert!((interpolate(&G, axis, &f[..n], q) - f[G.face_index(axis, 1, 1, 1)]).abs() < 1e-5);
    }
}

#[test]
fn cfl_and_substeps() {
    assert_eq!(cfl_dt(0.0, 0.1, 1.0, 0.01), 0.01);
    assert!((cfl_dt(100.0, 0.1, 1.0, 0.01) - 0.001).abs() < 1e-9);
    assert_eq!(split_substep(1.0, 2.0), 1.0);
    assert_eq!(split_substep(1.0, 0.6), 0.5);
    assert_eq!(split_substep(1.0, 0.3), 0.3);
    assert!(cfl_speed(0.0, 0.1, -9.81) > 2.2);
}

#[test]
fn jitter_stays_in_its_sub_cell_and_repeats() {
    for sub in 0..8 {
        let p = jittered_position(&G, [1, 2, 0], 2, sub, 1.0, 7, 0);
        let s = [sub % 2, (sub / 2) % 2, sub / 4];
        let c = [1, 2, 0];
        for a in 0..3 {
            let lo = c[a] as f32 * G.dx + s[a] as f32 * 0.25;
            assert!(p[a] >= lo && p[a] <= lo + 0.25, "{p:?}");
        }
        assert_eq!(p, jittered_position(&G, [1, 2, 0], 2, sub, 1.0, 7, 0));
    }
    // No jitter: sub-cell centres.
    let p = jittered_position(&G, [0, 0, 0], 2, 0, 0.0, 7, 0);
    assert_eq!(p, [0.125, 0.125, 0.125]);
}

#[test]
fn distances() {
    assert_eq!(box_sdf([0.5, 0.5, 0.5], [0.0; 3], [1.0; 3]), -0.5);
    assert!((box_sdf([2.0, 0.5, 0.5], [0.0; 3], [1.0; 3]) - 1.0).abs() < 1e-6);
    assert!((sphere_sdf([3.0, 0.0, 0.0], [0.0; 3], 1.0) - 2.0).abs() < 1e-6);
    // A plane tilted 45° along x: h = x; distance of (0, 1, 0) is 1/√2.
    let hf = [0.0, 1.0, 0.0, 1.0];
    let d = height_field_sdf(&hf, 2, 2, 1.0, 1.0, 1e-3, [0.5, 1.5, 0.5]);
    assert!((d - 1.0 / 2.0f32.sqrt()).abs() < 1e-4, "{d}");
}

#[test]
fn sphere_motion_velocity_is_the_derivative() {
    let m = SphereMotion {
        centre: [1.0, 0.5, 0.2],
        radius: 0.1,
        amplitude: [0.3, 0.1, 0.0],
        period: 2.0,
        phase: 0.4,
    };
    let (t, h) = (0.7f32, 1e-3f32);
    let (a, b) = (m.centre_at(t + h), m.centre_at(t - h));
    let v = m.velocity_at(t);
    for i in 0..3 {
        assert!(((a[i] - b[i]) / (2.0 * h) - v[i]).abs() < 2e-3);
    }
}

#[test]
fn square_fractions() {
    assert_eq!(fraction_inside_square([-1.0; 4]), 1.0);
    assert_eq!(fraction_inside_square([1.0; 4]), 0.0);
    // A straight cut through the middle, from either side.
    assert!((fraction_inside_square([-1.0, -1.0, 1.0, 1.0]) - 0.5).abs() < 1e-6);
    assert!((fraction_inside_square([1.0, -1.0, -1.0, 1.0]) - 0.5).abs() < 1e-6);
    // One corner, cut at the edge midpoints: 1/8.
    assert!((fraction_inside_square([-1.0, 1.0, 3.0, 1.0]) - 0.125).abs() < 1e-6);
    assert!((fraction_inside_square([1.0, -1.0, -3.0, -1.0]) - 0.875).abs() < 1e-6);
    assert_eq!(face_open_fraction([-1.0, -1.0, -1.0, 1e-4]), 0.0);
    assert!((face_open_fraction([-1.0, -1.0, -1.0, 1e4]) - 0.5).abs() < 1e-3);
}
