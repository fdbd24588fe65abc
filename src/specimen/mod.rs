//! Stage 1: pipeline -> specimen. Aggregates (paper Eqs. 1-4), a dense random disk assembly,
//! phases, ITZ particle layers and the bonded contacts with their classes.
//!
//! [`build`] runs the stages in order: `aggregates` (grading from `grading`), `packing`
//! (closed advancing front + void insertion), Hilbert ordering, phases, bonds and ITZ layers
//! (`phases`), then the `summary` (`specimen.json`). `io` saves and reloads the specimen as a
//! zstd-compressed `itzdem.Specimen` protobuf; `render` draws `specimen.png`.
//!
//! `Specimen` is the single hand-off to the run stage; it is saved and reloaded so a run never
//! has to regenerate it. Everything here is seeded and single-valued: the same pipeline and
//! seed give the same specimen bit for bit.

pub mod aggregates;
pub mod genesis;
pub mod grading;
pub mod io;
pub mod order;
pub mod packing;
pub mod phases;
pub mod render;
pub mod shape;
mod summary;

pub use summary::{BondsByPhase, SpecimenSummary};

use crate::config::LoadedPipeline;
use crate::error::{Error, Result};
use crate::material::ContactClass;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Particle phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Phase {
    Mortar = 0,
    Aggregate = 1,
}

impl Phase {
    /// The phase of a particle whose aggregate id is `id` (negative: in no aggregate).
    pub fn of_aggregate_id(id: i32) -> Phase {
        if id >= 0 {
            Phase::Aggregate
        } else {
            Phase::Mortar
        }
    }
}

/// One aggregate polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct Aggregate {
    pub id: u32,
    /// Size class (0 = coarse).
    pub size_class: u32,
    /// Circle centre (m).
    pub centre: [f64; 2],
    /// Circumradius (m).
    pub radius: f64,
    /// Vertices, counter-clockwise (m).
    pub vertices: Vec<[f64; 2]>,
}

/// Particles as structure of arrays (SI units).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub radius: Vec<f64>,
    pub phase: Vec<Phase>,
    /// 0 aggregate, 1..3 ITZ particle layers, 4 bulk mortar.
    pub itz_layer: Vec<u8>,
    /// Aggregate id, or -1 for mortar.
    pub aggregate_id: Vec<i32>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Bonded contacts at installation, `i < j`, sorted by (i, j).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bonds {
    pub i: Vec<u32>,
    pub j: Vec<u32>,
    pub class: Vec<ContactClass>,
}

impl Bonds {
    /// Number of bonds.
    pub fn len(&self) -> usize {
        self.i.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }
}

/// A generated specimen: geometry, phases and bonds. Materials come from the pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Specimen {
    /// Width and height of the specimen box (m).
    pub width: f64,
    pub height: f64,
    pub seed: u64,
    /// The pipeline text it was built from.
    pub pipeline_toml: String,
    pub particles: Particles,
    pub bonds: Bonds,
    pub aggregates: Vec<Aggregate>,
}

/// Independent random streams of the master seed, one per stage, so changing one stage's
/// draws never shifts another's.
const STREAM_AGGREGATES: u64 = 1;
const STREAM_PACKING: u64 = 2;

fn stream(seed: u64, k: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k);
    rng
}

/// `v` in the order `order` (new index -> old index).
fn permuted<T: Copy>(v: &[T], order: &[usize]) -> Vec<T> {
    order.iter().map(|&k| v[k]).collect()
}

/// Peak memory of the specimen stage per particle (bytes; the packing's front and grid, the
/// phases and bonds): the measured peak, rounded up (docs/performance.md).
const SPECIMEN_BYTES_PER_PARTICLE: f64 = 240.0;

/// Refuses a specimen whose build would not fit the memory available now (`MemAvailable` of
/// `/proc/meminfo`; no check where that cannot be read).
fn check_memory(p: &crate::config::Pipeline) -> Result<()> {
    match available_memory() {
        Some(avail) => check_memory_against(p, avail),
        None => Ok(()),
    }
}

fn check_memory_against(p: &crate::config::Pipeline, avail: f64) -> Result<()> {
    let n = p.estimated_particles();
    let need = n * SPECIMEN_BYTES_PER_PARTICLE;
    if need > avail {
        return Err(Error::Specimen(format!(
            "about {n:.0} particles need about {:.1} GB to build, {:.1} GB are available \
             (particles.radius_min_mm, particles.radius_max_mm)",
            need * 1e-9,
            avail * 1e-9
        )));
    }
    Ok(())
}

/// `MemAvailable` (bytes), where the system says it.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Builds the specimen a pipeline describes, and its summary (`specimen.json`).
pub fn build(lp: &LoadedPipeline) -> Result<(Specimen, SpecimenSummary)> {
    let t0 = std::time::Instant::now();
    let p = &lp.pipeline;
    check_memory(p)?;
    let width = p.specimen.width_mm * 1e-3;
    let height = p.specimen.height_mm * 1e-3;
    let disc = p.disc_diameter_si();
    let (aggs, class_report) = aggregates::generate_in(
        &p.aggregates,
        width,
        height,
        disc,
        &mut stream(p.seed, STREAM_AGGREGATES),
    )?;
    let (mut disks, genesis) = assembly(p, width, height, &aggs)?;
    if let Some(d) = disc {
        disks = shape::clip_to_disc(&disks, d);
    }
    let order = phases::hilbert_order(&disks.x, &disks.y, width, height);
    let x = permuted(&disks.x, &order);
    let y = permuted(&disks.y, &order);
    let radius = permuted(&disks.r, &order);
    let (phase, aggregate_id) = phases::assign_phases(&x, &y, &aggs, width, height)?;
    let (bi, bj) = phases::bond_pairs(
        &x,
        &y,
        &radius,
        p.particles.bond_gap_mm * 1e-3,
        width,
        height,
    )?;
    let itz_layer = phases::itz_layers(x.len(), &bi, &bj, &phase);
    let bonds = phases::classify(bi, bj, &itz_layer, &aggregate_id);
    let specimen = Specimen {
        width,
        height,
        seed: p.seed,
        pipeline_toml: lp.text.clone(),
        particles: Particles {
            x,
            y,
            radius,
            phase,
            itz_layer,
            aggregate_id,
        },
        bonds,
        aggregates: aggs,
    };
    let mut summary = SpecimenSummary::new(&specimen, p, class_report, t0.elapsed().as_secs_f64());
    summary.genesis = genesis;
    Ok((specimen, summary))
}

/// The disk assembly of `[packing]`: the constructive packing, or the relaxed genesis (with
/// its report).
fn assembly(
    p: &crate::config::Pipeline,
    width: f64,
    height: f64,
    aggs: &[Aggregate],
) -> Result<(packing::Disks, Option<genesis::GenesisReport>)> {
    let (r_min, r_max) = (
        p.particles.radius_min_mm * 1e-3,
        p.particles.radius_max_mm * 1e-3,
    );
    let rng = &mut stream(p.seed, STREAM_PACKING);
    if p.packing.relaxed() {
        let props = crate::material::class_properties(p);
        let k = &p.packing;
        let (d, report) = genesis::relax(
            &genesis::GenesisSpec {
                width,
                height,
                r_min,
                r_max,
                installed_stress: k.installed_stress_mpa * 1e6,
                stress_tolerance: k.stress_tolerance,
                unbalanced_ratio: k.unbalanced_ratio,
                max_cycles: k.max_cycles,
                friction: k.friction,
                stiffness_ratio: p.materials.mortar.stiffness_ratio,
                bond_gap: p.particles.bond_gap_mm * 1e-3,
                modulus_mortar: props[ContactClass::Mortar as usize].linear_modulus,
                modulus_aggregate: props[ContactClass::Aggregate as usize].linear_modulus,
                aggregates: aggs,
            },
            rng,
        )?;
        return Ok((d, Some(report)));
    }
    let d = packing::pack(
        &packing::PackingSpec {
            width,
            height,
            r_min,
            r_max,
            target_solid_fraction: p.particles.target_solid_fraction,
            overlap: p.particles.overlap,
        },
        rng,
    )?;
    Ok((d, None))
}

/// Write `specimen.json`, `specimen.png` and the reloadable `specimen.pb.zst` into `dir`.
/// Returns the seconds spent rendering the picture.
pub fn write_outputs(
    s: &Specimen,
    summary: &SpecimenSummary,
    dir: &std::path::Path,
) -> Result<f64> {
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let json = serde_json::to_string_pretty(summary)
        .map_err(|e| crate::Error::Other(format!("specimen.json: {e}")))?;
    let path = dir.join("specimen.json");
    std::fs::write(&path, json + "\n").map_err(|e| crate::Error::io(&path, e))?;
    let t = std::time::Instant::now();
    render::render_png(s, &dir.join("specimen.png"))?;
    let render_s = t.elapsed().as_secs_f64();
    io::save(s, &dir.join("specimen.pb.zst"))?;
    Ok(render_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> crate::config::Pipeline {
        let text = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/paper.toml"),
        )
        .unwrap();
        LoadedPipeline::from_text(&text, "paper.toml")
            .unwrap()
            .pipeline
    }

    #[test]
    fn the_estimate_is_within_a_per_cent_of_the_papers_packing() {
        // pipelines/paper.toml packs 258,811 disks (data-samples/reference/paper-fast/).
        let n = paper().estimated_particles();
        assert!((n / 258_811.0 - 1.0).abs() < 0.01, "{n}");
    }

    #[test]
    fn a_specimen_that_does_not_fit_the_memory_is_refused_before_it_is_built() {
        let p = paper();
        let need = p.estimated_particles() * SPECIMEN_BYTES_PER_PARTICLE;
        assert!(check_memory_against(&p, 1.01 * need).is_ok());
        let e = check_memory_against(&p, 0.99 * need)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("GB are available") && e.contains("radius_min_mm"),
            "{e}"
        );
    }
}
