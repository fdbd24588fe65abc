//! Hand-built specimens and pipelines for the verification tests.
#![allow(dead_code)]
use itzdem::config::{ItzPreset, LoadedPipeline, Pipeline};
use itzdem::material::{ContactClass, ContactProps, class_properties};
use itzdem::specimen::{Bonds, Particles, Phase, Specimen};

/// The embedded pipeline with mortar-only contacts (ITZ preset `none`), no damping, bare
/// platens (a test that wants the cap sets it), and PFC's time-step safety 0.8, at which the
/// verification cases were set up (the embedded pipeline runs at 1.2).
pub fn pipeline() -> Pipeline {
    let mut p = LoadedPipeline::load(None).unwrap().pipeline;
    p.itz.preset = ItzPreset::None;
    p.solver.damping = 0.0;
    p.experiment.platen_cap_mm = 0.0;
    p.solver.timestep_safety = 0.8;
    p
}

/// Mortar contact properties of `p` (SI).
pub fn mortar(p: &Pipeline) -> ContactProps {
    class_properties(p)[ContactClass::Mortar as usize]
}

/// A mortar specimen from particle centres and radii (m) and bonded pairs.
pub fn specimen(xy: &[(f64, f64)], r: &[f64], bonds: &[(u32, u32)]) -> Specimen {
    let n = xy.len();
    Specimen {
        width: 1.0,
        height: 1.0,
        seed: 0,
        pipeline_toml: String::new(),
        particles: Particles {
            x: xy.iter().map(|p| p.0).collect(),
            y: xy.iter().map(|p| p.1).collect(),
            radius: r.to_vec(),
            phase: vec![Phase::Mortar; n],
            itz_layer: vec![4; n],
            aggregate_id: vec![-1; n],
        },
        bonds: Bonds {
            i: bonds.iter().map(|b| b.0).collect(),
            j: bonds.iter().map(|b| b.1).collect(),
            class: vec![ContactClass::Mortar; bonds.len()],
        },
        aggregates: Vec::new(),
    }
}

/// Two bonded disks of radii r1 (at the origin) and r2 on the +x axis, surface gap `gap`.
pub fn pair(r1: f64, r2: f64, gap: f64) -> Specimen {
    specimen(&[(0.0, 0.0), (r1 + r2 + gap, 0.0)], &[r1, r2], &[(0, 1)])
}

/// A straight bonded chain of `n` equal disks along x with surface gaps `gap`.
pub fn chain(n: usize, r: f64, gap: f64) -> Specimen {
    let xy: Vec<(f64, f64)> = (0..n).map(|k| (k as f64 * (2.0 * r + gap), 0.0)).collect();
    let bonds: Vec<(u32, u32)> = (1..n as u32).map(|k| (k - 1, k)).collect();
    specimen(&xy, &vec![r; n], &bonds)
}

/// A hexagonal (triangular-lattice) patch of `cols` x `rows` equal disks with centre spacing
/// `l`, rows horizontal (odd rows shifted by l/2), every nearest-neighbour pair bonded.
pub fn hex_patch(cols: usize, rows: usize, r: f64, l: f64) -> Specimen {
    let h = l * 3f64.sqrt() / 2.0;
    let mut xy = Vec::new();
    for row in 0..rows {
        for c in 0..cols {
            let shift = if row % 2 == 1 { 0.5 * l } else { 0.0 };
            xy.push((c as f64 * l + shift, row as f64 * h));
        }
    }
    let mut bonds = Vec::new();
    for i in 0..xy.len() {
        for j in i + 1..xy.len() {
            let d = (xy[j].0 - xy[i].0).hypot(xy[j].1 - xy[i].1);
            if d < 1.01 * l {
                bonds.push((i as u32, j as u32));
            }
        }
    }
    specimen(&xy, &vec![r; xy.len()], &bonds)
}

/// Gives every particle of `e` a random half-step velocity (up to 0.5 mm/s a component) and
/// spin (up to 2.5 rad/s), from a fixed LCG sequence, for the undamped-dynamics tests.
pub fn excite_randomly(e: &mut itzdem::engine::Engine) {
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for k in 0..e.num_particles() {
        e.set_velocity(k, 1e-3 * rnd(), 1e-3 * rnd(), 5.0 * rnd());
    }
}

/// Relative error.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}
