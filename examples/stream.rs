//! STREAM-like memory bandwidth probe (`cargo run --release --example stream`): copy and
//! triad over 64 Mi f64 (512 MiB per array), best of 5, on 1 and 2 rayon threads. Bytes are
//! counted as STREAM does (read + written, no write-allocate), so the numbers compare with
//! the solver's bytes per step.
use rayon::prelude::*;
use std::time::Instant;
fn main() {
    let n = 1 << 26;
    let a = vec![1.0f64; n];
    let mut b = vec![2.0f64; n];
    let c = vec![0.5f64; n];
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut best_copy = f64::INFINITY;
            let mut best_triad = f64::INFINITY;
            for _ in 0..5 {
                let t = Instant::now();
                b.par_chunks_mut(1 << 16).zip(a.par_chunks(1 << 16)).for_each(|(b, a)| b.copy_from_slice(a));
                best_copy = best_copy.min(t.elapsed().as_secs_f64());
                let t = Instant::now();
                b.par_chunks_mut(1 << 16)
                    .zip(a.par_chunks(1 << 16).zip(c.par_chunks(1 << 16)))
                    .for_each(|(b, (a, c))| for k in 0..b.len() { b[k] = a[k] + 3.0 * c[k]; });
                best_triad = best_triad.min(t.elapsed().as_secs_f64());
            }
            let gb = (n * 8) as f64 / 1e9;
            println!("threads {threads}: copy {:.1} GB/s  triad {:.1} GB/s (STREAM counting, no write-allocate)",
                2.0 * gb / best_copy, 3.0 * gb / best_triad);
        });
    }
    std::hint::black_box(&b);
}
