//! `spindrift render DIR`: shaded frames (and meshes, POV-Ray scenes, a movie) of a folder
//! written by `run` or `enhance`, and the `[render]` hook of `run`. Argument parsing only:
//! the work is `spindrift_render` (a library an engine can call without files).

use crate::backend::BackendChoice;
use anyhow::{anyhow, Result};
use glam::Vec3;
use spindrift_cpu::flip::Solid as FlipSolid;
use spindrift_pipeline::scene::{self, Scene};
use spindrift_render::config::movie_format;
use spindrift_render::mesh::MeshParams;
use spindrift_render::sequence::{render_folder, FluidInput, FolderOptions, Outputs};
use spindrift_render::{Solid, SolidTrack};
use std::path::{Path, PathBuf};

/// Arguments of `spindrift render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Folder with `fluid_NNNN.ply` and/or `diffuse_NNNN.ply` (run's or enhance's output).
    pub dir: PathBuf,
    /// Output folder [DIR].
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Image width.
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height.
    #[arg(long)]
    pub height: Option<u32>,
    /// Eye position `x,y,z` [three-quarter view of the domain].
    #[arg(long, value_parser = vec3)]
    pub eye: Option<Vec3>,
    /// Point looked at `x,y,z`.
    #[arg(long, value_parser = vec3)]
    pub target: Option<Vec3>,
    /// Vertical field of view (degrees) [40].
    #[arg(long)]
    pub fov: Option<f32>,
    /// The scene (TOML or preset) the folder was run with: domain, d_p, solids, [render].
    #[arg(long)]
    pub scene: Option<String>,
    /// Fluid files, a pattern with one `*` (for enhance's outputs: its input particles).
    #[arg(long)]
    pub fluid: Option<String>,
    /// Domain `xmin,ymin,zmin,xmax,ymax,zmax` [scene, enhance.json or bounding box].
    #[arg(long, value_parser = domain6)]
    pub domain: Option<[f32; 6]>,
    /// Particle diameter d_p [scene, enhance.json or estimated].
    #[arg(long)]
    pub particle_diameter: Option<f32>,
    /// Also write `surface_NNNN.ply` (splashsurf_lib).
    #[arg(long)]
    pub mesh: bool,
    /// Also write `scene_NNNN.pov` (POV-Ray 3.7).
    #[arg(long)]
    pub pov: bool,
    /// Movie: auto (MP4 with ffmpeg, else GIF), mp4, gif, none.
    #[arg(long, default_value = "auto")]
    pub movie: String,
    /// Renderer: cpu (rayon, the reference) or wgpu (the raster pipeline; needs the `wgpu`
    /// feature and a Vulkan adapter).
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
    /// Frames per second of the movie [stats.jsonl or 30].
    #[arg(long)]
    pub fps: Option<f64>,
}

fn vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(*x, *y, *z)),
        _ => Err(format!("`{s}`: expected three finite numbers x,y,z")),
    }
}

fn domain6(s: &str) -> Result<[f32; 6], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}"))?;
    v.try_into()
        .map_err(|_| format!("`{s}`: expected six numbers"))
}

/// The renderer of `backend` (an error when this build has no wgpu).
pub fn renderer_for(backend: BackendChoice) -> Result<spindrift_render::RendererFactory> {
    match backend {
        BackendChoice::Cpu => Ok(spindrift_render::cpu_renderer),
        #[cfg(feature = "wgpu")]
        BackendChoice::Wgpu => Ok(spindrift_render_wgpu::gpu_renderer),
        #[cfg(not(feature = "wgpu"))]
        BackendChoice::Wgpu => Err(crate::backend::wgpu_unavailable()),
    }
}

/// One line for a library error (its Display already names the cause; anyhow's chain would
/// print the cause twice).
fn one_line(e: spindrift_render::RenderError) -> anyhow::Error {
    anyhow!("{e}")
}

/// The scene's solids for the renderer.
pub(crate) fn solids(s: &Scene) -> Vec<SolidTrack> {
    s.solids
        .iter()
        .map(|so| match so {
            FlipSolid::Box { min, max } => SolidTrack::fixed(Solid::Box {
                min: Vec3::from_array(*min),
                max: Vec3::from_array(*max),
            }),
            FlipSolid::Sphere(m) => SolidTrack {
                solid: Solid::Sphere {
                    center: Vec3::from_array(m.centre),
                    radius: m.radius,
                },
                amplitude: Vec3::from_array(m.amplitude),
                period: m.period,
                phase: m.phase,
            },
            FlipSolid::Terrain(hf) => {
                let rows = hf
                    .heights
                    .chunks(hf.nx.max(1) as usize)
                    .map(<[f32]>::to_vec)
                    .collect();
                SolidTrack::fixed(Solid::Terrain { heights: rows })
            }
        })
        .collect()
}

/// `spindrift render`.
pub fn main(a: RenderArgs) -> Result<()> {
    let movie = movie_format(&a.movie).map_err(one_line)?;
    let sc = a
        .scene
        .as_deref()
        .map(|s| scene::load(s, &[]))
        .transpose()?;
    let sec = sc.as_ref().map(|s| s.render.clone()).unwrap_or_default();
    let mut opts = FolderOptions {
        fluid: a
            .fluid
            .clone()
            .map_or(FluidInput::Folder, FluidInput::Pattern),
        size: [a.width.unwrap_or(sec.width), a.height.unwrap_or(sec.height)],
        eye: a.eye.or(sec.eye.map(Vec3::from_array)),
        target: a.target.or(sec.target.map(Vec3::from_array)),
        fov: a.fov.or(sec.fov),
        domain: a
            .domain
            .map(|d| (Vec3::new(d[0], d[1], d[2]), Vec3::new(d[3], d[4], d[5]))),
        particle_diameter: a.particle_diameter,
        solids: Vec::new(),
        look: sec.look.clone(),
        outputs: Outputs {
            dir: a.output.clone().unwrap_or_else(|| a.dir.clone()),
            mesh: a.mesh,
            pov: a.pov,
            movie,
            fps: a.fps.unwrap_or(0.0),
            mesh_params: MeshParams::default(),
        },
        every: 1,
        renderer: Some(renderer_for(a.backend)?),
    };
    if let Some(s) = &sc {
        opts.domain = opts
            .domain
            .or(Some((Vec3::ZERO, Vec3::from_array(s.flip.grid.size()))));
        opts.particle_diameter = opts.particle_diameter.or(Some(s.particle_diameter));
        opts.solids = solids(s);
        if opts.outputs.fps <= 0.0 {
            opts.outputs.fps = s.fps;
        }
    }
    let rep = render_folder(&a.dir, &opts).map_err(one_line)?;
    if let Some(d) = rep.domain {
        println!(
            "domain {:?}..{:?} ({}), d_p {:.5} ({})",
            d.min.to_array(),
            d.max.to_array(),
            rep.domain_from,
            d.particle_diameter,
            rep.diameter_from
        );
    }
    let p = &rep.passes;
    println!(
        "{} frames rendered by {} into {} (render_NNNN.png{}{}): mean {:.1} ms/frame ({}){}",
        rep.frames,
        rep.backend,
        opts.outputs.dir.display(),
        if a.mesh { ", surface_NNNN.ply" } else { "" },
        if a.pov { ", scene_NNNN.pov" } else { "" },
        p.total(),
        p.split(1),
        if a.mesh || a.pov {
            format!(", mesh {:.1} ms/frame", rep.mesh_ms)
        } else {
            String::new()
        }
    );
    match rep.movie {
        Some(m) => println!("movie: {}", m.display()),
        None => println!("movie: none"),
    }
    Ok(())
}

/// The `[render]` step of `run`: with `[render] enabled`, `run` renders the frames it wrote
/// once the simulation is over and its memory is freed (so the run's peak memory is the
/// larger of the two, not their sum), from the fluid and diffuse PLY files of the output
/// folder — the same images `spindrift render DIR --scene …` makes of that folder.
pub struct RunRender {
    opts: FolderOptions,
}

/// What a render needs that the particle files do not record.
pub struct Placement {
    /// The tank (min, max).
    pub domain: (Vec3, Vec3),
    /// d_p.
    pub particle_diameter: f32,
    /// Frames per second of the movie.
    pub fps: f64,
    /// The solids over time.
    pub solids: Vec<SolidTrack>,
}

impl RunRender {
    /// `None` unless the scene's `[render]` is enabled.
    pub fn new(s: &Scene, out: &Path, backend: BackendChoice) -> Result<Option<RunRender>> {
        let max = Vec3::from_array(s.flip.grid.size());
        let place = Placement {
            domain: (Vec3::ZERO, max),
            particle_diameter: s.particle_diameter,
            fps: s.fps,
            solids: solids(s),
        };
        RunRender::with(&s.render, place, out, FluidInput::Folder, backend)
    }

    /// `None` unless `sec` is enabled: renders `out`'s diffuse frames over `fluid`.
    pub fn with(
        sec: &spindrift_render::RenderSection,
        place: Placement,
        out: &Path,
        fluid: FluidInput,
        backend: BackendChoice,
    ) -> Result<Option<RunRender>> {
        if !sec.enabled {
            return Ok(None);
        }
        let renderer = renderer_for(backend)?;
        let (min, max) = place.domain;
        sec.camera(min, max).map_err(one_line)?;
        let opts = FolderOptions {
            fluid,
            size: [sec.width, sec.height],
            eye: sec.eye.map(Vec3::from_array),
            target: sec.target.map(Vec3::from_array),
            fov: sec.fov,
            domain: Some(place.domain),
            particle_diameter: Some(place.particle_diameter),
            solids: place.solids,
            look: sec.look.clone(),
            outputs: Outputs {
                dir: out.to_path_buf(),
                mesh: sec.mesh,
                pov: sec.pov,
                movie: movie_format(&sec.movie).map_err(one_line)?,
                fps: place.fps,
                mesh_params: MeshParams::default(),
            },
            every: sec.every,
            renderer: Some(renderer),
        };
        Ok(Some(RunRender { opts }))
    }

    /// Renders the frames written into the output folder and the movie; returns the line
    /// that says what was written.
    pub fn render(self) -> Result<String> {
        let t = std::time::Instant::now();
        let rep = render_folder(&self.opts.outputs.dir, &self.opts).map_err(one_line)?;
        let p = &rep.passes;
        Ok(format!(
            "rendered {} frames ({}) at {}×{} in {:.1} s ({:.0} ms/frame: {}); movie: {}",
            rep.frames,
            rep.backend,
            self.opts.size[0],
            self.opts.size[1],
            t.elapsed().as_secs_f64(),
            p.total(),
            p.split(0),
            rep.movie
                .as_deref()
                .and_then(Path::file_name)
                .map_or("none".into(), |m| m.to_string_lossy().into_owned())
        ))
    }
}
