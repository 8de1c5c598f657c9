//! The movie of a rendered sequence: MP4 (H.264) through `ffmpeg` when it is on PATH,
//! otherwise an animated GIF written by the `image` crate (frames scaled to at most 480
//! pixels wide, looping). Written under a temporary name and renamed into place.

use crate::RenderError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Which movie to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MovieFormat {
    /// MP4 if `ffmpeg` runs, else GIF.
    Auto,
    /// MP4 (an error without ffmpeg).
    Mp4,
    /// Animated GIF.
    Gif,
    /// No movie.
    None,
}

/// Whether `ffmpeg` can be started.
pub fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RenderError + '_ {
    move |source| RenderError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Writes the movie of the PNG `frames` (in order) at `fps` into `dir` as `movie.mp4` or
/// `movie.gif`; returns the path written (`None` for [`MovieFormat::None`] or no frames).
pub fn write_movie(
    dir: &Path,
    frames: &[PathBuf],
    fps: f64,
    format: MovieFormat,
) -> Result<Option<PathBuf>, RenderError> {
    if frames.is_empty() || format == MovieFormat::None {
        return Ok(None);
    }
    let fps = if fps.is_finite() && fps > 0.0 {
        fps
    } else {
        30.0
    };
    let mp4 = match format {
        MovieFormat::Mp4 => true,
        MovieFormat::Auto => ffmpeg_available(),
        _ => false,
    };
    if mp4 {
        let out = dir.join("movie.mp4");
        let tmp = dir.join(".movie.tmp.mp4");
        let mut child = Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "image2pipe",
                "-c:v",
                "png",
                "-framerate",
            ])
            .arg(format!("{fps}"))
            .args([
                "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "20",
            ])
            .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-f", "mp4"])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(io_err(&out))?;
        let mut feed = || -> Result<(), RenderError> {
            let stdin = child.stdin.as_mut().ok_or_else(|| RenderError::Image {
                path: out.display().to_string(),
                msg: "ffmpeg has no stdin".into(),
            })?;
            for f in frames {
                let bytes = std::fs::read(f).map_err(io_err(f))?;
                stdin.write_all(&bytes).map_err(io_err(&out))?;
            }
            Ok(())
        };
        let fed = feed();
        drop(child.stdin.take());
        let res = child.wait_with_output().map_err(io_err(&out))?;
        fed?;
        if !res.status.success() {
            let _ = std::fs::remove_file(&tmp);
            return Err(RenderError::Image {
                path: out.display().to_string(),
                msg: format!(
                    "ffmpeg failed: {}",
                    String::from_utf8_lossy(&res.stderr).trim()
                ),
            });
        }
        std::fs::rename(&tmp, &out).map_err(io_err(&out))?;
        return Ok(Some(out));
    }
    let out = dir.join("movie.gif");
    let tmp = dir.join(".movie.tmp.gif");
    write_gif(&tmp, frames, fps).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    std::fs::rename(&tmp, &out).map_err(io_err(&out))?;
    Ok(Some(out))
}

fn write_gif(path: &Path, frames: &[PathBuf], fps: f64) -> Result<(), RenderError> {
    use image::codecs::gif::{GifEncoder, Repeat};
    use image::{Delay, Frame};
    let img_err = |msg: String| RenderError::Image {
        path: path.display().to_string(),
        msg,
    };
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 20);
    enc.set_repeat(Repeat::Infinite)
        .map_err(|e| img_err(e.to_string()))?;
    let delay = Delay::from_numer_denom_ms((1000.0 / fps).round().max(10.0) as u32, 1);
    for f in frames {
        let img = image::open(f)
            .map_err(|e| RenderError::Image {
                path: f.display().to_string(),
                msg: e.to_string(),
            })?
            .to_rgba8();
        let img = if img.width() > 480 {
            let h = (img.height() as u64 * 480 / img.width() as u64).max(1) as u32;
            image::imageops::resize(&img, 480, h, image::imageops::FilterType::Triangle)
        } else {
            img
        };
        enc.encode_frame(Frame::from_parts(img, 0, 0, delay))
            .map_err(|e| img_err(e.to_string()))?;
    }
    Ok(())
}
