//! The real-reader test: a fresh synthetic log written by `Recorder` is decoded, every channel,
//! by the official Python `mcap` + `mcap-protobuf-support` packages (tests/py/read_log.py), and
//! the JSON summary is compared with what was written.
//!
//! Interpreter: `ITZDEM_PYTHON` if set, else `target/pyenv/bin/python`, created on first use
//! with `python3 -m venv` and `pip install mcap==1.6.0 mcap-protobuf-support==0.6.0` (the
//! versions this was verified with; needs PyPI once).
mod common;

use common::write_synthetic;
use itzdem::record::RecorderOptions;
use itzdem::record::reader::LogReader;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

const PIP_PACKAGES: [&str; 2] = ["mcap==1.6.0", "mcap-protobuf-support==0.6.0"];

fn run(cmd: &mut Command) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("ITZDEM_PYTHON") {
        return PathBuf::from(p);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join("target").join("pyenv");
    let py = venv.join("bin").join("python");
    if !py.exists() {
        run(Command::new("python3").arg("-m").arg("venv").arg(&venv));
        run(Command::new(venv.join("bin").join("pip"))
            .args(["install", "--quiet"])
            .args(PIP_PACKAGES));
    }
    py
}

fn read_with_python(log: &Path) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/read_log.py");
    let out = Command::new(python())
        .arg(&script)
        .arg(log)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "read_log.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from read_log.py")
}

fn close(a: &Value, b: f64) -> bool {
    a.as_f64()
        .is_some_and(|a| (a - b).abs() <= 1e-12 * b.abs().max(1.0))
}

#[test]
fn python_decodes_every_channel() {
    let dir = std::env::temp_dir().join(format!("itzdem-pyread-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("run.mcap");
    let n = 500;
    let w = write_synthetic(&log, n, 120, RecorderOptions::default());
    let j = read_with_python(&log);
    assert_eq!(j["reader"], "seeking", "{j}");

    // Counts per topic equal what was written (and what the Rust reader sees).
    let rust = LogReader::open(&log).unwrap();
    let counts = j["counts"].as_object().unwrap();
    assert_eq!(counts.len(), rust.message_counts().len());
    for (topic, &c) in rust.message_counts() {
        assert_eq!(counts[topic].as_u64(), Some(c), "{topic}");
    }
    assert_eq!(counts["/stress"], w.stress.len() as u64);
    assert_eq!(counts["/particles"], w.particles.len() as u64);
    assert_eq!(counts["/bonds"], w.bonds.len() as u64);
    assert_eq!(counts["/cracks"], w.cracks.len() as u64);
    assert_eq!(counts["/viz/particles"], w.viz_particle_frames as u64);
    assert_eq!(counts["/viz/cracks"], w.viz_crack_messages as u64);
    assert_eq!(j["schemas"]["/viz/particles"][0], "foxglove.PointCloud");
    assert_eq!(j["schemas"]["/viz/cracks"][0], "foxglove.SceneUpdate");

    // Field values.
    assert_eq!(j["specimen"]["particles"], n as u64);
    assert_eq!(j["specimen"]["bonds"], w.specimen.bond_i.len() as u64);
    assert!(close(&j["specimen"]["x0"], w.specimen.x[0]));
    let (s0, s1) = (&w.stress[0], w.stress.last().unwrap());
    assert_eq!(j["stress"]["first"]["step"], s0.step);
    assert!(close(
        &j["stress"]["first"]["axial_stress_mpa"],
        s0.axial_stress_mpa
    ));
    assert_eq!(j["stress"]["last"]["step"], s1.step);
    assert!(close(
        &j["stress"]["last"]["axial_stress_mpa"],
        s1.axial_stress_mpa
    ));
    assert!(close(&j["stress"]["last"]["axial_strain"], s1.axial_strain));
    assert_eq!(j["stress"]["last"]["cracks_total"], s1.cracks_total);
    assert_eq!(j["cracks"]["count"], w.cracks.len() as u64);
    assert_eq!(j["cracks"]["first"]["bond"], w.cracks[0].bond);
    assert_eq!(j["cracks"]["first"]["mode"], w.cracks[0].mode);
    assert_eq!(j["particles"]["first"]["n"], n as u64);
    assert_eq!(j["particles"]["first"]["step"], w.particles[0].step);
    let last = w.particles.last().unwrap();
    assert_eq!(j["particles"]["last"]["step"], last.step);
    assert!(close(
        &j["particles"]["last"]["ux_last"],
        f64::from(*last.ux.last().unwrap())
    ));
    assert_eq!(j["bonds"]["first"]["n"], w.specimen.bond_i.len() as u64);
    assert_eq!(j["run"]["end_reason"], "completed");
    assert_eq!(j["run"]["steps"], w.run.steps);
    assert_eq!(j["run"]["kernel"], "scalar-portable");
    assert_eq!(
        j["run"]["approximations"],
        serde_json::json!(w.run.approximations)
    );

    // The point cloud: stride, one point per particle, x/y as f32 of the specimen.
    let v = &j["viz_particles"];
    assert_eq!(v["point_stride"], 16);
    assert_eq!(v["points"], n as u64);
    assert_eq!(v["frame_id"], "specimen");
    assert_eq!(v["fields"]["x"], serde_json::json!([0, 7]));
    assert_eq!(v["fields"]["phase"], serde_json::json!([12, 1]));
    assert!(close(&v["x0"], f64::from(w.specimen.x[0] as f32)));
    assert!(close(&v["y0"], f64::from(w.specimen.y[0] as f32)));
    assert_eq!(v["stamp_ns"], (w.particles[0].time * 1e9).round() as u64);
    // Crack scene: one entity with a fixed id per message, holding every crack so far.
    let c = &j["viz_cracks"];
    assert_eq!(c["entities"], w.viz_crack_messages as u64);
    assert_eq!(c["ids"], serde_json::json!(["cracks"]));
    let so_far: Vec<u64> = w.viz_cracks_so_far.iter().map(|&k| k as u64).collect();
    assert_eq!(c["segments"], serde_json::json!(so_far));

    // A cut copy: the Python streaming fallback still decodes a prefix.
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("half.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let h = read_with_python(&cut);
    assert_eq!(h["reader"], "nonseeking", "{h}");
    let hs = h["stress"]["count"].as_u64().unwrap();
    assert!(hs > 0 && hs < w.stress.len() as u64, "{hs}");
    let rust_half = LogReader::open(&cut).unwrap();
    assert!(hs <= rust_half.message_counts()["/stress"]);
}

/// A real run (the tiny pipeline, all channels including the viewer ones) decoded by the
/// Python readers: counts and values agree with what the run itself reported.
#[test]
fn python_decodes_a_fresh_real_run() {
    use itzdem::config::LoadedPipeline;
    use itzdem::experiment::run_to_log;
    use itzdem::experiment::uniaxial::RunOptions;

    let dir = std::env::temp_dir().join(format!("itzdem-pyreal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("run.mcap");
    let lp = LoadedPipeline::load(Some(Path::new("pipelines/tiny.toml"))).unwrap();
    let (spec, _) = itzdem::specimen::build(&lp).unwrap();
    let opts = RunOptions::quiet();
    let (o, _) = run_to_log(&spec, &lp, &log, RecorderOptions::default(), &opts).unwrap();

    let j = read_with_python(&log);
    let c = &j["counts"];
    assert_eq!(c["/specimen"].as_u64(), Some(1));
    assert_eq!(c["/cracks"].as_u64(), Some(o.cracks), "{j}");
    assert_eq!(c["/stress"].as_u64(), Some(o.stress_samples));
    assert_eq!(c["/particles"].as_u64(), Some(o.particle_frames));
    assert_eq!(c["/bonds"].as_u64(), Some(o.bond_frames));
    assert!(c["/viz/particles"].as_u64().unwrap() > 0);
    assert!(c["/viz/cracks"].as_u64().unwrap() > 0);
    assert_eq!(
        j["specimen"]["particles"].as_u64(),
        Some(spec.particles.len() as u64)
    );
    assert_eq!(
        j["specimen"]["bonds"].as_u64(),
        Some(spec.bonds.len() as u64)
    );
    assert_eq!(j["run"]["steps"].as_u64(), Some(o.steps));
    assert_eq!(j["run"]["end_reason"], "completed");
    assert_eq!(
        j["particles"]["first"]["n"].as_u64(),
        Some(spec.particles.len() as u64)
    );
    // The last stress sample's crack count never exceeds the crack stream (the run may end
    // between two samples); the sampled peak is at most the run's every-step peak, and close.
    let last = &j["stress"]["last"];
    assert!(last["cracks_total"].as_u64().unwrap() <= o.cracks);
    let rust = LogReader::open(&log).unwrap();
    let peak = rust
        .stress()
        .unwrap()
        .iter()
        .map(|s| s.axial_stress_mpa)
        .fold(0.0, f64::max);
    assert!(
        peak <= o.peak_stress_mpa && peak >= 0.97 * o.peak_stress_mpa,
        "{peak} vs {}",
        o.peak_stress_mpa
    );
    let py_last = last["axial_stress_mpa"].as_f64().unwrap();
    let rust_last = rust.stress().unwrap().last().unwrap().axial_stress_mpa;
    assert_eq!(py_last.to_bits(), rust_last.to_bits());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The archived sample log (written while field 4 of RunInfo was named `levers`) decodes in
/// Python with its own embedded schema, and its approximations are the ones Rust reads.
#[test]
fn python_decodes_the_archived_sample_log() {
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples/golden/tiny/run.mcap");
    let j = read_with_python(&log);
    assert_eq!(j["reader"], "seeking");
    let run = LogReader::open(&log).unwrap().run_info().unwrap();
    assert_eq!(j["run"]["steps"], run.steps);
    assert_eq!(
        j["run"]["approximations"],
        serde_json::json!(run.approximations)
    );
}
