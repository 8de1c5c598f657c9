//! `.npy` in and out, `stats.jsonl`, and atomic writes (write to an unpredictable
//! temporary name in the same folder, then rename, so a failure leaves no partial file).
//!
//! An application that removes partial outputs when it is stopped (the `spindrift` binary
//! does, on SIGINT, SIGTERM and SIGHUP) installs a [`WriteTracker`]: every temporary file
//! and every published file of [`write_atomic`] goes through it. Without one the writes are
//! atomic all the same.

use crate::Error;
use ndarray::{ArrayD, IxDyn};
use ndarray_npy::WriteNpyExt;
use serde::Serialize;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// What the content closure of [`write_atomic`] may fail with: any error (I/O, an
/// encoder's), kept as the cause of [`Error::Write`].
pub type WriteResult = Result<(), Box<dyn std::error::Error + Send + Sync + 'static>>;

/// Observes the atomic writes of this library (see the module docs). Both methods run the
/// given closure under the tracker's lock, so that a clean-up running in between either
/// sees the path recorded or stops the operation (returning [`Error::Interrupted`]).
pub trait WriteTracker: Send + Sync {
    /// Runs `create`, which makes a temporary file or folder and returns its path, and
    /// records that path (for removal on an interrupt) until [`WriteTracker::temp_done`].
    fn create_temp(&self, create: &mut dyn FnMut() -> Result<PathBuf, Error>) -> Result<(), Error>;
    /// The temporary at `path` is gone (moved into place or removed).
    fn temp_done(&self, path: &Path);
    /// Runs `move_into_place` (the rename of a finished file to `to`) and records `to` as
    /// written.
    fn publish(
        &self,
        to: &Path,
        move_into_place: &mut dyn FnMut() -> Result<(), Error>,
    ) -> Result<(), Error>;
}

static TRACKER: OnceLock<&'static dyn WriteTracker> = OnceLock::new();

/// Installs the process's [`WriteTracker`] (the first call wins; returns whether this one
/// did).
pub fn set_write_tracker(t: &'static dyn WriteTracker) -> bool {
    TRACKER.set(t).is_ok()
}

fn tracker() -> Option<&'static dyn WriteTracker> {
    TRACKER.get().copied()
}

/// A temporary's record in the [`WriteTracker`], dropped when the temporary is gone.
struct TempRecord(PathBuf);

impl Drop for TempRecord {
    fn drop(&mut self) {
        if let Some(t) = tracker() {
            t.temp_done(&self.0);
        }
    }
}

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
pub fn read_npy(path: &Path) -> Result<NpyArray, Error> {
    crate::npy::read(path).map_err(|error| Error::Npy {
        path: path.to_path_buf(),
        error,
    })
}

/// Writes via `f` to a new file of an unpredictable name in `path`'s folder (created
/// with O_EXCL, so a planted file or symlink is never written through), then renames it
/// to `path` (which replaces a symlink there rather than following it). On failure the
/// temporary file is removed; so is it when the process is interrupted and a
/// [`WriteTracker`] cleans up.
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut File) -> WriteResult) -> Result<(), Error> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (mut tmp, _record) = temp_file_in(dir, &format!(".{name}.tmp-"))?;
    f(tmp.as_file_mut()).map_err(|cause| {
        Error::Write(crate::error::WriteError {
            path: path.to_path_buf(),
            cause,
        })
    })?;
    tmp.as_file().sync_all().ok();
    let mut tmp = Some(tmp);
    let mut move_into_place = || -> Result<(), Error> {
        let Some(t) = tmp.take() else {
            return Ok(());
        };
        t.persist(path).map(|_| ()).map_err(|e| Error::Io {
            action: "cannot move output into",
            path: path.to_path_buf(),
            source: e.error,
        })
    };
    match tracker() {
        Some(t) => t.publish(path, &mut move_into_place),
        None => move_into_place(),
    }
}

/// Creates a temporary file of an unpredictable name in `dir` (O_EXCL, never through a
/// symlink), recorded by the [`WriteTracker`] while the record lives.
fn temp_file_in(dir: &Path, prefix: &str) -> Result<(tempfile::NamedTempFile, TempRecord), Error> {
    let mut made = None;
    let mut create = || -> Result<PathBuf, Error> {
        let t = tempfile::Builder::new()
            .prefix(prefix)
            .tempfile_in(dir)
            .map_err(|e| Error::Io {
                action: "cannot create a temporary file in",
                path: dir.to_path_buf(),
                source: e,
            })?;
        let p = t.path().to_path_buf();
        made = Some(t);
        Ok(p)
    };
    match tracker() {
        Some(t) => t.create_temp(&mut create)?,
        None => {
            create()?;
        }
    }
    let t = made.ok_or(Error::Interrupted)?;
    let record = TempRecord(t.path().to_path_buf());
    Ok((t, record))
}

/// Writes a float32 array of the given shape as `.npy`.
pub fn write_npy_f32(path: &Path, shape: &[usize], data: Vec<f32>) -> Result<(), Error> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)?;
    write_atomic(path, |f| Ok(a.write_npy(f)?))
}

/// Writes a float64 array of the given shape as `.npy`.
pub fn write_npy_f64(path: &Path, shape: &[usize], data: Vec<f64>) -> Result<(), Error> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)?;
    write_atomic(path, |f| Ok(a.write_npy(f)?))
}

/// `stats.jsonl`: one JSON object per frame, the whole file rewritten atomically after
/// each frame (a reader never sees a half line).
pub struct StatsLog {
    path: PathBuf,
    buf: Vec<u8>,
}

impl StatsLog {
    /// A log written to `dir/stats.jsonl`.
    pub fn new(dir: &Path) -> Self {
        Self {
            path: dir.join("stats.jsonl"),
            buf: Vec::new(),
        }
    }

    /// Appends one line and rewrites the file.
    pub fn push<T: Serialize>(&mut self, line: &T) -> Result<(), Error> {
        serde_json::to_writer(&mut self.buf, line)?;
        self.buf.push(b'\n');
        let buf = &self.buf;
        write_atomic(&self.path, |file| Ok(file.write_all(buf)?))
    }
}
