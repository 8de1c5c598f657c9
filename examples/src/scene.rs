//! Scene files and presets — owned by the simulation work (issue 3). Placeholder.

/// Arguments of `spindrift presets`.
#[derive(clap::Args)]
pub struct PresetsArgs {}

pub fn presets_main(_a: PresetsArgs) -> anyhow::Result<()> {
    anyhow::bail!("no presets in this build yet")
}
