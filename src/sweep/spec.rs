//! Sweep files and their expansion into runs.
//!
//! ```toml
//! base = "small.toml"                     # relative to this file
//! [axes]
//! seeds = { from = 1, to = 5 }            # or [1, 2, 3]; sets the pipeline's `seed`
//! itz_presets = ["table2", "none"]        # sets `itz.preset`
//! [[axes.param]]                          # any pipeline key, as a dotted path
//! key = "experiment.platen_velocity_m_s"
//! values = [0.02, 0.01]
//! [[axes.mode]]                           # named bundles of settings: one axis `mode`
//! name = "faithful"
//! set = {}
//! [[axes.mode]]
//! name = "rigid"
//! set = { "solver.rigid_aggregates" = true }
//! [slurm]                                 # all optional
//! cpus_per_task = 2                       # per task
//! ntasks = 1                              # tasks (MPI processes) per run
//! nodes = 1                               # at most ntasks; unset: Slurm's choice
//! time = "01:00:00"
//! partition = "debug"
//! account = "proj"
//! extra_sbatch = ["--mem=4G"]
//! modules = ["gcc/13"]
//! [local]
//! jobs = 2
//! ```
//!
//! Each run's pipeline is the base TOML with the run's values set, validated through
//! [`Pipeline::from_toml`] at load time, so a bad key or value stops the sweep before any run
//! starts. Run ids are readable (`seed1-itz_table2-experiment.platen_velocity_m_s=0.02`) plus an
//! FNV-1a hash of the values, so they are unique even after sanitising and stable across
//! runs and platforms.

use crate::config::Pipeline;
use crate::config::overrides::{display_value, set_dotted};
use crate::error::{Error, Result};
use serde::{Deserialize, Deserializer, Serialize};
use std::path::{Path, PathBuf};

/// Axis name of the seed axis (the pipeline key it sets).
pub const SEED_AXIS: &str = "seed";
/// Axis name of the ITZ preset axis.
pub const ITZ_AXIS: &str = "itz.preset";
/// Axis name of the named-mode axis (`[[axes.mode]]`).
pub const MODE_AXIS: &str = "mode";
/// Longest readable part of a run id before the hash.
const MAX_READABLE: usize = 80;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    base: String,
    #[serde(default)]
    axes: AxesFile,
    #[serde(default)]
    slurm: SlurmConfig,
    #[serde(default)]
    local: LocalConfig,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxesFile {
    seeds: Option<SeedsAxis>,
    itz_presets: Option<Vec<String>>,
    #[serde(default)]
    param: Vec<ParamAxis>,
    #[serde(default)]
    mode: Vec<ModeAxis>,
}

/// One value of the `mode` axis: a name and the dotted pipeline keys it sets.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModeAxis {
    name: String,
    #[serde(default)]
    set: toml::Table,
}

#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "`axes.seeds` must be a list of seeds, [1, 2, 3], or { from = 1, to = 5 }"
)]
enum SeedsAxis {
    List(Vec<u64>),
    Range(SeedRange),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SeedRange {
    from: u64,
    to: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamAxis {
    key: String,
    values: Vec<toml::Value>,
}

/// `[slurm]`: job array settings; every field optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmConfig {
    /// `--cpus-per-task`, per task; also each task's RAYON_NUM_THREADS. Default 1.
    pub cpus_per_task: Option<u32>,
    /// `--ntasks`: processes per run; above 1 the run is launched by `srun` (an MPI build
    /// of itzdem). Default 1.
    #[serde(default, deserialize_with = "ntasks_value")]
    pub ntasks: Option<u32>,
    /// `--nodes` per run, at most `ntasks`; unset leaves it to Slurm.
    #[serde(default, deserialize_with = "nodes_value")]
    pub nodes: Option<u32>,
    /// `--time`, "HH:MM:SS" (or "D-HH:MM:SS").
    pub time: Option<String>,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Extra `#SBATCH` options, e.g. "--mem=4G".
    #[serde(default)]
    pub extra_sbatch: Vec<String>,
    /// `module load` lines run before each task.
    #[serde(default)]
    pub modules: Vec<String>,
}

impl SlurmConfig {
    /// Tasks per run: `ntasks`, else 1.
    pub fn tasks_per_run(&self) -> u32 {
        self.ntasks.unwrap_or(1)
    }
}

/// A `[slurm]` count, refused at parse time with its key and value as written (the parse
/// error also carries the line).
fn count<'de, D: Deserializer<'de>>(d: D, key: &str) -> Result<Option<u32>, D::Error> {
    let v = toml::Value::deserialize(d)?;
    match v.as_integer().map(u32::try_from) {
        Some(Ok(n)) if n >= 1 => Ok(Some(n)),
        _ => Err(serde::de::Error::custom(format!(
            "`{key}` = {v}: must be an integer in [1, {}]",
            u32::MAX
        ))),
    }
}

fn ntasks_value<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
    count(d, "slurm.ntasks")
}

fn nodes_value<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
    count(d, "slurm.nodes")
}

/// `[local]`: local runner settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalConfig {
    /// Runs at a time (default 1); `--jobs` overrides.
    pub jobs: Option<usize>,
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Position in the run list (the Slurm array index).
    pub index: usize,
    pub id: String,
    /// (axis name, value) in axis order.
    pub values: Vec<(String, toml::Value)>,
    /// The resolved pipeline, all defaults explicit, as written to `OUT/<id>/pipeline.toml`.
    pub pipeline_text: String,
}

/// A loaded, validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file, for messages.
    pub source: PathBuf,
    /// The base pipeline file.
    pub base: PathBuf,
    /// Axis names in order: `seed`, `itz.preset`, then the param keys.
    pub axes: Vec<String>,
    pub runs: Vec<RunSpec>,
    pub slurm: SlurmConfig,
    pub local: LocalConfig,
}

/// OUT/runs.json: what [`collect`](fn@super::collect) and the Slurm tasks read back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepIndex {
    pub sweep: String,
    pub base: String,
    pub axes: Vec<String>,
    pub runs: Vec<IndexedRun>,
}

/// One entry of [`SweepIndex::runs`]; values in axis order, as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexedRun {
    pub index: usize,
    pub id: String,
    pub values: serde_json::Map<String, serde_json::Value>,
}

impl SweepIndex {
    /// Read OUT/runs.json.
    pub fn load(out: &Path) -> Result<SweepIndex> {
        let path = out.join(super::SWEEP_JSON);
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_slice(&bytes).map_err(|e| Error::Other(format!("{}: {e}", path.display())))
    }
}

impl Sweep {
    /// Read a sweep file, expand its axes and validate every run's pipeline.
    pub fn load(path: &Path) -> Result<Sweep> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, &path.display().to_string(), dir)
    }

    /// Parse sweep text; `source` names it in errors, `dir` resolves `base`.
    pub fn from_toml(text: &str, source: &str, dir: &Path) -> Result<Sweep> {
        let parse_err = |message: String| Error::ConfigParse {
            file: source.to_string(),
            message,
        };
        let file: SweepFile = toml::from_str(text).map_err(|e| parse_err(first_line(&e, text)))?;
        let base = dir.join(&file.base);
        let base_text = std::fs::read_to_string(&base).map_err(|e| Error::io(&base, e))?;
        let base_source = base.display().to_string();
        // Validate the base on its own first, so its errors name the base file.
        Pipeline::from_toml(&base_text, &base_source)?;
        let base_value: toml::Table =
            toml::from_str(&base_text).map_err(|e| Error::ConfigParse {
                file: base_source.clone(),
                message: first_line(&e, &base_text),
            })?;

        let axes = axis_list(&file.axes, source)?;
        let mut runs = Vec::new();
        for (index, values) in product(&axes).into_iter().enumerate() {
            let id = run_id(&values);
            let mut table = base_value.clone();
            for (key, value) in &values {
                let sets: Vec<(String, toml::Value)> = if key == MODE_AXIS {
                    let name = display_value(value);
                    let mode = file.axes.mode.iter().find(|m| m.name == name);
                    mode.map(|m| flatten(&m.set)).unwrap_or_default()
                } else {
                    vec![(key.clone(), value.clone())]
                };
                for (key, value) in sets {
                    set_dotted(&mut table, &key, value.clone()).map_err(|allowed| {
                        Error::Config {
                            file: source.to_string(),
                            key: key.clone(),
                            got: display_value(&value),
                            allowed,
                        }
                    })?;
                }
            }
            let merged = toml::to_string(&table).map_err(|e| parse_err(e.to_string()))?;
            let run_source = format!("{source} (run {id})");
            let pipeline = Pipeline::from_toml(&merged, &run_source)?;
            let pipeline_text = resolved_text(&pipeline, source, &id, &values)?;
            runs.push(RunSpec {
                index,
                id,
                values,
                pipeline_text,
            });
        }
        let mut seen = std::collections::HashSet::new();
        for r in &runs {
            if !seen.insert(r.id.as_str()) {
                return Err(parse_err(format!(
                    "two runs share the id `{}`: an axis repeats a value",
                    r.id
                )));
            }
        }
        if let Some(t) = &file.slurm.time {
            check_time(t).map_err(|allowed| Error::Config {
                file: source.to_string(),
                key: "slurm.time".into(),
                got: t.clone(),
                allowed,
            })?;
        }
        let ntasks = file.slurm.tasks_per_run();
        if let Some(nodes) = file.slurm.nodes
            && nodes > ntasks
        {
            return Err(Error::Config {
                file: source.to_string(),
                key: "slurm.nodes".into(),
                got: nodes.to_string(),
                allowed: format!(
                    "must be at most slurm.ntasks ({ntasks}): every node runs at least one task"
                ),
            });
        }
        if file.slurm.cpus_per_task == Some(0) || file.local.jobs == Some(0) {
            return Err(parse_err(
                "`slurm.cpus_per_task` and `local.jobs` must be at least 1".into(),
            ));
        }
        Ok(Sweep {
            source: PathBuf::from(source),
            base,
            axes: axes.into_iter().map(|(k, _)| k).collect(),
            runs,
            slurm: file.slurm,
            local: file.local,
        })
    }

    /// The run list as written to OUT/runs.json.
    pub fn index(&self) -> SweepIndex {
        SweepIndex {
            sweep: self.source.display().to_string(),
            base: self.base.display().to_string(),
            axes: self.axes.clone(),
            runs: self
                .runs
                .iter()
                .map(|r| IndexedRun {
                    index: r.index,
                    id: r.id.clone(),
                    values: r
                        .values
                        .iter()
                        .map(|(k, v)| (k.clone(), toml_to_json(v)))
                        .collect(),
                })
                .collect(),
        }
    }

    /// Write OUT/runs.json, OUT/runs.txt and every `OUT/<id>/pipeline.toml`. Refuses a folder
    /// whose finished run came from a different pipeline text (a stale result under a
    /// reused id), since skipping it would silently mix two studies.
    pub fn write_layout(&self, out: &Path) -> Result<()> {
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
        for r in &self.runs {
            let dir = out.join(&r.id);
            let file = dir.join(super::PIPELINE_TOML);
            if super::is_finished(&dir) {
                let old = std::fs::read_to_string(&file).unwrap_or_default();
                if old != r.pipeline_text {
                    return Err(Error::Other(format!(
                        "{}: finished run with a different pipeline than {} now gives; \
                         use a fresh --out or remove the folder",
                        dir.display(),
                        self.source.display()
                    )));
                }
                continue;
            }
            std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
            write(&file, &r.pipeline_text)?;
        }
        let json =
            serde_json::to_string_pretty(&self.index()).map_err(|e| Error::Other(e.to_string()))?;
        write(&out.join(super::SWEEP_JSON), &(json + "\n"))?;
        let ids: String = self.runs.iter().map(|r| format!("{}\n", r.id)).collect();
        write(&out.join(super::RUNS_TXT), &ids)
    }

    /// Indices of the runs not finished in `out`.
    pub fn pending(&self, out: &Path) -> Vec<usize> {
        self.runs
            .iter()
            .filter(|r| !super::is_finished(&out.join(&r.id)))
            .map(|r| r.index)
            .collect()
    }
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// toml's message without its multi-line excerpt, with the line number.
fn first_line(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().to_string();
    match e.span() {
        Some(s) => {
            let line = 1 + text[..s.start.min(text.len())].matches('\n').count();
            format!("line {line}: {msg}")
        }
        None => msg,
    }
}

type Axis = (String, Vec<toml::Value>);

fn axis_list(a: &AxesFile, source: &str) -> Result<Vec<Axis>> {
    let err = |m: String| Error::ConfigParse {
        file: source.to_string(),
        message: m,
    };
    let mut axes: Vec<Axis> = Vec::new();
    if let Some(seeds) = &a.seeds {
        let list: Vec<u64> = match seeds {
            SeedsAxis::List(v) => v.clone(),
            SeedsAxis::Range(r) if r.from <= r.to && r.to - r.from < 100_000 => {
                (r.from..=r.to).collect()
            }
            SeedsAxis::Range(r) => {
                return Err(err(format!(
                    "`axes.seeds` = {{ from = {}, to = {} }}: need from <= to and at most 100000 seeds",
                    r.from, r.to
                )));
            }
        };
        let mut vals = Vec::new();
        for s in list {
            let v = i64::try_from(s)
                .map_err(|_| err(format!("`axes.seeds`: {s} does not fit a TOML integer")))?;
            vals.push(toml::Value::Integer(v));
        }
        axes.push((SEED_AXIS.into(), vals));
    }
    if let Some(p) = &a.itz_presets {
        axes.push((
            ITZ_AXIS.into(),
            p.iter().map(|s| toml::Value::String(s.clone())).collect(),
        ));
    }
    for p in &a.param {
        axes.push((p.key.clone(), p.values.clone()));
    }
    if !a.mode.is_empty() {
        for (i, m) in a.mode.iter().enumerate() {
            if m.name.is_empty() || a.mode[..i].iter().any(|o| o.name == m.name) {
                return Err(err(format!(
                    "`axes.mode` name `{}` is empty or repeated",
                    m.name
                )));
            }
            if let Some((k, _)) = flatten(&m.set)
                .into_iter()
                .find(|(k, _)| k.is_empty() || k.split('.').any(str::is_empty))
            {
                return Err(err(format!(
                    "`axes.mode` `{}`: `{k}` is not a dotted pipeline key",
                    m.name
                )));
            }
        }
        axes.push((
            MODE_AXIS.into(),
            a.mode
                .iter()
                .map(|m| toml::Value::String(m.name.clone()))
                .collect(),
        ));
    }
    for (i, (key, values)) in axes.iter().enumerate() {
        if values.is_empty() {
            return Err(err(format!("axis `{key}` has no values")));
        }
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(err(format!(
                "axis key `{key}` is not a dotted pipeline key"
            )));
        }
        if axes[..i].iter().any(|(k, _)| k == key) {
            return Err(err(format!(
                "axis `{key}` appears twice (seeds sets `seed`, itz_presets sets `itz.preset`)"
            )));
        }
    }
    Ok(axes)
}

/// A mode's settings as (dotted key, value), whether written `"a.b" = v` or `a.b = v` (which
/// TOML reads as nested tables); sorted by key, so the order of application is fixed.
fn flatten(t: &toml::Table) -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => walk(&key, inner, out),
                _ => out.push((key, v.clone())),
            }
        }
    }
    let mut out = Vec::new();
    walk("", t, &mut out);
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// Cartesian product, first axis slowest, so runs differing only in the last axis are adjacent.
fn product(axes: &[Axis]) -> Vec<Vec<(String, toml::Value)>> {
    let mut out: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (key, values) in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                values.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push((key.clone(), v.clone()));
                    p
                })
            })
            .collect();
    }
    out
}

fn resolved_text(
    p: &Pipeline,
    source: &str,
    id: &str,
    values: &[(String, toml::Value)],
) -> Result<String> {
    let body = toml::to_string(p).map_err(|e| Error::Other(format!("{source}: {e}")))?;
    // The file must read back to the same pipeline, bit for bit, or local and Slurm runs of
    // it could differ from what was validated here.
    let back = Pipeline::from_toml(&body, source)?;
    if &back != p {
        return Err(Error::Other(format!(
            "{source}: run {id}: the resolved pipeline does not read back identically"
        )));
    }
    // No file paths here: the same sweep named by another path must give the same text.
    let mut head = format!("# Written by `itzdem sweep`: run {id}.\n");
    for (k, v) in values {
        head.push_str(&format!("# {k} = {}\n", display_value(v)));
    }
    Ok(format!("{head}\n{body}"))
}

fn toml_to_json(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::String(display_value(v)))
}

/// The run id: readable axis values, sanitised to `[A-Za-z0-9._=-]`, then an 8-hex-digit
/// FNV-1a hash of the canonical values (unique even when sanitising or truncation collide).
pub fn run_id(values: &[(String, toml::Value)]) -> String {
    let mut canon = String::new();
    let mut parts = Vec::new();
    for (k, v) in values {
        let shown = display_value(v);
        canon.push_str(&format!("{k}={shown}\n"));
        parts.push(match k.as_str() {
            SEED_AXIS => format!("seed{shown}"),
            ITZ_AXIS => format!("itz_{shown}"),
            _ => format!("{k}={shown}"),
        });
    }
    let mut readable: String = parts
        .join("-")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    readable.truncate(MAX_READABLE);
    let hash = format!("{:08x}", fnv1a64(canon.as_bytes()) as u32);
    if readable.is_empty() {
        format!("run-{hash}")
    } else {
        format!("{readable}-{hash}")
    }
}

/// FNV-1a, 64 bit: fixed, platform-independent (std's hasher is randomised per process).
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// "HH:MM:SS", "MM:SS", "MM" or "D-HH:MM:SS" (Slurm's own forms, minus the rare ones).
fn check_time(t: &str) -> Result<(), String> {
    let allowed = || "must be \"HH:MM:SS\" or \"D-HH:MM:SS\"".to_string();
    let (days, hms) = match t.split_once('-') {
        Some((d, rest)) => (Some(d), rest),
        None => (None, t),
    };
    if let Some(d) = days
        && (d.is_empty() || !d.chars().all(|c| c.is_ascii_digit()))
    {
        return Err(allowed());
    }
    let fields: Vec<&str> = hms.split(':').collect();
    let ok = !fields.is_empty()
        && fields.len() <= 3
        && fields
            .iter()
            .all(|f| !f.is_empty() && f.len() <= 3 && f.chars().all(|c| c.is_ascii_digit()))
        && fields
            .iter()
            .skip(1)
            .all(|f| f.parse::<u32>().is_ok_and(|v| v < 60));
    if ok { Ok(()) } else { Err(allowed()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines")
    }

    fn load(text: &str) -> Result<Sweep> {
        Sweep::from_toml(text, "test-sweep.toml", &small_dir())
    }

    #[test]
    fn modes_set_several_keys_and_nested_forms_agree() {
        let s = load(
            r#"
            base = "small.toml"
            [axes]
            seeds = [1, 2]
            [[axes.mode]]
            name = "faithful"
            [[axes.mode]]
            name = "fast"
            set = { "solver.rigid_aggregates" = true, solver.adaptive_rate.enabled = true }
            "#,
        )
        .unwrap();
        assert_eq!(s.axes, ["seed", "mode"]);
        assert_eq!(s.runs.len(), 4);
        let p = |k: usize| Pipeline::from_toml(&s.runs[k].pipeline_text, "run").unwrap();
        assert!(!p(0).solver.rigid_aggregates && !p(0).solver.adaptive_rate.enabled);
        assert!(p(1).solver.rigid_aggregates && p(1).solver.adaptive_rate.enabled);
        assert_eq!(s.runs[1].values[1].1, toml::Value::String("fast".into()));
        let bad = load(
            r#"
            base = "small.toml"
            [[axes.mode]]
            name = "x"
            set = { "loading.no_such_key" = 1 }
            "#,
        );
        assert!(bad.unwrap_err().to_string().contains("no_such_key"));
        let twice = load(
            r#"
            base = "small.toml"
            [[axes.mode]]
            name = "x"
            [[axes.mode]]
            name = "x"
            "#,
        );
        assert!(twice.unwrap_err().to_string().contains("repeated"));
    }

    #[test]
    fn product_of_axes_in_order_with_stable_ids() {
        let s = load(
            r#"
            base = "small.toml"
            [axes]
            seeds = { from = 1, to = 3 }
            itz_presets = ["table2", "none"]
            [[axes.param]]
            key = "experiment.platen_velocity_m_s"
            values = [0.02, 0.01]
            "#,
        )
        .unwrap();
        assert_eq!(
            s.axes,
            ["seed", "itz.preset", "experiment.platen_velocity_m_s"]
        );
        assert_eq!(s.runs.len(), 12);
        // First axis slowest, last fastest.
        let v = |i: usize| -> Vec<String> {
            s.runs[i]
                .values
                .iter()
                .map(|(_, v)| display_value(v))
                .collect()
        };
        assert_eq!(v(0), ["1", "table2", "0.02"]);
        assert_eq!(v(1), ["1", "table2", "0.01"]);
        assert_eq!(v(2), ["1", "none", "0.02"]);
        assert_eq!(v(11), ["3", "none", "0.01"]);
        // Ids: readable prefix + fixed hash; the literal value pins the hash across platforms.
        assert_eq!(
            s.runs[0].id,
            format!(
                "seed1-itz_table2-experiment.platen_velocity_m_s=0.02-{:08x}",
                fnv1a64(b"seed=1\nitz.preset=table2\nexperiment.platen_velocity_m_s=0.02\n") as u32
            )
        );
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        let ids: std::collections::HashSet<_> = s.runs.iter().map(|r| &r.id).collect();
        assert_eq!(ids.len(), 12);
        // The resolved pipeline carries the values and reads back as a valid pipeline.
        let p = Pipeline::from_toml(&s.runs[11].pipeline_text, "x").unwrap();
        assert_eq!(p.seed, 3);
        assert_eq!(p.itz.preset, crate::config::ItzPreset::None);
        assert_eq!(p.experiment.platen_velocity_m_s, 0.01);
        // Loading twice gives the same ids and texts.
        let tiny =
            load(&std::fs::read_to_string(small_dir().join("sweep-tiny.toml")).unwrap()).unwrap();
        let again =
            load(&std::fs::read_to_string(small_dir().join("sweep-tiny.toml")).unwrap()).unwrap();
        assert_eq!(tiny.runs, again.runs);
        // Pinned: ids must not change between versions, or re-runs would redo finished work.
        let ids: Vec<&str> = tiny.runs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "seed1-itz_table2-c1673a1b",
                "seed1-itz_none-913d7fcf",
                "seed2-itz_table2-5a2586e8",
                "seed2-itz_none-3d506e38"
            ]
        );
    }

    #[test]
    fn ids_are_sanitised_and_unique_after_sanitising() {
        let a = run_id(&[("name".into(), toml::Value::String("a b/c".into()))]);
        let b = run_id(&[("name".into(), toml::Value::String("a_b_c".into()))]);
        assert!(a.starts_with("name=a_b_c-"), "{a}");
        assert!(b.starts_with("name=a_b_c-"), "{b}");
        assert_ne!(a, b);
        assert!(
            a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "._=-".contains(c))
        );
        let long = run_id(&[("name".into(), toml::Value::String("x".repeat(500)))]);
        assert_eq!(long.len(), MAX_READABLE + 9);
        assert!(run_id(&[]).starts_with("run-"));
    }

    #[test]
    fn seed_list_and_single_run() {
        let s = load("base = \"small.toml\"\n[axes]\nseeds = [7, 9]\n").unwrap();
        assert_eq!(s.runs.len(), 2);
        assert!(s.runs[1].id.starts_with("seed9-"));
        let one = load("base = \"small.toml\"\n").unwrap();
        assert_eq!(one.runs.len(), 1);
        assert!(one.axes.is_empty());
    }

    #[test]
    fn bad_key_or_value_names_sweep_file_and_key() {
        let e = load(
            "base = \"small.toml\"\n[[axes.param]]\nkey = \"loading.platen_velocty\"\nvalues = [1.0]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("test-sweep.toml") && e.contains("platen_velocty"),
            "{e}"
        );
        let e = load(
            "base = \"small.toml\"\n[[axes.param]]\nkey = \"solver.damping\"\nvalues = [0.5, 2.0]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("test-sweep.toml") && e.contains("solver.damping"),
            "{e}"
        );
        let e = load("base = \"small.toml\"\n[axes]\nitz_presets = [\"bogus\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("test-sweep.toml") && e.contains("itz"), "{e}");
        let e = load("base = \"small.toml\"\n[[axes.param]]\nkey = \"seed.x\"\nvalues = [1]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`seed` is a value"), "{e}");
        let e = load("base = \"small.toml\"\n[axes]\nseeds = [1]\n[[axes.param]]\nkey = \"seed\"\nvalues = [2]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("appears twice"), "{e}");
        let e = load("base = \"small.toml\"\nbogus = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        let e = load("base = \"small.toml\"\n[slurm]\ntime = \"1:99:00\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("slurm.time"), "{e}");
        let e = load("base = \"nope.toml\"\n").unwrap_err().to_string();
        assert!(e.contains("nope.toml"), "{e}");
        let e = load("base = \"small.toml\"\n[axes]\nseeds = [1, 1]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("share the id"), "{e}");
    }

    #[test]
    fn time_forms() {
        for ok in ["01:00:00", "10:00", "5", "2-12:00:00"] {
            assert!(check_time(ok).is_ok(), "{ok}");
        }
        for bad in ["", "1:60:00", "a:00:00", "1:2:3:4", "-1:00:00", "1:00:"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn layout_written_and_stale_result_refused() {
        let out = crate::sweep::tempdir("layout");
        let s = load("base = \"small.toml\"\n[axes]\nseeds = [1, 2]\n").unwrap();
        s.write_layout(&out).unwrap();
        let idx = SweepIndex::load(&out).unwrap();
        assert_eq!(idx, s.index());
        assert_eq!(idx.runs[1].values["seed"], serde_json::json!(2));
        let runs_txt = std::fs::read_to_string(out.join("runs.txt")).unwrap();
        assert_eq!(runs_txt, format!("{}\n{}\n", s.runs[0].id, s.runs[1].id));
        let dir = out.join(&s.runs[0].id);
        assert_eq!(
            std::fs::read_to_string(dir.join("pipeline.toml")).unwrap(),
            s.runs[0].pipeline_text
        );
        assert_eq!(s.pending(&out), [0, 1]);
        // Fabricate a finished run 0: it is no longer pending.
        std::fs::write(dir.join("run.mcap"), b"x").unwrap();
        std::fs::write(dir.join("report.json"), b"{}").unwrap();
        assert_eq!(s.pending(&out), [1]);
        s.write_layout(&out).unwrap();
        // A report that does not parse is not finished.
        std::fs::write(dir.join("report.json"), b"{").unwrap();
        assert_eq!(s.pending(&out), [0, 1]);
        std::fs::write(dir.join("report.json"), b"{}").unwrap();
        // Same ids, different base content: refused.
        std::fs::write(dir.join("pipeline.toml"), "other").unwrap();
        let e = s.write_layout(&out).unwrap_err().to_string();
        assert!(e.contains("different pipeline"), "{e}");
        std::fs::remove_dir_all(&out).unwrap();
    }
}
