//! `spindrift run` — owned by the simulation work (issue 3). Placeholder until it lands.

/// Arguments of `spindrift run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Scene file (TOML) or preset name.
    pub scene: String,
}

pub fn main(_a: RunArgs) -> anyhow::Result<()> {
    anyhow::bail!("`spindrift run` is not available in this build yet")
}
