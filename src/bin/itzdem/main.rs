//! `itzdem`: generate specimens, run uniaxial compression experiments recorded as MCAP logs,
//! benchmark the solver. Each subcommand lives in its own file; this file parses, dispatches
//! and decides the exit code.
mod cmd_bench;
mod cmd_calibrate;
mod cmd_run;
mod cmd_specimen;
mod cmd_sweep;

use clap::{Parser, Subcommand};
use itzdem::ranks::World;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
    /// Validate a pipeline file (or a sweep file, or an analysis settings file).
    Check {
        /// Pipeline TOML (default: the embedded small pipeline).
        pipeline: Option<PathBuf>,
        /// Override a pipeline value before checking it (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Generate the specimen: specimen.json, specimen.png and the reloadable specimen.pb.zst.
    Specimen {
        /// Pipeline TOML (default: the embedded small pipeline).
        pipeline: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out/specimen")]
        out: PathBuf,
        /// Override a pipeline value, e.g. `--set experiment.platen_velocity_m_s=0.01` (repeatable,
        /// applied in order; the specimen file records the merged pipeline).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run the pipeline's test (its experiment kind) to failure, record run.mcap, analyse it.
    Run(cmd_run::RunArgs),
    /// Time loaded solver steps on a bonded specimen.
    Bench(cmd_bench::BenchArgs),
    /// Run a parameter sweep locally or as a Slurm job array.
    Sweep(cmd_sweep::SweepArgs),
    /// Calibrate the mortar moduli and bond strengths to target E, peak (and Poisson's ratio).
    Calibrate(cmd_calibrate::CalibrateArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // MPI ends when the universe is dropped, at the end of main.
    #[cfg(feature = "mpi")]
    let (_universe, ranks) = match itzdem::ranks::mpi::start() {
        Ok(started) => started,
        Err(e) => {
            eprintln!("itzdem: error: MPI: {e}");
            return ExitCode::FAILURE;
        }
    };
    #[cfg(not(feature = "mpi"))]
    let ranks: World = None;
    // Each process would otherwise run the whole test on its own, into the same files.
    if let (None, Some(n)) = (&ranks, itzdem::ranks::launched_ranks()) {
        let why = if cfg!(feature = "mpi") {
            "MPI sees one: under srun, the cluster's MPI plugin must match the MPI library \
             (`srun --mpi=pmi2` for MPICH, or MpiDefault in slurm.conf)"
        } else {
            "this build has no MPI: build it with `cargo build --release --features mpi`"
        };
        eprintln!("itzdem: error: launched as one of {n} processes (mpirun or srun), but {why}");
        return ExitCode::FAILURE;
    }
    let interrupt = Arc::new(AtomicBool::new(false));
    {
        let flag = interrupt.clone();
        // A second signal while the run is closing its log exits at once.
        let _ = ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    }
    // Run the command on a worker of a pool of its own (RAYON_NUM_THREADS or one per CPU), so
    // that the solver's parallel loops start on a worker instead of waking one from the main
    // thread twice per step.
    match rayon::ThreadPoolBuilder::new().build() {
        Ok(pool) => pool.install(|| dispatch(cli, interrupt, ranks)),
        Err(_) => dispatch(cli, interrupt, ranks),
    }
}

/// `itzdem check`: a pipeline, a sweep (a file with `base`, every run validated) or an
/// analysis settings file (only `[analysis]`).
fn check(path: Option<&std::path::Path>, set: &[String]) -> itzdem::error::Result<()> {
    let table: Option<toml::Table> = path
        .filter(|_| set.is_empty())
        .and_then(|p| std::fs::read_to_string(p).ok())
        .and_then(|t| t.parse().ok());
    if let (Some(path), Some(t)) = (path, &table) {
        if t.contains_key("base") {
            let sweep = itzdem::sweep::Sweep::load(path)?;
            println!("{}: ok (sweep, {} runs)", path.display(), sweep.runs.len());
            return Ok(());
        }
        if t.len() == 1 && t.contains_key("analysis") {
            itzdem::analysis::AnalysisConfig::load(Some(path))?;
            println!("{}: ok (analysis settings)", path.display());
            return Ok(());
        }
    }
    let p = itzdem::config::LoadedPipeline::load(path)?.with_overrides(set)?;
    println!("{}: ok ({})", p.source, p.pipeline.name);
    Ok(())
}

fn dispatch(cli: Cli, interrupt: Arc<AtomicBool>, ranks: World) -> ExitCode {
    match run_command(cli, interrupt, &ranks) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("itzdem: error: {e}");
            // The other ranks would wait for this one in their next collective: end them all.
            if let Some(c) = &ranks {
                c.abort(1);
            }
            ExitCode::FAILURE
        }
    }
}

fn run_command(
    cli: Cli,
    interrupt: Arc<AtomicBool>,
    ranks: &World,
) -> itzdem::error::Result<ExitCode> {
    if ranks.is_some() && !matches!(cli.command, Command::Run(_) | Command::Bench(_)) {
        return Err(itzdem::Error::Other(
            "only `itzdem run` and `itzdem bench` run over several ranks".into(),
        ));
    }
    match cli.command {
        Command::Check { pipeline, set } => check(pipeline.as_deref(), &set)?,
        Command::Specimen { pipeline, out, set } => {
            cmd_specimen::run(pipeline.as_deref(), &set, &out)?
        }
        Command::Run(a) => {
            if !cmd_run::run(a, interrupt.clone(), ranks)? {
                eprintln!(
                    "itzdem: run ended early (see the end reason above); the log is complete up to there"
                );
                return Ok(ExitCode::from(if interrupt.load(Ordering::SeqCst) {
                    130
                } else {
                    2
                }));
            }
        }
        Command::Bench(a) => cmd_bench::run(&a, ranks)?,
        Command::Sweep(a) => cmd_sweep::run(a)?,
        Command::Calibrate(a) => cmd_calibrate::run(a)?,
    }
    Ok(ExitCode::SUCCESS)
}
