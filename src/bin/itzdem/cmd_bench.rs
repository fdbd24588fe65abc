//! `itzdem bench`: time loaded solver steps on a synthetic bonded specimen.
use itzdem::config::LoadedPipeline;
use itzdem::engine::bench::{bench_specimen, run_bench};
use std::path::PathBuf;

/// Arguments of `itzdem bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Number of particles in the synthetic specimen (the paper: ~259,000).
    #[arg(long, default_value_t = 259_000)]
    pub particles: usize,
    /// Timed steps (after 20 warm-up steps).
    #[arg(long, default_value_t = 200)]
    pub steps: u64,
    /// Seed of the synthetic specimen.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pipeline for materials and loading (default: the embedded small pipeline).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs the benchmark and prints the report.
pub fn run(a: &BenchArgs) -> itzdem::Result<()> {
    let p = LoadedPipeline::load(a.pipeline.as_deref())?.pipeline;
    let specimen = bench_specimen(a.particles, a.seed);
    let r = run_bench(&specimen, &p, 20, a.steps)?;
    if a.json {
        let v = serde_json::json!({
            "particles": r.particles,
            "contacts": r.contacts,
            "steps": r.steps,
            "ms_per_step": r.ms_per_step,
            "mcups": r.mcups,
            "threads": r.threads,
            "peak_rss_mb": r.peak_rss_mb,
            "cpu_ms_per_step": r.cpu_ms_per_step,
            "stage_ms": r.stage_ms,
        });
        println!("{v}");
    } else {
        println!(
            "particles {}  contacts {}  steps {}  {:.3} ms/step  {:.1} M contact-updates/s  \
             threads {}  peak RSS {:.1} MB  CPU {:.3} ms/step",
            r.particles,
            r.contacts,
            r.steps,
            r.ms_per_step,
            r.mcups,
            r.threads,
            r.peak_rss_mb,
            r.cpu_ms_per_step
        );
        println!(
            "stages (ms/step): rebuild {:.3}  contacts {:.3}  platens+breaks {:.3}  gather+integrate {:.3}",
            r.stage_ms[0], r.stage_ms[1], r.stage_ms[2], r.stage_ms[3]
        );
    }
    Ok(())
}
