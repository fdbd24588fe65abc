//! `itzdem run [PIPELINE] --out DIR`: build (or reload) the specimen, run the uniaxial test,
//! record `DIR/run.mcap`, then analyse it into `DIR/report.{json,md}` and figures.
use itzdem::config::LoadedPipeline;
use itzdem::experiment::{self, uniaxial::EndReason, uniaxial::RunOptions};
use itzdem::record::RecorderOptions;
use itzdem::{Error, Result, specimen};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(clap::Args)]
pub struct RunArgs {
    /// Pipeline TOML (default: the embedded pipelines/small.toml).
    pub pipeline: Option<PathBuf>,
    /// Output folder for run.mcap, the report and figures.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Reuse a saved specimen (specimen.pb.zst from `itzdem specimen`) instead of generating.
    #[arg(long)]
    pub specimen: Option<PathBuf>,
    /// Override the pipeline's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Skip the analysis after the run.
    #[arg(long)]
    pub no_analyze: bool,
}

/// Check the output folder before any work: create it and prove it is writable.
pub fn prepare_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let probe = dir.join(".itzdem-write-test");
    std::fs::write(&probe, b"ok").map_err(|e| Error::io(dir, e))?;
    std::fs::remove_file(&probe).map_err(|e| Error::io(&probe, e))?;
    Ok(())
}

pub fn run(args: RunArgs, interrupt: Arc<AtomicBool>) -> Result<bool> {
    let mut lp = LoadedPipeline::load(args.pipeline.as_deref())?;
    if let Some(seed) = args.seed {
        lp.pipeline.seed = seed;
    }
    prepare_out_dir(&args.out)?;
    let quiet = args.quiet;
    let say = |s: &str| {
        if !quiet {
            eprintln!("{s}");
        }
    };

    let spec = match &args.specimen {
        Some(path) => {
            let s = specimen::io::load(path)?;
            say(&format!(
                "specimen: {} ({} particles, {} bonds)",
                path.display(),
                s.particles.len(),
                s.bonds.len()
            ));
            s
        }
        None => {
            let (s, summary) = specimen::build(&lp)?;
            specimen::write_outputs(&s, &summary, &args.out)?;
            say(&format!(
                "specimen: {} particles, {} bonds, aggregate fraction {:.3} ({:.1} s)",
                summary.particles,
                summary.contacts,
                summary.aggregate_area_fraction,
                summary.seconds
            ));
            s
        }
    };

    let log_path = args.out.join("run.mcap");
    let rec_opts = RecorderOptions {
        viz: lp.pipeline.recording.viz,
        ..RecorderOptions::default()
    };
    let opts = RunOptions { quiet, interrupt };
    let (o, bytes) = experiment::run_to_log(&spec, &lp, &log_path, rec_opts, &opts)?;
    say(&format!(
        "run: {} steps in {:.1} s (dt {:.3e} s), peak {:.2} MPa at strain {:.3e}, {} cracks, end: {}",
        o.steps,
        o.wall_seconds,
        o.timestep,
        o.peak_stress_mpa,
        o.peak_strain,
        o.cracks,
        o.end.label()
    ));
    println!("log: {} ({:.1} MB)", log_path.display(), bytes as f64 / 1e6);

    if !args.no_analyze {
        let report = itzdem::analysis::analyze_log(&log_path, None, &args.out)?;
        println!("report: {}", args.out.join("report.md").display());
        println!("figures: {}", args.out.display());
        let _ = report;
    }
    Ok(matches!(o.end, EndReason::Failed | EndReason::MaxStrain))
}
