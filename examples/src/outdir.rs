//! Output folders of `analyze`, `run` and `enhance`: what a command leaves when it does
//! not finish.
//!
//! * An existing folder that is not empty is refused, unless `--force`: then the files
//!   named as spindrift's outputs ([`is_spindrift_output`]: `fluid_*.ply`, `diffuse_*.ply`,
//!   `preview_*.png`, heat maps, `y_*.npy`, `stats.jsonl`, `analysis.jsonl`,
//!   `enhance.json`, and the temporaries and staging folders of an interrupted run) are
//!   deleted before anything is written — so no stale frame of a longer earlier run
//!   remains — and every other file is left alone.
//! * While the command runs the folder holds the marker [`INCOMPLETE`]; every file written
//!   into it is recorded. When the command fails, or is stopped by SIGINT, SIGTERM or
//!   SIGHUP ([`install_signal_cleanup`]), the recorded files, the marker and the
//!   temporaries are removed, and the folder too when the command created it. Only a
//!   SIGKILL (or a power cut) can leave output behind, and then the marker says the folder
//!   is incomplete.

use anyhow::{anyhow, bail, Context, Result};
use spindrift_pipeline::io::WriteTracker;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The output options of `run` and `enhance`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct OutputArgs {
    /// Write into a non-empty --output: spindrift's earlier outputs there are deleted
    /// first, other files kept.
    #[arg(long)]
    pub force: bool,
    /// Memory budget, such as 512M or 4G [what the machine has free]: a scene or image
    /// that needs more is refused before anything is allocated.
    #[arg(long, value_name = "SIZE")]
    pub max_memory: Option<String>,
    /// Render shaded frames (`render_NNNN.png`) and a movie after the frames are written
    /// (the same as `--set render.enabled=true`; `[render]` keys set the camera and size).
    #[arg(long)]
    pub render: bool,
    /// The up axis of the PLY files: `y` (the simulation's, Houdini) or `z` (Blender:
    /// (x, y, z) → (x, −z, y)); the same as `--set output.up="z"`.
    #[arg(long, value_name = "AXIS", value_parser = ["y", "z"])]
    pub up: Option<String>,
}

impl OutputArgs {
    /// The `--set` overrides these options stand for.
    pub fn sets(&self) -> Vec<String> {
        let mut sets = Vec::new();
        if self.render {
            sets.push("render.enabled=true".into());
        }
        if let Some(up) = &self.up {
            sets.push(format!("output.up=\"{up}\""));
        }
        sets
    }

    /// Sets the memory budget of `--max-memory` for the rest of the process.
    pub fn apply_memory_budget(&self) -> Result<()> {
        if let Some(s) = &self.max_memory {
            spindrift_pipeline::limits::set_memory_budget(parse_bytes(s)?);
        }
        Ok(())
    }
}

/// Parses a byte count: `512M`, `4G`, `1.5GiB`, `2000000` (K, M, G, T are powers of 1024).
pub fn parse_bytes(s: &str) -> Result<u64> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let x: f64 = num
        .parse()
        .map_err(|_| anyhow!("--max-memory {s}: expected a size such as 512M or 4G"))?;
    let mul = match unit.trim().to_ascii_uppercase().trim_end_matches("IB") {
        "" | "B" => 1.0,
        "K" | "KB" => 1024.0,
        "M" | "MB" => MIB,
        "G" | "GB" => MIB * 1024.0,
        "T" | "TB" => MIB * MIB,
        _ => bail!("--max-memory {s}: unknown unit (use K, M, G or T)"),
    };
    let b = x * mul;
    if !(1.0..1.8e19).contains(&b) {
        bail!("--max-memory {s}: must be at least one byte");
    }
    Ok(b as u64)
}

const MIB: f64 = 1024.0 * 1024.0;

/// The marker file of a folder being written.
pub const INCOMPLETE: &str = ".spindrift-incomplete";

struct Active {
    dir: PathBuf,
    created: bool,
    files: Vec<PathBuf>,
}

#[derive(Default)]
struct State {
    active: Option<Active>,
    temps: Vec<PathBuf>,
    /// Set by the signal clean-up: from then on nothing is created or published.
    stopped: bool,
}

static STATE: Mutex<State> = Mutex::new(State {
    active: None,
    temps: Vec::new(),
    stopped: false,
});

fn state() -> std::sync::MutexGuard<'static, State> {
    STATE.lock().unwrap_or_else(|e| e.into_inner())
}

fn remove(p: &Path) {
    if p.is_dir() && !p.is_symlink() {
        let _ = std::fs::remove_dir_all(p);
    } else {
        let _ = std::fs::remove_file(p);
    }
}

/// Removes the temporaries and the active folder's files (see the module docs).
fn clean(s: &mut State) -> usize {
    for t in s.temps.drain(..) {
        remove(&t);
    }
    let Some(a) = s.active.take() else {
        return 0;
    };
    for f in &a.files {
        remove(f);
    }
    // The renderer (`[render]`, after the frames) writes through its own atomic writes; the
    // folder held none of its names when the command began (`prepare`), so every one there
    // now is this command's.
    let mut rendered = 0;
    for e in std::fs::read_dir(&a.dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if is_render_output(&name) {
            remove(&e.path());
            rendered += 1;
        }
    }
    remove(&a.dir.join(INCOMPLETE));
    if a.created {
        let _ = std::fs::remove_dir(&a.dir);
    }
    a.files.len() + rendered
}

/// A temporary file or folder, removed on an interrupt while the guard lives.
pub struct TempGuard(PathBuf);

impl Drop for TempGuard {
    fn drop(&mut self) {
        state().temps.retain(|t| t != &self.0);
    }
}

fn stopped() -> anyhow::Error {
    anyhow!("interrupted")
}

/// The library's atomic writes ([`spindrift_pipeline::io::write_atomic`]) recorded here:
/// their temporaries for the interrupt clean-up, the files they publish as written into
/// the active output folder. Creation and recording hold one lock, so the clean-up misses
/// no temporary.
struct Tracker;

impl WriteTracker for Tracker {
    fn create_temp(
        &self,
        create: &mut dyn FnMut() -> Result<PathBuf, spindrift_pipeline::Error>,
    ) -> Result<(), spindrift_pipeline::Error> {
        let mut s = state();
        if s.stopped {
            return Err(spindrift_pipeline::Error::Interrupted);
        }
        let p = create()?;
        s.temps.push(p);
        Ok(())
    }

    fn temp_done(&self, path: &Path) {
        state().temps.retain(|t| t != path);
    }

    fn publish(
        &self,
        to: &Path,
        move_into_place: &mut dyn FnMut() -> Result<(), spindrift_pipeline::Error>,
    ) -> Result<(), spindrift_pipeline::Error> {
        let mut s = state();
        if s.stopped {
            return Err(spindrift_pipeline::Error::Interrupted);
        }
        move_into_place()?;
        record(&mut s, to);
        Ok(())
    }
}

fn record(s: &mut State, to: &Path) {
    if let Some(a) = s.active.as_mut() {
        if to.parent() == Some(a.dir.as_path()) && !a.files.iter().any(|f| f == to) {
            a.files.push(to.to_path_buf());
        }
    }
}

/// Creates a staging folder of an unpredictable name in `dir`, recorded for the interrupt
/// clean-up while the guard lives.
pub fn temp_dir_in(dir: &Path, prefix: &str) -> Result<(tempfile::TempDir, TempGuard)> {
    let mut s = state();
    if s.stopped {
        return Err(stopped());
    }
    let t = tempfile::Builder::new()
        .prefix(prefix)
        .tempdir_in(dir)
        .with_context(|| format!("cannot create a staging folder in {}", dir.display()))?;
    s.temps.push(t.path().to_path_buf());
    let g = TempGuard(t.path().to_path_buf());
    Ok((t, g))
}

/// Moves a finished file into place (`rename`, which replaces a symlink at `to` rather
/// than following it) and records it as written into the active output folder; under the
/// clean-up's lock, so an interrupt either sees the file recorded or stops the move.
pub fn publish(move_into_place: impl FnOnce() -> Result<()>, to: &Path) -> Result<()> {
    let mut s = state();
    if s.stopped {
        return Err(stopped());
    }
    move_into_place()?;
    record(&mut s, to);
    Ok(())
}

/// Whether a folder entry is one of spindrift's outputs or temporaries.
pub fn is_spindrift_output(name: &str) -> bool {
    let ext = |e: &[&str]| e.iter().any(|x| name.ends_with(x));
    let prefixed = |p: &[&str]| p.iter().any(|x| name.starts_with(x));
    name.starts_with(".spindrift-")
        || (name.starts_with('.') && name.contains(".tmp-"))
        || matches!(name, "stats.jsonl" | "analysis.jsonl" | "enhance.json")
        || (prefixed(&["fluid_", "diffuse_"]) && ext(&[".ply"]))
        || (prefixed(&["preview_", "depth_", "x1_", "x2_", "x3_", "y_"]) && ext(&[".png"]))
        || (name.starts_with("y_") && ext(&[".npy"]))
        || is_render_output(name)
}

/// Whether a folder entry is written by the `[render]` step (`spindrift_render`):
/// `render_*.png`, `surface_*.ply`, `scene_*.pov`, `movie.mp4`/`movie.gif`, or one of their
/// temporaries (`.NAME.tmp`, `.movie.tmp.*`).
pub fn is_render_output(name: &str) -> bool {
    let name = name
        .strip_prefix('.')
        .and_then(|n| n.strip_suffix(".tmp"))
        .unwrap_or(name);
    let ext = |e: &str| name.ends_with(e);
    (name.starts_with("render_") && ext(".png"))
        || (name.starts_with("surface_") && ext(".ply"))
        || (name.starts_with("scene_") && ext(".pov"))
        || matches!(
            name,
            "movie.mp4" | "movie.gif" | ".movie.tmp.mp4" | ".movie.tmp.gif"
        )
        || name.starts_with("movie.tmp.")
}

/// An output folder being written (see the module docs). Dropped without
/// [`OutputDir::finish`], it removes what was written.
pub struct OutputDir {
    dir: PathBuf,
    done: bool,
}

impl OutputDir {
    /// Checks and opens `dir` for writing: refused when it exists and is not empty,
    /// unless `force`; created when missing.
    pub fn prepare(dir: &Path, force: bool) -> Result<Self> {
        let mut s = state();
        if s.stopped {
            return Err(stopped());
        }
        let mut created = false;
        if dir.exists() {
            if !dir.is_dir() {
                bail!("--output {}: exists and is not a folder", dir.display());
            }
            let entries: Vec<String> = std::fs::read_dir(dir)
                .with_context(|| format!("cannot read {}", dir.display()))?
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            if !entries.is_empty() && !force {
                let mut first = entries.clone();
                first.sort();
                bail!(
                    "--output {}: the folder is not empty ({} entries, such as `{}`); give a new or empty folder, or --force to replace spindrift's earlier outputs there",
                    dir.display(),
                    entries.len(),
                    first[0]
                );
            }
            for e in entries.iter().filter(|e| is_spindrift_output(e)) {
                remove(&dir.join(e));
            }
        } else {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            created = true;
        }
        let marker = dir.join(INCOMPLETE);
        std::fs::write(
            &marker,
            "spindrift is writing this folder; if this file remains, the run was killed and the folder is incomplete\n",
        )
        .with_context(|| format!("cannot write {}", marker.display()))?;
        s.active = Some(Active {
            dir: dir.to_path_buf(),
            created,
            files: Vec::new(),
        });
        Ok(Self {
            dir: dir.to_path_buf(),
            done: false,
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Everything was written: the marker goes, the files stay.
    pub fn finish(mut self) -> Result<()> {
        self.done = true;
        state().active = None;
        std::fs::remove_file(self.dir.join(INCOMPLETE))
            .with_context(|| format!("cannot remove {}", self.dir.join(INCOMPLETE).display()))
    }

    /// The command failed after `completed` frames: removes what was written and returns
    /// the error, saying so.
    pub fn abandon(mut self, e: anyhow::Error, completed: u32) -> anyhow::Error {
        self.done = true;
        let n = clean(&mut state());
        let frames = match completed {
            0 => "no frame had completed".to_string(),
            1 => "frame 0 had completed".to_string(),
            k => format!("frames 0–{} had completed", k - 1),
        };
        anyhow!("{e:#} ({frames}; the {n} files written were removed)")
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.done {
            clean(&mut state());
        }
    }
}

/// On SIGINT, SIGTERM and SIGHUP: removes what the active command wrote (module docs)
/// and exits with 128 + the signal. The signals are blocked in every thread and taken by
/// one waiting thread, so the clean-up runs as ordinary code, never in a signal handler.
/// Also installs the tracker of the library's atomic writes. Call before any other thread
/// starts.
pub fn install_signal_cleanup() {
    spindrift_pipeline::io::set_write_tracker(&Tracker);
    #[cfg(unix)]
    // SAFETY: plain libc calls on a local signal set; the waiting thread only calls
    // sigwait, ordinary Rust code and _exit.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for s in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            libc::sigaddset(&mut set, s);
        }
        if libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) != 0 {
            return;
        }
        let spawned = std::thread::Builder::new()
            .name("spindrift-signals".into())
            .spawn(move || loop {
                let mut sig = 0;
                if libc::sigwait(&set, &mut sig) == 0 {
                    let mut s = state();
                    s.stopped = true;
                    clean(&mut s);
                    libc::_exit(128 + sig);
                }
            });
        if spawned.is_err() {
            libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_bytes("512M").unwrap(), 512 << 20);
        assert_eq!(parse_bytes("4G").unwrap(), 4 << 30);
        assert_eq!(parse_bytes("1.5GiB").unwrap(), 3 << 29);
        assert_eq!(parse_bytes("2000").unwrap(), 2000);
        for bad in ["", "x", "4Q", "0", "-1G", "1e400"] {
            assert!(parse_bytes(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn output_names() {
        for n in [
            "fluid_0000.ply",
            "diffuse_0012.ply",
            "preview_0001.png",
            "depth_L0_0000.png",
            "y_0003.npy",
            "x2_0000.png",
            "stats.jsonl",
            ".spindrift-staging-abc",
            ".stats.jsonl.tmp-XyZ123",
            "render_0030.png",
            ".render_0030.png.tmp",
            "surface_0001.ply",
            "scene_0002.pov",
            "movie.gif",
            "movie.mp4",
            ".movie.tmp.gif",
        ] {
            assert!(is_spindrift_output(n), "{n}");
        }
        for n in [
            "notes.txt",
            "fluid.ply",
            "y.npy",
            "scene.toml",
            ".git",
            "render.png",
            "movie.mov",
            "my_scene_0002.pov",
        ] {
            assert!(!is_spindrift_output(n), "{n}");
        }
    }
}
