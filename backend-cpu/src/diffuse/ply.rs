//! Binary little-endian PLY output of diffuse particles (docs/DESIGN.md §6.2): `diffuse_NNNN.ply` with
//! float `x y z vx vy vz`, uchar `class` (0 spray, 1 foam, 2 bubble), float `lifetime`:
//! 29 bytes per vertex.

use spindrift_core::particles::DiffuseParticle;
use std::io::{self, Write};

/// Bytes of one vertex record.
pub const PLY_VERTEX_BYTES: usize = 29;

/// The file name of frame `frame`: `diffuse_0007.ply`.
pub fn ply_file_name(frame: u32) -> String {
    format!("diffuse_{frame:04}.ply")
}

/// The PLY header for `n` particles.
pub fn ply_header(n: usize) -> String {
    format!(
        "ply\nformat binary_little_endian 1.0\ncomment spindrift diffuse particles\n\
         element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n\
         property float vx\nproperty float vy\nproperty float vz\nproperty uchar class\n\
         property float lifetime\nend_header\n"
    )
}

/// Writes `particles` as a binary little-endian PLY file into `w` (buffered internally in
/// blocks; wrap a file in nothing else).
pub fn write_ply<W: Write>(mut w: W, particles: &[DiffuseParticle]) -> io::Result<()> {
    w.write_all(ply_header(particles.len()).as_bytes())?;
    let mut buf = Vec::with_capacity(PLY_VERTEX_BYTES * 4096);
    for block in particles.chunks(4096) {
        buf.clear();
        for p in block {
            for v in p.position.iter().chain(&p.velocity) {
                buf.extend_from_slice(&v.to_le_bytes());
            }
            buf.push(p.class() as u8);
            buf.extend_from_slice(&p.lifetime.to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    w.flush()
}
