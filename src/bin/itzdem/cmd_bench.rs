//! `itzdem bench`: time loaded solver steps on the real specimen (the builder's output for the
//! paper pipeline, radii scaled to the requested particle count).
use itzdem::bench::{ROUND_STEPS, Variant, paper_pipeline, run_bench, scale_pipeline};
use itzdem::config::LoadedPipeline;
use itzdem::engine::Kernel;
use std::path::PathBuf;

/// Arguments of `itzdem bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// About this many particles: radii and bond gap are scaled by one factor (default: the
    /// pipeline's own radii; the paper pipeline gives ~259,000).
    #[arg(long)]
    pub particles: Option<usize>,
    /// Timed steps (after 20 warm-up steps).
    #[arg(long, default_value_t = 200)]
    pub steps: u64,
    /// Synchronise the particles and gather the bonds' forces every this many timed steps, as
    /// a run does for each log frame of particles and bonds (0: only the synchronisation
    /// after the last).
    #[arg(long, default_value_t = 0)]
    pub sync_every: u64,
    /// Specimen seed (default: the pipeline's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Pipeline for specimen, materials and loading (default: the embedded paper pipeline).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Override a pipeline value, e.g. `--set experiment.platen_velocity_m_s=0.01` (repeatable,
    /// applied in order, before `--particles` scales the radii).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// The build of the contact loop and the integration: auto (the fastest the CPU has:
    /// lanes-avx512, else lanes-avx2, else scalar-portable), lanes-avx512, lanes-avx2,
    /// lanes-portable, scalar-avx512, scalar-avx2 or scalar-portable. A build the CPU lacks
    /// runs as the next narrower one of its kind; the report names the one that ran. The
    /// results are the same bit for bit (compare `state_digest`).
    #[arg(long, default_value = "auto", value_parser = parse_kernel)]
    pub kernel: Kernel,
    /// Do not prefetch the j-side particle state and the histories in the contact loop (same
    /// results, to time what the prefetch gives).
    #[arg(long)]
    pub no_prefetch: bool,
    /// Run the integration as its own pass after the contacts instead of fused into the
    /// contact pass (same results, to time what the fusion gives).
    #[arg(long)]
    pub no_fuse: bool,
    /// Time the default step, the same with the integration as its own pass and without
    /// prefetch, and, unfused, every other build the CPU runs (lanes and scalar) on one run,
    /// taking turns every 20 steps, so the machine's drift hits all alike.
    #[arg(long, conflicts_with_all = ["kernel", "no_prefetch", "no_fuse"])]
    pub compare: bool,
}

pub fn parse_kernel(s: &str) -> Result<Kernel, String> {
    s.parse()
}

/// Runs the benchmark and prints the report.
pub fn run(a: &BenchArgs, ranks: &itzdem::ranks::World) -> itzdem::Result<()> {
    let root = ranks.as_ref().is_none_or(|c| c.rank() == 0);
    let mut lp = match &a.pipeline {
        None => paper_pipeline(None)?,
        Some(path) => LoadedPipeline::load(Some(path))?,
    }
    .with_overrides(&crate::cmd_run::with_seed(&a.set, a.seed))?;
    if let Some(n) = a.particles {
        lp = scale_pipeline(&lp, n)?;
    }
    let t = std::time::Instant::now();
    let (specimen, _) = itzdem::specimen::build(&lp)?;
    if !a.json && root {
        println!(
            "specimen: {} particles, {} bonds, built in {:.1} s ({})",
            specimen.particles.len(),
            specimen.bonds.len(),
            t.elapsed().as_secs_f64(),
            lp.source
        );
    }
    let variants: Vec<Variant> = if a.compare {
        Variant::comparison()
    } else {
        vec![Variant {
            kernel: a.kernel,
            prefetch: !a.no_prefetch,
            fuse: !a.no_fuse,
        }]
    };
    let r = run_bench(
        &specimen,
        &lp.pipeline,
        20,
        a.steps,
        a.sync_every,
        &variants,
        ranks,
    )?;
    if !root {
        return Ok(());
    }
    let m = r.memory;
    if a.json {
        let mut v = serde_json::json!({
            "particles": r.particles,
            "contacts": r.contacts,
            "steps": r.steps,
            "ms_per_step": r.ms_per_step,
            "mcups": r.mcups,
            "threads": r.threads,
            "peak_rss_mb": r.peak_rss_mb,
            "rank_rss_mb": r.rank_rss_mb,
            "rank_peak_rss_mb": r.rank_peak_rss_mb,
            "cpu_ms_per_step": r.cpu_ms_per_step,
            "stage_ms": r.stage_ms,
            "timestep_s": r.timestep,
            "rigid_bodies": r.rigid_bodies,
            "kernel": r.kernel,
            "prefetch": variants[0].prefetch,
            "fused": variants[0].fuse,
            "state_digest": format!("{:016x}", r.state_digest),
            "ranks": r.ranks,
            "rebuilds": r.rebuilds,
            "exchange_ms_per_step": r.exchange_ms,
            "exchange_bytes_per_step": r.exchange_bytes,
            "sync_ms_per_step": r.sync_ms,
            "sync_bytes_per_step": r.sync_bytes,
            "rank_sync_bytes_per_step": r.rank_sync_bytes,
            "engine_bytes": {
                "particles": m.particles,
                "contacts": m.contacts,
                "slots": m.slots,
                "bonds": m.bonds,
                "scratch": m.scratch,
                "total": m.total(),
                "per_particle": m.total() as f64 / r.particles.max(1) as f64,
            },
        });
        if a.compare {
            v["round_steps"] = ROUND_STEPS.into();
            v["variants"] = r
                .variants
                .iter()
                .map(|t| {
                    serde_json::json!({
                        "variant": t.variant.label(),
                        "steps": t.steps,
                        "ms_per_step": t.ms_per_step,
                        "contact_ms_per_step": t.contact_ms,
                    })
                })
                .collect();
        }
        println!("{v}");
    } else {
        println!(
            "particles {}  contacts {}  steps {}  {:.3} ms/step  {:.1} M contact-updates/s  \
             threads {}  kernel {}  peak RSS {:.1} MB  CPU {:.3} ms/step",
            r.particles,
            r.contacts,
            r.steps,
            r.ms_per_step,
            r.mcups,
            r.threads,
            r.kernel,
            r.peak_rss_mb,
            r.cpu_ms_per_step
        );
        println!(
            "stages (ms/step): rebuild {:.3}  contacts {:.3}  platens+breaks {:.3}  gather+integrate {:.3}{}",
            r.stage_ms[0],
            r.stage_ms[1],
            r.stage_ms[2],
            r.stage_ms[3],
            if r.fused {
                "  (fused: the contacts include the integration of all but the deferred particles)"
            } else {
                ""
            }
        );
        println!(
            "timestep {:.4e} s  aggregate bodies {}  simulated {:.3} us per wall second  \
             state digest {:016x}",
            r.timestep,
            r.rigid_bodies,
            1e6 * r.timestep / (1e-3 * r.ms_per_step),
            r.state_digest
        );
        let gb = |b: u64| b as f64 / 1e9;
        println!(
            "engine arrays {:.3} GB ({:.0} bytes per particle): particles {:.3}  contacts {:.3}  \
             slots {:.3}  bonds {:.3}  scratch {:.3}",
            gb(m.total()),
            m.total() as f64 / r.particles.max(1) as f64,
            gb(m.particles),
            gb(m.contacts),
            gb(m.slots),
            gb(m.bonds),
            gb(m.scratch)
        );
        if a.compare {
            println!("variants, taking turns every {ROUND_STEPS} steps on this run:");
            for t in &r.variants {
                println!(
                    "  {:<30} {:>5} steps  {:.3} ms/step  contacts {:.3} ms/step",
                    t.variant.label(),
                    t.steps,
                    t.ms_per_step,
                    t.contact_ms
                );
            }
        }
    }
    Ok(())
}
