//! A POV-Ray 3.7 scene per frame, as the paper rendered its results: the camera, a sun and
//! a sky, the floor, the solids, the fluid surface as a `mesh2` (vertices, normals, faces)
//! with a refractive water material that absorbs by distance, and the whitewater as small
//! spheres with a material per class (`Spray`, `Foam`, `Bubble`, declared at the top so a
//! user can restyle them). POV-Ray is left-handed: z is mirrored (`z_pov = −z`).

use crate::camera::Camera;
use crate::mesh::TriMesh;
use crate::scene::{DiffusePoint, Domain, Solid};
use crate::RenderError;
use glam::Vec3;
use std::io::Write;
use std::path::Path;

fn v(p: Vec3) -> String {
    format!("<{:.6},{:.6},{:.6}>", p.x, p.y, -p.z)
}

/// Everything one scene shows.
pub struct PovFrame<'a> {
    /// Camera (its image aspect is used; POV-Ray's `+W +H` set the size).
    pub camera: &'a Camera,
    /// The tank.
    pub domain: &'a Domain,
    /// The fluid surface.
    pub surface: &'a TriMesh,
    /// Whitewater.
    pub diffuse: &'a [DiffusePoint],
    /// Solids.
    pub solids: &'a [Solid],
    /// Sphere diameters of spray, foam, bubbles (world units).
    pub diffuse_diameter: [f32; 3],
}

/// Writes the scene of `f` to `path` (atomically).
pub fn write_pov(path: &Path, f: &PovFrame) -> Result<(), RenderError> {
    crate::write_atomic(path, |w| write_scene(w, f))
}

fn write_scene(w: &mut impl Write, f: &PovFrame) -> std::io::Result<()> {
    let c = f.camera;
    let aspect = c.width as f32 / c.height.max(1) as f32;
    let hfov = 2.0
        * ((0.5 * c.fov_deg).to_radians().tan() * aspect)
            .atan()
            .to_degrees();
    let d = f.domain;
    let size = d.max - d.min;
    let tile = size.x.max(size.z) / 12.0;
    let sun = crate::optics::sun_direction() * 50.0 * size.length();
    writeln!(
        w,
        "// spindrift: POV-Ray 3.7 scene (povray +W{} +H{} +A scene.pov)",
        c.width, c.height
    )?;
    writeln!(
        w,
        "#version 3.7;\nglobal_settings {{ assumed_gamma 1.0 max_trace_level 12 }}"
    )?;
    writeln!(
        w,
        "camera {{ perspective location {} look_at {} right x*{aspect:.6} up y angle {hfov:.4} }}",
        v(c.eye),
        v(c.target)
    )?;
    writeln!(
        w,
        "light_source {{ {} color rgb <1.0,0.96,0.9>*1.2 }}",
        v(sun)
    )?;
    writeln!(
        w,
        "sky_sphere {{ pigment {{ gradient y color_map {{ [0 color rgb <0.85,0.9,0.97>] [1 color rgb <0.25,0.45,0.85>] }} }} }}"
    )?;
    writeln!(
        w,
        "plane {{ y, {:.6} pigment {{ checker color rgb <0.78,0.76,0.70> color rgb <0.55,0.53,0.50> scale {tile:.6} translate {} }} finish {{ diffuse 0.8 ambient 0.15 }} }}",
        d.min.y,
        v(Vec3::new(d.min.x, 0.0, d.min.z))
    )?;
    writeln!(
        w,
        "#declare Water = material {{ texture {{ pigment {{ rgbf <1,1,1,0.98> }} finish {{ ambient 0 diffuse 0 reflection {{ 0.02, 1 fresnel on }} specular 0.8 roughness 0.002 conserve_energy }} }} interior {{ ior 1.333 fade_distance {:.6} fade_power 1001 fade_color <0.2,0.62,0.78> }} }}",
        0.5 * size.y.max(1e-6)
    )?;
    writeln!(w, "#declare Spray = material {{ texture {{ pigment {{ color rgb <1,1,1> }} finish {{ ambient 0.6 diffuse 0.6 }} }} }}")?;
    writeln!(w, "#declare Foam = material {{ texture {{ pigment {{ color rgb <0.95,0.97,1> }} finish {{ ambient 0.5 diffuse 0.7 }} }} }}")?;
    writeln!(w, "#declare Bubble = material {{ texture {{ pigment {{ rgbt <0.9,0.95,1,0.6> }} finish {{ ambient 0.3 diffuse 0.3 }} }} }}")?;
    writeln!(w, "#declare Solid = texture {{ pigment {{ color rgb <0.8,0.42,0.22> }} finish {{ diffuse 0.8 ambient 0.2 }} }}")?;
    for s in f.solids {
        match s {
            Solid::Sphere { center, radius } => writeln!(
                w,
                "sphere {{ {}, {radius:.6} texture {{ Solid }} }}",
                v(*center)
            )?,
            Solid::Box { min, max } => {
                writeln!(w, "box {{ {}, {} texture {{ Solid }} }}", v(*min), v(*max))?
            }
            Solid::Terrain { heights } => terrain(w, heights, d)?,
        }
    }
    let m = f.surface;
    if !m.triangles.is_empty() {
        writeln!(w, "mesh2 {{\n vertex_vectors {{ {}", m.vertices.len())?;
        for p in &m.vertices {
            writeln!(w, "  {}", v(*p))?;
        }
        writeln!(w, " }}\n normal_vectors {{ {}", m.normals.len())?;
        for n in &m.normals {
            writeln!(w, "  {}", v(*n))?;
        }
        writeln!(w, " }}\n face_indices {{ {}", m.triangles.len())?;
        for t in &m.triangles {
            writeln!(w, "  <{},{},{}>", t[0], t[1], t[2])?;
        }
        writeln!(w, " }}\n material {{ Water }}\n}}")?;
    }
    for (k, name) in ["Spray", "Foam", "Bubble"].iter().enumerate() {
        let r = 0.5 * f.diffuse_diameter[k];
        let mut any = false;
        for p in f.diffuse.iter().filter(|p| p.class as usize == k) {
            if !any {
                writeln!(w, "union {{")?;
                any = true;
            }
            writeln!(
                w,
                " sphere {{ {}, {r:.6} }}",
                v(Vec3::from_array(p.position))
            )?;
        }
        if any {
            writeln!(w, " material {{ {name} }} no_shadow\n}}")?;
        }
    }
    Ok(())
}

fn terrain(w: &mut impl Write, h: &[Vec<f32>], d: &Domain) -> std::io::Result<()> {
    let nz = h.len();
    let nx = h.first().map_or(0, Vec::len);
    if nx < 2 || nz < 2 || h.iter().any(|r| r.len() != nx) {
        return Ok(());
    }
    writeln!(w, "mesh2 {{ vertex_vectors {{ {}", nx * nz)?;
    for (k, row) in h.iter().enumerate() {
        for (i, &y) in row.iter().enumerate() {
            let x = d.min.x + (d.max.x - d.min.x) * i as f32 / (nx - 1) as f32;
            let z = d.min.z + (d.max.z - d.min.z) * k as f32 / (nz - 1) as f32;
            writeln!(w, " {}", v(Vec3::new(x, y, z)))?;
        }
    }
    writeln!(w, "}} face_indices {{ {}", 2 * (nx - 1) * (nz - 1))?;
    for k in 0..nz - 1 {
        for i in 0..nx - 1 {
            let a = k * nx + i;
            writeln!(
                w,
                " <{},{},{}> <{},{},{}>",
                a,
                a + 1,
                a + nx + 1,
                a,
                a + nx + 1,
                a + nx
            )?;
        }
    }
    writeln!(
        w,
        "}} texture {{ pigment {{ color rgb <0.55,0.47,0.36> }} }} }}"
    )
}
