//! The Brazilian splitting test end to end: a small disc built by the specimen stages with
//! `shape = "disc"`, split to failure and analysed. Every /stress sample's splitting stress is
//! 2P/(pi D t) of its platen forces, the report says the kind and carries the strength under
//! `strength.splitting_tensile_mpa` (the curve's peak), and the pipeline rules of the kind
//! are one-line errors.
#[path = "common/discs.rs"]
mod discs;

use itzdem::analysis::analyze_log;
use itzdem::analysis::brazilian::Strength;
use itzdem::config::LoadedPipeline;
use itzdem::experiment::{run_to_log, uniaxial::RunOptions};
use itzdem::record::{LogReader, RecorderOptions};
use itzdem::specimen;
use std::path::PathBuf;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-brazilian-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The tiny disc, recording stress more often.
fn pipeline_text() -> String {
    discs::tiny_disc_text().replace("stress_every = 100", "stress_every = 20")
}

#[test]
fn a_small_disc_splits_and_reports_its_splitting_strength() {
    let dir = tempdir("run");
    let lp = LoadedPipeline::from_text(&pipeline_text(), "brazilian test pipeline").unwrap();
    let (s, summary) = specimen::build(&lp).unwrap();
    assert!(summary.particles > 300, "{} particles", summary.particles);
    // Every particle lies inside the disc.
    let d = 30e-3;
    for k in 0..s.particles.len() {
        let (x, y, r) = (s.particles.x[k], s.particles.y[k], s.particles.radius[k]);
        assert!((x - 0.5 * d).hypot(y - 0.5 * d) + r <= 0.5 * d * (1.0 + 1e-12));
    }
    let log = dir.join("run.mcap");
    let opts = RunOptions::quiet();
    let (outcome, _) = run_to_log(&s, &lp, &log, RecorderOptions::default(), &opts).unwrap();
    assert_eq!(outcome.end.label(), "completed", "{:?}", outcome.end);

    let stress = LogReader::open(&log).unwrap().stress().unwrap();
    let mut peak: f64 = 0.0;
    for st in &stress {
        let p = 0.5 * (st.top_force.abs() + st.bottom_force.abs());
        let expect = 2.0 * p / (std::f64::consts::PI * d * 1.0) * 1e-6;
        assert!((st.splitting_stress_mpa - expect).abs() <= 1e-12 * expect.max(1e-9));
        assert!((st.axial_stress_mpa - p / d * 1e-6).abs() <= 1e-12 * expect.max(1e-9));
        peak = peak.max(st.splitting_stress_mpa);
    }
    let report = analyze_log(&log, None, &dir).unwrap();
    assert_eq!(report.kind.as_deref(), Some("brazilian"));
    let Some(Strength::Brazilian(strength)) = report.strength.as_ref() else {
        panic!("no Brazilian strength: {:?}", report.strength);
    };
    assert_eq!(strength.splitting_tensile_mpa, report.peak_stress_mpa);
    assert!((report.peak_stress_mpa - peak).abs() <= 1e-12 * peak);
    assert!(peak > 0.5 && peak < 20.0, "f_t {peak} MPa");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["kind"], "brazilian");
    assert_eq!(
        json["strength"]["splitting_tensile_mpa"].as_f64(),
        Some(strength.splitting_tensile_mpa)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_kind_and_the_shape_go_together() {
    let text = pipeline_text();
    let rect = text.replace("shape = \"disc\"", "shape = \"rectangle\"");
    let e = LoadedPipeline::from_text(&rect, "p.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("specimen.diameter_mm") && e.contains("p.toml"),
        "{e}"
    );
    let box_off = text.replace("height_mm = 30.0", "height_mm = 40.0");
    let e = LoadedPipeline::from_text(&box_off, "p.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("diameter x diameter"), "{e}");
    let no_d = text.replace("diameter_mm = 30.0", "");
    let e = LoadedPipeline::from_text(&no_d, "p.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs specimen.diameter_mm"), "{e}");
    let uniaxial_rect = text
        .replace("shape = \"disc\"", "")
        .replace("diameter_mm = 30.0", "");
    let e = LoadedPipeline::from_text(&uniaxial_rect, "p.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("experiment.kind") && e.contains("disc"), "{e}");
}
