//! File formats of the tool: `.npy` in and out, heat-map PNGs, and atomic writes (write to
//! an unpredictable temporary name in the same folder, then rename, so a failure leaves no
//! partial file).

use anyhow::{anyhow, Result};
use ndarray::{ArrayD, IxDyn};
use ndarray_npy::WriteNpyExt;
use std::fs::File;
use std::path::Path;

/// A 2-D or 3-D array read from `.npy`, with its original element type.
#[derive(Debug)]
pub enum NpyArray {
    /// float32 data.
    F32(ArrayD<f32>),
    /// float64 data.
    F64(ArrayD<f64>),
}

impl NpyArray {
    /// The shape.
    pub fn shape(&self) -> &[usize] {
        match self {
            NpyArray::F32(a) => a.shape(),
            NpyArray::F64(a) => a.shape(),
        }
    }
    /// The data as float32, row-major.
    pub fn to_f32(&self) -> Vec<f32> {
        match self {
            NpyArray::F32(a) => a.iter().copied().collect(),
            NpyArray::F64(a) => a.iter().map(|&v| v as f32).collect(),
        }
    }
}

/// Reads a float32 or float64 `.npy` file (any other dtype, a malformed header or a
/// header whose shape the file does not hold is a one-line error naming the file;
/// [`crate::npy`]).
pub fn read_npy(path: &Path) -> Result<NpyArray> {
    crate::npy::read(path).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// Writes via `f` to a new file of an unpredictable name in `path`'s folder (created
/// with O_EXCL, so a planted file or symlink is never written through), then renames it
/// to `path` (which replaces a symlink there rather than following it). On failure the
/// temporary file is removed; so is it when the process is interrupted
/// ([`crate::outdir`]).
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut File) -> Result<()>) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (mut tmp, _guard) = crate::outdir::temp_file_in(dir, &format!(".{name}.tmp-"))?;
    f(tmp.as_file_mut())?;
    tmp.as_file().sync_all().ok();
    crate::outdir::publish(
        || {
            tmp.persist(path)
                .map(|_| ())
                .map_err(|e| anyhow!("cannot move output into {}: {}", path.display(), e.error))
        },
        path,
    )
}

/// Writes a float32 array of the given shape as `.npy`.
pub fn write_npy_f32(path: &Path, shape: &[usize], data: Vec<f32>) -> Result<()> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)?;
    write_atomic(path, |f| Ok(a.write_npy(f)?))
}

/// Writes a float64 array of the given shape as `.npy`.
pub fn write_npy_f64(path: &Path, shape: &[usize], data: Vec<f64>) -> Result<()> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)?;
    write_atomic(path, |f| Ok(a.write_npy(f)?))
}

/// A heat map of `values` (w×h, row-major) with the perceptual "viridis" map from `lo`
/// to `hi`; pixels where `mask` is false are drawn dark grey.
pub fn heat_map_png(
    path: &Path,
    w: usize,
    h: usize,
    values: &[f32],
    mask: &dyn Fn(usize) -> bool,
    lo: f32,
    hi: f32,
) -> Result<()> {
    let mut img = image::RgbImage::new(w as u32, h as u32);
    let span = if hi > lo { hi - lo } else { 1.0 };
    for (i, px) in img.pixels_mut().enumerate() {
        if !mask(i) || !values[i].is_finite() {
            *px = image::Rgb([40, 40, 40]);
            continue;
        }
        let t = ((values[i] - lo) / span).clamp(0.0, 1.0) as f64;
        let c = colorous::VIRIDIS.eval_continuous(t);
        *px = image::Rgb([c.r, c.g, c.b]);
    }
    write_atomic(path, |f| {
        let mut w = std::io::BufWriter::new(f);
        img.write_to(&mut w, image::ImageFormat::Png)?;
        Ok(())
    })
}

/// The range of the finite, masked values (for heat-map scaling); (0, 1) when empty.
pub fn finite_range(values: &[f32], mask: &dyn Fn(usize) -> bool) -> (f32, f32) {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for (i, &v) in values.iter().enumerate() {
        if mask(i) && v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}
