//! The presets of docs/DESIGN.md §5, after the paper's Table 1: their TOML is
//! `examples/presets/*.toml`, compiled in.

use crate::Error;

/// The presets (docs/DESIGN.md §5): name and TOML.
pub const PRESETS: [(&str, &str); 4] = [
    (
        "dam-break",
        include_str!("../../../examples/presets/dam-break.toml"),
    ),
    (
        "interaction",
        include_str!("../../../examples/presets/interaction.toml"),
    ),
    (
        "pouring",
        include_str!("../../../examples/presets/pouring.toml"),
    ),
    (
        "waterfall",
        include_str!("../../../examples/presets/waterfall.toml"),
    ),
];

/// A preset's TOML by name.
pub fn preset(name: &str) -> Result<&'static str, Error> {
    PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| Error::NoPreset {
            name: name.to_string(),
            known: PRESETS.map(|p| p.0).join(", "),
        })
}

/// A preset's `description` (empty when it has none).
pub fn description(text: &str) -> String {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| {
            t.get("description")
                .and_then(|d| d.as_str().map(String::from))
        })
        .unwrap_or_default()
}
