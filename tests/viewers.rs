//! The viewer-facing outputs of a fresh run log: the Foxglove/Lichtblick layout
//! (`viewers/itzdem-layout.json`) names only topics and fields the log has, and the run's last
//! frame has its `/viz/*` frame with every crack of the run.
mod common;

use itzdem::config::LoadedPipeline;
use itzdem::experiment::run_to_log;
use itzdem::experiment::uniaxial::RunOptions;
use itzdem::proto::foxglove;
use itzdem::record::{LogReader, RecorderOptions};
use prost::Message;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const LAYOUT: &str = "viewers/itzdem-layout.json";

/// A run of pipelines/tiny.toml with the default recorder (viz on), made once per binary.
fn tiny_log() -> &'static Path {
    static LOG: OnceLock<PathBuf> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("itzdem-viewers-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("run.mcap");
        let lp = LoadedPipeline::load(Some(Path::new("pipelines/tiny.toml"))).unwrap();
        let (spec, _) = itzdem::specimen::build(&lp).unwrap();
        let (o, _) = run_to_log(
            &spec,
            &lp,
            &log,
            RecorderOptions::default(),
            &RunOptions::quiet(),
        )
        .unwrap();
        assert!(o.cracks > 20, "the tiny run must crack");
        log
    })
}

/// Field names of every message type of every channel: topic -> (schema name, fields), from
/// the FileDescriptorSet embedded in the log.
fn schema_fields(log: &Path) -> BTreeMap<String, (String, BTreeSet<String>)> {
    let bytes = std::fs::read(log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let mut out = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("a schema");
        let fds = prost_types::FileDescriptorSet::decode(&schema.data[..]).unwrap();
        let fields = fds
            .file
            .iter()
            .flat_map(|f| {
                let package = f.package().to_string();
                f.message_type
                    .iter()
                    .map(move |m| (format!("{package}.{}", m.name()), m))
            })
            .find(|(name, _)| *name == schema.name)
            .map(|(_, m)| m.field.iter().map(|f| f.name().to_string()).collect())
            .unwrap_or_else(|| panic!("{}: no {} in its schema", ch.topic, schema.name));
        out.insert(ch.topic.clone(), (schema.name.clone(), fields));
    }
    out
}

/// The first `/viz/particles` message of the log.
fn first_cloud(log: &Path) -> foxglove::PointCloud {
    let bytes = std::fs::read(log).unwrap();
    let m = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.channel.topic == "/viz/particles")
        .expect("a /viz/particles message");
    foxglove::PointCloud::decode(&m.data[..]).unwrap()
}

/// Panel ids at the leaves of the layout's mosaic tree.
fn leaves(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(id) => out.push(id.clone()),
        Value::Object(m) => {
            leaves(&m["first"], out);
            leaves(&m["second"], out);
        }
        other => panic!("layout node {other}"),
    }
}

/// A Plot message path `/topic.field` checked against the schemas.
fn check_path(path: &str, schemas: &BTreeMap<String, (String, BTreeSet<String>)>) {
    let (topic, field) = path.split_once('.').unwrap_or((path, ""));
    let (schema, fields) = schemas
        .get(topic)
        .unwrap_or_else(|| panic!("{LAYOUT}: topic {topic} is not in a fresh log"));
    let first = field.split(['.', '[']).next().unwrap();
    assert!(
        fields.contains(first),
        "{LAYOUT}: {path}: {schema} has no field `{first}` ({fields:?})"
    );
}

#[test]
fn layout_names_only_topics_and_fields_of_a_fresh_log() {
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(LAYOUT).unwrap()).unwrap();
    let log = tiny_log();
    let schemas = schema_fields(log);
    let cloud = first_cloud(log);
    let cloud_fields: BTreeSet<&str> = cloud.fields.iter().map(|f| f.name.as_str()).collect();
    let panels = layout["configById"].as_object().unwrap();
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    assert_eq!(
        ids.iter().collect::<BTreeSet<_>>(),
        panels.keys().collect::<BTreeSet<_>>(),
        "every panel laid out once"
    );
    let (mut n3d, mut nplot) = (0, 0);
    for (id, cfg) in panels {
        if id.starts_with("3D!") {
            n3d += 1;
            assert_eq!(cfg["followTf"], cloud.frame_id.as_str(), "{id}: frame");
            assert_eq!(cfg["cameraState"]["perspective"], false, "{id}: 2D");
            for (topic, t) in cfg["topics"].as_object().unwrap() {
                assert!(
                    schemas.contains_key(topic),
                    "{id}: no {topic} in a fresh log"
                );
                if let Some(f) = t.get("colorField") {
                    let f = f.as_str().unwrap();
                    assert!(cloud_fields.contains(f), "{id}: {topic} has no field {f}");
                }
            }
            assert!(cfg["topics"]["/viz/particles"]["colorField"] == "damage");
            assert!(cfg["topics"]["/viz/cracks"]["visible"] == true);
        } else if id.starts_with("Plot!") {
            nplot += 1;
            for p in cfg["paths"].as_array().unwrap() {
                check_path(p["value"].as_str().unwrap(), &schemas);
            }
            check_path(cfg["xAxisPath"]["value"].as_str().unwrap(), &schemas);
        } else {
            panic!("{LAYOUT}: unexpected panel {id}");
        }
    }
    assert_eq!(n3d, 1);
    assert!(nplot >= 1);
    let stress = &panels["Plot!stress-strain"];
    assert_eq!(stress["paths"][0]["value"], "/stress.axial_stress_mpa");
    assert_eq!(stress["xAxisPath"]["value"], "/stress.axial_strain");
}

/// The run's last particle frame (the end state) has its viz frame, and the last
/// `/viz/cracks` draws every crack of the run.
#[test]
fn the_last_frame_has_its_viz_frame_with_every_crack() {
    let log = tiny_log();
    let r = LogReader::open(log).unwrap();
    let counts = r.message_counts();
    assert_eq!(counts["/viz/particles"], counts["/particles"]);
    assert_eq!(counts["/viz/cracks"], counts["/particles"]);
    let cracks = r.cracks().unwrap();
    let msgs = common::viz_crack_messages(log);
    let last_frame = *r.particle_frame_index().last().unwrap();
    let (t, u) = msgs.last().unwrap();
    assert_eq!(*t, last_frame.log_time);
    let tensile = cracks.iter().filter(|c| c.mode == 1).count();
    assert_eq!(
        common::viz_crack_segments(u),
        (tensile, cracks.len() - tensile)
    );
}

/// `node` (`ITZDEM_NODE` if set) when it and the packages of tests/js (`npm ci --prefix
/// tests/js`, done by .ci/run) are there; `None` (skip) otherwise, a failure under `CI=true`.
fn node_with_packages() -> Option<PathBuf> {
    let node = std::env::var_os("ITZDEM_NODE").map_or_else(|| PathBuf::from("node"), PathBuf::from);
    let runs = std::process::Command::new(&node)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let installed = ["@mcap/core", "protobufjs", "fzstd"].iter().all(|p| {
        Path::new("tests/js/node_modules")
            .join(p)
            .join("package.json")
            .is_file()
    });
    if runs && installed {
        return Some(node);
    }
    let why = if runs {
        "tests/js/node_modules is incomplete (run `npm ci --prefix tests/js`)"
    } else {
        "node is not on PATH (or ITZDEM_NODE)"
    };
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but {why}"
    );
    eprintln!("skipped: {why}");
    None
}

/// The reader of the web viewers (@mcap/core, protobufjs types from the embedded schemas)
/// decodes a fresh log and finds at each particle frame a `/viz/cracks` scene with every crack
/// so far (tests/js/check_log.mjs checks each frame and exits non-zero on a mismatch).
#[test]
fn js_reader_finds_every_crack_so_far_at_each_frame() {
    let Some(node) = node_with_packages() else {
        return;
    };
    let log = tiny_log();
    let out = std::process::Command::new(node)
        .arg("tests/js/check_log.mjs")
        .arg(log)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "check_log.mjs: {err}");
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = LogReader::open(log).unwrap();
    let counts = r.message_counts();
    assert_eq!(j["frames"].as_u64(), Some(counts["/particles"]));
    assert_eq!(j["cracks"].as_u64(), Some(counts["/cracks"]));
    for (topic, n) in counts {
        assert_eq!(j["counts"][topic].as_u64(), Some(*n), "{topic}");
    }
    // The same script refuses a log written before /viz/cracks carried every crack so far.
    let old = std::process::Command::new(node_with_packages().unwrap())
        .arg("tests/js/check_log.mjs")
        .arg("data-samples/golden/tiny/run.mcap")
        .output()
        .unwrap();
    assert!(
        !old.status.success(),
        "the archived sample has per-batch scenes"
    );
}

/// The Python that has the `vtk` package (`ITZDEM_PYTHON`, else target/pyenv); `None` (skip)
/// when there is none, a failure under `CI=true` (.ci/run installs it).
fn python_with_vtk() -> Option<PathBuf> {
    let py = std::env::var_os("ITZDEM_PYTHON").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyenv/bin/python"),
        PathBuf::from,
    );
    let has = std::process::Command::new(&py)
        .args(["-c", "import vtk, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if has {
        return Some(py);
    }
    let why = format!("{} cannot import vtk and numpy", py.display());
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but {why}"
    );
    eprintln!("skipped: {why}");
    None
}

fn f32s(v: &Value) -> Vec<f32> {
    v["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn u64s(v: &Value) -> Vec<u64> {
    v["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap() as u64)
        .collect()
}

/// `analyze --vtk` read back with VTK's own XML reader: the frames asked for, one point per
/// particle with the specimen's and the frame's values, the cracks so far then the intact
/// bonds as lines, damage = broken fraction of each particle's bonds.
#[test]
fn vtk_export_reads_back_with_the_vtk_package() {
    let Some(py) = python_with_vtk() else {
        return;
    };
    let log = tiny_log();
    let dir = log.with_file_name("vtk");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_analyze"))
        .arg(log)
        .args(["--vtk-bonds", "--vtk-frames", "4", "--vtk"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = std::process::Command::new(py)
        .arg("tests/py/read_vtk.py")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        "{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let j: Value = serde_json::from_slice(&read.stdout).unwrap();
    let r = LogReader::open(log).unwrap();
    let sp = r.specimen().unwrap();
    let cracks = r.cracks().unwrap();
    let idx = r.particle_frame_index();
    let sets = j["sets"].as_array().unwrap();
    let picked = itzdem::analysis::vtk::pick_frames(idx.len(), Some(4));
    assert_eq!(sets.len(), 4);
    let (n, nb) = (sp.x.len(), sp.bond_i.len());
    let mut bonds_of = vec![0f32; n];
    for (&i, &k) in sp.bond_i.iter().zip(&sp.bond_j) {
        bonds_of[i as usize] += 1.0;
        bonds_of[k as usize] += 1.0;
    }
    let mut saw_damage = false;
    for (set, &k) in sets.iter().zip(&picked) {
        let f = r.particle_frame(&idx[k]).unwrap();
        assert_eq!(set["timestep"].as_f64(), Some(f.time));
        assert_eq!(u64s(&set["field_data"]["step"]), vec![f.step]);
        assert_eq!(set["points"].as_u64(), Some(n as u64));
        assert_eq!(set["verts"].as_u64(), Some(n as u64));
        let pd = &set["point_data"];
        let radius: Vec<f32> = sp.radius.iter().map(|&r| r as f32).collect();
        assert_eq!(f32s(&pd["radius"]), radius);
        let phase: Vec<u64> = sp.phase.iter().map(|&p| p.into()).collect();
        assert_eq!(u64s(&pd["phase"]), phase);
        let layer: Vec<u64> = sp.itz_layer.iter().map(|&p| p.into()).collect();
        assert_eq!(u64s(&pd["itz_layer"]), layer);
        let disp = f32s(&pd["displacement"]);
        assert_eq!(pd["displacement"]["components"], 3);
        for i in 0..n {
            assert_eq!(
                [disp[3 * i], disp[3 * i + 1], disp[3 * i + 2]],
                [f.ux[i], f.uy[i], 0.0]
            );
        }
        assert_eq!(f32s(&pd["rotation"]), f.rot);
        let xy = f32s(&serde_json::json!({"values": set["xy"]}));
        assert_eq!(xy[0], (sp.x[0] + f64::from(f.ux[0])) as f32);
        assert_eq!(xy[1], (sp.y[0] + f64::from(f.uy[0])) as f32);
        // Cracks so far, then every intact bond.
        let so_far: Vec<_> = cracks.iter().filter(|c| c.step <= f.step).collect();
        assert_eq!(
            set["lines"].as_u64(),
            Some(nb as u64),
            "cracks + intact = bonds"
        );
        let cd = &set["cell_data"];
        let (kind, mode, step) = (u64s(&cd["kind"]), u64s(&cd["mode"]), u64s(&cd["step"]));
        let class: Vec<i64> = cd["class"]["values"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect();
        assert!(kind[..n].iter().all(|&x| x == 0));
        assert!(class[..n].iter().all(|&x| x == -1));
        let lines = &set["line_points"];
        let mut damage = vec![0f32; n];
        for (c, cr) in so_far.iter().enumerate() {
            assert_eq!(kind[n + c], 1);
            assert_eq!(mode[n + c], cr.mode as u64);
            assert_eq!(step[n + c], cr.step);
            assert_eq!(class[n + c], i64::from(cr.contact_class));
            assert_eq!(lines[2 * c], cr.particle_i);
            assert_eq!(lines[2 * c + 1], cr.particle_j);
            damage[cr.particle_i as usize] += 1.0;
            damage[cr.particle_j as usize] += 1.0;
        }
        assert!(kind[n + so_far.len()..].iter().all(|&x| x == 2));
        let intact = (0..nb).filter(|b| so_far.iter().all(|c| c.bond as usize != *b));
        for (line, b) in (n + so_far.len()..).zip(intact) {
            assert_eq!(class[line], i64::from(sp.bond_class[b]));
            let at = 2 * (line - n);
            assert_eq!(
                (&lines[at], &lines[at + 1]),
                (&sp.bond_i[b].into(), &sp.bond_j[b].into())
            );
        }
        let damage: Vec<f32> = damage
            .iter()
            .zip(&bonds_of)
            .map(|(d, &b)| if b == 0.0 { 0.0 } else { d / b })
            .collect();
        assert_eq!(f32s(&pd["damage"]), damage);
        saw_damage |= damage.iter().any(|&d| d > 0.0);
    }
    assert!(saw_damage, "the exported frames include cracked ones");
}
