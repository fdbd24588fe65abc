//! Recorder throughput and size at the paper's scale (259,000 particles). Ignored by default;
//! run with `cargo test --release --test record_bench -- --ignored --nocapture`.
mod common;

use common::hash01;
use itzdem::proto::{BondFrame, ParticleFrame, Specimen, StressSample};
use itzdem::record::reader::LogReader;
use itzdem::record::{Recorder, RecorderOptions};
use prost::Message;
use std::time::Instant;

#[test]
#[ignore]
fn bench_259k_particles() {
    let n = 259_000usize;
    let nb = 580_000usize;
    let frames = 10u64;
    let dir = std::env::temp_dir().join(format!("itzdem-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let side = (n as f64).sqrt().ceil() as usize;
    let specimen = Specimen {
        x: (0..n).map(|i| (i % side) as f64 * 2e-4).collect(),
        y: (0..n).map(|i| (i / side) as f64 * 2e-4).collect(),
        radius: (0..n)
            .map(|i| 1e-4 * (0.8 + 0.4 * hash01(i as u64)))
            .collect(),
        phase: (0..n)
            .map(|i| (hash01(i as u64 + 1) < 0.4) as u32)
            .collect(),
        itz_layer: (0..n).map(|i| (i % 5) as u32).collect(),
        aggregate_id: (0..n).map(|i| (i / 1000) as i32).collect(),
        bond_i: (0..nb).map(|b| (b % n) as u32).collect(),
        bond_j: (0..nb).map(|b| ((b + 1) % n) as u32).collect(),
        bond_class: (0..nb).map(|b| (b % 7) as u32).collect(),
        bond_tensile: vec![3e6; nb],
        bond_cohesion: vec![9e6; nb],
        ..Default::default()
    };
    let phase: Vec<u8> = specimen.phase.iter().map(|&p| p as u8).collect();
    // Displacements: an affine field (strain * position) plus per-particle noise at 1e-3 of
    // it, like a loaded dense packing; full-entropy low mantissa bits, as real DEM floats.
    let frame = |k: u64| -> ParticleFrame {
        let e = 1e-4 * k as f64;
        let noise = |i: usize, s: u64| (hash01(i as u64 * 31 + s + k * 7) - 0.5) * 1e-3;
        ParticleFrame {
            step: k * 1000,
            time: k as f64 * 1e-3,
            axial_strain: e,
            ux: (0..n)
                .map(|i| (0.2 * e * specimen.x[i] * (1.0 + noise(i, 1))) as f32)
                .collect(),
            uy: (0..n)
                .map(|i| (-e * specimen.y[i] * (1.0 + noise(i, 2))) as f32)
                .collect(),
            rot: (0..n).map(|i| (noise(i, 3) * e) as f32).collect(),
            vx: (0..n).map(|i| (noise(i, 4) * 1e-2) as f32).collect(),
            vy: (0..n)
                .map(|i| (-0.05 * specimen.y[i] / 0.1 + noise(i, 5) * 1e-3) as f32)
                .collect(),
        }
    };
    let frames_data: Vec<ParticleFrame> = (1..=frames).map(frame).collect();
    let bond = BondFrame {
        step: 1000,
        time: 1e-3,
        state: (0..nb)
            .map(|b| if hash01(b as u64) < 0.02 { 1 } else { 3 })
            .collect(),
        normal_force: (0..nb)
            .map(|b| (hash01(b as u64 + 9) * 50.0) as f32)
            .collect(),
        shear_force: (0..nb)
            .map(|b| (hash01(b as u64 + 8) * 10.0 - 5.0) as f32)
            .collect(),
        moment: (0..nb)
            .map(|b| (hash01(b as u64 + 7) * 1e-3) as f32)
            .collect(),
    };
    let raw_frame = frames_data[0].encoded_len();
    let raw_bond = bond.encoded_len();
    println!(
        "raw /particles frame: {raw_frame} B ({:.2} B/particle); raw /bonds frame: {raw_bond} B",
        raw_frame as f64 / n as f64
    );

    for viz in [false, true] {
        let path = dir.join(format!("bench-viz{viz}.mcap"));
        let opts = RecorderOptions {
            viz,
            ..RecorderOptions::default()
        };
        let mut rec = Recorder::create(&path, opts).unwrap();
        rec.write_specimen(&specimen).unwrap();
        let base = std::fs::metadata(&path).unwrap().len();
        let mut damage = vec![0f32; n];
        let mut xs = specimen.x.clone();
        let mut ys = specimen.y.clone();
        let mut raw = 0usize;
        let t0 = Instant::now();
        for f in &frames_data {
            rec.write_particles(f, f.time).unwrap();
            raw += f.encoded_len();
            rec.write_stress(&StressSample {
                step: f.step,
                time: f.time,
                ..Default::default()
            })
            .unwrap();
            if viz {
                // Displaced positions and a growing damage field, as the engine would send.
                for i in 0..n {
                    xs[i] = specimen.x[i] + f64::from(f.ux[i]);
                    ys[i] = specimen.y[i] + f64::from(f.uy[i]);
                    if hash01(i as u64 + f.step) < 0.01 {
                        damage[i] += 0.25;
                    }
                }
                rec.write_viz_particles(&xs, &ys, &phase, &damage, f.time)
                    .unwrap();
                raw += 16 * n + 120;
            }
        }
        let dt_frames = t0.elapsed().as_secs_f64();
        let after_frames = std::fs::metadata(&path).unwrap().len();
        let tb = Instant::now();
        rec.write_bonds(&bond, 1e-3).unwrap();
        let dt_bond = tb.elapsed().as_secs_f64();
        let after_bond = std::fs::metadata(&path).unwrap().len();
        let total = rec.finish().unwrap();
        let on_disk = after_frames - base;
        println!(
            "viz={viz}: {frames} frames, raw {:.1} MB -> {:.1} MB on disk ({:.0} B/frame on disk, ratio {:.2}), \
             write {:.1} MB/s raw ({:.3} s/frame); bond frame {} B on disk (ratio {:.2}, {:.1} MB/s); file {total} B",
            raw as f64 / 1e6,
            on_disk as f64 / 1e6,
            on_disk as f64 / frames as f64,
            raw as f64 / on_disk as f64,
            raw as f64 / 1e6 / dt_frames,
            dt_frames / frames as f64,
            after_bond - after_frames,
            raw_bond as f64 / (after_bond - after_frames) as f64,
            raw_bond as f64 / 1e6 / dt_bond,
        );
        let tr = Instant::now();
        let r = LogReader::open(&path).unwrap();
        let t_open = tr.elapsed().as_secs_f64();
        let idx = r.particle_frame_index();
        let t1 = Instant::now();
        let mid = r.particle_frame(&idx[idx.len() / 2]).unwrap();
        let t_one = t1.elapsed().as_secs_f64();
        assert_eq!(mid, frames_data[idx.len() / 2]);
        let t2 = Instant::now();
        for (fr, f) in idx.iter().zip(&frames_data) {
            assert_eq!(&r.particle_frame(fr).unwrap(), f);
        }
        let t_all = t2.elapsed().as_secs_f64();
        println!(
            "viz={viz}: read back: open+scan {t_open:.3} s, one frame (indexed) {t_one:.3} s, all {} frames {t_all:.3} s",
            idx.len()
        );
    }
}
