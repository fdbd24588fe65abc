//! The biaxial test: the lateral walls' servo holds the set confining stress within 2 % or
//! 0.05 MPa (whichever is larger) on every /stress sample from the start of the axial
//! loading through the peak, on tiny's specimen at 0.5, 2 and 5 MPa (at 0.5 MPa the walls
//! touch the tiny prism at one to a few particles each, whose vibrations after crack bursts
//! the servo must follow); the report says the kind
//! and the confinement it measured; `confining_stress_mpa` belongs to the biaxial kind.
use itzdem::analysis::analyze_log;
use itzdem::analysis::brazilian::Strength;
use itzdem::config::LoadedPipeline;
use itzdem::experiment::{run_to_log, uniaxial::RunOptions};
use itzdem::record::{LogReader, RecorderOptions};
use itzdem::specimen;
use std::path::PathBuf;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-biaxial-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pipeline(sigma3: f64) -> LoadedPipeline {
    let sets = [
        "experiment.kind=biaxial".to_string(),
        format!("experiment.confining_stress_mpa={sigma3}"),
        "experiment.max_strain=0.006".to_string(),
    ];
    let lp = LoadedPipeline::load(Some(std::path::Path::new("pipelines/tiny.toml")))
        .unwrap()
        .with_overrides(&sets)
        .unwrap();
    assert_eq!(lp.pipeline.experiment.max_strain, 0.006);
    lp
}

#[test]
fn the_servo_holds_the_confining_stress_through_the_peak() {
    let dir = tempdir("servo");
    for sigma3 in [0.5, 2.0, 5.0] {
        let lp = pipeline(sigma3);
        let (s, _) = specimen::build(&lp).unwrap();
        let log = dir.join(format!("run-{sigma3}.mcap"));
        run_to_log(
            &s,
            &lp,
            &log,
            RecorderOptions::default(),
            &RunOptions::quiet(),
        )
        .unwrap();
        let out = dir.join(format!("report-{sigma3}"));
        let report = analyze_log(&log, None, &out).unwrap();
        assert_eq!(report.kind.as_deref(), Some("biaxial"));
        assert!(report.peak_reached, "no peak at {sigma3} MPa");
        let stress = LogReader::open(&log).unwrap().stress().unwrap();
        let tol = (0.02 * sigma3).max(0.05);
        let mut worst: f64 = 0.0;
        for st in stress
            .iter()
            .filter(|st| st.step as f64 <= report.peak_step)
        {
            worst = worst.max((st.confining_stress_mpa - sigma3).abs());
        }
        eprintln!(
            "sigma3 {sigma3} MPa: peak sigma1 {:.3} MPa, largest confinement error to the peak \
             {worst:.4} MPa",
            report.peak_stress_mpa
        );
        assert!(
            worst <= tol,
            "confinement off by {worst} MPa at {sigma3} MPa"
        );
        let Some(Strength::Biaxial(b)) = &report.strength else {
            panic!("no biaxial strength: {:?}", report.strength);
        };
        assert_eq!(b.confining_set_mpa, sigma3);
        assert!((b.confining_max_deviation_to_peak_mpa - worst).abs() < 1e-12);
        assert_eq!(b.peak_axial_mpa, report.peak_stress_mpa);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn confinement_belongs_to_the_biaxial_kind() {
    let text = std::fs::read_to_string("pipelines/biaxial-small.toml").unwrap();
    let e = LoadedPipeline::from_text(
        &text.replace("kind = \"biaxial\"", "kind = \"uniaxial_compression\""),
        "p.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("experiment.confining_stress_mpa") && e.contains("p.toml"),
        "{e}"
    );
}
