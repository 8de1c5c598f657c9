//! `spindrift presets [show NAME]`: the presets of docs/DESIGN.md §5
//! (`spindrift_pipeline::scene::PRESETS`).

use anyhow::Result;
use spindrift_pipeline::scene::{presets, PRESETS};

/// Arguments of `spindrift presets`.
#[derive(clap::Args)]
pub struct PresetsArgs {
    #[command(subcommand)]
    pub what: Option<PresetsCmd>,
}

/// `spindrift presets show NAME`.
#[derive(clap::Subcommand)]
pub enum PresetsCmd {
    /// Print a preset as TOML.
    Show {
        /// Preset name (see `spindrift presets`).
        name: String,
    },
}

pub fn presets_main(a: PresetsArgs) -> Result<()> {
    match a.what {
        None => {
            for (name, text) in PRESETS {
                println!("{name:<12} {}", presets::description(text));
            }
            Ok(())
        }
        Some(PresetsCmd::Show { name }) => {
            print!("{}", presets::preset(&name)?);
            Ok(())
        }
    }
}
