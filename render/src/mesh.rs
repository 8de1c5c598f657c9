//! The fluid surface as a triangle mesh, by splashsurf_lib (Löschner et al.'s particle
//! surface reconstruction: SPH density on a marching-cubes grid, subdomains stitched into
//! one closed mesh), written as binary little-endian PLY with per-vertex normals.
//!
//! splashsurf takes each particle for a cube of side 2r, so it is given
//! `r = ½·d_p·(π/6)^⅓` (the cube of the same volume as the d_p sphere) and the rest density
//! comes out right; the kernel's compact support is `2·smoothing_length·r`, the cube edge
//! `cube_size·r`, the iso level `iso` of the rest density.

use crate::RenderError;
use glam::Vec3;
use splashsurf_lib::nalgebra::Vector3;
use splashsurf_lib::Parameters;
use std::io::Write;
use std::path::Path;

/// Reconstruction settings (defaults: splashsurf's recommended smoothing length 2·r, cube
/// edge 1.5·r ≈ 0.6·d_p — at 0.75·r a 250k-particle frame took 4–8 s and 65 MB —, iso 0.6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshParams {
    /// Kernel smoothing length, in splashsurf particle radii (compact support = 2×).
    pub smoothing_length: f32,
    /// Marching-cubes edge, in splashsurf particle radii.
    pub cube_size: f32,
    /// Iso level as a fraction of the rest density.
    pub iso: f32,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self {
            smoothing_length: 2.0,
            cube_size: 1.5,
            iso: 0.6,
        }
    }
}

/// A triangle mesh with vertex normals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Vec3>,
    /// Unit vertex normals (pointing out of the liquid).
    pub normals: Vec<Vec3>,
    /// Triangles (counter-clockwise seen from outside).
    pub triangles: Vec<[u32; 3]>,
}

/// Reconstructs the surface of the particles at `pos` of diameter `d_p` (non-finite
/// positions are dropped; fewer than one particle gives an empty mesh).
pub fn reconstruct(pos: &[[f32; 3]], d_p: f32, p: &MeshParams) -> Result<TriMesh, RenderError> {
    if !(d_p.is_finite() && d_p > 0.0) {
        return Err(RenderError::Mesh(format!(
            "particle diameter {d_p} must be positive"
        )));
    }
    if !(p.smoothing_length > 0.0 && p.cube_size > 0.0 && p.iso > 0.0 && p.iso < 1.0) {
        return Err(RenderError::Mesh(format!("bad parameters {p:?}")));
    }
    let pts: Vec<Vector3<f32>> = pos
        .iter()
        .filter(|q| q.iter().all(|c| c.is_finite()))
        .map(|q| Vector3::new(q[0], q[1], q[2]))
        .collect();
    if pts.is_empty() {
        return Ok(TriMesh::default());
    }
    let r = 0.5 * d_p * (std::f32::consts::PI / 6.0).cbrt();
    let mut params = Parameters::new(r, 2.0 * p.smoothing_length * r, p.cube_size * r);
    params.iso_surface_threshold = p.iso;
    let rec = splashsurf_lib::reconstruct_surface::<i64, f32>(&pts, &params)
        .map_err(|e| RenderError::Mesh(format!("{e}")))?;
    let mesh = rec.mesh;
    let normals = mesh.par_vertex_normals();
    let mut triangles = Vec::with_capacity(mesh.triangles.len());
    for t in &mesh.triangles {
        let idx = t.map(|i| u32::try_from(i).unwrap_or(u32::MAX));
        if idx.contains(&u32::MAX) {
            return Err(RenderError::Mesh("more than 2³² vertices".into()));
        }
        triangles.push(idx);
    }
    Ok(TriMesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| Vec3::new(v.x, v.y, v.z))
            .collect(),
        normals: normals.iter().map(|n| Vec3::new(n.x, n.y, n.z)).collect(),
        triangles,
    })
}

/// Writes `mesh` as binary little-endian PLY: vertex `x y z nx ny nz` (float), face
/// `vertex_indices` (uchar count, uint indices). Written atomically.
pub fn write_ply(path: &Path, mesh: &TriMesh) -> Result<(), RenderError> {
    crate::write_atomic(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment spindrift fluid surface (splashsurf_lib)\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\n\
             element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
            mesh.vertices.len(),
            mesh.triangles.len()
        )?;
        let mut buf = Vec::with_capacity(1 << 20);
        for (v, n) in mesh.vertices.iter().zip(&mesh.normals) {
            for c in v.to_array().into_iter().chain(n.to_array()) {
                buf.extend_from_slice(&c.to_le_bytes());
            }
            if buf.len() > 1 << 20 {
                w.write_all(&buf)?;
                buf.clear();
            }
        }
        for t in &mesh.triangles {
            buf.push(3);
            for i in t {
                buf.extend_from_slice(&i.to_le_bytes());
            }
            if buf.len() > 1 << 20 {
                w.write_all(&buf)?;
                buf.clear();
            }
        }
        w.write_all(&buf)
    })
}

/// Edges used by other than exactly two triangles (0 for a closed, watertight mesh), and
/// degenerate triangles.
pub fn open_edges(mesh: &TriMesh) -> usize {
    let mut edges: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    let mut bad = 0;
    for t in &mesh.triangles {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            bad += 1;
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    bad + edges.values().filter(|&&c| c != 2).count()
}
