//! The WGSL sources: one file per stage under `shaders/`, each compiled as the shared
//! prelude `math.wgsl` followed by the stage's file (WGSL has no includes). The stages of
//! the fluid hash (`bin`, `classify`, seeding's `seeding_append`) put `grid.wgsl` (its
//! uniforms, cell arithmetic and neighbour search) before their own file, and `compact`
//! puts `scan.wgsl` (its uniforms and flags) before its own.
//!
//! Public so that the naga validation test (no GPU needed) checks exactly what the device
//! compiles, and that a stage's `Params` struct has the size of its Rust twin.

/// The shared prelude: no-fluid convention, clamps, libm ports, two-float arithmetic.
pub const MATH: &str = include_str!("../shaders/math.wgsl");

/// A shader stage: its name (the file stem) and its own source.
#[derive(Clone, Copy, Debug)]
pub struct Stage {
    /// File stem under `shaders/`; its host side is `src/<name>.rs` (`seeding_append`:
    /// `src/seeding.rs`).
    pub name: &'static str,
    /// The stage's source (without the prelude).
    pub source: &'static str,
    /// `size_of` the Rust twin of the stage's uniform `Params` struct.
    pub params_size: usize,
}

/// Every stage's WGSL modules, in the order of the `stages!` line of lib.rs (each stage file
/// lists its own in `SHADERS`).
pub const STAGES: [Stage; crate::MODULES] = crate::SHADERS;

impl Stage {
    /// The module the device compiles: the prelude, then the stage.
    pub fn module_source(&self) -> String {
        format!("{MATH}\n// ---- {}.wgsl ----\n{}", self.name, self.source)
    }
}

/// The stage of a given name.
pub fn stage(name: &str) -> Option<&'static Stage> {
    STAGES.iter().find(|s| s.name == name)
}

/// The source of a stage that shares another file's declarations: `shaders/<prelude>.wgsl`,
/// then `shaders/<name>.wgsl` (`after!("grid", "bin")`: the fluid hash's stages after
/// `grid.wgsl`; `after!("scan", "compact")`: compaction after the prefix sum's `Params`).
macro_rules! after {
    ($prelude:literal, $name:literal) => {
        concat!(
            include_str!(concat!("../shaders/", $prelude, ".wgsl")),
            "\n// ---- ",
            $name,
            ".wgsl ----\n",
            include_str!(concat!("../shaders/", $name, ".wgsl"))
        )
    };
}
pub(crate) use after;
