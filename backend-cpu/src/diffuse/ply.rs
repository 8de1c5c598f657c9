//! Binary little-endian PLY output of diffuse particles (docs/DESIGN.md §6.2): `diffuse_NNNN.ply` with
//! float `x y z vx vy vz`, uchar `class` (0 spray, 1 foam, 2 bubble), float `lifetime`,
//! then the interop columns (docs/interop.md): uint `id`, float `age`, float `pscale`:
//! 41 bytes per vertex.

use spindrift_core::particles::{DiffuseParticle, SPRITE_DIAMETER};
use spindrift_core::tags::DiffuseTags;
use std::io::{self, Write};

/// Bytes of one vertex record.
pub const PLY_VERTEX_BYTES: usize = 41;

/// How the interop columns and axes are written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlyOptions {
    /// `pscale` per class (spray, foam, bubble), world units: the sprite radius.
    pub pscale: [f32; 3],
    /// Z-up output (Blender): `(x, y, z)` → `(x, −z, y)` for positions and velocities, a
    /// rotation by +90° about x (right-handed, y-up becomes z-up).
    pub z_up: bool,
}

impl PlyOptions {
    /// Y-up, `pscale` = half the renderer's default sprite diameter
    /// ([`SPRITE_DIAMETER`]) for particles of diameter `d_p`.
    pub fn for_diameter(d_p: f32) -> Self {
        Self {
            pscale: SPRITE_DIAMETER.map(|s| 0.5 * s * d_p),
            z_up: false,
        }
    }
}

/// A y-up vector in the output's axes: unchanged, or `(x, −z, y)` for z-up.
#[inline]
pub fn to_up(v: [f32; 3], z_up: bool) -> [f32; 3] {
    if z_up {
        [v[0], -v[2], v[1]]
    } else {
        v
    }
}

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
         property float lifetime\nproperty uint id\nproperty float age\n\
         property float pscale\nend_header\n"
    )
}

/// Writes `particles` (with their `tags`, in the same order) as a binary little-endian
/// PLY file into `w` (buffered internally in blocks; wrap a file in nothing else). A
/// particle without a tag (a caller's mismatch) gets id `u32::MAX` and age 0.
pub fn write_ply<W: Write>(
    mut w: W,
    particles: &[DiffuseParticle],
    tags: &DiffuseTags,
    opt: &PlyOptions,
) -> io::Result<()> {
    w.write_all(ply_header(particles.len()).as_bytes())?;
    let mut buf = Vec::with_capacity(PLY_VERTEX_BYTES * 4096);
    let (ids, ages) = (tags.ids(), tags.ages());
    for (b, block) in particles.chunks(4096).enumerate() {
        buf.clear();
        for (k, p) in block.iter().enumerate() {
            let i = 4096 * b + k;
            let (x, v) = (to_up(p.position, opt.z_up), to_up(p.velocity, opt.z_up));
            for c in x.iter().chain(&v) {
                buf.extend_from_slice(&c.to_le_bytes());
            }
            let class = p.class();
            buf.push(class as u8);
            buf.extend_from_slice(&p.lifetime.to_le_bytes());
            buf.extend_from_slice(&ids.get(i).copied().unwrap_or(u32::MAX).to_le_bytes());
            buf.extend_from_slice(&ages.get(i).copied().unwrap_or(0.0).to_le_bytes());
            buf.extend_from_slice(&opt.pscale[class as usize].to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    w.flush()
}
