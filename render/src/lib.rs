//! spindrift-render: see the result of a spindrift run.
//!
//! * [`Renderer`]: the CPU (rayon) reference renderer — screen-space fluid rendering (Van
//!   der Laan et al. 2009) with the narrow-range depth filter of Truong & Yuksel 2018
//!   ([`smooth`] says why), Fresnel reflection of a procedural sky, refraction with
//!   Beer–Lambert absorption, a specular highlight, and spray, foam and bubble sprites
//!   depth-tested against the liquid;
//! * [`mesh`]: a triangle mesh of the fluid surface per frame (splashsurf_lib), PLY with
//!   normals;
//! * [`pov`]: a POV-Ray scene per frame (the surface as `mesh2`, whitewater as spheres);
//! * [`movie`]: MP4 through `ffmpeg` when it is on PATH, else an animated GIF;
//! * [`sequence`]: all of it over a folder written by `spindrift run` or `enhance`.
//!
//! Library code never panics on data: bad input is a [`RenderError`].
#![warn(missing_docs)]

pub mod background;
pub mod camera;
pub mod config;
mod folder;
pub mod mesh;
pub mod movie;
pub mod optics;
pub mod ply;
pub mod pov;
pub mod raster;
pub mod renderer;
pub mod scene;
pub mod sequence;
pub mod shade;
pub mod smooth;
pub mod splat;
pub mod synthetic;
pub mod whitewater;

pub use camera::{Camera, View};
pub use config::RenderSection;
pub use renderer::{cpu_renderer, FrameRenderer, PassTimings, Renderer, RendererFactory};
pub use scene::{Class, DiffusePoint, Domain, Frame, Look, Solid, SolidTrack};

/// Everything that can go wrong.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A camera that cannot be used.
    #[error("camera: {0}")]
    Camera(String),
    /// A domain that cannot be used.
    #[error("domain: {0}")]
    Domain(String),
    /// A bad look setting.
    #[error("render setting: {0}")]
    Look(String),
    /// A malformed input file.
    #[error("{path}: {msg}")]
    Input {
        /// The file.
        path: String,
        /// What is wrong.
        msg: String,
    },
    /// Surface reconstruction failed.
    #[error("surface mesh: {0}")]
    Mesh(String),
    /// An I/O error on a path.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The render device (a GPU backend) failed or is missing.
    #[error("render device: {0}")]
    Device(String),
    /// Image encoding failed.
    #[error("{path}: {msg}")]
    Image {
        /// The file.
        path: String,
        /// What went wrong.
        msg: String,
    },
}

/// Writes a file through `f` under a temporary name in the same folder, then renames it
/// into place: a failure leaves no partial file.
pub fn write_atomic(
    path: &std::path::Path,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), RenderError> {
    let err = |source| RenderError::Io {
        path: path.display().to_string(),
        source,
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let res = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        f(&mut w)?;
        std::io::Write::flush(&mut w)?;
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(err)
}
