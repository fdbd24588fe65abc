//! Golden tests on the committed sample run (`data-samples/golden/tiny/`, made by the command
//! in `data-samples/golden/tiny/README.md`). They catch a change in how logs are read or
//! analysed, and a change in the physics: re-running the sample's pipeline and seed must
//! reproduce its crack stream and curve exactly.
use itzdem::analysis::report::read_report;
use itzdem::analysis::{REPORT_SCHEMA_VERSION, Report, analyze_log};
use itzdem::config::LoadedPipeline;
use itzdem::experiment::run_to_log;
use itzdem::experiment::uniaxial::RunOptions;
use itzdem::record::{LogReader, RecorderOptions};
use itzdem::specimen;
use serde_json::Value;
use std::path::Path;

const SAMPLE: &str = "data-samples/golden/tiny/run.mcap";
/// The report analyze wrote for the sample when it was made (schema version 1).
const GOLDEN_REPORT: &str = "data-samples/golden/tiny/report.json";

fn golden() -> serde_json::Value {
    let text = std::fs::read_to_string(GOLDEN_REPORT).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn sample_log_reads_with_every_channel() {
    let r = LogReader::open(Path::new(SAMPLE)).unwrap();
    assert!(r.truncated().is_none(), "sample log must be complete");
    assert!(r.is_indexed());
    let counts = r.message_counts();
    for topic in [
        "/specimen",
        "/particles",
        "/bonds",
        "/cracks",
        "/stress",
        "/run",
        "/viz/particles",
        "/viz/cracks",
    ] {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "no {topic} in the sample: {counts:?}"
        );
    }
    let spec = r.specimen().unwrap();
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string("data-samples/golden/tiny/specimen.json").unwrap(),
    )
    .unwrap();
    assert_eq!(spec.x.len() as u64, summary["particles"].as_u64().unwrap());
    assert_eq!(
        spec.bond_i.len() as u64,
        summary["contacts"].as_u64().unwrap()
    );
    let cracks = r.cracks().unwrap();
    assert_eq!(counts["/cracks"], cracks.len() as u64);
    let last = r.stress().unwrap().pop().unwrap();
    assert!(last.cracks_total <= cracks.len() as u64);
    // Frames decode with one entry per particle.
    let idx = r.particle_frame_index();
    let f = r.particle_frame(idx.last().unwrap()).unwrap();
    assert_eq!(f.ux.len(), spec.x.len());
}

#[test]
fn sample_report_is_reproduced_by_analyze() {
    let out = tempdir("golden-analyze");
    let report = analyze_log(Path::new(SAMPLE), None, &out).unwrap();
    let g = golden();
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
            "{what}: {a} vs golden {b}"
        );
    };
    close(
        report.peak_stress_mpa,
        g["peak_stress_mpa"].as_f64().unwrap(),
        "peak stress",
    );
    close(
        report.peak_strain,
        g["peak_strain"].as_f64().unwrap(),
        "peak strain",
    );
    close(
        report.youngs_modulus_gpa.unwrap(),
        g["youngs_modulus_gpa"].as_f64().unwrap(),
        "E",
    );
    close(
        report.poisson_ratio.unwrap(),
        g["poisson_ratio"].as_f64().unwrap(),
        "nu",
    );
    let gs = g["stages"].as_array().unwrap();
    assert_eq!(report.stages.len(), gs.len());
    for (s, gs) in report.stages.iter().zip(gs) {
        assert_eq!(s.name, gs["name"].as_str().unwrap());
        assert_eq!(
            s.cracks.total,
            gs["cracks"]["total"].as_u64().unwrap(),
            "stage {}",
            s.name
        );
        assert_eq!(
            s.cracks.itz1,
            gs["cracks"]["itz1"].as_u64().unwrap(),
            "stage {}",
            s.name
        );
        assert_eq!(
            s.cracks.mortar,
            gs["cracks"]["mortar"].as_u64().unwrap(),
            "stage {}",
            s.name
        );
    }
    let gst = g["states"].as_array().unwrap();
    assert_eq!(report.states.len(), gst.len());
    for name in [
        "report.json",
        "report.md",
        "stress_strain.png",
        "cracks_V.png",
        "patterns_E.png",
    ] {
        assert!(out.join(name).is_file(), "{name} not written");
    }
}

/// The committed report.json predates schema version 2 (`report_version: 1`, `run.levers`).
/// Re-analysing the archived log must give it back in every key and every number, bit for
/// bit (stages, states, crack counts, peak, E and nu, patterns, angles, warnings, settings);
/// only the version key and the renamed `levers` may differ. The old file itself must still
/// read as a [`Report`] through the aliases, equal to the fresh one but for its version.
#[test]
fn archived_sample_log_gives_its_archived_report_exactly() {
    let out = tempdir("golden-exact");
    let fresh = analyze_log(Path::new(SAMPLE), None, &out).unwrap();
    assert_eq!(fresh.schema_version, REPORT_SCHEMA_VERSION);

    // As text, as the two reports are stored: equal f64 give equal text.
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let mut golden = golden();
    assert_eq!(
        golden["report_version"], 1,
        "the sample is a version 1 report"
    );
    assert!(golden.get("schema_version").is_none());
    assert!(golden["run"].get("levers").is_some());
    let normalise = |v: &mut Value| {
        let o = v.as_object_mut().unwrap();
        o.remove("schema_version");
        o.remove("report_version");
        let run = o["run"].as_object_mut().unwrap();
        if let Some(l) = run.remove("levers") {
            run.insert("approximations".into(), l);
        }
    };
    let mut fresh_json = written.clone();
    normalise(&mut fresh_json);
    // Keys added after the archived report (additive, `null`-able): present in the fresh
    // one, compared no further here (their own tests are in src/analysis/).
    for key in ["thresholds", "failure_index", "energy"] {
        assert!(fresh_json.get(key).is_some(), "fresh report lacks `{key}`");
        fresh_json.as_object_mut().unwrap().remove(key);
    }
    normalise(&mut golden);
    let mut diffs = Vec::new();
    json_diff(&golden, &fresh_json, "report", &mut diffs);
    assert!(
        diffs.is_empty(),
        "re-analysis differs from data-samples/golden/tiny/report.json:\n{}",
        diffs.join("\n")
    );
    assert_eq!(written["schema_version"], REPORT_SCHEMA_VERSION);
    assert!(written["run"].get("approximations").is_some());

    // The old file through the reader: aliases, version 1, the same numbers.
    let old = read_report(Path::new(GOLDEN_REPORT)).unwrap();
    assert_eq!(old.schema_version, 1);
    assert_eq!(
        old.run.as_ref().unwrap().approximations,
        ["aggregate_mass_scaling=10"]
    );
    assert!(fresh.thresholds.is_some() && old.thresholds.is_none());
    assert_eq!(
        Report {
            schema_version: REPORT_SCHEMA_VERSION,
            thresholds: fresh.thresholds.clone(),
            failure_index: fresh.failure_index.clone(),
            energy: fresh.energy.clone(),
            ..old
        },
        fresh
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Every path at which `a` and `b` differ (values compared exactly), into `out`.
fn json_diff(a: &Value, b: &Value, path: &str, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                match y.get(k) {
                    Some(vb) => json_diff(va, vb, &format!("{path}.{k}"), out),
                    None => out.push(format!("{path}.{k}: missing in the fresh report")),
                }
            }
            for k in y.keys().filter(|k| !x.contains_key(*k)) {
                out.push(format!("{path}.{k}: not in the archived report"));
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                json_diff(va, vb, &format!("{path}[{i}]"), out);
            }
        }
        _ if a == b => {}
        _ => out.push(format!("{path}: archived {a}, fresh {b}")),
    }
}

#[test]
fn rerunning_the_sample_pipeline_reproduces_its_cracks_bit_for_bit() {
    let sample = LogReader::open(Path::new(SAMPLE)).unwrap();
    let stored = sample.specimen().unwrap();
    let lp = LoadedPipeline::from_stored_text(&stored.pipeline_toml, "sample pipeline").unwrap();
    let (spec, _) = specimen::build(&lp).unwrap();
    let out = tempdir("golden-rerun");
    let path = out.join("run.mcap");
    let opts = RunOptions::quiet();
    let (outcome, _) = run_to_log(
        &spec,
        &lp,
        &path,
        RecorderOptions {
            viz: false,
            ..Default::default()
        },
        &opts,
    )
    .unwrap();
    let fresh = LogReader::open(&path).unwrap();
    let (a, b) = (sample.cracks().unwrap(), fresh.cracks().unwrap());
    assert_eq!(a.len(), b.len(), "crack count differs from the sample");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.step, x.bond, x.mode), (y.step, y.bond, y.mode));
        assert_eq!(x.x.to_bits(), y.x.to_bits());
        assert_eq!(x.axial_stress.to_bits(), y.axial_stress.to_bits());
    }
    let run = sample.run_info().unwrap();
    assert_eq!(run.steps, outcome.steps);
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
