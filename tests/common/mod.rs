//! A small synthetic run log with every channel, shared by the recorder/reader tests.
#![allow(dead_code)]

pub mod runs;

use itzdem::proto::{BondFrame, Crack, CrackMode, ParticleFrame, RunInfo, Specimen, StressSample};
use itzdem::record::{Recorder, RecorderOptions};
use std::path::Path;

/// Everything written to the synthetic log, for comparison.
pub struct Written {
    pub specimen: Specimen,
    pub particles: Vec<ParticleFrame>,
    pub bonds: Vec<BondFrame>,
    pub stress: Vec<StressSample>,
    pub cracks: Vec<Crack>,
    pub viz_particle_frames: usize,
    /// `/viz/cracks` messages, one per viz particle frame.
    pub viz_crack_messages: usize,
    /// Cracks logged up to each viz frame (what its `/viz/cracks` message must draw).
    pub viz_cracks_so_far: Vec<usize>,
    pub run: RunInfo,
    pub bytes: u64,
}

/// Deterministic pseudo-random value in [0, 1) from an integer (no RNG state needed).
pub fn hash01(k: u64) -> f64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Writes a log of `n` particles and `2n` bonds over `steps` steps: stress every step, a crack
/// every 3rd step, a particle frame every 10th, a bond frame every 20th. `dt` is tiny on
/// purpose (0.4 ns) so several messages share a log time.
pub fn write_synthetic(path: &Path, n: usize, steps: u64, opts: RecorderOptions) -> Written {
    let dt = 4e-10;
    let nb = 2 * n;
    let specimen = Specimen {
        version: 1,
        seed: 42,
        pipeline_toml: "[specimen]\nwidth = 0.1\n".into(),
        width: 0.1,
        height: 0.1,
        thickness: 1.0,
        x: (0..n).map(|i| hash01(i as u64) * 0.1).collect(),
        y: (0..n).map(|i| hash01(i as u64 + 7_000) * 0.1).collect(),
        radius: (0..n)
            .map(|i| 1e-3 + 1e-4 * hash01(i as u64 + 9_000))
            .collect(),
        phase: (0..n).map(|i| (i % 3 == 0) as u32).collect(),
        itz_layer: (0..n).map(|i| (i % 5) as u32).collect(),
        aggregate_id: (0..n)
            .map(|i| if i % 3 == 0 { (i / 30) as i32 } else { -1 })
            .collect(),
        bond_i: (0..nb).map(|b| (b % n) as u32).collect(),
        bond_j: (0..nb).map(|b| ((b * 7 + 1) % n) as u32).collect(),
        bond_class: (0..nb).map(|b| (b % 7) as u32).collect(),
        bond_tensile: (0..nb)
            .map(|b| 3e6 + hash01(b as u64) as f32 * 1e6)
            .collect(),
        bond_cohesion: (0..nb)
            .map(|b| 9e6 + hash01(b as u64 + 1) as f32 * 1e6)
            .collect(),
        aggregates: vec![],
    };
    let mut rec = Recorder::create(path, opts).expect("create log");
    rec.write_specimen(&specimen).unwrap();
    let mut w = Written {
        specimen,
        particles: vec![],
        bonds: vec![],
        stress: vec![],
        cracks: vec![],
        viz_particle_frames: 0,
        viz_crack_messages: 0,
        viz_cracks_so_far: vec![],
        run: RunInfo::default(),
        bytes: 0,
    };
    let mut pending = Vec::new();
    let mut damage = vec![0f32; n];
    for step in 1..=steps {
        let t = step as f64 * dt;
        let strain = step as f64 * 1e-6;
        if step % 3 == 0 {
            let b = (step as usize * 13) % nb;
            let c = Crack {
                step,
                time: t,
                axial_strain: strain,
                axial_stress: 1e6 * step as f64,
                x: hash01(step) * 0.1,
                y: hash01(step + 1) * 0.1,
                normal_angle: hash01(step + 2) * std::f64::consts::PI,
                width: 2e-3,
                mode: if step % 2 == 0 {
                    CrackMode::Tensile
                } else {
                    CrackMode::Shear
                } as i32,
                contact_class: (b % 7) as u32,
                particle_i: w.specimen.bond_i[b],
                particle_j: w.specimen.bond_j[b],
                bond: b as u32,
                sigma: 3.1e6,
                tau: 1.2e6,
            };
            damage[c.particle_i as usize] += 0.25;
            rec.write_crack(&c).unwrap();
            pending.push(c);
            w.cracks.push(c);
        }
        let s = StressSample {
            step,
            time: t,
            axial_strain: strain,
            axial_stress_mpa: 30.0 * (1.0 - (-(step as f64) / 40.0).exp()),
            top_force: 1e5 + step as f64,
            bottom_force: 1e5 - step as f64,
            lateral_strain: -0.2 * strain,
            cracks_total: w.cracks.len() as u64,
            cracks_tensile: w.cracks.iter().filter(|c| c.mode == 1).count() as u64,
            cracks_shear: w.cracks.iter().filter(|c| c.mode == 2).count() as u64,
            cracks_by_class: (0..7).map(|k| k * step).collect(),
            kinetic_energy: 1e-3 * step as f64,
            unbalanced_force_ratio: 1e-4,
            platen_velocity: 0.05,
            ..Default::default()
        };
        rec.write_stress(&s).unwrap();
        w.stress.push(s);
        if step % 10 == 0 {
            let k = step as f32;
            let f = ParticleFrame {
                step,
                time: t,
                axial_strain: strain,
                ux: (0..n).map(|i| 1e-6 * k * hash01(i as u64) as f32).collect(),
                uy: (0..n)
                    .map(|i| -1e-6 * k * hash01(i as u64 + 3) as f32)
                    .collect(),
                rot: (0..n)
                    .map(|i| 1e-3 * hash01(i as u64 + step) as f32)
                    .collect(),
                vx: (0..n).map(|i| i as f32 * 1e-4).collect(),
                vy: vec![0.5; n],
            };
            rec.write_particles(&f, t).unwrap();
            w.particles.push(f);
            let x: Vec<f64> = w.specimen.x.clone();
            let y: Vec<f64> = w.specimen.y.clone();
            let phase: Vec<u8> = w.specimen.phase.iter().map(|&p| p as u8).collect();
            rec.write_viz_particles(&x, &y, &phase, &damage, t).unwrap();
            rec.write_viz_cracks(&pending, t).unwrap();
            if opts_viz(&rec) {
                w.viz_particle_frames += 1;
                w.viz_crack_messages += 1;
                w.viz_cracks_so_far.push(w.cracks.len());
            }
            pending.clear();
        }
        if step % 20 == 0 {
            let b = BondFrame {
                step,
                time: t,
                state: (0..nb)
                    .map(|i| if hash01(i as u64 + step) < 0.1 { 1 } else { 3 })
                    .collect(),
                normal_force: (0..nb).map(|i| i as f32).collect(),
                shear_force: (0..nb).map(|i| -(i as f32)).collect(),
                moment: (0..nb).map(|i| 0.01 * i as f32).collect(),
            };
            rec.write_bonds(&b, t).unwrap();
            w.bonds.push(b);
        }
    }
    w.run = RunInfo {
        steps,
        wall_seconds: 1.25,
        threads: 2,
        approximations: vec!["itz=table2".into()],
        end_reason: "completed".into(),
        timestep: dt,
        version: "test".into(),
        ranks: Some(1),
        kernel: Some("scalar-portable".into()),
    };
    rec.write_run_info(&w.run).unwrap();
    w.bytes = rec.finish().unwrap();
    w
}

fn opts_viz(rec: &Recorder) -> bool {
    rec.viz_enabled()
}

/// Every `/viz/cracks` message of a log as (log time, decoded scene update), in file order,
/// read with the `mcap` crate directly (the library reader skips the viz channels).
pub fn viz_crack_messages(path: &Path) -> Vec<(u64, itzdem::proto::foxglove::SceneUpdate)> {
    use prost::Message;
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/viz/cracks")
        .map(|m| {
            let u = itzdem::proto::foxglove::SceneUpdate::decode(&m.data[..]).unwrap();
            (m.log_time, u)
        })
        .collect()
}

/// Segments of each mode in one `/viz/cracks` message, checked to be the single
/// fixed-id entity of LINE_LISTs: (tensile, shear) from the line colours.
pub fn viz_crack_segments(u: &itzdem::proto::foxglove::SceneUpdate) -> (usize, usize) {
    assert_eq!(u.entities.len(), 1, "one entity per /viz/cracks message");
    let e = &u.entities[0];
    assert_eq!(e.id, itzdem::record::channels::VIZ_CRACKS_ENTITY);
    let (mut tensile, mut shear) = (0, 0);
    for l in &e.lines {
        assert_eq!(l.r#type, 2, "LINE_LIST");
        let red = l.color.as_ref().unwrap().r > 0.5;
        if red {
            tensile += l.points.len() / 2;
        } else {
            shear += l.points.len() / 2;
        }
    }
    (tensile, shear)
}
