//! `--backend cpu|wgpu`.

/// Which backend a command runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum BackendChoice {
    /// rayon on the CPU (always available).
    #[default]
    Cpu,
    /// WGSL compute through wgpu (needs the `wgpu` feature and a Vulkan adapter).
    Wgpu,
}

#[cfg(not(feature = "wgpu"))]
pub fn wgpu_unavailable() -> anyhow::Error {
    anyhow::anyhow!(
        "this spindrift was built without the wgpu backend; rebuild with `cargo build --release -p spindrift-examples --features wgpu`"
    )
}
