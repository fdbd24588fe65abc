//! `itzdem`: generate specimens, run experiments, benchmark the solver.
mod cmd_bench;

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
    /// Time loaded solver steps on a synthetic bonded specimen.
    Bench(cmd_bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { pipeline } => itzdem::config::LoadedPipeline::load(pipeline.as_deref())
            .map(|p| println!("{}: ok ({})", p.source, p.pipeline.name)),
        Command::Bench(a) => cmd_bench::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("itzdem: error: {e}");
            ExitCode::FAILURE
        }
    }
}
