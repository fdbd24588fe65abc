//! `itzdem run [PIPELINE] --out DIR`: build (or reload) the specimen, run the uniaxial test,
//! record `DIR/run.mcap`, then analyse it into `DIR/report.{json,md}` and figures.
//! `itzdem run --resume DIR` continues such a run from `DIR/checkpoint.pb.zst` into the next
//! log segment `DIR/run.K.mcap` and analyses the whole chain of segments.
use itzdem::config::LoadedPipeline;
use itzdem::engine::Kernel;
use itzdem::experiment::checkpoint;
use itzdem::experiment::{self, uniaxial::EndReason, uniaxial::RunOptions};
use itzdem::ranks::World;
use itzdem::record::{RecorderOptions, chain};
use itzdem::{Error, Result, specimen};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(clap::Args)]
pub struct RunArgs {
    /// Pipeline TOML (default: the embedded pipelines/small.toml).
    #[arg(conflicts_with = "resume")]
    pub pipeline: Option<PathBuf>,
    /// Output folder for run.mcap, the report and figures.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Reuse a saved specimen (specimen.pb.zst from `itzdem specimen`) instead of generating.
    #[arg(long, conflicts_with = "resume")]
    pub specimen: Option<PathBuf>,
    /// Override the pipeline's seed (the same as `--set seed=N`).
    #[arg(long, conflicts_with = "resume")]
    pub seed: Option<u64>,
    /// Override a pipeline value, e.g. `--set experiment.platen_velocity_m_s=0.01` (repeatable,
    /// applied in order; the log records the merged pipeline).
    #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with = "resume")]
    pub set: Vec<String>,
    /// Continue the interrupted run in DIR from DIR/checkpoint.pb.zst (its pipeline, seed and
    /// specimen come from the checkpoint and DIR/run.mcap) into a new segment DIR/run.K.mcap.
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Skip the analysis after the run.
    #[arg(long)]
    pub no_analyze: bool,
    /// The build of the contact loop, as for `itzdem bench` (default auto: the fastest the
    /// CPU has); the log and the report name the one that ran. The results are the same bits.
    #[arg(long, default_value = "auto", value_parser = crate::cmd_bench::parse_kernel)]
    pub kernel: Kernel,
}

/// The `--set` list with `--seed N` as `seed=N` after the others, so the pipeline text that
/// logs and specimen files store has the seed that ran.
pub fn with_seed(sets: &[String], seed: Option<u64>) -> Vec<String> {
    sets.iter()
        .cloned()
        .chain(seed.map(|s| format!("seed={s}")))
        .collect()
}

/// Check the output folder before any work: create it and prove it is writable.
pub fn prepare_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let probe = dir.join(".itzdem-write-test");
    std::fs::write(&probe, b"ok").map_err(|e| Error::io(dir, e))?;
    std::fs::remove_file(&probe).map_err(|e| Error::io(&probe, e))?;
    Ok(())
}

/// Removes what a previous run left in `dir` that would be taken for part of the new run:
/// its checkpoint and its resumed log segments (`run.K.mcap`).
fn remove_stale_run_files(dir: &Path) -> Result<()> {
    checkpoint::remove(&dir.join(checkpoint::FILE_NAME))?;
    for p in chain::segment_paths(dir)? {
        if p.file_name().and_then(|n| n.to_str()) != Some(chain::FIRST_SEGMENT) {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(())
}

fn report_run(o: &experiment::uniaxial::RunOutcome, quiet: bool) {
    if quiet {
        return;
    }
    // Mass scaling and the specimen decide the step; say what the run took.
    let mut stepping = String::new();
    let (scaled, added) = o.selective_mass;
    if scaled > 0 {
        stepping += &format!(
            ", {scaled} aggregate particles heavier by {:.1} % of the aggregate's mass",
            100.0 * added
        );
    }
    eprintln!(
        "run: {} steps in {:.1} s (dt {:.3e} s{}), peak {:.2} MPa at strain {:.3e}, {} cracks, end: {}",
        o.steps,
        o.wall_seconds,
        o.timestep,
        stepping,
        o.peak_stress_mpa,
        o.peak_strain,
        o.cracks,
        o.end.label()
    );
    if o.segment_seconds > 0.0 {
        let share = |s: f64| 100.0 * s / o.segment_seconds;
        let [rebuild, contacts, platens, integrate] = o.stage_seconds;
        eprintln!(
            "time ({}): contacts (with the integration, where fused) {:.1} %, gather and \
             integration {:.1} %, neighbour rebuilds {:.1} % \
             ({} in all), platens and breaks {:.1} %, set-up, sampling and recording {:.1} %",
            o.kernel,
            share(contacts),
            share(integrate),
            share(rebuild),
            o.rebuilds,
            share(platens),
            share(o.segment_seconds - o.stage_seconds.iter().sum::<f64>()),
        );
    }
    if o.checkpoints > 0 {
        eprintln!(
            "checkpoints: {} written, last {:.2} MB, {:.2} s in all",
            o.checkpoints,
            o.checkpoint_bytes as f64 / 1e6,
            o.checkpoint_seconds
        );
    }
}

/// `itzdem run --resume DIR`.
fn resume(dir: &Path, args: &RunArgs, interrupt: Arc<AtomicBool>, ranks: &World) -> Result<bool> {
    let root = is_root(ranks);
    let r = checkpoint::prepare_resume(dir)?;
    if let Some(c) = ranks {
        // Every rank has read the chain before rank 0 starts the new segment.
        c.barrier();
    }
    if root {
        prepare_out_dir(dir)?;
    }
    let quiet = args.quiet || !root;
    if !quiet {
        eprintln!(
            "resume: {} from step {} into {}",
            dir.display(),
            r.checkpoint.engine.as_ref().map_or(0, |e| e.step),
            r.segment_path.display()
        );
    }
    let rec_opts = RecorderOptions {
        viz: r.pipeline.pipeline.recording.viz,
        ..RecorderOptions::default()
    };
    let opts = RunOptions {
        quiet,
        interrupt,
        checkpoint: root.then(|| dir.join(checkpoint::FILE_NAME)),
        ranks: ranks.clone(),
        kernel: args.kernel,
    };
    let (o, bytes) = experiment::resume_to_log(&r, rec_opts, &opts)?;
    let done = matches!(o.end, EndReason::Failed | EndReason::MaxStrain);
    if !root {
        return Ok(done);
    }
    report_run(&o, args.quiet);
    println!(
        "log: {} ({:.1} MB), segment {} of {}",
        r.segment_path.display(),
        bytes as f64 / 1e6,
        r.chain.len(),
        dir.display()
    );
    if !args.no_analyze {
        itzdem::analysis::analyze_logs(&r.chain, None, dir)?;
        println!("report: {}", dir.join("report.md").display());
        println!("figures: {}", dir.display());
    }
    Ok(done)
}

/// Whether this process writes the run's files and speaks: the only one, or rank 0.
fn is_root(ranks: &World) -> bool {
    ranks.as_ref().is_none_or(|c| c.rank() == 0)
}

pub fn run(args: RunArgs, interrupt: Arc<AtomicBool>, ranks: &World) -> Result<bool> {
    if let Some(dir) = args.resume.clone() {
        return resume(&dir, &args, interrupt, ranks);
    }
    let root = is_root(ranks);
    let lp = LoadedPipeline::load(args.pipeline.as_deref())?
        .with_overrides(&with_seed(&args.set, args.seed))?;
    if root {
        prepare_out_dir(&args.out)?;
        remove_stale_run_files(&args.out)?;
    }
    // Every rank builds the same specimen and takes the same steps; rank 0 alone writes.
    let quiet = args.quiet || !root;
    let say = |s: &str| {
        if !quiet {
            eprintln!("{s}");
        }
    };

    let spec = match &args.specimen {
        Some(path) => {
            let s = specimen::io::load(path)?;
            let differ = specimen::io::recipe_differences(&s, &lp.pipeline);
            if !differ.is_empty() {
                // Shown with --quiet too: the run is not what the pipeline file describes.
                eprintln!(
                    "itzdem: warning: {} does not match {} in {}; the run uses the file's specimen",
                    path.display(),
                    lp.source,
                    differ.join(", ")
                );
            }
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
            if root {
                specimen::write_outputs(&s, &summary, &args.out)?;
            }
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
    let opts = RunOptions {
        quiet,
        interrupt,
        checkpoint: root.then(|| args.out.join(checkpoint::FILE_NAME)),
        ranks: ranks.clone(),
        kernel: args.kernel,
    };
    let (o, bytes) = experiment::run_to_log(&spec, &lp, &log_path, rec_opts, &opts)?;
    let done = matches!(o.end, EndReason::Failed | EndReason::MaxStrain);
    if !root {
        return Ok(done);
    }
    report_run(&o, quiet);
    println!("log: {} ({:.1} MB)", log_path.display(), bytes as f64 / 1e6);

    if !args.no_analyze {
        let report = itzdem::analysis::analyze_log(&log_path, None, &args.out)?;
        println!("report: {}", args.out.join("report.md").display());
        println!("figures: {}", args.out.display());
        let _ = report;
    }
    Ok(done)
}
