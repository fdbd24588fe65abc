//! Every invalid pipeline value is rejected before any work, with a message that names the
//! file, the key, the value and the allowed range. One row per case.
use itzdem::config::{ItzPreset, LoadedPipeline, Pipeline, SMALL_PIPELINE};
use std::path::Path;

/// Replace the first line starting with `key =` (after trimming) inside `[section]`.
fn with(section: &str, key: &str, value: &str) -> String {
    let mut out = String::new();
    let mut in_section = section.is_empty();
    let mut done = false;
    for line in SMALL_PIPELINE.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            in_section =
                t.trim_end() == format!("[{section}]") || t.starts_with(&format!("[{section}]"));
        }
        if in_section && !done && t.starts_with(&format!("{key} =")) {
            out.push_str(&format!("{key} = {value}\n"));
            done = true;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(
        done,
        "test bug: key {section}.{key} not found in small.toml"
    );
    out
}

fn err_of(text: &str) -> String {
    match Pipeline::from_toml(text, "case.toml") {
        Ok(_) => panic!("pipeline was accepted but should not be:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn embedded_and_paper_pipelines_are_valid() {
    let small = LoadedPipeline::load(None).unwrap();
    assert_eq!(small.pipeline.name, "small");
    let paper = LoadedPipeline::load(Some(std::path::Path::new("pipelines/paper.toml"))).unwrap();
    assert_eq!(paper.pipeline.specimen.width_mm, 150.0);
    assert_eq!(paper.pipeline.specimen.height_mm, 300.0);
    assert_eq!(paper.pipeline.itz_ratios(), [0.80, 0.86, 0.90, 0.94, 0.98]);
}

/// Every pipeline and sweep file the repository ships validates (a sweep expands its axes and
/// checks each run's merged pipeline), so a study's command cannot fail on its own file.
#[test]
fn every_shipped_pipeline_and_sweep_is_valid() {
    let mut files: Vec<_> = ["pipelines", "data-samples"]
        .iter()
        .flat_map(|dir| walk_toml(Path::new(dir)))
        .collect();
    files.sort();
    let mut sweeps = 0;
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(f).unwrap();
        if name.starts_with("sweep") || text.lines().any(|l| l.starts_with("[axes]")) {
            let s = itzdem::sweep::Sweep::load(f).unwrap_or_else(|e| panic!("{e}"));
            assert!(!s.runs.is_empty(), "{}: no runs", f.display());
            sweeps += 1;
        } else if name == "analysis.toml" {
            itzdem::analysis::AnalysisConfig::load(Some(f)).unwrap_or_else(|e| panic!("{e}"));
        } else {
            LoadedPipeline::load(Some(f)).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    assert!(sweeps >= 10, "found {sweeps} sweep files in {files:?}");
}

fn walk_toml(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(walk_toml(&path));
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
    out
}

#[test]
fn table_of_bad_values() {
    // (section, key, bad value, fragments the message must contain)
    let cases: &[(&str, &str, &str, &[&str])] = &[
        (
            "specimen",
            "width_mm",
            "-75.0",
            &["specimen.width_mm", "-75", "(0, 10000]"],
        ),
        (
            "specimen",
            "height_mm",
            "0.0",
            &["specimen.height_mm", "(0, 10000]"],
        ),
        (
            "particles",
            "radius_min_mm",
            "0.0",
            &["particles.radius_min_mm", "(0, inf)"],
        ),
        (
            "particles",
            "radius_max_mm",
            "0.3",
            &["particles.radius_max_mm", ">= particles.radius_min_mm"],
        ),
        (
            "particles",
            "radius_max_mm",
            "6.0",
            &["particles.radius_max_mm", "1/20"],
        ),
        (
            "particles",
            "target_solid_fraction",
            "0.99",
            &["particles.target_solid_fraction", "[0.5, 0.95]"],
        ),
        (
            "particles",
            "bond_gap_mm",
            "-0.1",
            &["particles.bond_gap_mm"],
        ),
        (
            "particles",
            "overlap",
            "0.2",
            &["particles.overlap", "0.2", "[0, 0.1)"],
        ),
        (
            "aggregates",
            "area_fraction",
            "0.7",
            &["aggregates.area_fraction", "0.7", "[0, 0.6]"],
        ),
        (
            "aggregates",
            "class_shares",
            "[0.5, 0.3, 0.3]",
            &["aggregates.class_shares", "sum to 1"],
        ),
        (
            "aggregates",
            "class_shares",
            "[0.5, 0.5]",
            &["aggregates.class_shares", "one share per class"],
        ),
        (
            "aggregates",
            "class_radius_mm",
            "[[10.0, 15.0], [7.5, 10.0], [0.6, 7.5]]",
            &[
                "aggregates.class_radius_mm[2]",
                "2 x particles.radius_max_mm",
            ],
        ),
        (
            "aggregates",
            "class_radius_mm",
            "[[10.0, 45.0], [7.5, 10.0], [2.5, 7.5]]",
            &["aggregates.class_radius_mm[0]", "short side"],
        ),
        (
            "aggregates",
            "class_radius_mm",
            "[[15.0, 10.0], [7.5, 10.0], [2.5, 7.5]]",
            &["aggregates.class_radius_mm[0]", "0 < min <= max"],
        ),
        (
            "aggregates",
            "spacing_k",
            "0.9",
            &["aggregates.spacing_k", "[1, 3]"],
        ),
        ("aggregates", "alpha_max", "2.5", &["aggregates.alpha_max"]),
        (
            "aggregates",
            "vertices",
            "[2, 10]",
            &["aggregates.vertices", "3 <= min"],
        ),
        (
            "aggregates",
            "max_attempts",
            "0",
            &["aggregates.max_attempts"],
        ),
        (
            "materials.mortar",
            "bond_modulus_gpa",
            "-10.0",
            &["materials.mortar.bond_modulus_gpa"],
        ),
        (
            "materials.mortar",
            "friction_angle_deg",
            "90.0",
            &["materials.mortar.friction_angle_deg", "[0, 90)"],
        ),
        (
            "materials.aggregate",
            "moment_factor",
            "1.5",
            &["materials.aggregate.moment_factor", "[0, 1]"],
        ),
        (
            "materials.mortar",
            "density_kg_m3",
            "0.0",
            &["materials.mortar.density_kg_m3"],
        ),
        (
            "experiment",
            "platen_velocity_m_s",
            "-0.02",
            &["experiment.platen_velocity_m_s", "-0.02", "(0, 10]"],
        ),
        ("solver", "damping", "1.0", &["solver.damping", "[0, 1)"]),
        (
            "solver",
            "timestep_safety",
            "1.5",
            &["solver.timestep_safety", "(0, 1.2]"],
        ),
        (
            "solver",
            "density_scaling",
            "0.5",
            &["solver.density_scaling"],
        ),
        (
            "experiment",
            "max_strain",
            "0.0",
            &["experiment.max_strain"],
        ),
        (
            "experiment",
            "platen_cap_mm",
            "1.5",
            &["experiment.platen_cap_mm", "1.5", "[0, 1]"],
        ),
        (
            "solver",
            "aggregate_mass_scaling",
            "0.5",
            &["solver.aggregate_mass_scaling", "[1, 10000]"],
        ),
        (
            "solver.adaptive_rate",
            "window_steps",
            "0",
            &["solver.adaptive_rate.window_steps", "at least 1"],
        ),
        (
            "solver.adaptive_rate",
            "growth",
            "1.0",
            &["solver.adaptive_rate.growth", "(1, 2]"],
        ),
        (
            "solver.adaptive_rate",
            "max_factor",
            "0.5",
            &["solver.adaptive_rate.max_factor", "[1, 100]"],
        ),
        (
            "solver.adaptive_rate",
            "unbalanced_max",
            "0.0",
            &["solver.adaptive_rate.unbalanced_max", "(0, 1]"],
        ),
        (
            "recording",
            "stress_every",
            "0",
            &["recording.stress_every", "at least 1"],
        ),
        (
            "recording",
            "checkpoint_every_seconds",
            "-5.0",
            &["recording.checkpoint_every_seconds", "-5", "[0, 604800]"],
        ),
        (
            "recording",
            "checkpoint_every_steps",
            "-1",
            &["case.toml", "recording.checkpoint_every_steps"],
        ),
        (
            "itz",
            "preset",
            "\"explicit\"",
            &["itz.ratios", "five ratios"],
        ),
        (
            "itz",
            "preset",
            "\"weird\"",
            &["case.toml", "unknown variant"],
        ),
        (
            "specimen",
            "width_mm",
            "\"wide\"",
            &["case.toml", "invalid type"],
        ),
    ];
    for (section, key, value, must) in cases {
        let msg = err_of(&with(section, key, value));
        assert!(!msg.contains('\n'), "message must be one line: {msg}");
        assert!(
            msg.starts_with("case.toml"),
            "message must name the file: {msg}"
        );
        for m in *must {
            assert!(
                msg.contains(m),
                "{section}.{key} = {value}: message `{msg}` lacks `{m}`"
            );
        }
    }
}

#[test]
fn explicit_itz_ratios_out_of_range() {
    let text = with(
        "itz",
        "preset",
        "\"explicit\"\nratios = [0.8, 0.9, 1.6, 0.9, 0.9]",
    );
    let msg = err_of(&text);
    assert!(
        msg.contains("itz.ratios[2]") && msg.contains("(0, 1.5]"),
        "{msg}"
    );
    let text = with("itz", "preset", "\"explicit\"\nratios = [0.8, 0.9]");
    assert!(err_of(&text).contains("exactly five"));
    let text = with(
        "itz",
        "preset",
        "\"table2\"\nratios = [0.8, 0.9, 0.9, 0.9, 0.9]",
    );
    assert!(err_of(&text).contains("only allowed with preset"));
}

#[test]
fn unknown_key_is_rejected() {
    let text = SMALL_PIPELINE.replace("[experiment]", "[experiment]\nplaten_speed = 3.0");
    let msg = err_of(&text);
    assert!(
        msg.contains("platen_speed") && msg.contains("unknown field"),
        "{msg}"
    );
}

#[test]
fn missing_file_names_the_path() {
    let e = LoadedPipeline::load(Some(std::path::Path::new("no/such/pipeline.toml"))).unwrap_err();
    assert!(e.to_string().contains("no/such/pipeline.toml"), "{e}");
}

#[test]
fn itz_presets_have_documented_values() {
    assert_eq!(
        ItzPreset::Table2.ratios(None),
        [0.80, 0.86, 0.90, 0.94, 0.98]
    );
    let lin = ItzPreset::Linear.ratios(None);
    assert!((lin[0] - 0.80).abs() < 1e-12 && (lin[4] - 0.98).abs() < 1e-12);
    assert!(lin.windows(2).all(|w| w[1] > w[0]));
    let u = ItzPreset::UShape.ratios(None);
    assert!(u[2] < u[1] && u[1] < u[0] && u[2] < u[3] && u[3] < u[4]);
    let mean = |r: [f64; 5]| r.iter().sum::<f64>() / 5.0;
    assert!((mean(u) - mean(ItzPreset::Table2.ratios(None))).abs() < 1e-12);
    assert!(
        ItzPreset::Uniform
            .ratios(None)
            .iter()
            .all(|&v| (v - 0.896).abs() < 1e-12)
    );
    assert_eq!(ItzPreset::None.ratios(None), [1.0; 5]);
}

/// The run metadata names every approximation that is on, and only those: the faithful paper
/// pipeline has none; a time-step safety factor above PFC's 0.8 counts as one.
#[test]
fn approximations_name_what_is_on() {
    let paper = LoadedPipeline::load(Some(Path::new("pipelines/paper.toml"))).unwrap();
    assert!(
        paper.pipeline.approximations().is_empty(),
        "{:?}",
        paper.pipeline.approximations()
    );
    let mut p = LoadedPipeline::load(None).unwrap().pipeline;
    assert_eq!(
        p.approximations(),
        vec![
            "timestep_safety=1.2".to_string(),
            "aggregate_mass_scaling=10".to_string()
        ]
    );
    p.solver.timestep_safety = 0.8;
    assert_eq!(
        p.approximations(),
        vec!["aggregate_mass_scaling=10".to_string()]
    );
}

#[test]
fn strength_scatter_is_range_checked_and_written_only_when_set() {
    let set = |v: &str| {
        SMALL_PIPELINE.replace(
            "[materials.mortar]\n",
            &format!("[materials.mortar]\nstrength_cov = {v}\n"),
        )
    };
    let msg = err_of(&set("0.7"));
    assert!(
        msg.contains("materials.mortar.strength_cov") && msg.contains("[0, 0.5]"),
        "{msg}"
    );
    let p = Pipeline::from_toml(&set("0.25"), "case.toml").unwrap();
    assert_eq!(p.materials.mortar.strength_cov, 0.25);
    assert_eq!(p.materials.aggregate.strength_cov, 0.0);
    // Pipelines written by sweeps and calibrate keep their old text without scatter.
    let text = toml::to_string(&p).unwrap();
    assert_eq!(text.matches("strength_cov").count(), 1, "{text}");
    let plain = toml::to_string(&LoadedPipeline::load(None).unwrap().pipeline).unwrap();
    assert!(!plain.contains("strength_cov"), "{plain}");
}

/// small.toml written in the old layout: one `[loading]` table with the removed keys off.
fn old_layout() -> String {
    let mut out = String::new();
    for line in SMALL_PIPELINE.lines() {
        match line.trim_end() {
            "[experiment]" => out.push_str("[loading]\n"),
            "[solver]" => {}
            "[solver.adaptive_rate]" => out.push_str("[loading.adaptive]\n"),
            l if l.starts_with("kind =") => {}
            l if l.starts_with("selective_mass_scaling =") => out.push_str(
                "affine_aggregates = false\nsubcycle_aggregates = false\n\
                 aggregate_shell_layers = 0\nselective_mass_substeps = 1\n",
            ),
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

#[test]
fn a_pipeline_of_the_old_layout_is_refused_with_every_new_key() {
    let msg = err_of(&old_layout());
    assert_eq!(msg.lines().count(), 1, "{msg}");
    for part in [
        "case.toml",
        "[loading] is now [experiment]",
        "`loading.platen_velocity_m_s`: now `experiment.platen_velocity_m_s`",
        "`loading.damping`: now `solver.damping`",
        "`loading.adaptive`: now `solver.adaptive_rate`",
        "`loading.selective_mass_substeps`: now `solver.selective_mass_scaling`",
        "`loading.subcycle_aggregates`: removed: see docs/approximations.md",
        "`loading.affine_aggregates`: removed: see docs/approximations.md",
    ] {
        assert!(msg.contains(part), "{part:?} missing in: {msg}");
    }
    // The old layout is named before serde's unknown-field message.
    assert!(!msg.contains("unknown field"), "{msg}");
    let order = SMALL_PIPELINE.replace("order = \"hilbert\"", "order = \"aggregates-first\"");
    let msg = err_of(&order);
    assert!(
        msg.contains("particles.order") && msg.contains("docs/approximations.md"),
        "{msg}"
    );
}

#[test]
fn old_keys_in_overrides_are_refused_with_their_new_name() {
    let lp = LoadedPipeline::load(None).unwrap();
    let msg = lp
        .with_overrides(&["loading.adaptive.enabled=true".into()])
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("loading.adaptive.enabled") && msg.contains("solver.adaptive_rate.enabled"),
        "{msg}"
    );
    let lp = LoadedPipeline::load(None).unwrap();
    let msg = lp
        .with_overrides(&["loading.subcycle_aggregates=true".into()])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("docs/approximations.md"), "{msg}");
}

#[test]
fn stored_text_of_the_old_layout_is_migrated() {
    // What an archived log stores: read as today's small.toml with selective mass scaling on.
    let p = Pipeline::from_stored_toml(&old_layout(), "log").unwrap();
    let mut want = Pipeline::from_toml(SMALL_PIPELINE, "small").unwrap();
    want.solver.selective_mass_scaling = true;
    assert_eq!(p, want);
    // Today's layout reads as it is.
    assert_eq!(
        Pipeline::from_stored_toml(SMALL_PIPELINE, "log").unwrap(),
        Pipeline::from_toml(SMALL_PIPELINE, "small").unwrap()
    );
    // A removed approximation that was on cannot be read any more.
    for (old, on) in [
        ("subcycle_aggregates = false", "subcycle_aggregates = true"),
        ("aggregate_shell_layers = 0", "aggregate_shell_layers = 2"),
        ("selective_mass_substeps = 1", "selective_mass_substeps = 2"),
    ] {
        let text = old_layout().replace(old, on);
        let msg = Pipeline::from_stored_toml(&text, "log")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("docs/approximations.md"), "{on}: {msg}");
    }
}

#[test]
fn more_particles_than_the_engine_indexes_are_refused_by_name() {
    // The paper's box with disks of 0.008-0.01 mm: about 160 million, past the 2^27 - 1 the
    // engine's contact word indexes; paper-fine.toml's 21 million pass.
    let text = SMALL_PIPELINE
        .replace("width_mm = 75.0", "width_mm = 150.0")
        .replace("height_mm = 150.0", "height_mm = 300.0");
    let lp = LoadedPipeline::from_text(&text, "big").unwrap();
    let msg = lp
        .with_overrides(&[
            "particles.radius_min_mm=0.008".into(),
            "particles.radius_max_mm=0.01".into(),
            "particles.bond_gap_mm=0.0004".into(),
            "experiment.platen_cap_mm=0.01".into(),
        ])
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("particles.radius_min_mm") && msg.contains("at most 134217727"),
        "{msg}"
    );
    LoadedPipeline::load(Some(Path::new("pipelines/paper-fine.toml"))).unwrap();
}

/// `[slurm]` tasks and nodes per run: each refused value gives one line naming the sweep file,
/// the key and the value, before any run folder is written.
#[test]
fn slurm_tasks_and_nodes_per_run_are_refused_by_name() {
    use itzdem::{Error, sweep::Sweep};
    let load = |slurm: &str| {
        let text = format!("base = \"small.toml\"\n[axes]\nseeds = [1, 2]\n[slurm]\n{slurm}");
        Sweep::from_toml(&text, "case-sweep.toml", Path::new("pipelines"))
    };
    // ([slurm] lines, fragments the message must contain); a bad count is a parse error with
    // its line, nodes above ntasks a range error.
    let parse_cases: &[(&str, &[&str])] = &[
        (
            "ntasks = 0",
            &["line 5", "`slurm.ntasks` = 0", "[1, 4294967295]"],
        ),
        ("ntasks = -2", &["`slurm.ntasks` = -2", "integer"]),
        ("ntasks = 2.5", &["`slurm.ntasks` = 2.5", "integer"]),
        ("ntasks = \"4\"", &["`slurm.ntasks` = \"4\"", "integer"]),
        ("ntasks = 4294967296", &["`slurm.ntasks` = 4294967296"]),
        (
            "ntasks = 4\nnodes = 0",
            &["line 6", "`slurm.nodes` = 0", "[1, 4294967295]"],
        ),
        ("nodes = true", &["`slurm.nodes` = true", "integer"]),
    ];
    for (slurm, wants) in parse_cases {
        let e = load(slurm).expect_err(slurm);
        let msg = e.to_string();
        assert!(matches!(e, Error::ConfigParse { .. }), "{slurm}: {e:?}");
        assert!(!msg.contains('\n'), "{slurm}: {msg}");
        for w in wants.iter().chain(&["case-sweep.toml"]) {
            assert!(msg.contains(w), "{slurm}: message `{msg}` lacks `{w}`");
        }
    }
    for (slurm, nodes, ntasks) in [("ntasks = 2\nnodes = 3", 3, 2), ("nodes = 2", 2, 1)] {
        let e = load(slurm).expect_err(slurm);
        let Error::Config {
            key, got, allowed, ..
        } = &e
        else {
            panic!("{slurm}: {e:?}");
        };
        assert_eq!(
            (key.as_str(), got.as_str()),
            ("slurm.nodes", nodes.to_string().as_str())
        );
        assert!(allowed.contains(&format!("slurm.ntasks ({ntasks})")), "{e}");
        assert!(
            e.to_string()
                .starts_with("case-sweep.toml: `slurm.nodes` = "),
            "{e}"
        );
    }
    let ok = load("ntasks = 8\nnodes = 2").unwrap();
    assert_eq!((ok.slurm.ntasks, ok.slurm.nodes), (Some(8), Some(2)));
    assert_eq!(ok.slurm.tasks_per_run(), 8);
    let ok = load("ntasks = 3\nnodes = 3").unwrap();
    assert_eq!(ok.slurm.nodes, Some(3));
    let default = load("").unwrap();
    assert_eq!(
        (default.slurm.tasks_per_run(), default.slurm.nodes),
        (1, None)
    );
}
