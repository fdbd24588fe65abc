//! `itzdem sweep`: expand a sweep file into run folders, then run them locally or write (and
//! submit) a Slurm job array. Without `--local` or `--slurm` it only writes the layout.
use itzdem::sweep::{self, LocalOptions, Outcome, Sweep};
use itzdem::{Error, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(group = clap::ArgGroup::new("mode").args(["local", "slurm"]))]
pub struct SweepArgs {
    /// Sweep TOML (see pipelines/sweep-tiny.toml).
    pub sweep: PathBuf,
    /// Output folder: OUT/runs.json, OUT/<id>/ per run.
    #[arg(long)]
    pub out: PathBuf,
    /// Run the missing runs here, as child processes.
    #[arg(long)]
    pub local: bool,
    /// Runs at a time with --local (default: [local] jobs, else 1).
    #[arg(long, requires = "local")]
    pub jobs: Option<usize>,
    /// Write OUT/sweep.sbatch, a job array over the missing runs.
    #[arg(long)]
    pub slurm: bool,
    /// Submit it with sbatch and print the job id.
    #[arg(long, requires = "slurm")]
    pub submit: bool,
    /// Executable each run calls as `EXE run ...`: a path, or a name looked up on PATH
    /// (e.g. `itzdem`). Default: this executable's absolute path.
    #[arg(long)]
    pub exe: Option<String>,
}

pub fn run(args: SweepArgs) -> Result<()> {
    let sweep = Sweep::load(&args.sweep)?;
    let out = std::path::absolute(&args.out).map_err(|e| Error::io(&args.out, e))?;
    sweep.write_layout(&out)?;
    let exe = match &args.exe {
        // A bare name stays a PATH lookup; a path becomes absolute (tasks `cd` elsewhere).
        Some(e) if !e.contains('/') => e.clone(),
        Some(e) => std::path::absolute(e)
            .map_err(|err| Error::io(e, err))?
            .display()
            .to_string(),
        None => std::env::current_exe()
            .map_err(|e| Error::Other(format!("cannot find this executable: {e}")))?
            .display()
            .to_string(),
    };
    if args.local {
        let opts = LocalOptions {
            jobs: args.jobs.or(sweep.local.jobs).unwrap_or(1),
            exe: PathBuf::from(exe),
            cores: None,
        };
        let summary = sweep::run_local(&sweep, &out, &opts, &mut |line| println!("{line}"))?;
        let failed = summary.failed();
        if failed.is_empty() {
            println!(
                "sweep: all {} runs finished in {}",
                summary.outcomes.len(),
                out.display()
            );
            return Ok(());
        }
        let list: Vec<String> = failed
            .iter()
            .map(|(id, o)| match o {
                Outcome::Failed { log, reason, .. } => {
                    format!("{id} ({reason}; log {})", log.display())
                }
                _ => id.to_string(),
            })
            .collect();
        return Err(Error::Other(format!(
            "{} of {} runs failed: {}",
            failed.len(),
            summary.outcomes.len(),
            list.join(", ")
        )));
    }
    if args.slurm {
        let Some(script) = sweep::write_sbatch(&sweep, &out, &exe)? else {
            println!(
                "sweep: all {} runs finished; nothing to submit",
                sweep.runs.len()
            );
            return Ok(());
        };
        println!(
            "sweep: wrote {} ({} array tasks of {} runs)",
            script.path.display(),
            script.indices.len(),
            sweep.runs.len()
        );
        if args.submit {
            let job = sweep::submit(&script.path)?;
            println!("{job}");
        }
        return Ok(());
    }
    let pending = sweep.pending(&out);
    println!(
        "sweep: {} runs ({} to run) laid out in {}; add --local or --slurm to run them",
        sweep.runs.len(),
        pending.len(),
        out.display()
    );
    for r in &sweep.runs {
        println!("  {:>4}  {}", r.index, r.id);
    }
    Ok(())
}
