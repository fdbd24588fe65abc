//! `cargo bench --bench step`: loaded solver steps on the real (paper pipeline) specimen at
//! three sizes (the same kernel as `itzdem bench`), to show the cost per contact stays flat.
use itzdem::bench::{paper_specimen, run_bench};

fn main() {
    // `cargo test --benches` passes no arguments worth honouring; keep that run short.
    let quick = std::env::args().any(|a| a == "--test");
    let sizes: &[Option<usize>] = if quick {
        &[Some(2_000)]
    } else {
        &[Some(25_000), Some(100_000), None]
    };
    for &n in sizes {
        let (s, lp) = paper_specimen(n).expect("bench specimen");
        let steps = if quick { 5 } else { 100 };
        let r = run_bench(&s, &lp.pipeline, 10, steps, 0, &[], &None).expect("bench run");
        println!(
            "particles {:>7}  contacts {:>7}  {:8.3} ms/step  CPU {:8.3} ms/step  {:6.1} MCUPS  threads {}  peak RSS {:.0} MB",
            r.particles,
            r.contacts,
            r.ms_per_step,
            r.cpu_ms_per_step,
            r.mcups,
            r.threads,
            r.peak_rss_mb
        );
    }
}
