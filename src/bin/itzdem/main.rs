//! `itzdem`: generate specimens, run experiments, benchmark the solver.
mod cmd_sweep;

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
    /// Run a parameter sweep locally or as a Slurm job array.
    Sweep(cmd_sweep::SweepArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { pipeline } => itzdem::config::LoadedPipeline::load(pipeline.as_deref())
            .map(|p| println!("{}: ok ({})", p.source, p.pipeline.name)),
        Command::Sweep(args) => cmd_sweep::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("itzdem: error: {e}");
            ExitCode::FAILURE
        }
    }
}
