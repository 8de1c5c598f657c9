//! Rendering a sequence: [`FrameWriter`] turns one frame's particles into
//! `render_NNNN.png` (and `surface_NNNN.ply` with `mesh`, `scene_NNNN.pov` with `pov`), and
//! the movie at the end; [`render_folder`] does it over a folder of `fluid_NNNN.ply` and
//! `diffuse_NNNN.ply` files as `spindrift run` and `enhance` write them.
//!
//! What the folder does not record is derived, in this order: the domain from the options,
//! else `enhance.json`, else the bounding box of the fluid over all frames widened by ½ d_p
//! (the floor at its lowest particle − ½ d_p); d_p from the options, else `enhance.json`,
//! else [`estimate_diameter`]; the frame rate from the options, else the `time` column of
//! `stats.jsonl`, else 30.

use crate::camera::Camera;
use crate::mesh::{reconstruct, write_ply, MeshParams, TriMesh};
use crate::movie::{write_movie, MovieFormat};
use crate::ply::read_vertices;
use crate::pov::{write_pov, PovFrame};
use crate::renderer::{cpu_renderer, FrameRenderer, PassTimings, RendererFactory};
use crate::scene::{Class, DiffusePoint, Domain, Frame, Look};
use crate::RenderError;
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to write per frame.
#[derive(Clone, Debug)]
pub struct Outputs {
    /// Output folder.
    pub dir: PathBuf,
    /// Write `surface_NNNN.ply`.
    pub mesh: bool,
    /// Write `scene_NNNN.pov`.
    pub pov: bool,
    /// The movie.
    pub movie: MovieFormat,
    /// Frames per second of the movie.
    pub fps: f64,
    /// Surface reconstruction settings.
    pub mesh_params: MeshParams,
}

/// Per-frame results.
#[derive(Clone, Debug, Default)]
pub struct FrameReport {
    /// Pass timings of the render.
    pub passes: PassTimings,
    /// Surface reconstruction (ms; 0 when not asked).
    pub mesh_ms: f64,
    /// Triangles of the surface mesh.
    pub triangles: usize,
}

/// Renders frames one after another into an output folder.
pub struct FrameWriter {
    renderer: Box<dyn FrameRenderer>,
    domain: Domain,
    out: Outputs,
    pngs: Vec<PathBuf>,
}

impl FrameWriter {
    /// A writer for `camera`, `look` and `domain` (the folder is created), on the CPU.
    pub fn new(
        camera: Camera,
        look: Look,
        domain: Domain,
        out: Outputs,
    ) -> Result<FrameWriter, RenderError> {
        Self::with_renderer(cpu_renderer, camera, look, domain, out)
    }

    /// The same on the renderer `make` builds.
    pub fn with_renderer(
        make: RendererFactory,
        camera: Camera,
        look: Look,
        domain: Domain,
        out: Outputs,
    ) -> Result<FrameWriter, RenderError> {
        domain.validate()?;
        std::fs::create_dir_all(&out.dir).map_err(|source| RenderError::Io {
            path: out.dir.display().to_string(),
            source,
        })?;
        Ok(FrameWriter {
            renderer: make(camera, look)?,
            domain,
            out,
            pngs: Vec::new(),
        })
    }

    /// The renderer (its camera, look and last timings).
    pub fn renderer(&self) -> &dyn FrameRenderer {
        self.renderer.as_ref()
    }

    /// Renders and writes frame number `n`.
    pub fn write_frame(&mut self, n: u32, frame: &Frame) -> Result<FrameReport, RenderError> {
        let img = self.renderer.render_frame(&self.domain, frame)?;
        let png = self.out.dir.join(format!("render_{n:04}.png"));
        save_png(&png, &img)?;
        self.pngs.push(png);
        let mut rep = FrameReport {
            passes: self.renderer.pass_timings(),
            ..FrameReport::default()
        };
        if self.out.mesh || self.out.pov {
            let t = Instant::now();
            let mesh = reconstruct(
                frame.fluid,
                self.domain.particle_diameter,
                &self.out.mesh_params,
            )?;
            rep.mesh_ms = t.elapsed().as_secs_f64() * 1e3;
            rep.triangles = mesh.triangles.len();
            if self.out.mesh {
                write_ply(&self.out.dir.join(format!("surface_{n:04}.ply")), &mesh)?;
            }
            if self.out.pov {
                self.pov(n, frame, &mesh)?;
            }
        }
        Ok(rep)
    }

    fn pov(&self, n: u32, frame: &Frame, mesh: &TriMesh) -> Result<(), RenderError> {
        let look = self.renderer.frame_look();
        let d_p = self.domain.particle_diameter;
        write_pov(
            &self.out.dir.join(format!("scene_{n:04}.pov")),
            &PovFrame {
                camera: &self.renderer.frame_view().camera,
                domain: &self.domain,
                surface: mesh,
                diffuse: frame.diffuse,
                solids: frame.solids,
                diffuse_diameter: look.diffuse_size.map(|s| 0.5 * s * d_p),
            },
        )
    }

    /// Writes the movie of the frames written so far; returns its path.
    pub fn finish(&self) -> Result<Option<PathBuf>, RenderError> {
        write_movie(&self.out.dir, &self.pngs, self.out.fps, self.out.movie)
    }
}

/// Writes an 8-bit RGB PNG atomically.
pub fn save_png(path: &Path, img: &image::RgbImage) -> Result<(), RenderError> {
    crate::write_atomic(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })
}

/// The fluid positions of a PLY file (`x y z`; other properties ignored).
pub fn read_fluid(path: &Path) -> Result<Vec<[f32; 3]>, RenderError> {
    let v = read_vertices(path, &["x", "y", "z"])?;
    if !v.present.iter().all(|&p| p) {
        return Err(RenderError::Input {
            path: path.display().to_string(),
            msg: "vertex has no x, y, z".into(),
        });
    }
    Ok(v.values
        .chunks_exact(3)
        .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
        .collect())
}

/// The diffuse particles of a `diffuse_NNNN.ply` (`x y z class`); an unknown class code
/// is an error.
pub fn read_diffuse(path: &Path) -> Result<Vec<DiffusePoint>, RenderError> {
    let v = read_vertices(path, &["x", "y", "z", "class"])?;
    if !v.present.iter().all(|&p| p) {
        return Err(RenderError::Input {
            path: path.display().to_string(),
            msg: "vertex has no x, y, z, class".into(),
        });
    }
    v.values
        .chunks_exact(4)
        .map(|c| {
            let class = Class::from_code(c[3] as u8)
                .filter(|_| c[3] >= 0.0 && c[3] <= 2.0)
                .ok_or_else(|| RenderError::Input {
                    path: path.display().to_string(),
                    msg: format!("class {} is not 0, 1 or 2", c[3]),
                })?;
            Ok(DiffusePoint {
                position: [c[0] as f32, c[1] as f32, c[2] as f32],
                class,
            })
        })
        .collect()
}

/// An estimate of the particle diameter: the particles are counted in cubes of edge
/// `h = 4·(bounding volume / N)^⅓`; the 75th percentile of the counts of occupied cubes
/// is taken for a cube full of liquid, so `V = h³ / count` per particle and
/// `d_p = (6V/π)^⅓`, the volume-equivalent sphere (what `run` uses). `None` for fewer than
/// 8 particles.
pub fn estimate_diameter(pos: &[[f32; 3]]) -> Option<f32> {
    let pts: Vec<Vec3> = pos
        .iter()
        .map(|p| Vec3::from_array(*p))
        .filter(|p| p.is_finite())
        .collect();
    if pts.len() < 8 {
        return None;
    }
    let (lo, hi) = pts
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), p| {
            (a.min(*p), b.max(*p))
        });
    let ext = (hi - lo).max(Vec3::splat(1e-6));
    let h = 4.0 * (ext.x * ext.y * ext.z / pts.len() as f32).cbrt();
    let mut cells: std::collections::HashMap<[i32; 3], u32> = std::collections::HashMap::new();
    for p in &pts {
        let c = ((*p - lo) / h).floor();
        *cells
            .entry([c.x as i32, c.y as i32, c.z as i32])
            .or_default() += 1;
    }
    let mut counts: Vec<u32> = cells.into_values().collect();
    counts.sort_unstable();
    let full = counts[(counts.len() * 3 / 4).min(counts.len() - 1)].max(1) as f32;
    Some((6.0 / std::f32::consts::PI * h * h * h / full).cbrt())
}

/// The fluid files of a folder render.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum FluidInput {
    /// `DIR/fluid_NNNN.ply`, matched to `diffuse_NNNN.ply` by number (`run`'s folders).
    #[default]
    Folder,
    /// A pattern with one `*` (`IN/frame_*.ply`), ordered by the number in the `*` part
    /// and matched to the diffuse frames in order (`enhance`'s inputs).
    Pattern(String),
    /// These files in this order, matched to the diffuse frames in order.
    Files(Vec<PathBuf>),
}

/// Options of [`render_folder`].
#[derive(Clone, Debug)]
pub struct FolderOptions {
    /// Where the fluid of each frame is.
    pub fluid: FluidInput,
    /// Image width and height.
    pub size: [u32; 2],
    /// Eye, target and vertical field of view (degrees); `None`: the three-quarter view.
    pub eye: Option<Vec3>,
    /// Point looked at.
    pub target: Option<Vec3>,
    /// Vertical field of view.
    pub fov: Option<f32>,
    /// Domain (min, max); `None`: derived.
    pub domain: Option<(Vec3, Vec3)>,
    /// d_p; `None`: derived.
    pub particle_diameter: Option<f32>,
    /// Solids at a time (seconds).
    pub solids: Vec<crate::scene::SolidTrack>,
    /// Look.
    pub look: Look,
    /// What to write (`fps` ≤ 0: derived).
    pub outputs: Outputs,
    /// Render only the frames whose number is a multiple of this (0 or 1: every frame).
    pub every: u32,
    /// The renderer (None: the CPU's).
    pub renderer: Option<RendererFactory>,
}

/// The summary of [`render_folder`].
#[derive(Clone, Debug, Default)]
pub struct FolderReport {
    /// Frames rendered.
    pub frames: usize,
    /// The domain and d_p used, and where they came from.
    pub domain: Option<Domain>,
    /// "options", "enhance.json" or "bounding box" / "estimated".
    pub domain_from: &'static str,
    /// Where d_p came from.
    pub diameter_from: &'static str,
    /// The movie written.
    pub movie: Option<PathBuf>,
    /// Mean pass timings.
    pub passes: PassTimings,
    /// Mean mesh time (ms).
    pub mesh_ms: f64,
    /// Which backend rendered (`"cpu"` or the adapter's name).
    pub backend: String,
}

pub use crate::folder::render_folder;
