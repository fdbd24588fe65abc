//! `itzdem calibrate` end to end on pipelines/tiny.toml (E 7.61 GPa, peak 10.59 MPa at its
//! defaults): targets 1.3x those reached within 10 %, the outputs, the transfer run, and a
//! target out of reach stopping with the reachable range.
#[path = "common/discs.rs"]
mod discs;

use itzdem::config::Pipeline;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-cal-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn tiny() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/tiny.toml")
}

#[test]
fn tiny_reaches_1_3x_its_defaults_and_transfers_to_another_seed() {
    let out = tempdir("tiny");
    // The transfer specimen: tiny with another seed (a different packing and aggregates).
    let other = out.join("tiny-seed2.toml");
    let text = std::fs::read_to_string(tiny())
        .unwrap()
        .replace("seed = 1\n", "seed = 2\n");
    assert!(text.contains("seed = 2\n"));
    std::fs::write(&other, text).unwrap();
    let (e_t, p_t) = (9.9, 13.8);
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_itzdem"))
        .arg("calibrate")
        .arg(tiny())
        .args([
            "--target-e",
            "9.9",
            "--target-peak",
            "13.8",
            "--tolerance",
            "0.1",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--transfer")
        .arg(&other)
        .output()
        .unwrap();
    let secs = t0.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    eprintln!("{stderr}calibrate on tiny: {secs:.1} s");

    let toml = std::fs::read_to_string(out.join("calibrated.toml")).unwrap();
    let p = Pipeline::from_toml(&toml, "calibrated.toml").unwrap();
    assert_eq!(p.name, "tiny");
    assert!(
        p.recording.viz,
        "calibrated.toml keeps the user's recording settings"
    );

    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("calibration.json")).unwrap()).unwrap();
    assert_eq!(j["converged"], true);
    assert_eq!(j["tolerance"], 0.1);
    assert_eq!(j["targets"]["youngs_modulus_gpa"], e_t);
    let trials = j["trials"].as_array().unwrap();
    assert!(!trials.is_empty() && trials.len() <= 8);
    // The first trial is the pipeline's own parameters.
    let first = &trials[0]["parameters"];
    assert_eq!(first["mortar_bond_modulus_gpa"], 10.0);
    assert_eq!(first["tensile_strength_mpa"], 20.0);
    let best = &trials[j["best_trial"].as_u64().unwrap() as usize - 1];
    let e = best["youngs_modulus_gpa"].as_f64().unwrap();
    let pk = best["peak_stress_mpa"].as_f64().unwrap();
    assert!((e / e_t - 1.0).abs() <= 0.1, "E {e}");
    assert!((pk / p_t - 1.0).abs() <= 0.1, "peak {pk}");
    assert!(best["seconds"].as_f64().unwrap() > 0.0);
    assert!(best["poisson_ratio"].as_f64().is_some());
    // calibrated.toml holds the best trial's values, the ratios kept.
    let bp = &best["parameters"];
    let m = &p.materials.mortar;
    assert!((m.bond_modulus_gpa - bp["mortar_bond_modulus_gpa"].as_f64().unwrap()).abs() < 1e-9);
    assert!((m.tensile_strength_mpa / m.cohesion_mpa - 1.0).abs() < 1e-12);
    assert!(
        (p.materials.aggregate.bond_modulus_gpa / m.bond_modulus_gpa - 10.0).abs() < 1e-9,
        "aggregate moduli keep their ratio to mortar"
    );
    let tr = &j["transfer"];
    assert!(tr["youngs_modulus_gpa"].as_f64().unwrap() > 0.0);
    let de = tr["youngs_modulus_change"].as_f64().unwrap();
    assert!(de.abs() < 0.5, "another seed of the same recipe: {de}");
    assert!(out.join("convergence.png").is_file());
    assert!(out.join("trial-1/report.json").is_file());
    assert!(out.join("transfer/report.json").is_file());
}

#[test]
fn an_unreachable_target_stops_with_the_reachable_range() {
    let out = tempdir("unreachable");
    // 20x tiny's modulus needs a modulus factor beyond the allowed 10.
    let o = Command::new(env!("CARGO_BIN_EXE_itzdem"))
        .arg("calibrate")
        .arg(tiny())
        .args(["--target-e", "150", "--target-peak", "10.6"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    let last = stderr.lines().last().unwrap_or_default();
    assert!(
        last.starts_with(
            "itzdem: error: calibrate: target Young's modulus 150 GPa is out of reach"
        ),
        "{stderr}"
    );
    // One trial at tiny's defaults: E about 7.2 GPa (first-branch secant), peak about 10.5 MPa
    // (the exact digits follow the crack sequence, which moves with round-off).
    assert!(
        last.contains("reachable so far: E 7.") && last.contains("GPa, peak 10."),
        "{last}"
    );
    // The record of what was tried is still written.
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("calibration.json")).unwrap()).unwrap();
    assert_eq!(j["converged"], false);
    assert_eq!(j["trials"].as_array().unwrap().len(), 1);
    assert!(j["stopped"].as_str().unwrap().contains("out of reach"));
}

/// The parallel first round (start + one probe per unknown) with a Poisson's ratio target,
/// through the library API with three cores assumed (oversubscribed on a 2-core machine,
/// hence ignored): `cargo test --release --test calibrate -- --ignored --nocapture`.
#[test]
#[ignore = "runs 4+ trials of tiny, 3 at a time"]
fn poisson_target_with_parallel_probes_on_tiny() {
    use itzdem::calibrate::{CalibrateOptions, SolverConfig, Targets, TrialKind, calibrate};
    use itzdem::config::LoadedPipeline;
    let out = tempdir("probes");
    let opts = CalibrateOptions {
        pipeline: LoadedPipeline::load(Some(&tiny())).unwrap(),
        specimen_pipeline: None,
        targets: Targets {
            youngs_modulus_gpa: 9.9,
            peak_stress_mpa: 13.8,
            poisson_ratio: Some(0.1),
            tensile: None,
        },
        solver: SolverConfig {
            tolerance: 0.05,
            ..SolverConfig::default()
        },
        jobs: 4,
        cores: Some(4),
        exe: PathBuf::from(env!("CARGO_BIN_EXE_itzdem")),
        out: out.clone(),
        transfer: None,
        tensile_pipeline: None,
        front_ratios: Vec::new(),
        force_front: false,
    };
    let t0 = Instant::now();
    let cal = calibrate(&opts, &mut |s| eprintln!("{s}")).unwrap();
    eprintln!(
        "{:.1} s, {} trials",
        t0.elapsed().as_secs_f64(),
        cal.trials.len()
    );
    assert_eq!(cal.trials[0].kind, TrialKind::Start);
    assert!(cal.trials[1..4].iter().all(|t| t.kind == TrialKind::Probe));
    assert!(cal.converged, "{:?}", cal.stopped);
    let best = &cal.trials[cal.best_trial - 1];
    assert!(best.parameters.stiffness_ratio > 1.5, "nu rises with kappa");
}

fn brazilian_small() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/brazilian-small.toml")
}

/// `itzdem calibrate ARGS` on tiny: its exit status and its stderr.
fn calibrate_tiny(args: &[&str], out: &Path) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_itzdem"))
        .arg("calibrate")
        .arg(tiny())
        .args(["--target-e", "9.9", "--target-peak", "13.8"])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn tensile_flags_are_checked_before_any_run() {
    let dir = tempdir("tensile-flags");
    let disc = brazilian_small();
    let disc = disc.to_str().unwrap();
    let tension = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/tension-small.toml");
    let tension = tension.to_str().unwrap();
    let tiny_path = tiny();
    let tiny_str = tiny_path.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        // clap: a tensile target needs the tensile pipeline; one tensile target at most.
        (vec!["--splitting-mpa", "3.5"], "--tensile-pipeline"),
        (
            vec![
                "--splitting-mpa",
                "3.5",
                "--tension-mpa",
                "3",
                "--tensile-pipeline",
                disc,
            ],
            "cannot be used with",
        ),
        (
            vec!["--splitting-mpa=-1", "--tensile-pipeline", disc],
            "itzdem: error: calibrate: --splitting-mpa = -1: must be a positive MPa value",
        ),
        (
            vec!["--tension-mpa", "0", "--tensile-pipeline", tension],
            "itzdem: error: calibrate: --tension-mpa = 0: must be a positive MPa value",
        ),
        (
            vec!["--splitting-mpa", "3.5", "--tensile-pipeline", tiny_str],
            "`experiment.kind` = \"uniaxial_compression\": the tensile pipeline of a Splitting target must be \"brazilian\"",
        ),
        (
            vec!["--tension-mpa", "3", "--tensile-pipeline", disc],
            "`experiment.kind` = \"brazilian\": the tensile pipeline of a Direct target must be \"direct_tension\"",
        ),
        (
            vec!["--tensile-pipeline", disc],
            "needs a tensile target (--splitting-mpa or --tension-mpa)",
        ),
        (
            vec![
                "--splitting-mpa",
                "3.5",
                "--tensile-pipeline",
                disc,
                "--front",
                "--no-front",
            ],
            "cannot be used with",
        ),
        (
            vec![
                "--splitting-mpa",
                "3.5",
                "--tensile-pipeline",
                disc,
                "--front-ratios",
                "0.2,0",
            ],
            "itzdem: error: calibrate: --front-ratios = 0: each ratio must be positive",
        ),
    ];
    for (k, (args, want)) in cases.iter().enumerate() {
        let out = dir.join(format!("case-{k}"));
        let (ok, stderr) = calibrate_tiny(args, &out);
        assert!(!ok, "{args:?} succeeded");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: nothing is run or written");
    }
}

/// tests/brazilian.rs's 30 mm disc with tiny's disks and aggregates, as a file.
fn tiny_disc(dir: &Path) -> PathBuf {
    let text = discs::tiny_disc_text();
    let p = dir.join("tiny-disc.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_splitting_target_runs_the_disc_beside_each_trial_and_maps_the_front() {
    let out = tempdir("splitting");
    let disc = tiny_disc(&out);
    // One trial (out of budget at once), then the front at half the tensile strength, forced.
    let (ok, stderr) = calibrate_tiny(
        &[
            "--splitting-mpa",
            "1.0",
            "--tensile-pipeline",
            disc.to_str().unwrap(),
            "--max-trials",
            "1",
            "--front-ratios",
            "0.5",
            "--front",
        ],
        &out.join("cal"),
    );
    assert!(!ok);
    let last = stderr.lines().last().unwrap_or_default();
    assert!(last.contains("not converged within 1 trials"), "{stderr}");
    assert!(last.contains("peak/tensile "), "{last}");
    let cal = out.join("cal");
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cal.join("calibration.json")).unwrap()).unwrap();
    assert_eq!(j["targets"]["tensile"]["kind"], "splitting");
    assert_eq!(j["targets"]["tensile"]["strength_mpa"], 1.0);
    let t1 = &j["trials"][0];
    assert_eq!(t1["parameters"]["tensile_factor"], 1.0);
    assert_eq!(t1["relative_errors"].as_array().unwrap().len(), 3);
    let ft1 = t1["tensile_strength_mpa"].as_f64().unwrap();
    let peak1 = t1["peak_stress_mpa"].as_f64().unwrap();
    assert!(ft1 > 0.5 && ft1 < peak1, "splitting {ft1}, peak {peak1}");
    assert!(cal.join("trial-1-tensile/report.json").is_file());
    // The front point: the same moduli and cohesion, half the bond tensile strength.
    let f = &j["front"][0];
    assert_eq!(f["tensile_to_cohesion"], 0.5);
    assert_eq!(f["bond_tensile_strength_mpa"], 10.0);
    assert_eq!(f["cohesion_mpa"], 20.0);
    let ft_half = f["tensile_strength_mpa"].as_f64().unwrap();
    assert!(
        ft_half < ft1,
        "half the bond tensile strength splits lower: {ft_half} vs {ft1}"
    );
    let ratio = f["compressive_to_tensile"].as_f64().unwrap();
    let peak_half = f["peak_stress_mpa"].as_f64().unwrap();
    assert!((ratio - peak_half / ft_half).abs() < 1e-9);
    assert!(
        j["front_summary"]
            .as_str()
            .unwrap()
            .starts_with("front: peak/tensile ")
    );
    assert!(cal.join("front.png").is_file() && cal.join("front-1-tensile").is_dir());
    // calibrated.toml keeps the untied strengths of the best (only) trial.
    let toml = std::fs::read_to_string(cal.join("calibrated.toml")).unwrap();
    assert!(toml.contains("Splitting tensile strength 1 MPa"), "{toml}");
}
