//! The `[render]` section of a scene file: `run` renders each frame it writes when
//! `enabled = true`; `spindrift render --scene` takes the camera from it too.
//!
//! Keys: `enabled` \[false\], `eye`, `target` (\[x, y, z\]; default: the three-quarter view of
//! the domain), `fov` (degrees) \[40\], `width` \[1280\], `height` \[720\], `mesh` \[false\],
//! `pov` \[false\], `movie` (`auto`, `mp4`, `gif`, `none`) \[auto\], `every` (render every
//! n-th frame) \[1\], and `[render.look]` with the keys of [`Look`].

use crate::camera::Camera;
use crate::movie::MovieFormat;
use crate::scene::Look;
use crate::RenderError;
use glam::Vec3;
use serde::Deserialize;

/// `[render]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    /// Render while running.
    pub enabled: bool,
    /// Eye position.
    pub eye: Option<[f32; 3]>,
    /// Point looked at.
    pub target: Option<[f32; 3]>,
    /// Vertical field of view (degrees).
    pub fov: Option<f32>,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Write surface meshes.
    pub mesh: bool,
    /// Write POV-Ray scenes.
    pub pov: bool,
    /// `auto`, `mp4`, `gif` or `none`.
    pub movie: String,
    /// Render every n-th frame.
    pub every: u32,
    /// The look.
    pub look: Look,
}

impl Default for RenderSection {
    fn default() -> Self {
        Self {
            enabled: false,
            eye: None,
            target: None,
            fov: None,
            width: 1280,
            height: 720,
            mesh: false,
            pov: false,
            movie: "auto".into(),
            every: 1,
            look: Look::default(),
        }
    }
}

/// Parses `auto`, `mp4`, `gif` or `none`.
pub fn movie_format(s: &str) -> Result<MovieFormat, RenderError> {
    Ok(match s {
        "auto" => MovieFormat::Auto,
        "mp4" => MovieFormat::Mp4,
        "gif" => MovieFormat::Gif,
        "none" => MovieFormat::None,
        _ => {
            return Err(RenderError::Look(format!(
                "movie = `{s}`: must be auto, mp4, gif or none"
            )))
        }
    })
}

impl RenderSection {
    /// The camera for a domain `[min, max]`: the three-quarter view with the section's
    /// overrides (checked).
    pub fn camera(&self, min: Vec3, max: Vec3) -> Result<Camera, RenderError> {
        let mut c = Camera::three_quarter(min, max, self.width, self.height);
        if let Some(e) = self.eye {
            c.eye = Vec3::from_array(e);
        }
        if let Some(t) = self.target {
            c.target = Vec3::from_array(t);
        }
        if let Some(f) = self.fov {
            c.fov_deg = f;
        }
        c.view()?;
        Ok(c)
    }

    /// Checks every key.
    pub fn validate(&self) -> Result<(), RenderError> {
        movie_format(&self.movie)?;
        self.look.validate()?;
        if self.every == 0 {
            return Err(RenderError::Look("every must be at least 1".into()));
        }
        self.camera(Vec3::ZERO, Vec3::ONE).map(|_| ())
    }
}
