//! The library's one error type, [`Error`].
//!
//! Every message is one line. A variant that wraps another error (`Scene`, `Frame`,
//! `Context`, `Solid`, `Io`, `Ply`, `InFile`) displays only its own part and returns the
//! wrapped error from [`std::error::Error::source`]: print the whole chain
//! ([`Error::one_line`], or anyhow's `{:#}`) for the full line, such as
//! `scene dam-break: domain.cells[1] = 0: must be an integer from 1 to 4096`. The
//! `spindrift` command line prints exactly that line after `error: `.

use std::path::PathBuf;

/// Why a scene, a frame or a file was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A preset name that is not one of [`crate::scene::PRESETS`].
    #[error("no preset `{name}` (presets: {known})")]
    NoPreset {
        /// The name asked for.
        name: String,
        /// The presets, comma-separated.
        known: String,
    },
    /// A scene path (`*.toml` or with a `/`) that names no file.
    #[error("scene file {path} not found")]
    SceneNotFound {
        /// The path as given.
        path: String,
    },
    /// A scene file that is not valid TOML.
    #[error("{scene}: invalid TOML at line {line}: {message}")]
    Toml {
        /// The scene as given (path or preset name).
        scene: String,
        /// 1-based line of the error (0: unknown).
        line: usize,
        /// The parser's message, on one line.
        message: String,
    },
    /// An error in the scene `scene` (a path or a preset name).
    #[error("scene {scene}")]
    Scene {
        /// The scene as given.
        scene: String,
        /// What is wrong in it.
        #[source]
        source: Box<Error>,
    },
    /// A key the format does not have, or a value of the wrong type (`domain.cells[1]:
    /// invalid type: …`; without a key when the whole file is wrong).
    #[error("{}", match key { Some(k) => format!("{k}: {message}"), None => message.clone() })]
    Schema {
        /// The key's path, such as `domain.cells[1]`.
        key: Option<String>,
        /// The deserialiser's message, on one line.
        message: String,
    },
    /// A key whose value is refused: `KEY = VALUE: REASON`, or `KEY: REASON` when the
    /// reason says the value itself.
    #[error("{}", match value { Some(v) => format!("{key} = {v}: {reason}"), None => format!("{key}: {reason}") })]
    Key {
        /// The key, such as `domain.cells[1]`, `analysis.max_outer` or `--set max_outer`.
        key: String,
        /// The value as shown.
        value: Option<String>,
        /// What is wrong, and the rule.
        reason: String,
    },
    /// A key that breaks a rule stated as a sentence: `output.ply_every must be at least
    /// 1`.
    #[error("{key} must {rule}")]
    KeyMust {
        /// The key.
        key: String,
        /// The rule (`be finite`, `be at least 1`).
        rule: String,
    },
    /// Two keys out of order: `fluid[0].max[1] = 0.1 must exceed fluid[0].min[1] = 0.2`.
    #[error("{key} = {value} must {relation} {other} = {other_value}")]
    KeyOrder {
        /// The key that is out of order.
        key: String,
        /// Its value.
        value: String,
        /// `exceed`, `not precede`.
        relation: &'static str,
        /// The key it is compared with.
        other: String,
        /// That key's value.
        other_value: String,
    },
    /// A box corner outside the domain: `column.max[0] = 5 is outside the domain (0 ..=
    /// 1.5)`.
    #[error("{key} = {value} is outside the domain (0 ..= {size})")]
    OutsideDomain {
        /// The corner's coordinate, such as `fluid[0].max[1]`.
        key: String,
        /// Its value.
        value: f64,
        /// The domain's size on that axis.
        size: f64,
    },
    /// A command-line value refused: `--fps 0: must be positive and at most 1e6`.
    #[error("{arg} {value}: {reason}")]
    Arg {
        /// The option, such as `--fps`.
        arg: String,
        /// The value as shown.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// Settings that contradict each other (`render.enabled = true needs output.ply =
    /// true: …`).
    #[error("{0}")]
    Conflict(String),
    /// A `--set` override that is not `section.key=VALUE`.
    #[error("--set expects section.key=VALUE, got `{0}`")]
    SetSyntax(String),
    /// A `--set` override whose key path does not fit the table.
    #[error("--set {path}: {reason}")]
    SetPath {
        /// The key path.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A `[render]` section the renderer refuses.
    #[error("render: {0}")]
    Render(spindrift_render::RenderError),
    /// The FLIP solver's error (its configuration, seeding or a frame's step).
    #[error(transparent)]
    Flip(#[from] spindrift_cpu::flip::FlipError),
    /// A solid the solver refuses.
    #[error("solid")]
    Solid(#[source] spindrift_cpu::flip::FlipError),
    /// A core error (a parameter out of range, a buffer of the wrong size).
    #[error(transparent)]
    Core(#[from] spindrift_core::CoreError),
    /// The CPU backend's error (the diffuse system).
    #[error(transparent)]
    Cpu(#[from] spindrift_cpu::CpuError),
    /// An analysis backend's error (`AnalysisBackend::Error`: the CPU's or the GPU's).
    #[error(transparent)]
    Backend(Box<dyn std::error::Error + Send + Sync + 'static>),
    /// An error in a part of the scene or the pipeline: `analysis`, `diffuse`,
    /// `diffuse (wgpu)`, `capture`, `capture.pixel_size`.
    #[error("{part}")]
    Context {
        /// The part.
        part: String,
        /// What went wrong there.
        #[source]
        source: Box<Error>,
    },
    /// An error in frame `frame` (0-based).
    #[error("frame {frame}")]
    Frame {
        /// The frame.
        frame: u32,
        /// What went wrong.
        #[source]
        source: Box<Error>,
    },
    /// A limit of the tool (README, "Bad input") that the scene or the input exceeds:
    /// substeps per frame, iteration counts.
    #[error("{what}: {reason}")]
    Limit {
        /// What sets the count (`time`, `diffuse`).
        what: String,
        /// The count, its inputs and the limit.
        reason: String,
    },
    /// More memory than the budget ([`crate::limits::memory_budget`]).
    #[error("{what}: needs about {} of memory, more than the {} available ({from}); use a coarser grid or image, or set --max-memory", crate::limits::human(*need), crate::limits::human(*have as f64))]
    Memory {
        /// The input that sets the size.
        what: String,
        /// Bytes needed (estimated).
        need: f64,
        /// Bytes of the budget.
        have: u64,
        /// Where the budget comes from (`--max-memory`, `free memory`, …).
        from: &'static str,
    },
    /// A pixel value of magnitude ≥ [`crate::limits::MAX_VALUE`].
    #[error("{}: value {value} at row {row}, column {column}: a finite value must be below {:e} in magnitude (NaN or ±inf mark a pixel without fluid)", path.display(), crate::limits::MAX_VALUE)]
    Value {
        /// The file.
        path: PathBuf,
        /// The value as shown.
        value: String,
        /// Its row.
        row: usize,
        /// Its column.
        column: usize,
    },
    /// A file that could not be read, created or moved.
    #[error("{action} {}", path.display())]
    Io {
        /// `cannot read`, `cannot read scene file`, `cannot create a temporary file in`,
        /// `cannot move output into`.
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// Writing a file failed (an atomic write's content: I/O, encoding); displayed as
    /// the cause alone.
    #[error(transparent)]
    Write(WriteError),
    /// A `.npy` file refused ([`crate::npy`]).
    #[error("{}: {error}", path.display())]
    Npy {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        error: crate::npy::NpyError,
    },
    /// A PLY file refused ([`crate::ply::PlyError`]).
    #[error("{}", path.display())]
    Ply {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: crate::ply::PlyError,
    },
    /// A particle file with an extension other than `.ply` or `.npy`.
    #[error("{}: unknown particle format (expected .ply or .npy)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// A particle array of a shape other than N×3 or N×6.
    #[error("a particle array must have shape N×3 or N×6, this one is {shape:?}")]
    ParticleShape {
        /// The array's shape.
        shape: Vec<usize>,
    },
    /// A `--particles` pattern that is not a glob ([`crate::enhance::particle_files`]).
    #[error("bad --particles pattern `{pattern}`")]
    Pattern {
        /// The pattern as given.
        pattern: String,
        /// The glob parser's error.
        #[source]
        source: glob::PatternError,
    },
    /// A `--particles` pattern that matches no file.
    #[error("no particle files match `{pattern}`")]
    NoFiles {
        /// The pattern as given.
        pattern: String,
    },
    /// A particle file refused by `enhance` (a non-finite value, a duplicate id, a frame
    /// without velocities that cannot be matched to a neighbour).
    #[error("{}: {reason}", path.display())]
    Particles {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A particle sequence without a single particle and no domain given.
    #[error("no frame has any particle: give the domain with --domain")]
    NoParticles,
    /// An error in the input file `path`.
    #[error("{}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: Box<Error>,
    },
    /// An array whose data does not fill its shape.
    #[error(transparent)]
    Shape(#[from] ndarray::ShapeError),
    /// `stats.jsonl` could not be encoded.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A call out of order (`use_gpu_diffuse` after the first frame).
    #[error("{0}")]
    Usage(String),
    /// The process is being stopped ([`crate::io::WriteTracker`]): nothing more is written.
    #[error("interrupted")]
    Interrupted,
}

impl Error {
    /// The error and its causes on one line, joined by `: ` (what `spindrift` prints
    /// after `error: `).
    pub fn one_line(&self) -> String {
        let mut s = self.to_string();
        let mut cur = std::error::Error::source(self);
        while let Some(c) = cur {
            s.push_str(": ");
            s.push_str(&c.to_string());
            cur = c.source();
        }
        s
    }

    /// `KEY: REASON`.
    pub(crate) fn key(key: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        Error::Key {
            key: key.into(),
            value: None,
            reason: reason.to_string(),
        }
    }

    /// `KEY = VALUE: REASON`.
    pub(crate) fn key_value(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Error::Key {
            key: key.into(),
            value: Some(value.to_string()),
            reason: reason.into(),
        }
    }

    /// `KEY must RULE`.
    pub(crate) fn must(key: impl Into<String>, rule: impl Into<String>) -> Self {
        Error::KeyMust {
            key: key.into(),
            rule: rule.into(),
        }
    }

    /// `PART: <self>`.
    pub(crate) fn within(self, part: impl Into<String>) -> Self {
        Error::Context {
            part: part.into(),
            source: Box::new(self),
        }
    }

    /// `frame FRAME: <self>`.
    pub(crate) fn in_frame(self, frame: u32) -> Self {
        Error::Frame {
            frame,
            source: Box::new(self),
        }
    }

    /// An analysis backend's error.
    pub(crate) fn backend<E: std::error::Error + Send + Sync + 'static>(e: E) -> Self {
        Error::Backend(Box::new(e))
    }
}

#[cfg(feature = "wgpu")]
impl From<spindrift_wgpu::WgpuError> for Error {
    fn from(e: spindrift_wgpu::WgpuError) -> Self {
        Error::backend(e)
    }
}

/// The content of an atomic write failed: the file it was for and the cause (an
/// [`std::io::Error`], an image or JSON encoder's error, …). Displays as the cause alone;
/// [`std::error::Error::source`] is the cause's source.
#[derive(Debug)]
pub struct WriteError {
    /// The file being written.
    pub path: PathBuf,
    /// The cause.
    pub cause: Box<dyn std::error::Error + Send + Sync + 'static>,
}

impl std::fmt::Display for WriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.cause.fmt(f)
    }
}

impl std::error::Error for WriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.cause.source()
    }
}

/// `Result<T, spindrift_pipeline::Error>`.
pub type Result<T, E = Error> = std::result::Result<T, E>;
