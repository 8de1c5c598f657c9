//! Particle-file fixtures of the `enhance` tests: `run`'s PLY read back, frames written as
//! ASCII and binary PLY (either byte order, with or without velocities and ids) and `.npy`,
//! and synthetic frames of particles in known motion; the check of a one-line error.

use std::io::Write;
use std::path::Path;
use std::process::Output;

/// Positions and velocities of a `run` fluid PLY (binary little-endian, 6 floats).
pub(crate) fn read_run_ply(path: &Path) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let b = std::fs::read(path).unwrap();
    let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    // x y z vx vy vz (float) and the uint id.
    let f: Vec<f32> = b[end..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let p = f.chunks_exact(7).map(|r| [r[0], r[1], r[2]]).collect();
    let v = f.chunks_exact(7).map(|r| [r[3], r[4], r[5]]).collect();
    (p, v)
}

pub(crate) fn write_ascii(
    path: &Path,
    p: &[[f32; 3]],
    v: Option<&[[f32; 3]]>,
    ids: Option<&[i64]>,
) {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    write!(
        w,
        "ply\nformat ascii 1.0\ncomment test\nelement vertex {}\n",
        p.len()
    )
    .unwrap();
    if ids.is_some() {
        writeln!(w, "property int id").unwrap();
    }
    for n in ["x", "y", "z"] {
        writeln!(w, "property float {n}").unwrap();
    }
    if v.is_some() {
        for n in ["vx", "vy", "vz"] {
            writeln!(w, "property float {n}").unwrap();
        }
    }
    writeln!(w, "end_header").unwrap();
    for i in 0..p.len() {
        if let Some(ids) = ids {
            write!(w, "{} ", ids[i]).unwrap();
        }
        // {:?} of an f32 is its shortest round-trip form.
        write!(w, "{:?} {:?} {:?}", p[i][0], p[i][1], p[i][2]).unwrap();
        if let Some(v) = v {
            write!(w, " {:?} {:?} {:?}", v[i][0], v[i][1], v[i][2]).unwrap();
        }
        writeln!(w).unwrap();
    }
}

/// Binary PLY in either byte order: double x y z, int id, optionally float vx vy vz.
pub(crate) fn write_binary(
    path: &Path,
    be: bool,
    p: &[[f32; 3]],
    v: Option<&[[f32; 3]]>,
    ids: &[i64],
) {
    let order = if be { "big" } else { "little" };
    let mut b = format!(
        "ply\nformat binary_{order}_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty int id\n{}end_header\n",
        p.len(),
        if v.is_some() {
            "property float vx\nproperty float vy\nproperty float vz\n"
        } else {
            ""
        }
    )
    .into_bytes();
    for i in 0..p.len() {
        for c in p[i] {
            let c = c as f64;
            b.extend_from_slice(&if be { c.to_be_bytes() } else { c.to_le_bytes() });
        }
        let id = ids[i] as i32;
        b.extend_from_slice(&if be {
            id.to_be_bytes()
        } else {
            id.to_le_bytes()
        });
        if let Some(v) = v {
            for c in v[i] {
                b.extend_from_slice(&if be { c.to_be_bytes() } else { c.to_le_bytes() });
            }
        }
    }
    std::fs::write(path, b).unwrap();
}

pub(crate) fn write_npy(path: &Path, p: &[[f32; 3]], v: Option<&[[f32; 3]]>) {
    use ndarray_npy::WriteNpyExt;
    let cols = if v.is_some() { 6 } else { 3 };
    let mut data = Vec::with_capacity(p.len() * cols);
    for i in 0..p.len() {
        data.extend_from_slice(&p[i]);
        if let Some(v) = v {
            data.extend_from_slice(&v[i]);
        }
    }
    let a = ndarray::Array2::from_shape_vec((p.len(), cols), data).unwrap();
    a.write_npy(std::fs::File::create(path).unwrap()).unwrap();
}

/// A synthetic liquid with a known motion: a slab of particles on a lattice (spacing h)
/// with a gentle travelling wave, and a splash out of a disc in its middle: each particle
/// of the disc's upper half flies off on a straight line with its own velocity (a hash of
/// its index), so the surface breaks up. Frame k at t = k/60: positions and exact
/// velocities.
pub(crate) fn synthetic(k: u32) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let h = 0.01f32;
    let t = k as f32 / 60.0;
    let hash = |i: u32, s: u32| {
        ((i.wrapping_mul(2_654_435_761) ^ s).wrapping_mul(2_246_822_519) >> 8) as f32
            / (1u32 << 24) as f32
    };
    let (mut p, mut v) = (Vec::new(), Vec::new());
    let mut n = 0u32;
    for i in 0..48 {
        for j in 0..12 {
            for l in 0..24 {
                n += 1;
                let (x, y, z) = (
                    (i as f32 + 0.5) * h,
                    (j as f32 + 0.5) * h,
                    (l as f32 + 0.5) * h,
                );
                let w = 0.003 * (25.0 * x - 4.0 * t).sin();
                let wv = -0.012 * (25.0 * x - 4.0 * t).cos();
                let (dx, dz) = (x - 0.24, z - 0.12);
                let mut u = [0.0f32; 3];
                if dx * dx + dz * dz < 0.05f32.powi(2) && j >= 6 {
                    let r = (dx * dx + dz * dz).sqrt().max(1e-6);
                    let out = 0.6 * hash(n, 1);
                    u = [out * dx / r, 0.4 + 1.6 * hash(n, 2), out * dz / r];
                }
                p.push([x + u[0] * t, y + w + u[1] * t, z + u[2] * t]);
                v.push([u[0], wv + u[1], u[2]]);
            }
        }
    }
    (p, v)
}

/// A fixed shuffle of `n` indices (a multiplicative permutation) per frame.
pub(crate) fn shuffle(n: usize, k: u32) -> Vec<usize> {
    let m = 7919 * (k as usize + 1);
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by_key(|&i| (i * m) % n);
    idx
}

pub(crate) fn assert_one_line_error(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
}

/// A tiny valid frame: `n` particles on a line, with velocities.
pub(crate) fn line_frame(n: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    (
        (0..n).map(|i| [0.01 * i as f32, 0.05, 0.02]).collect(),
        vec![[0.1, 0.0, 0.0]; n],
    )
}
