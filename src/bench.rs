//! Solver benchmark: the real specimen at about N particles and timed loaded steps.
//!
//! [`paper_specimen`] builds the paper's specimen (pipelines/paper.toml, embedded) with the
//! real builder, radii and bond gap scaled by one factor so that about N particles result:
//! same box, aggregates, grading, Hilbert particle order and coordination, so the bench times
//! the contact mix and memory layout of a real run.
//!
//! `bench_specimen` is the older synthetic stand-in (quick to build): a jittered (not regular) dense
//! disk assembly with radii in [0.20, 0.25] mm, bonds at the smallest gaps (about 2.2 per
//! particle), circular aggregates over ~40 % of the area and the ITZ layer-sum classes around
//! them, so the contact mix resembles the real model.
use crate::config::{LoadedPipeline, Pipeline};
use crate::engine::{Engine, EngineParams, Kernel, Memory};
use crate::error::{Error, Result};
use crate::material::ContactClass;
use crate::ranks::World;
use crate::specimen::{Aggregate, Bonds, Particles, Phase, Specimen};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::time::Instant;

/// Target bonds per particle (the paper's 578k / 259k).
const BONDS_PER_PARTICLE: f64 = 2.23;

/// The paper's pipeline, the bench's default material and specimen recipe.
pub const PAPER_PIPELINE: &str = include_str!("../pipelines/paper.toml");

/// Solid fraction the non-overlapping packing reaches (pipelines/paper.toml), for the count.
const PACKED_FRACTION: f64 = 0.825;

/// The paper pipeline with radii and bond gap scaled so the builder gives about `n` particles
/// (see [`scale_pipeline`]); `None` keeps the paper's own radii (~259k particles).
pub fn paper_pipeline(n: Option<usize>) -> Result<LoadedPipeline> {
    let base = LoadedPipeline::from_text(PAPER_PIPELINE, "<embedded paper.toml>")?;
    match n {
        None => Ok(base),
        Some(n) => scale_pipeline(&base, n),
    }
}

/// `base` with radii and bond gap scaled by one factor so that its specimen has about `n`
/// particles: `n ~ area * 0.825 / ((1 - overlap)^2 pi r_mean^2)`. Box, aggregates, materials
/// and the overlap are kept.
pub fn scale_pipeline(base: &LoadedPipeline, n: usize) -> Result<LoadedPipeline> {
    let mut p = base.pipeline.clone();
    let area = p.specimen.width_mm * p.specimen.height_mm;
    let r_mean = 0.5 * (p.particles.radius_min_mm + p.particles.radius_max_mm);
    let fraction = PACKED_FRACTION / (1.0 - p.particles.overlap).powi(2);
    let target = (area * fraction / (std::f64::consts::PI * n.max(1) as f64)).sqrt();
    let s = target / r_mean;
    p.particles.radius_min_mm *= s;
    p.particles.radius_max_mm *= s;
    p.particles.bond_gap_mm *= s;
    let text = toml::to_string(&p).map_err(|e| Error::Other(format!("bench pipeline: {e}")))?;
    LoadedPipeline::from_text(&text, &format!("{} scaled to ~{n} particles", base.source))
}

/// The solver parameters of the paper's pipeline (its materials, ITZ, solver and platens),
/// the bench's default; unit tests of the engine build from these, not from a pipeline file.
pub fn paper_params() -> Result<EngineParams> {
    Ok(EngineParams::from_pipeline(&paper_pipeline(None)?.pipeline))
}

/// The real specimen of [`paper_pipeline`]`(n)` and that pipeline.
pub fn paper_specimen(n: Option<usize>) -> Result<(Specimen, LoadedPipeline)> {
    let lp = paper_pipeline(n)?;
    let (s, _) = crate::specimen::build(&lp)?;
    Ok((s, lp))
}

/// A synthetic bonded specimen of about `n` particles (a fraction of a per cent fewer).
pub fn bench_specimen(n: usize, seed: u64) -> Specimen {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut lat = JitteredLattice::new(n.max(4), &mut rng);
    let radius = lat.draw_radii(&mut rng);
    let n = radius.len();
    let aggregates = place_aggregates(lat.width, lat.height, &mut rng);
    let aggregate_id = aggregate_ids(&lat.x, &lat.y, &aggregates);
    let pairs = smallest_gap_pairs(&lat, &radius);
    let layer = itz_layers(n, &pairs, &aggregate_id);
    let bonds = Bonds {
        i: pairs.iter().map(|p| p.0).collect(),
        j: pairs.iter().map(|p| p.1).collect(),
        class: pairs
            .iter()
            .map(|&(i, j)| ContactClass::from_layer_sum(layer[i as usize], layer[j as usize]))
            .collect(),
    };
    let JitteredLattice {
        x,
        y,
        width,
        height,
        ..
    } = lat;
    Specimen {
        width,
        height,
        seed,
        pipeline_toml: String::new(),
        particles: Particles {
            x,
            y,
            radius,
            phase: aggregate_id
                .iter()
                .map(|&a| Phase::of_aggregate_id(a))
                .collect(),
            itz_layer: layer,
            aggregate_id,
        },
        bonds,
        aggregates,
    }
}

/// Radius range of [`bench_specimen`]'s particles.
const BENCH_RADII: (f64, f64) = (0.20e-3, 0.25e-3);

/// The particle sites of [`bench_specimen`]: a triangular lattice of spacing `a`, jittered.
struct JitteredLattice {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Sites per lattice row.
    cols: usize,
    /// Lattice spacing.
    a: f64,
    width: f64,
    height: f64,
}

impl JitteredLattice {
    /// `n` sites at spacing 2 R_max with a +-5 % jitter: overlaps stay rare and small.
    fn new(n: usize, rng: &mut ChaCha8Rng) -> Self {
        let a = 2.0 * BENCH_RADII.1;
        let row = a * 3f64.sqrt() / 2.0;
        let width = (n as f64 * a * row / 2.0).sqrt();
        let cols = ((width / a).round() as usize).max(2);
        let rows = n.div_ceil(cols);
        let width = cols as f64 * a;
        let height = rows as f64 * row + a;
        let mut x = Vec::with_capacity(n);
        let mut y = Vec::with_capacity(n);
        'fill: for r in 0..rows {
            for c in 0..cols {
                if x.len() == n {
                    break 'fill;
                }
                let shift = if r % 2 == 1 { 0.5 * a } else { 0.0 };
                x.push((c as f64 + 0.5) * a + shift + rng.random_range(-0.05..0.05) * a);
                y.push((r as f64 + 0.5) * row + rng.random_range(-0.05..0.05) * a);
            }
        }
        JitteredLattice {
            x,
            y,
            cols,
            a,
            width,
            height,
        }
    }

    /// Radii drawn in order, each capped so it does not overlap an earlier kept neighbour
    /// (lattice neighbours lie within cols + 3 indices); the rare site whose cap falls below
    /// R_min is dropped (and removed from the sites), so the assembly starts force-free.
    fn draw_radii(&mut self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let (rmin, rmax) = BENCH_RADII;
        let (x, y, cols) = (&mut self.x, &mut self.y, self.cols);
        let mut radius: Vec<f64> = Vec::with_capacity(x.len());
        let mut kept = 0usize;
        for k in 0..x.len() {
            let mut r = rng.random_range(rmin..rmax);
            for j in kept.saturating_sub(cols + 3)..kept {
                let d = (x[k] - x[j]).hypot(y[k] - y[j]);
                r = r.min(d - radius[j]);
            }
            if r >= rmin {
                x[kept] = x[k];
                y[kept] = y[k];
                radius.push(r);
                kept += 1;
            }
        }
        x.truncate(kept);
        y.truncate(kept);
        radius
    }
}

/// Circular aggregates (non-overlapping, spacing 1.1) over about 40 % of the area.
fn place_aggregates(width: f64, height: f64, rng: &mut ChaCha8Rng) -> Vec<Aggregate> {
    let mut aggregates: Vec<Aggregate> = Vec::new();
    let ra_max = (7.5e-3f64).min(width / 6.0);
    let ra_min = (2.5e-3f64).min(ra_max);
    let mut area = 0.0;
    for _ in 0..20_000 {
        if area > 0.4 * width * height {
            break;
        }
        let ra = rng.random_range(ra_min..=ra_max);
        let cx = rng.random_range(ra..(width - ra).max(ra + 1e-9));
        let cy = rng.random_range(ra..(height - ra).max(ra + 1e-9));
        let free = aggregates
            .iter()
            .all(|g| (g.centre[0] - cx).hypot(g.centre[1] - cy) > 1.1 * (g.radius + ra));
        if free {
            aggregates.push(Aggregate {
                id: aggregates.len() as u32,
                size_class: 0,
                centre: [cx, cy],
                radius: ra,
                vertices: Vec::new(),
            });
            area += std::f64::consts::PI * ra * ra;
        }
    }
    aggregates
}

/// Per particle the id of the (last) aggregate whose disk holds its centre, -1 for mortar.
fn aggregate_ids(x: &[f64], y: &[f64], aggregates: &[Aggregate]) -> Vec<i32> {
    let mut aggregate_id = vec![-1i32; x.len()];
    for k in 0..x.len() {
        for g in aggregates {
            let (dx, dy) = (x[k] - g.centre[0], y[k] - g.centre[1]);
            if dx * dx + dy * dy < g.radius * g.radius {
                aggregate_id[k] = g.id as i32;
            }
        }
    }
    aggregate_id
}

/// The bonded pairs, sorted: those with the smallest gaps among lattice neighbours (index
/// distance <= cols+1, centre distance < 1.3 a), [`BONDS_PER_PARTICLE`] per particle.
fn smallest_gap_pairs(lat: &JitteredLattice, radius: &[f64]) -> Vec<(u32, u32)> {
    let (x, y, n) = (&lat.x, &lat.y, radius.len());
    let mut cand: Vec<(f64, u32, u32)> = Vec::new();
    for i in 0..n {
        for j in i + 1..(i + lat.cols + 2).min(n) {
            let d = (x[j] - x[i]).hypot(y[j] - y[i]);
            let gap = d - radius[i] - radius[j];
            if d < 1.3 * lat.a {
                cand.push((gap, i as u32, j as u32));
            }
        }
    }
    cand.sort_by(|p, q| p.0.total_cmp(&q.0).then((p.1, p.2).cmp(&(q.1, q.2))));
    cand.truncate((BONDS_PER_PARTICLE * n as f64) as usize);
    let mut pairs: Vec<(u32, u32)> = cand.iter().map(|c| (c.1, c.2)).collect();
    pairs.sort_unstable();
    pairs
}

/// ITZ particle layers: BFS from aggregate particles (layer 0) through mortar along bonds,
/// up to layer 3; mortar farther away is layer 4.
fn itz_layers(n: usize, pairs: &[(u32, u32)], aggregate_id: &[i32]) -> Vec<u8> {
    let mut nbr: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &(i, j) in pairs {
        nbr[i as usize].push(j);
        nbr[j as usize].push(i);
    }
    let mut layer = vec![4u8; n];
    let mut queue = VecDeque::new();
    for k in 0..n {
        if aggregate_id[k] >= 0 {
            layer[k] = 0;
            queue.push_back(k);
        }
    }
    while let Some(k) = queue.pop_front() {
        if layer[k] >= 3 {
            continue;
        }
        for &q in &nbr[k] {
            let q = q as usize;
            if aggregate_id[q] < 0 && layer[q] > layer[k] + 1 {
                layer[q] = layer[k] + 1;
                queue.push_back(q);
            }
        }
    }
    layer
}

/// One configuration of the contact loop that a bench run times; every configuration gives
/// the same state bit for bit, only the time differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variant {
    pub kernel: Kernel,
    /// j-side prefetch ([`Engine::set_prefetch`]).
    pub prefetch: bool,
    /// The integration fused into the contact pass ([`Engine::set_fuse`]).
    pub fuse: bool,
}

impl Default for Variant {
    /// What a run uses.
    fn default() -> Self {
        Variant {
            kernel: Kernel::Auto,
            prefetch: true,
            fuse: true,
        }
    }
}

impl Variant {
    /// The variants `itzdem bench --compare` alternates: the default, the same unfused and
    /// unfused without prefetch, then unfused every other build this CPU runs as named
    /// ([`Kernel::ALL`] order: the lanes builds, then the scalar ones); all but the first
    /// unfused, so that they time the loops alone.
    pub fn comparison() -> Vec<Variant> {
        let unfused = |kernel, prefetch| Variant {
            kernel,
            prefetch,
            fuse: false,
        };
        let auto = Kernel::Auto.build();
        let mut v = vec![
            Variant::default(),
            unfused(Kernel::Auto, true),
            unfused(Kernel::Auto, false),
        ];
        for k in Kernel::ALL[1..].iter().copied() {
            if k.runs_here() && k != auto {
                v.push(unfused(k, true));
            }
        }
        v
    }

    /// The build that ran, then what differs from a run's: "lanes-avx2",
    /// "lanes-avx2-unfused", "lanes-avx2-noprefetch-unfused", "scalar-portable-unfused", ...
    pub fn label(self) -> String {
        let mut s = self.kernel.resolved().to_string();
        if !self.prefetch {
            s += "-noprefetch";
        }
        if !self.fuse {
            s += "-unfused";
        }
        s
    }
}

/// Steps per round when a bench run alternates variants: short enough that the machine's
/// drift (which on the VMs here moves single runs by 20 % within minutes) hits every
/// variant alike, long enough that the timer and the switch cost nothing.
pub const ROUND_STEPS: u64 = 20;

/// Time of one variant within a bench run.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantTiming {
    pub variant: Variant,
    pub steps: u64,
    pub ms_per_step: f64,
    /// Contact phase alone (ms per step).
    pub contact_ms: f64,
}

/// What `itzdem bench` reports.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    pub particles: usize,
    pub contacts: usize,
    pub steps: u64,
    pub ms_per_step: f64,
    /// Million contact updates per second.
    pub mcups: f64,
    pub threads: usize,
    /// Peak resident memory (MB), from VmHWM; 0 where /proc is unavailable.
    pub peak_rss_mb: f64,
    /// Per rank (one entry on one process): resident memory after the last timed step (MB,
    /// VmRSS) and its peak until then (VmHWM).
    pub rank_rss_mb: Vec<f64>,
    pub rank_peak_rss_mb: Vec<f64>,
    /// Process CPU time (all threads) per step (ms), from /proc/self/stat; on a busy machine
    /// this, divided by the threads, is closer to the uncontended wall time. 0 if unknown.
    pub cpu_ms_per_step: f64,
    /// Wall ms per step in (rebuild, contact forces, platens + breaks, gather + integrate).
    pub stage_ms: [f64; 4],
    /// The run's time step (s): with ms/step it sets the simulated time per wall second.
    pub timestep: f64,
    /// Rigid aggregate bodies (0 unless `solver.rigid_aggregates`).
    pub rigid_bodies: usize,
    /// The contact-loop build of the first variant ("avx2" or "portable").
    pub kernel: &'static str,
    /// Whether the first variant's steps fused the integration into the contact pass
    /// ([`Engine::integration_fused`]).
    pub fused: bool,
    /// Per variant, in the order given; the variants took turns in rounds of
    /// [`ROUND_STEPS`] steps.
    pub variants: Vec<VariantTiming>,
    /// FNV-1a digest of the final state's bits (see [`state_digest`]): equal digests mean
    /// two builds or thread counts gave the same run.
    pub state_digest: u64,
    /// Ranks the run spans (1 without MPI).
    pub ranks: usize,
    /// Neighbour rebuilds in the timed steps.
    pub rebuilds: u64,
    /// Per step on this rank: milliseconds in the exchanges between ranks (halo, cross slots,
    /// breaks, reductions) and the bytes it sent in them.
    pub exchange_ms: f64,
    pub exchange_bytes: u64,
    /// Per step on this rank: milliseconds in what the rebuilds exchange (the positions, the
    /// new lists, the chunks that change hands) and the bytes it sent in them.
    pub sync_ms: f64,
    pub sync_bytes: u64,
    /// Per rank, the bytes it sent in those per step (rank 0 first).
    pub rank_sync_bytes: Vec<u64>,
    /// What the engine's arrays held after the last timed step, on this rank (rank 0).
    pub memory: Memory,
}

/// FNV-1a over the bits of every particle's position, rotation, velocity and spin and every
/// bond's state, so that two runs can be compared bit for bit from their bench reports.
pub fn state_digest(e: &Engine) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for a in [e.x(), e.y(), e.rotation(), e.vx(), e.vy(), e.omega()] {
        for v in a {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    eat(e.bond_states());
    h
}

/// Times `steps` loaded steps (platens moving at the pipeline's velocity) after `warmup`
/// steps, on the current rayon pool. With several `variants` they take turns in rounds of
/// [`ROUND_STEPS`] steps on the one run, so each is timed on the same states and under the
/// same machine load; an empty list means the default variant. On several ranks it
/// synchronises the particles and gathers the bonds' forces every `sync_every` timed steps
/// (0: never), as a run does for its log frames.
pub fn run_bench(
    specimen: &Specimen,
    p: &Pipeline,
    warmup: u64,
    steps: u64,
    sync_every: u64,
    variants: &[Variant],
    ranks: &World,
) -> Result<BenchReport> {
    let turns = ROUND_STEPS * variants.len() as u64;
    if variants.len() > 1 && steps < turns {
        return Err(Error::Other(format!(
            "bench: --steps {steps} leaves some of the {} variants --compare times on this CPU \
             without a turn of {ROUND_STEPS} steps; give at least {turns}",
            variants.len()
        )));
    }
    let default = [Variant::default()];
    let variants = if variants.is_empty() {
        &default[..]
    } else {
        variants
    };
    let set = |e: &mut Engine, v: Variant| {
        e.set_kernel(v.kernel);
        e.set_prefetch(v.prefetch);
        e.set_fuse(v.fuse);
    };
    let params = EngineParams::from_pipeline(p);
    let mut e = match ranks {
        Some(c) => Engine::new_split(specimen, &params, c.clone())?,
        None => Engine::new(specimen, &params)?,
    };
    set(&mut e, variants[0]);
    e.install_platens();
    e.set_platen_velocity(p.experiment.platen_velocity_m_s);
    for _ in 0..warmup {
        e.step()?;
    }
    let mut timings: Vec<VariantTiming> = variants
        .iter()
        .map(|&variant| VariantTiming {
            variant,
            steps: 0,
            ms_per_step: 0.0,
            contact_ms: 0.0,
        })
        .collect();
    let mut contact_updates = 0u64;
    let stages0 = e.stage_seconds();
    let rebuilds0 = e.rebuild_count();
    let exchange0 = e.exchange_stats();
    let cpu0 = cpu_seconds();
    let t0 = Instant::now();
    // A bond frame's forces, what a run reads at each of its log frames (rank 0 writes them).
    let writes = ranks.as_ref().is_none_or(|c| c.rank() == 0);
    let bonds = if sync_every > 0 && writes {
        specimen.bonds.len()
    } else {
        0
    };
    let mut frame = [(); 3].map(|_| vec![0.0f32; bonds]);
    let mut done = 0u64;
    let mut round = 0usize;
    while done < steps {
        let k = round % variants.len();
        set(&mut e, variants[k]);
        let n = ROUND_STEPS.min(steps - done);
        let contact0 = e.stage_seconds()[1];
        let r0 = Instant::now();
        for k in done..done + n {
            contact_updates += e.contact_updates_per_step() as u64;
            e.step()?;
            if sync_every > 0 && (k + 1) % sync_every == 0 {
                e.synchronize_particles();
                let [a, b, c] = &mut frame;
                e.bond_forces(a, b, c);
            }
        }
        let t = &mut timings[k];
        t.ms_per_step += 1e3 * r0.elapsed().as_secs_f64();
        t.contact_ms += 1e3 * (e.stage_seconds()[1] - contact0);
        t.steps += n;
        done += n;
        round += 1;
    }
    let secs = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu0;
    let stages = e.stage_seconds();
    for t in &mut timings {
        let n = t.steps.max(1) as f64;
        t.ms_per_step /= n;
        t.contact_ms /= n;
    }
    let per = |k: usize| 1e3 * (stages[k] - stages0[k]) / steps.max(1) as f64;
    let exchange = e.exchange_stats();
    // What a rank holds while it steps (its own contacts; rank 0 the whole list only after a
    // checkpoint's synchronisation, which the bench does after this).
    let memory = e.memory();
    let per_rank = |kb: f64| match ranks {
        Some(c) => {
            let mut all = Vec::new();
            c.all_gather_len(kb as usize, &mut all);
            all.into_iter().map(|v| v as f64 / 1024.0).collect()
        }
        None => vec![kb / 1024.0],
    };
    let rank_rss_mb = per_rank(status_kb("VmRSS:"));
    let rank_peak_rss_mb = per_rank(status_kb("VmHWM:"));
    let sync_bytes = (exchange.sync_bytes - exchange0.sync_bytes) / steps.max(1);
    let rank_sync_bytes = match ranks {
        Some(c) => {
            let mut all = Vec::new();
            c.all_gather_len(sync_bytes as usize, &mut all);
            all.into_iter().map(|v| v as u64).collect()
        }
        None => vec![sync_bytes],
    };
    e.synchronize();
    Ok(BenchReport {
        particles: e.num_particles(),
        contacts: e.num_contacts(),
        steps,
        ms_per_step: 1e3 * secs / steps.max(1) as f64,
        mcups: contact_updates as f64 / secs.max(1e-12) / 1e6,
        threads: rayon::current_num_threads(),
        peak_rss_mb: peak_rss_mb(),
        rank_rss_mb,
        rank_peak_rss_mb,
        cpu_ms_per_step: 1e3 * cpu / steps.max(1) as f64,
        stage_ms: [per(0), per(1), per(2), per(3)],
        timestep: e.dt(),
        rigid_bodies: e.num_rigid_bodies(),
        kernel: variants[0].kernel.resolved(),
        fused: variants[0].fuse && e.integration_fused(),
        variants: timings,
        state_digest: state_digest(&e),
        ranks: e.ranks(),
        rebuilds: e.rebuild_count() - rebuilds0,
        exchange_ms: 1e3 * (exchange.step_seconds - exchange0.step_seconds) / steps.max(1) as f64,
        exchange_bytes: (exchange.step_bytes - exchange0.step_bytes) / steps.max(1),
        sync_ms: 1e3 * (exchange.sync_seconds - exchange0.sync_seconds) / steps.max(1) as f64,
        sync_bytes,
        rank_sync_bytes,
        memory,
    })
}

/// User + system CPU time of this process (s), from /proc/self/stat (0 if unavailable).
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let Some(rest) = s.rfind(')').map(|k| &s[k + 1..]) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Linux reports these in USER_HZ, 100 on every mainstream configuration.
    (ticks(11) + ticks(12)) / 100.0
}

/// VmHWM of this process in MB (0 if unknown).
pub fn peak_rss_mb() -> f64 {
    status_kb("VmHWM:") / 1024.0
}

/// A kB field of /proc/self/status (`key` with its colon); 0 where it is unavailable.
fn status_kb(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_pipeline_scales_to_the_requested_count() {
        let lp = paper_pipeline(Some(20_000)).unwrap();
        let pt = &lp.pipeline.particles;
        let r = 0.5 * (pt.radius_min_mm + pt.radius_max_mm);
        let fraction = PACKED_FRACTION / (1.0 - pt.overlap).powi(2);
        let n = 150.0 * 300.0 * fraction / (std::f64::consts::PI * r * r);
        assert!((n - 20_000.0).abs() < 1.0, "{n}");
        // Shape of the distribution and relative bond gap kept.
        assert!((pt.radius_max_mm / pt.radius_min_mm - 1.25).abs() < 1e-12);
        assert!((pt.bond_gap_mm / pt.radius_min_mm - 0.05).abs() < 1e-12);
        assert_eq!(pt.overlap, 0.0524);
        assert_eq!(
            paper_pipeline(None)
                .unwrap()
                .pipeline
                .particles
                .radius_min_mm,
            0.20
        );
        // The smallest count the paper box allows: 2 R_max must stay below the 2.5 mm aggregates.
        let (s, _) = paper_specimen(Some(12_000)).unwrap();
        let n = s.particles.len() as f64;
        assert!((n / 12_000.0 - 1.0).abs() < 0.1, "{n} particles");
    }

    #[test]
    fn bench_specimen_has_the_requested_mix() {
        let s = bench_specimen(3000, 7);
        let n = s.particles.len();
        assert!(n > 2950 && n <= 3000, "{n} particles");
        let per = s.bonds.len() as f64 / n as f64;
        assert!(
            (per - BONDS_PER_PARTICLE).abs() < 0.05,
            "{per} bonds per particle"
        );
        let has = |c: ContactClass| s.bonds.class.contains(&c);
        assert!(
            has(ContactClass::Mortar) && has(ContactClass::Aggregate) && has(ContactClass::Itz1)
        );
        assert!(
            s.particles
                .radius
                .iter()
                .all(|&r| (0.2e-3..0.25e-3).contains(&r))
        );
    }
}
