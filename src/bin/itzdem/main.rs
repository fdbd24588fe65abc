//! `itzdem`: generate specimens, run experiments, benchmark the solver.
mod cmd_specimen;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "itzdem",
    version,
    about = "Meso-scale DEM of concrete with a multi-layer ITZ"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a pipeline file and print it resolved.
    Check {
        /// Pipeline TOML (default: the embedded small pipeline).
        pipeline: Option<std::path::PathBuf>,
    },
    /// Build a specimen: DIR/specimen.json, specimen.png and specimen.pb.zst.
    Specimen {
        /// Pipeline TOML (default: the embedded small pipeline).
        pipeline: Option<std::path::PathBuf>,
        /// Output directory (created if missing).
        #[arg(long)]
        out: std::path::PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { pipeline } => itzdem::config::LoadedPipeline::load(pipeline.as_deref())
            .map(|p| println!("{}: ok ({})", p.source, p.pipeline.name)),
        Command::Specimen { pipeline, out } => cmd_specimen::run(pipeline.as_deref(), &out),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("itzdem: error: {e}");
            ExitCode::FAILURE
        }
    }
}
