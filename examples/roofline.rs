//! Memory roofline of the full-scale step (`docs/performance.md`, "Roofline of the full-scale
//! step"): `cargo run --release --example roofline -- [PIPELINE] [ROUNDS] [SMALL]` (defaults
//! `pipelines/paper-fast.toml`, 10, 60000) builds the specimen and prints the DRAM bytes per
//! step of the fused pass from the model of that section (array by array, from this
//! specimen's counts) and where the j side of the bonds lies along the particle order. Then it
//! takes turns, ROUNDS times, between a STREAM copy and triad (256 MiB per array, best of
//! three, on the global rayon pool: `RAYON_NUM_THREADS` sets its size) and 20 loaded steps, so
//! that the step and the bandwidth it is held against are measured in the same minutes. Each
//! round prints the step's time, the bandwidth, the step as a multiple of its memory floor
//! (bytes per step over that round's bandwidth), and the time per contact against that of the
//! same specimen scaled to about SMALL particles (its arrays in L3; 0 = none), stepped in the
//! same round. Bytes are counted as STREAM counts them: read plus written, no write-allocate.
use itzdem::bench::scale_pipeline;
use itzdem::config::LoadedPipeline;
use itzdem::engine::{Engine, EngineParams};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// Particles per parallel work item of the engine (`PARTICLE_CHUNK`).
const CHUNK: usize = 2048;
/// Loaded steps per round.
const STEPS: usize = 20;

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// The largest (`hi`) or smallest value.
fn best_of(v: &[f64], hi: bool) -> f64 {
    v.iter()
        .copied()
        .fold(if hi { 0.0 } else { f64::INFINITY }, |m, x| {
            if hi { m.max(x) } else { m.min(x) }
        })
}

fn main() -> itzdem::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map_or("pipelines/paper-fast.toml", |s| s.as_str());
    let rounds: usize = args.get(1).map_or(10, |s| s.parse().expect("ROUNDS"));
    let small_n: usize = args.get(2).map_or(60_000, |s| s.parse().expect("SMALL"));
    let lp = LoadedPipeline::load(Some(Path::new(path)))?
        .with_overrides(&["solver.adaptive_rate.enabled=false".to_string()])?;
    let (specimen, _) = itzdem::specimen::build(&lp)?;
    let engine = |specimen: &itzdem::specimen::Specimen, lp: &LoadedPipeline| {
        let p = &lp.pipeline;
        let mut e = Engine::new(specimen, &EngineParams::from_pipeline(p))?;
        e.install_platens();
        e.set_platen_velocity(p.experiment.platen_velocity_m_s);
        for _ in 0..20 {
            e.step()?;
        }
        itzdem::Result::Ok(e)
    };
    let mut e = engine(&specimen, &lp)?;
    let (n, c) = (e.num_particles(), e.num_contacts());
    // The same specimen scaled down until its arrays fit in L3, stepped in the same rounds:
    // if the full-scale step were bound by DRAM, its time per contact would be well above
    // this one's.
    let mut small = if small_n > 0 {
        let lps = scale_pipeline(&lp, small_n)?;
        let (s, _) = itzdem::specimen::build(&lps)?;
        Some(engine(&s, &lps)?)
    } else {
        None
    };

    // Where the j side of each bond lies: its distance along the (Hilbert) particle order,
    // and whether it falls in a later chunk (a cross slot).
    let b = &specimen.bonds;
    let mut dist: Vec<f64> = Vec::with_capacity(b.len());
    let mut cross = 0usize;
    let mut slotted = vec![false; n];
    for (&i, &j) in b.i.iter().zip(&b.j) {
        let (i, j) = (i.min(j) as usize, i.max(j) as usize);
        dist.push((j - i) as f64);
        if j / CHUNK != i / CHUNK {
            cross += 1;
            slotted[j] = true;
        }
    }
    let receivers = slotted.iter().filter(|&&s| s).count();
    // Bonds installed across an overlap, whose reference gap g0 is not zero.
    let pt = &specimen.particles;
    let overlapped =
        b.i.iter()
            .zip(&b.j)
            .filter(|&(&i, &j)| {
                let (i, j) = (i as usize, j as usize);
                let d = (pt.x[j] - pt.x[i]).hypot(pt.y[j] - pt.y[i]);
                d - pt.radius[i] - pt.radius[j] < 0.0
            })
            .count();
    dist.sort_by(f64::total_cmp);
    let q = |f: f64| dist[((dist.len() - 1) as f64 * f) as usize];
    let within = |d: f64| dist.partition_point(|&x| x < d) as f64 / dist.len() as f64;
    println!(
        "{n} particles, {c} contacts, {} bonds; bond j - i along the order: median {:.0}, \
         90 % {:.0}, 99 % {:.0}, 99.9 % {:.0}, max {:.0}; within 680 (the six j-side arrays in \
         32 KiB of L1) {:.1} %, within 10,900 (in 512 KiB of L2) {:.1} %; bonds into a later \
         chunk {cross} ({:.2} %), received by {receivers} particles; bonds with g0 != 0 \
         (installed overlapped) {overlapped} ({:.1} %)",
        b.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        q(0.999),
        dist[dist.len() - 1],
        100.0 * within(680.0),
        100.0 * within(10_900.0),
        100.0 * cross as f64 / b.len() as f64,
        100.0 * overlapped as f64 / b.len() as f64
    );

    // The model: (array, bytes per element, read, written, elements per step).
    let cr = cross as f64 * c as f64 / b.len() as f64;
    let (nf, cf) = (n as f64, c as f64);
    let rows: [(&str, f64, bool, bool, f64); 14] = [
        ("hist (fs, bond fn fs m)", 32.0, true, true, cf),
        ("g0", 8.0, true, false, cf),
        ("pairs (i, j)", 8.0, true, false, cf),
        ("cj", 4.0, true, false, cf),
        ("x, y, vx, vy, omega", 40.0, true, true, nf),
        ("theta", 8.0, true, true, nf),
        ("radius", 8.0, true, false, nf),
        ("inv_mass, inv_inertia", 16.0, true, false, nf),
        ("x_ref, y_ref", 16.0, true, false, nf),
        ("fx, fy, torque", 24.0, false, true, nf),
        ("out (cross slots)", 24.0, true, true, cr),
        ("adj (per cross slot)", 4.0, true, false, cr),
        ("slotted, adj_start (per slot)", 8.0, true, false, cr),
        ("deferred (per slot)", 9.0, true, false, cr),
    ];
    let mut total = 0.0;
    println!("array | bytes/elem | access | elements/step | MB/step");
    for (name, bytes, r, w, elems) in rows {
        let mb = bytes * elems * (f64::from(u8::from(r)) + f64::from(u8::from(w))) / 1e6;
        total += mb;
        let rw = match (r, w) {
            (true, true) => "R+W",
            (true, false) => "R",
            _ => "W",
        };
        println!("{name} | {bytes} | {rw} | {elems:.0} | {mb:.2}");
    }
    println!("total {total:.1} MB/step (STREAM counting, no write-allocate)");

    // Turns: bandwidth, then steps.
    let len = 1usize << 25;
    let a = vec![1.0f64; len];
    let mut bb = vec![2.0f64; len];
    let cc = vec![0.5f64; len];
    const PIECE: usize = 1 << 16;
    let (mut copy, mut triad, mut step) = (vec![], vec![], vec![]);
    let mut per_contact: Vec<[f64; 2]> = vec![];
    let gb = (len * 8) as f64 / 1e9;
    for r in 0..rounds {
        // Best of three of each, as the load of the other processes comes and goes.
        let (mut cp, mut tr) = (0.0f64, 0.0f64);
        for _ in 0..3 {
            let t = Instant::now();
            bb.par_chunks_mut(PIECE)
                .zip(a.par_chunks(PIECE))
                .for_each(|(b, a)| b.copy_from_slice(a));
            cp = cp.max(2.0 * gb / t.elapsed().as_secs_f64());
            let t = Instant::now();
            bb.par_chunks_mut(PIECE)
                .zip(a.par_chunks(PIECE).zip(cc.par_chunks(PIECE)))
                .for_each(|(b, (a, c))| {
                    for k in 0..b.len() {
                        b[k] = a[k] + 3.0 * c[k];
                    }
                });
            tr = tr.max(3.0 * gb / t.elapsed().as_secs_f64());
            std::hint::black_box(&bb);
        }
        copy.push(cp);
        triad.push(tr);
        let t = Instant::now();
        for _ in 0..STEPS {
            e.step()?;
        }
        step.push(1e3 * t.elapsed().as_secs_f64() / STEPS as f64);
        let (cp, tr, ms) = (copy[r], triad[r], step[r]);
        let ns_full = 1e6 * ms / c as f64;
        let mut line = format!(
            "round {r}: copy {cp:.1} GB/s  triad {tr:.1} GB/s  step {ms:.2} ms  ({:.1} GB/s \
             moved; {:.2}x the copy floor, {:.2}x the triad floor)  {ns_full:.1} ns/contact",
            total / ms,
            ms / (total / cp),
            ms / (total / tr)
        );
        if let Some(s) = small.as_mut() {
            let steps = STEPS * n / s.num_particles();
            let t = Instant::now();
            for _ in 0..steps {
                s.step()?;
            }
            let ns = 1e9 * t.elapsed().as_secs_f64() / (steps * s.num_contacts()) as f64;
            per_contact.push([ns_full, ns]);
            line += &format!(
                "; {} particles {ns:.1} ns/contact (full / small {:.2})",
                s.num_particles(),
                ns_full / ns
            );
        }
        println!("{line}");
    }
    if !per_contact.is_empty() {
        let r: Vec<f64> = per_contact.iter().map(|[f, s]| f / s).collect();
        println!(
            "ns per contact, full scale over the L3-resident specimen: best {:.2} median {:.2}",
            best_of(&r, false),
            median(&r)
        );
    }
    let ratios: Vec<f64> = step
        .iter()
        .zip(&copy)
        .map(|(ms, cp)| ms / (total / cp))
        .collect();
    println!(
        "{} threads, {rounds} rounds: copy best {:.1} median {:.1} GB/s; triad best {:.1} \
         median {:.1} GB/s; step best {:.2} median {:.2} ms; floor at the best copy {:.2} ms; \
         step over its round's copy floor: best {:.2} median {:.2}; rebuilds {}",
        rayon::current_num_threads(),
        best_of(&copy, true),
        median(&copy),
        best_of(&triad, true),
        median(&triad),
        best_of(&step, false),
        median(&step),
        total / best_of(&copy, true),
        best_of(&ratios, false),
        median(&ratios),
        e.rebuild_count()
    );
    Ok(())
}
