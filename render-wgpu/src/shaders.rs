//! The WGSL of every pass: one file per pass in `shaders/` (named as the CPU modules), each
//! assembled with the shared parts it needs (`common.wgsl`: the camera and helpers;
//! `raster.wgsl`: sprite projection and coverage; `optics.wgsl`: Fresnel, Beer–Lambert,
//! sky). Public so that tests can validate every module with naga without a GPU.

/// `shaders/common.wgsl`.
pub const COMMON: &str = include_str!("../shaders/common.wgsl");
/// `shaders/raster.wgsl`.
pub const RASTER: &str = include_str!("../shaders/raster.wgsl");
/// `shaders/optics.wgsl`.
pub const OPTICS: &str = include_str!("../shaders/optics.wgsl");

/// One pass's shader module.
#[derive(Clone, Copy, Debug)]
pub struct Shader {
    /// The pass (and its file, `shaders/<name>.wgsl`).
    pub name: &'static str,
    /// The sources concatenated into the module, the pass's own last.
    pub parts: &'static [&'static str],
    /// The size of the pass's uniform `Params` struct in Rust (`None`: it has none); the
    /// WGSL struct must have the same size.
    pub params_size: Option<usize>,
    /// The fragment entry points (every module's vertex entry is `vs_main`).
    pub fragment_entries: &'static [&'static str],
}

impl Shader {
    /// The WGSL of the module.
    pub fn source(&self) -> String {
        self.parts.join("\n")
    }
}

/// The passes, in the order they run (each pass's module owns its `SHADER`).
pub const SHADERS: &[Shader] = &[
    crate::background::SHADER,
    crate::splat::SHADER,
    crate::smooth::SHADER,
    crate::shade::SHADER,
    crate::whitewater::SHADER,
    crate::composite::SHADER,
];
