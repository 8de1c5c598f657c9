//! `spindrift`: the command-line tool (docs/DESIGN.md §6). Every subcommand has `--help`; errors go
//! to stderr as one line with a non-zero exit, and no output file is left half-written
//! (outputs are written to a temporary name and renamed into place).
//!
//! The binary is the command line over the `spindrift-pipeline` library (scenes, the
//! per-frame `Pipeline`, the `Enhancer`, particle and image I/O): argument parsing,
//! progress and printing, output folders with their clean-up on signals, and the tools
//! (`analyze`, `filter`, `bench`, `report`, `render`).
// The arguments' doc comments are the `--help` texts, where `[40]` is the default, not a
// link (clap prints them as written, so they are not escaped).
#![allow(rustdoc::broken_intra_doc_links)]

use clap::{Parser, Subcommand};

mod allocator;
mod analyze;
mod backend;
mod bench;
mod capture_bench;
mod enhance;
mod filter;
mod interactive;
mod outdir;
mod presets;
mod render;
mod report;
mod run;
mod tables;

#[derive(Parser)]
#[command(
    name = "spindrift",
    version,
    about = "Find where a liquid breaks, splashes and traps air, and add spray, foam and bubbles there."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Guided filter of a 2-D .npy image (guidance = input).
    Filter(filter::FilterArgs),
    /// Space and time–space analysis over a sequence of depth frames.
    Analyze(analyze::AnalyzeArgs),
    /// Simulate a scene (TOML file or preset).
    Run(run::RunArgs),
    /// Spray, foam and bubbles for particle files from any simulator (PLY or .npy).
    Enhance(enhance::EnhanceArgs),
    /// Benchmarks (`spindrift bench filter …` for the guided filter).
    Bench(bench::BenchArgs),
    /// Reports (`spindrift report error-vs-time`).
    Report(report::ReportArgs),
    /// List the presets, or print one as TOML.
    Presets(presets::PresetsArgs),
    /// Shaded frames, surface meshes, POV-Ray scenes and a movie of a run/enhance folder.
    Render(render::RenderArgs),
}

/// Clap's error text up to its usage block, on one line.
fn one_line(text: &str) -> String {
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:"))
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .collect();
    if parts.is_empty() {
        "error: invalid arguments".to_string()
    } else {
        parts.join(" ")
    }
}

fn main() {
    // Before any other thread: large buffers go back to the system when freed, and an
    // interrupted command removes its partial outputs.
    allocator::return_large_buffers();
    outdir::install_signal_cleanup();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit();
            }
            // One line, as for every other error, with all that clap says before its usage
            // block (the missing arguments' names, "a similar … exists"); the usage block
            // is one `--help` away.
            eprintln!("{} (see --help)", one_line(&e.render().to_string()));
            std::process::exit(2);
        }
    };
    let r = match cli.cmd {
        Cmd::Filter(a) => filter::main(a),
        Cmd::Analyze(a) => analyze::main(a),
        Cmd::Run(a) => run::main(a),
        Cmd::Enhance(a) => enhance::main(a),
        Cmd::Bench(a) => bench::main(a),
        Cmd::Presets(a) => presets::presets_main(a),
        Cmd::Render(a) => render::main(a),
        Cmd::Report(a) => match a.what {
            report::ReportWhat::ErrorVsTime(a) => report::main(a),
        },
    };
    if let Err(e) = r {
        // One line: the error and its causes.
        let mut msg = format!("error: {e}");
        for c in e.chain().skip(1) {
            msg.push_str(&format!(": {c}"));
        }
        eprintln!("{msg}");
        std::process::exit(1);
    }
}
