//! `cargo bench --bench step`: loaded solver steps on synthetic bonded specimens of three
//! sizes (the same kernel as `itzdem bench`), to show the cost per contact stays flat.
use itzdem::config::LoadedPipeline;
use itzdem::engine::bench::{bench_specimen, run_bench};

fn main() {
    // `cargo test --benches` passes no arguments worth honouring; keep that run short.
    let quick = std::env::args().any(|a| a == "--test");
    let p = LoadedPipeline::load(None)
        .expect("embedded pipeline")
        .pipeline;
    let sizes: &[usize] = if quick {
        &[2_000]
    } else {
        &[25_000, 100_000, 259_000]
    };
    for &n in sizes {
        let s = bench_specimen(n, 1);
        let steps = if quick { 5 } else { 100 };
        let r = run_bench(&s, &p, 10, steps).expect("bench run");
        println!(
            "particles {:>7}  contacts {:>7}  {:8.3} ms/step  {:6.1} MCUPS  threads {}  peak RSS {:.0} MB",
            r.particles, r.contacts, r.ms_per_step, r.mcups, r.threads, r.peak_rss_mb
        );
    }
}
