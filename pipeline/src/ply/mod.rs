//! Particle frames from other simulators: a small, strict PLY reader and `.npy` arrays.
//!
//! **PLY** (Turk's format, version 1.0): `ascii`, `binary_little_endian` and
//! `binary_big_endian`; scalar properties of every PLY type (`char`/`int8`,
//! `uchar`/`uint8`, `short`/`int16`, `ushort`/`uint16`, `int`/`int32`, `uint`/`uint32`,
//! `float`/`float32`, `double`/`float64`) and list properties (read and skipped). The
//! `vertex` element must have `x y z`; `vx vy vz` (all three or none) and an integer-valued
//! `id` are optional; other properties and other elements (faces, …) are skipped. Every
//! element is read to the end of the file: a short file is [`PlyError::Truncated`], extra
//! binary bytes are [`PlyError::TrailingBytes`] (they mean the header does not describe the
//! data), and every other departure is a typed error naming the header line or the vertex.
//!
//! **`.npy`**: float32 or float64 arrays of shape N×3 (positions) or N×6 (positions, then
//! velocities).
//!
//! **Writing**: `run`'s `fluid_NNNN.ply` ([`write_fluid_ply`]) and the `diffuse_NNNN.ply`
//! of `run` and `enhance` ([`write_diffuse_ply`]), binary little-endian
//! (docs/DESIGN.md §6.2), each written atomically.
//!
//! The reader is `parse` (~560 lines), its unit tests `tests`.

mod parse;
#[cfg(test)]
mod tests;

pub use parse::{parse_ply, PlyError};

use crate::io::{read_npy, write_atomic, NpyArray};
use crate::Error;
use glam::Vec3;
use spindrift_cpu::diffuse::{to_up, DiffuseParticle, DiffuseTags, PlyOptions};
use std::io::Write;
use std::path::Path;

/// One frame of fluid particles as read from a file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleFrame {
    /// Positions.
    pub positions: Vec<[f32; 3]>,
    /// Velocities, when the file has them.
    pub velocities: Option<Vec<[f32; 3]>>,
    /// Particle ids (for matching across frames), when the file has them.
    pub ids: Option<Vec<i64>>,
}

impl ParticleFrame {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the frame has no particle.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Reads a particle frame from `.ply` or `.npy` (by extension, any case); any other
/// extension is an error naming the formats known.
pub fn read_particles(path: &Path) -> Result<ParticleFrame, Error> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "ply" => {
            let bytes = std::fs::read(path).map_err(|e| Error::Io {
                action: "cannot read",
                path: path.to_path_buf(),
                source: e,
            })?;
            parse_ply(&bytes).map_err(|source| Error::Ply {
                path: path.to_path_buf(),
                source,
            })
        }
        "npy" => {
            let a = read_npy(path)?;
            frame_from_npy(&a).map_err(|e| Error::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            })
        }
        _ => Err(Error::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// An N×3 (positions) or N×6 (positions, velocities) array as a frame.
pub fn frame_from_npy(a: &NpyArray) -> Result<ParticleFrame, Error> {
    let shape = a.shape().to_vec();
    let cols = match shape[..] {
        [_, c @ (3 | 6)] => c,
        _ => return Err(Error::ParticleShape { shape }),
    };
    let data = a.to_f32();
    let row = |r: &[f32], o: usize| [r[o], r[o + 1], r[o + 2]];
    let positions = data.chunks_exact(cols).map(|r| row(r, 0)).collect();
    let velocities = (cols == 6).then(|| data.chunks_exact(6).map(|r| row(r, 3)).collect());
    Ok(ParticleFrame {
        positions,
        velocities,
        ids: None,
    })
}

/// The options of the diffuse PLY files: `pscale` the sprite radius the renderer draws
/// (half of `look.diffuse_size`, in particle diameters `d_p`) and the up axis of
/// `output.up`.
pub fn diffuse_ply_options(diffuse_size: [f32; 3], d_p: f32, up: crate::scene::Up) -> PlyOptions {
    PlyOptions {
        pscale: diffuse_size.map(|s| 0.5 * s * d_p),
        z_up: up.is_z(),
    }
}

/// The write buffer of a PLY file: under glibc's mmap threshold of the binary (128 KiB),
/// so each file's buffer is reused heap, not fresh pages that fault one by one.
const WRITE_BUFFER: usize = 64 << 10;

/// Bytes of one vertex of `fluid_NNNN.ply`.
pub const FLUID_VERTEX_BYTES: usize = 32;

/// Writes the fluid particles as binary little-endian PLY (float x y z vx vy vz, uint id:
/// the particle's stable id, the same in every frame, float pscale: the particle radius
/// `pscale`), `fluid_NNNN.ply` of `run`; `z_up` maps the axes as [`PlyOptions::z_up`].
pub fn write_fluid_ply(
    path: &Path,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    ids: &[u32],
    pscale: f32,
    z_up: bool,
) -> Result<(), Error> {
    write_atomic(path, |f| {
        let mut w = std::io::BufWriter::with_capacity(WRITE_BUFFER, f);
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment spindrift fluid particles\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nproperty uint id\nproperty float pscale\nend_header\n",
            pos.len()
        )?;
        for ((p, v), id) in pos.iter().zip(vel).zip(ids) {
            for c in to_up(*p, z_up).iter().chain(&to_up(*v, z_up)) {
                w.write_all(&c.to_le_bytes())?;
            }
            w.write_all(&id.to_le_bytes())?;
            w.write_all(&pscale.to_le_bytes())?;
        }
        w.flush()?;
        Ok(())
    })
}

/// Writes the living diffuse particles `sys` (with their `tags`) as `diffuse_NNNN.ply`
/// content, moved by `offset` (the capture frame's origin in the caller's world; zero for
/// `run`), with the `pscale` and axes of `opt`.
pub fn write_diffuse_ply(
    path: &Path,
    sys: &[DiffuseParticle],
    tags: &DiffuseTags,
    offset: Vec3,
    opt: &PlyOptions,
) -> Result<(), Error> {
    write_atomic(path, |file| {
        let mut w = std::io::BufWriter::with_capacity(WRITE_BUFFER, file);
        if offset == Vec3::ZERO {
            spindrift_cpu::diffuse::write_ply(&mut w, sys, tags, opt)?;
        } else {
            let moved: Vec<DiffuseParticle> = sys
                .iter()
                .map(|p| DiffuseParticle {
                    position: (p.pos() + offset).to_array(),
                    ..*p
                })
                .collect();
            spindrift_cpu::diffuse::write_ply(&mut w, &moved, tags, opt)?;
        }
        w.flush()?;
        Ok(())
    })
}
