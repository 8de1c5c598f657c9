//! The WGSL sources: one file per stage under `shaders/`, each compiled as the shared
//! prelude `math.wgsl` followed by the stage's file (WGSL has no includes).
//!
//! Public so that the naga validation test (no GPU needed) checks exactly what the device
//! compiles, and that a stage's `Params` struct has the size of its Rust twin.

/// The shared prelude: no-fluid convention, clamps, libm ports, two-float arithmetic.
pub const MATH: &str = include_str!("../shaders/math.wgsl");

/// A shader stage: its name (the file stem) and its own source.
#[derive(Clone, Copy, Debug)]
pub struct Stage {
    /// File stem under `shaders/`, and the Rust module of its host side.
    pub name: &'static str,
    /// The stage's source (without the prelude).
    pub source: &'static str,
    /// `size_of` the Rust twin of the stage's uniform `Params` struct.
    pub params_size: usize,
}

/// Every stage of this round.
pub const STAGES: [Stage; 10] = [
    Stage {
        name: "buffers",
        source: include_str!("../shaders/buffers.wgsl"),
        params_size: core::mem::size_of::<crate::buffers::FillParams>(),
    },
    Stage {
        name: "guided",
        source: include_str!("../shaders/guided.wgsl"),
        params_size: core::mem::size_of::<crate::guided::GuidedParams>(),
    },
    Stage {
        name: "surface",
        source: include_str!("../shaders/surface.wgsl"),
        params_size: core::mem::size_of::<crate::surface::SurfaceParams>(),
    },
    Stage {
        name: "level",
        source: include_str!("../shaders/level.wgsl"),
        params_size: core::mem::size_of::<crate::level::LevelParams>(),
    },
    Stage {
        name: "regression",
        source: include_str!("../shaders/regression.wgsl"),
        params_size: core::mem::size_of::<crate::regression::RegressionParams>(),
    },
    Stage {
        name: "capture",
        source: include_str!("../shaders/capture.wgsl"),
        params_size: core::mem::size_of::<crate::capture::CaptureUniforms>(),
    },
    Stage {
        name: "seeding",
        source: include_str!("../shaders/seeding.wgsl"),
        params_size: core::mem::size_of::<crate::seeding::SeedUniforms>(),
    },
    Stage {
        name: "scan",
        source: include_str!("../shaders/scan.wgsl"),
        params_size: core::mem::size_of::<crate::particles::ScanUniforms>(),
    },
    Stage {
        name: "classify",
        source: include_str!("../shaders/classify.wgsl"),
        params_size: core::mem::size_of::<crate::particles::ClassifyUniforms>(),
    },
    Stage {
        name: "advect",
        source: include_str!("../shaders/advect.wgsl"),
        params_size: core::mem::size_of::<crate::particles::AdvectUniforms>(),
    },
];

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
