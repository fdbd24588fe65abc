//! Collecting a sweep: one row per finished run (swept values + headline numbers from its
//! report.json), means and sample standard deviations per group over seeds (a group is all
//! swept values except the seed), and the missing or failed runs with their logs.
//!
//! Writes OUT/sweep.csv (one row per run), OUT/sweep.json (rows, groups, missing),
//! OUT/sweep.md (group means and standard deviations) and OUT/sweep.png (one panel each for
//! peak stress, Young's modulus and the cracks at each stage end: group means, error bars
//! one standard deviation). When every finished run is a biaxial test, also the failure
//! envelope ([`super::envelope`]): in sweep.json, sweep.md and OUT/envelope.png.

use super::envelope::{Envelope, EnvelopePoint};
use super::spec::{MODE_AXIS, SEED_AXIS, SweepIndex};
use crate::analysis::brazilian::BiaxialStrength;
use crate::error::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The headline numbers read from each report.json, in column order.
pub const METRICS: [&str; 4] = [
    "peak_stress_mpa",
    "peak_strain",
    "youngs_modulus_gpa",
    "poisson_ratio",
];

/// One finished run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRow {
    pub index: usize,
    pub id: String,
    /// Swept values in axis order, as text.
    pub values: Vec<String>,
    /// Values of [`SweepTable::columns`]; None where the report has no number.
    pub metrics: Vec<Option<f64>>,
}

/// Mean and sample standard deviation (n - 1; None below two values) of each column.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupStats {
    /// (axis, value) of the non-seed axes.
    pub key: Vec<(String, String)>,
    pub ids: Vec<String>,
    pub mean: Vec<Option<f64>>,
    pub std: Vec<Option<f64>>,
}

impl GroupStats {
    /// `itz.preset=none, loading.x=0.01`, or `all` when only seeds are swept.
    pub fn label(&self) -> String {
        if self.key.is_empty() {
            "all".into()
        } else {
            self.key
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    }
}

/// A run without a finished result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissingRun {
    pub id: String,
    pub dir: PathBuf,
    /// run.log, else the newest slurm-*.out, if any.
    pub log: Option<PathBuf>,
    pub reason: String,
}

/// Everything [`collect`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepTable {
    pub axes: Vec<String>,
    /// [`METRICS`] then `cracks_total@<stage>` for each stage name seen, in order.
    pub columns: Vec<String>,
    pub rows: Vec<RunRow>,
    pub groups: Vec<GroupStats>,
    pub missing: Vec<MissingRun>,
    /// Files written.
    pub csv: PathBuf,
    pub json: PathBuf,
    /// Group means and standard deviations as a Markdown table.
    pub md: PathBuf,
    pub png: Option<PathBuf>,
    /// The Mohr-Coulomb envelope, when every finished run is of kind `biaxial`.
    pub envelope: Option<Envelope>,
}

impl SweepTable {
    /// Human summary: counts, one line per group (peak stress mean +- std), missing runs.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} runs finished, {} missing; wrote {}, {} and {}\n",
            self.rows.len(),
            self.missing.len(),
            self.csv.display(),
            self.json.display(),
            self.md.display()
        );
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
        for g in &self.groups {
            s.push_str(&format!(
                "  {} (n = {}): peak stress {} +- {} MPa\n",
                g.label(),
                g.ids.len(),
                fmt(g.mean[0]),
                fmt(g.std[0])
            ));
        }
        if let Some(e) = &self.envelope {
            s.push_str(&e.summary());
        }
        for m in &self.missing {
            s.push_str(&format!(
                "  missing {}: {}{}\n",
                m.id,
                m.reason,
                m.log
                    .as_ref()
                    .map_or(String::new(), |l| format!("; log {}", l.display()))
            ));
        }
        s
    }
}

struct Report {
    metrics: [Option<f64>; 4],
    stage_cracks: Vec<(String, Option<f64>)>,
    /// `run.wall_seconds`: the run's own wall time, from its log.
    wall_seconds: Option<f64>,
    /// The strength of a run of `kind` `biaxial`.
    biaxial: Option<BiaxialStrength>,
}

fn read_report(path: &Path) -> std::result::Result<Report, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    // Reports of older schema versions have the same headline keys; a newer one may not.
    crate::analysis::report::check_schema_version(&v, path).map_err(|e| e.to_string())?;
    let metrics = METRICS.map(|k| v.get(k).and_then(serde_json::Value::as_f64));
    let stage_cracks = v
        .get("stages")
        .and_then(|s| s.as_array())
        .map(|stages| {
            stages
                .iter()
                .enumerate()
                .map(|(i, st)| {
                    let name = st
                        .get("name")
                        .and_then(|n| n.as_str())
                        .map_or_else(|| format!("stage{i}"), str::to_string);
                    let total = st
                        .get("cracks")
                        .and_then(|c| c.get("total"))
                        .and_then(serde_json::Value::as_f64);
                    (name, total)
                })
                .collect()
        })
        .unwrap_or_default();
    let wall_seconds = v
        .get("run")
        .and_then(|r| r.get("wall_seconds"))
        .and_then(serde_json::Value::as_f64);
    let kind = v.get("kind").and_then(|k| k.as_str()).map(str::to_string);
    let biaxial = if kind.as_deref() == Some("biaxial") {
        let strength = v.get("strength").cloned().unwrap_or_default();
        Some(
            serde_json::from_value::<BiaxialStrength>(strength)
                .map_err(|e| format!("{}: `strength` of a biaxial run: {e}", path.display()))?,
        )
    } else {
        None
    };
    Ok(Report {
        metrics,
        stage_cracks,
        wall_seconds,
        biaxial,
    })
}

fn log_of(dir: &Path) -> Option<PathBuf> {
    let run_log = dir.join(super::RUN_LOG);
    if run_log.is_file() {
        return Some(run_log);
    }
    let mut slurm: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("slurm-") && n.ends_with(".out"))
        })
        .filter_map(|p| Some((p.metadata().ok()?.modified().ok()?, p)))
        .collect();
    slurm.sort();
    slurm.pop().map(|(_, p)| p)
}

/// Mean and sample standard deviation of the present values.
pub fn mean_std(values: &[Option<f64>]) -> (Option<f64>, Option<f64>) {
    let v: Vec<f64> = values.iter().flatten().copied().collect();
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.len() >= 2)
        .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), std)
}

/// Read OUT/runs.json and every `OUT/<id>/report.json`; write OUT/sweep.csv,
/// OUT/sweep.json and OUT/sweep.png (when at least one run finished).
pub fn collect(out: &Path) -> Result<SweepTable> {
    let index = SweepIndex::load(out)?;
    let mut found = Vec::new();
    let mut missing = Vec::new();
    for r in &index.runs {
        let dir = out.join(&r.id);
        let state = super::run_state(&dir);
        if state != super::RunState::Finished {
            let reason = match state {
                super::RunState::NoLog => "no run.mcap",
                super::RunState::Interrupted => {
                    "interrupted: its report covers only part of the test"
                }
                _ => "report.json missing or unreadable",
            };
            missing.push(MissingRun {
                id: r.id.clone(),
                log: log_of(&dir),
                dir,
                reason: reason.into(),
            });
            continue;
        }
        match read_report(&dir.join(super::REPORT_JSON)) {
            Ok(rep) => found.push((r, rep)),
            Err(reason) => missing.push(MissingRun {
                id: r.id.clone(),
                log: log_of(&dir),
                dir,
                reason,
            }),
        }
    }
    let mut stages: Vec<String> = Vec::new();
    for (_, rep) in &found {
        for (name, _) in &rep.stage_cracks {
            if !stages.contains(name) {
                stages.push(name.clone());
            }
        }
    }
    let mut columns: Vec<String> = METRICS.iter().map(|s| s.to_string()).collect();
    columns.extend(stages.iter().map(|s| format!("cracks_total@{s}")));
    columns.push("wall_seconds".into());
    let value_text = |v: &serde_json::Value| match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    let rows: Vec<RunRow> = found
        .iter()
        .map(|(r, rep)| {
            let mut metrics = rep.metrics.to_vec();
            metrics.extend(stages.iter().map(|s| {
                rep.stage_cracks
                    .iter()
                    .find(|(n, _)| n == s)
                    .and_then(|(_, t)| *t)
            }));
            metrics.push(rep.wall_seconds);
            RunRow {
                index: r.index,
                id: r.id.clone(),
                values: index
                    .axes
                    .iter()
                    .map(|a| r.values.get(a).map_or(String::new(), value_text))
                    .collect(),
                metrics,
            }
        })
        .collect();
    let all_values: Vec<Vec<String>> = index
        .runs
        .iter()
        .map(|r| {
            index
                .axes
                .iter()
                .map(|a| r.values.get(a).map_or(String::new(), value_text))
                .collect()
        })
        .collect();
    let groups = group(&index.axes, &all_values, &rows, columns.len());
    let csv = out.join("sweep.csv");
    let json = out.join("sweep.json");
    let md = out.join("sweep.md");
    let png = if groups.is_empty() {
        None
    } else {
        let p = out.join("sweep.png");
        plot(&p, &columns, &groups)?;
        Some(p)
    };
    let envelope = biaxial_points(&found)
        .map(|points| super::envelope::envelope(out, points))
        .transpose()?;
    let table = SweepTable {
        envelope,
        axes: index.axes.clone(),
        columns,
        rows,
        groups,
        missing,
        csv,
        json,
        md,
        png,
    };
    if index.axes.iter().any(|a| a == MODE_AXIS) {
        let path = out.join(COMPARISON_JSON);
        let text = serde_json::to_string_pretty(&comparison(&found))
            .map_err(|e| Error::Other(e.to_string()))?;
        std::fs::write(&path, text + "\n").map_err(|e| Error::io(&path, e))?;
    }
    std::fs::write(&table.csv, to_csv(&table)).map_err(|e| Error::io(&table.csv, e))?;
    std::fs::write(&table.md, to_markdown(&table)).map_err(|e| Error::io(&table.md, e))?;
    let text = serde_json::to_string_pretty(&table).map_err(|e| Error::Other(e.to_string()))?;
    std::fs::write(&table.json, text + "\n").map_err(|e| Error::io(&table.json, e))?;
    Ok(table)
}

/// The envelope points when every finished run is biaxial (None without runs or with others).
fn biaxial_points(found: &[(&super::spec::IndexedRun, Report)]) -> Option<Vec<EnvelopePoint>> {
    if found.is_empty() {
        return None;
    }
    found
        .iter()
        .map(|(r, rep)| {
            let b = rep.biaxial.as_ref()?;
            let seed = r.values.get(SEED_AXIS).map(|v| match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            });
            Some(EnvelopePoint::new(&r.id, seed, b))
        })
        .collect()
}

/// OUT/comparison.json, written when the sweep has a `mode` axis (a study of approximations): one object
/// per finished run with its mode, seed, headline numbers, cumulative cracks at the end of
/// each stage and wall time.
pub const COMPARISON_JSON: &str = "comparison.json";

fn comparison(found: &[(&super::spec::IndexedRun, Report)]) -> Vec<serde_json::Value> {
    found
        .iter()
        .map(|(r, rep)| {
            let cracks: serde_json::Map<String, serde_json::Value> = rep
                .stage_cracks
                .iter()
                .map(|(n, t)| (n.clone(), serde_json::json!(t)))
                .collect();
            serde_json::json!({
                "id": r.id,
                "mode": r.values.get(MODE_AXIS),
                "seed": r.values.get(SEED_AXIS),
                "peak_stress_mpa": rep.metrics[0],
                "youngs_modulus_gpa": rep.metrics[2],
                "poisson_ratio": rep.metrics[3],
                "cracks_at_stage_end": cracks,
                "wall_seconds": rep.wall_seconds,
            })
        })
        .collect()
}

/// Groups in order of first appearance in the sweep (not among finished runs only, so the
/// order does not depend on which runs failed); groups with no finished run are left out.
fn group(
    axes: &[String],
    all_values: &[Vec<String>],
    rows: &[RunRow],
    ncols: usize,
) -> Vec<GroupStats> {
    type Key = Vec<(String, String)>;
    let key_of = |values: &[String]| -> Key {
        axes.iter()
            .zip(values)
            .filter(|(a, _)| a.as_str() != SEED_AXIS)
            .map(|(a, v)| (a.clone(), v.clone()))
            .collect()
    };
    let mut groups: Vec<(Key, Vec<&RunRow>)> = Vec::new();
    for values in all_values {
        let key = key_of(values);
        if !groups.iter().any(|(k, _)| *k == key) {
            groups.push((key, Vec::new()));
        }
    }
    for r in rows {
        let key = key_of(&r.values);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    groups.retain(|(_, members)| !members.is_empty());
    groups
        .into_iter()
        .map(|(key, members)| {
            let (mean, std) = (0..ncols)
                .map(|c| mean_std(&members.iter().map(|r| r.metrics[c]).collect::<Vec<_>>()))
                .unzip();
            GroupStats {
                key,
                ids: members.iter().map(|r| r.id.clone()).collect(),
                mean,
                std,
            }
        })
        .collect()
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn to_csv(t: &SweepTable) -> String {
    let mut head = vec!["index".to_string(), "id".to_string()];
    head.extend(t.axes.iter().cloned());
    head.extend(t.columns.iter().cloned());
    let mut s = head
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",")
        + "\n";
    for r in &t.rows {
        let mut f = vec![r.index.to_string(), csv_field(&r.id)];
        f.extend(r.values.iter().map(|v| csv_field(v)));
        // `{:?}` is Rust's shortest round-trip form: the CSV keeps every bit.
        f.extend(
            r.metrics
                .iter()
                .map(|m| m.map_or(String::new(), |v| format!("{v:?}"))),
        );
        s.push_str(&f.join(","));
        s.push('\n');
    }
    s
}

/// Group labels for tables and figures: the values of the axes that differ between groups
/// (an axis with one value, such as a single `mode`, says nothing), and those axes' names.
fn group_labels(groups: &[GroupStats]) -> (Vec<String>, String) {
    let first = groups.first().map_or(&[][..], |g| &g.key[..]);
    let varying: Vec<usize> = (0..first.len())
        .filter(|&k| groups.iter().any(|g| g.key.get(k) != first.get(k)))
        .collect();
    let axes = varying
        .iter()
        .map(|&k| first[k].0.clone())
        .collect::<Vec<_>>()
        .join(", ");
    let labels = groups
        .iter()
        .map(|g| {
            let name = if varying.is_empty() {
                g.label()
            } else {
                varying
                    .iter()
                    .filter_map(|&k| g.key.get(k).map(|(_, v)| v.clone()))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!("{name} (n={})", g.ids.len())
        })
        .collect();
    (labels, axes)
}

/// A column of sweep.md and sweep.png: its index, title and decimals in the table.
struct SummaryColumn {
    index: usize,
    title: String,
    decimals: usize,
}

/// The columns drawn in sweep.png, one panel each, and in sweep.md.
fn summary_columns(columns: &[String]) -> Vec<SummaryColumn> {
    columns
        .iter()
        .enumerate()
        .filter_map(|(index, name)| {
            let (title, decimals) = match name.as_str() {
                "peak_stress_mpa" => ("peak stress (MPa)".to_string(), 2),
                "youngs_modulus_gpa" => ("Young's modulus (GPa)".to_string(), 2),
                "poisson_ratio" => ("Poisson's ratio".to_string(), 3),
                "wall_seconds" => ("wall time (s)".to_string(), 0),
                other => (
                    format!(
                        "cracks at the end of stage {}",
                        other.strip_prefix("cracks_total@")?
                    ),
                    1,
                ),
            };
            Some(SummaryColumn {
                index,
                title,
                decimals,
            })
        })
        .collect()
}

/// OUT/sweep.md: one row per group, mean +- sample standard deviation of every column.
fn to_markdown(t: &SweepTable) -> String {
    let cols = summary_columns(&t.columns);
    let (labels, axes) = group_labels(&t.groups);
    let first = if axes.is_empty() { "group" } else { &axes };
    let mut s = format!(
        "Mean +- sample standard deviation over the seeds of each group ({} runs).\n\n| {first} |",
        t.rows.len()
    );
    for col in &cols {
        s.push_str(&format!(" {} |", col.title));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(cols.len()));
    s.push('\n');
    for (g, label) in t.groups.iter().zip(&labels) {
        s.push_str(&format!("| {label} |"));
        for col in &cols {
            let (c, digits) = (col.index, col.decimals);
            let cell = match (g.mean[c], g.std[c]) {
                (Some(m), Some(sd)) => format!("{m:.digits$} +- {sd:.digits$}"),
                (Some(m), None) => format!("{m:.digits$}"),
                _ => "-".into(),
            };
            s.push_str(&format!(" {cell} |"));
        }
        s.push('\n');
    }
    if let Some(e) = &t.envelope {
        s.push_str(&e.markdown());
    }
    s
}

/// sweep.png: one panel per column of [`summary_columns`] but the wall time and Poisson's
/// ratio, each the group means with one-standard-deviation bars.
fn plot(path: &Path, columns: &[String], groups: &[GroupStats]) -> Result<()> {
    use plotters::prelude::*;
    // A font that fails to register only loses the labels.
    crate::plot::ensure_font();
    let err = |e: String| Error::Other(format!("{}: plot: {e}", path.display()));
    let panels: Vec<(usize, String)> = summary_columns(columns)
        .into_iter()
        .filter(|c| columns[c.index] != "wall_seconds" && columns[c.index] != "poisson_ratio")
        .map(|c| (c.index, c.title))
        .collect();
    let (labels, axes) = group_labels(groups);
    let ncols = panels.len().clamp(1, 4);
    let nrows = panels.len().div_ceil(ncols).max(1);
    let panel_w = (80 + 100 * groups.len() as u32).clamp(380, 1200);
    let root = BitMapBackend::new(path, (panel_w * ncols as u32, 40 + 340 * nrows as u32))
        .into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = root
        .titled(
            "Sweep: mean +- 1 standard deviation over seeds, per group",
            ("sans-serif", 20),
        )
        .map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((nrows, ncols));
    let n = groups.len() as f64;
    for ((c, title), area) in panels.iter().zip(areas.iter()) {
        let pts: Vec<(f64, f64, f64)> = groups
            .iter()
            .enumerate()
            .filter_map(|(i, g)| Some((i as f64, g.mean[*c]?, g.std[*c].unwrap_or(0.0))))
            .collect();
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1 - p.2), hi.max(p.1 + p.2))
            });
        // From zero (or below, for negative values) to the top of the highest error bar.
        // All zero (no cracks yet at the end of stage I, say): a unit range, not a 1e-9 one.
        let (lo, hi) = if lo.is_finite() {
            let lo = lo.min(0.0);
            let span = if hi - lo > 1e-9 { hi - lo } else { 1.0 };
            (lo - 0.02 * span, lo.max(hi) + 0.08 * span)
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(if axes.is_empty() { 40 } else { 55 })
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..n - 0.5, lo..hi)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(groups.len().max(1))
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .x_desc(axes.as_str())
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(pts.iter().map(|&(x, m, s)| {
                PathElement::new(vec![(x, m - s), (x, m + s)], BLACK.stroke_width(2))
            }))
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, m, _)| Circle::new((x, m), 5, BLUE.filled())),
            )
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::spec::IndexedRun;
    use crate::sweep::tempdir;

    fn fake_run(out: &Path, id: &str, peak: f64, e: f64, cracks: &[(&str, u64)]) {
        let dir = out.join(id);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("run.mcap"), b"mcap").unwrap();
        let stages: Vec<_> = cracks
            .iter()
            .map(|(n, t)| serde_json::json!({"name": n, "cracks": {"total": t}}))
            .collect();
        let rep = serde_json::json!({
            "peak_stress_mpa": peak, "peak_strain": 0.002, "youngs_modulus_gpa": e,
            "poisson_ratio": null, "stages": stages,
            "run": {"wall_seconds": 100.0, "end_reason": "completed"},
        });
        std::fs::write(dir.join("report.json"), rep.to_string()).unwrap();
    }

    #[test]
    fn rows_groups_and_missing_by_hand() {
        let out = tempdir("collect");
        let run = |index: usize, id: &str, seed: u64, preset: &str| IndexedRun {
            index,
            id: id.into(),
            values: [
                ("seed".to_string(), serde_json::json!(seed)),
                ("itz.preset".to_string(), serde_json::json!(preset)),
            ]
            .into_iter()
            .collect(),
        };
        let idx = SweepIndex {
            sweep: "s.toml".into(),
            base: "b.toml".into(),
            axes: vec!["seed".into(), "itz.preset".into()],
            runs: vec![
                run(0, "a1", 1, "table2"),
                run(1, "b1", 1, "none"),
                run(2, "a2", 2, "table2"),
                run(3, "b2", 2, "none"),
                run(4, "a3", 3, "table2"),
            ],
        };
        std::fs::write(out.join("runs.json"), serde_json::to_string(&idx).unwrap()).unwrap();
        fake_run(&out, "a1", 30.0, 20.0, &[("peak", 10), ("end", 40)]);
        fake_run(&out, "a2", 32.0, 22.0, &[("peak", 14), ("end", 50)]);
        fake_run(&out, "a3", 37.0, 21.0, &[("peak", 12), ("end", 60)]);
        fake_run(&out, "b1", 40.0, 25.0, &[("peak", 5)]);
        // b2 failed: a log, no report.
        std::fs::create_dir_all(out.join("b2")).unwrap();
        std::fs::write(out.join("b2/run.log"), "boom").unwrap();

        let t = collect(&out).unwrap();
        assert_eq!(
            t.columns,
            [
                "peak_stress_mpa",
                "peak_strain",
                "youngs_modulus_gpa",
                "poisson_ratio",
                "cracks_total@peak",
                "cracks_total@end",
                "wall_seconds"
            ]
        );
        assert_eq!(t.rows.len(), 4);
        assert_eq!(t.rows[1].id, "b1");
        assert_eq!(t.rows[1].values, ["1", "none"]);
        assert_eq!(t.rows[1].metrics[5], None); // b1 has no "end" stage
        assert_eq!(t.groups.len(), 2);
        let a = &t.groups[0];
        assert_eq!(a.key, [("itz.preset".to_string(), "table2".to_string())]);
        assert_eq!(a.ids, ["a1", "a2", "a3"]);
        // Peak stress 30, 32, 37: mean 33, squared deviations 9 + 1 + 16 = 26, std sqrt(13).
        assert_eq!(a.mean[0], Some(33.0));
        assert!((a.std[0].unwrap() - 13f64.sqrt()).abs() < 1e-12);
        // E 20, 22, 21: mean 21, std 1. Cracks at end 40, 50, 60: mean 50, std 10.
        assert!((a.mean[2].unwrap() - 21.0).abs() < 1e-12);
        assert!((a.std[2].unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(a.mean[5], Some(50.0));
        assert!((a.std[5].unwrap() - 10.0).abs() < 1e-12);
        // poisson_ratio null everywhere: no mean.
        assert_eq!(a.mean[3], None);
        // One run in group b: mean, no std.
        assert_eq!(t.groups[1].mean[0], Some(40.0));
        assert_eq!(t.groups[1].std[0], None);
        assert_eq!(t.missing.len(), 1);
        assert_eq!(t.missing[0].id, "b2");
        assert_eq!(t.missing[0].log, Some(out.join("b2/run.log")));

        let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 5);
        assert!(lines[0].starts_with("index,id,seed,itz.preset,peak_stress_mpa,"));
        assert_eq!(lines[1], "0,a1,1,table2,30.0,0.002,20.0,,10.0,40.0,100.0");
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
        assert_eq!(json["missing"][0]["id"], "b2");
        let png = std::fs::read(out.join("sweep.png")).unwrap();
        assert_eq!(&png[..4], b"\x89PNG");
        let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
        let md: Vec<&str> = md.lines().collect();
        assert_eq!(
            md[2],
            "| itz.preset | peak stress (MPa) | Young's modulus (GPa) | Poisson's ratio | \
             cracks at the end of stage peak | cracks at the end of stage end | wall time (s) |"
        );
        assert_eq!(
            md[4],
            "| table2 (n=3) | 33.00 +- 3.61 | 21.00 +- 1.00 | - | 12.0 +- 2.0 | 50.0 +- 10.0 | \
             100 +- 0 |"
        );
        assert_eq!(md[5], "| none (n=1) | 40.00 | 25.00 | - | 5.0 | - | 100 |");
        assert!(t.summary().contains("missing b2"));
        std::fs::remove_dir_all(&out).unwrap();
    }

    /// A biaxial run's report: the peak and the confinement applied there.
    fn fake_biaxial(out: &Path, id: &str, set: f64, applied: f64, peak: f64) {
        fake_run(out, id, peak, 24.0, &[("peak", 10)]);
        let path = out.join(id).join("report.json");
        let mut rep: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        rep["kind"] = "biaxial".into();
        rep["strength"] = serde_json::json!({
            "peak_axial_mpa": peak, "peak_deviator_mpa": peak - applied,
            "confining_set_mpa": set, "confining_at_peak_mpa": applied,
            "confining_max_deviation_to_peak_mpa": 0.004,
        });
        std::fs::write(&path, rep.to_string()).unwrap();
    }

    fn biaxial_index(out: &Path, sets: &[f64]) {
        let runs = sets
            .iter()
            .enumerate()
            .map(|(i, s)| IndexedRun {
                index: i,
                id: format!("r{i}"),
                values: [
                    ("seed".to_string(), serde_json::json!(1)),
                    (
                        "experiment.confining_stress_mpa".to_string(),
                        serde_json::json!(s),
                    ),
                ]
                .into_iter()
                .collect(),
            })
            .collect();
        let idx = SweepIndex {
            sweep: "s.toml".into(),
            base: "b.toml".into(),
            axes: vec!["seed".into(), "experiment.confining_stress_mpa".into()],
            runs,
        };
        std::fs::write(out.join("runs.json"), serde_json::to_string(&idx).unwrap()).unwrap();
    }

    /// A biaxial sweep gets the envelope: the fit of the applied confinements in sweep.json
    /// and sweep.md, envelope.png; one confinement only says why there is no fit.
    #[test]
    fn a_biaxial_sweep_has_its_failure_envelope_and_figure() {
        let out = tempdir("envelope");
        biaxial_index(&out, &[0.0, 2.0, 5.0]);
        // sigma_1 = 25 + 4 sigma_3 exactly at the applied values.
        for (i, (set, applied)) in [(0.0, 0.001), (2.0, 2.002), (5.0, 4.99)]
            .into_iter()
            .enumerate()
        {
            fake_biaxial(&out, &format!("r{i}"), set, applied, 25.0 + 4.0 * applied);
        }
        let t = collect(&out).unwrap();
        let env = t.envelope.as_ref().expect("an envelope");
        let fit = env.fit.as_ref().unwrap();
        assert!((fit.k - 4.0).abs() < 1e-9 && (fit.sigma_c0_mpa - 25.0).abs() < 1e-9);
        // sin phi = 3/5: phi = 36.87 deg, c = 25 x 0.4 / (2 x 0.8) = 6.25 MPa.
        assert!((fit.cohesion_mpa - 6.25).abs() < 1e-9, "{fit:?}");
        let norm = env.normalised.as_ref().unwrap();
        assert!((norm.fc_mpa - 25.004).abs() < 1e-9 && norm.fc_source.contains("0 MPa"));
        let png = std::fs::read(out.join("envelope.png")).unwrap();
        assert_eq!(&png[..4], b"\x89PNG");
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
        assert!((json["envelope"]["fit"]["k"].as_f64().unwrap() - 4.0).abs() < 1e-9);
        let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
        assert!(md.contains("## Failure envelope") && md.contains("cohesion 6.250 MPa"));
        assert!(t.summary().contains("envelope (3 runs)"));
        std::fs::remove_dir_all(&out).unwrap();

        let out = tempdir("envelope-one");
        biaxial_index(&out, &[2.0]);
        fake_biaxial(&out, "r0", 2.0, 2.0, 33.0);
        let t = collect(&out).unwrap();
        let env = t.envelope.as_ref().unwrap();
        assert!(env.fit.is_none() && env.fit_error.as_ref().unwrap().contains("at least 2"));
        let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
        assert!(
            md.contains("No Mohr-Coulomb fit: 1 distinct set confinement"),
            "{md}"
        );
        assert!(out.join("envelope.png").is_file());
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_uniaxial_sweep_has_no_envelope() {
        let out = tempdir("no-envelope");
        biaxial_index(&out, &[0.0]);
        fake_run(&out, "r0", 30.0, 20.0, &[("peak", 10)]);
        assert_eq!(collect(&out).unwrap().envelope, None);
        assert!(!out.join("envelope.png").exists());
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn labels_name_only_the_axes_that_vary() {
        let g = |preset: &str, n: usize| GroupStats {
            key: vec![
                ("itz.preset".into(), preset.into()),
                ("mode".into(), "fast".into()),
            ],
            ids: (0..n).map(|i| i.to_string()).collect(),
            mean: vec![],
            std: vec![],
        };
        let (labels, axes) = group_labels(&[g("table2", 5), g("none", 4)]);
        assert_eq!(labels, ["table2 (n=5)", "none (n=4)"]);
        assert_eq!(axes, "itz.preset");
        // One group: nothing varies, so the label is the whole key.
        let (labels, axes) = group_labels(&[g("table2", 2)]);
        assert_eq!(labels, ["itz.preset=table2, mode=fast (n=2)"]);
        assert_eq!(axes, "");
    }

    #[test]
    fn an_interrupted_run_is_not_finished() {
        let out = tempdir("interrupted");
        fake_run(&out, "r", 30.0, 20.0, &[("peak", 10)]);
        assert!(super::super::is_finished(&out.join("r")));
        let rep =
            serde_json::json!({"peak_stress_mpa": 30.0, "run": {"end_reason": "interrupted"}});
        std::fs::write(out.join("r/report.json"), rep.to_string()).unwrap();
        assert!(!super::super::is_finished(&out.join("r")));
        std::fs::remove_dir_all(&out).unwrap();
    }

    /// A report of a newer schema version is not read as if it were known: the run is
    /// listed missing, the reason naming the file; an older one (no schema_version) is read.
    #[test]
    fn a_report_of_a_newer_schema_version_is_missing_with_its_file() {
        let out = tempdir("newer-report");
        let run = |index: usize, id: &str| IndexedRun {
            index,
            id: id.into(),
            values: [("seed".to_string(), serde_json::json!(index))]
                .into_iter()
                .collect(),
        };
        let idx = SweepIndex {
            sweep: "s.toml".into(),
            base: "b.toml".into(),
            axes: vec!["seed".into()],
            runs: vec![run(0, "old"), run(1, "new")],
        };
        std::fs::write(out.join("runs.json"), serde_json::to_string(&idx).unwrap()).unwrap();
        fake_run(&out, "old", 30.0, 20.0, &[("peak", 10)]);
        let rep = serde_json::json!({"schema_version": 99, "peak_stress_mpa": 1.0});
        std::fs::create_dir_all(out.join("new")).unwrap();
        std::fs::write(out.join("new/run.mcap"), b"mcap").unwrap();
        std::fs::write(out.join("new/report.json"), rep.to_string()).unwrap();
        let t = collect(&out).unwrap();
        assert_eq!(t.rows.len(), 1);
        assert_eq!(t.rows[0].id, "old");
        assert_eq!(t.missing.len(), 1);
        let reason = &t.missing[0].reason;
        assert!(
            reason.contains("new/report.json") && reason.contains("schema_version 99"),
            "{reason}"
        );
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn group_order_follows_the_sweep_not_the_finished_runs() {
        let axes = ["seed".to_string(), "itz.preset".to_string()];
        let v = |s: &str, p: &str| vec![s.to_string(), p.to_string()];
        let all = [v("1", "x"), v("1", "y"), v("2", "x"), v("2", "y")];
        let row = |index: usize, id: &str, values: Vec<String>, peak: f64| RunRow {
            index,
            id: id.into(),
            values,
            metrics: vec![Some(peak)],
        };
        // Run 0 (seed 1, x) failed: x still comes first.
        let rows = [
            row(1, "y1", v("1", "y"), 1.0),
            row(2, "x2", v("2", "x"), 2.0),
        ];
        let g = group(&axes, &all, &rows, 1);
        let labels: Vec<String> = g.iter().map(GroupStats::label).collect();
        assert_eq!(labels, ["itz.preset=x", "itz.preset=y"]);
        assert_eq!(g[0].ids, ["x2"]);
    }

    #[test]
    fn mean_std_closed_forms() {
        assert_eq!(mean_std(&[]), (None, None));
        assert_eq!(mean_std(&[Some(2.0), None]), (Some(2.0), None));
        let (m, s) = mean_std(&[Some(1.0), Some(2.0), Some(3.0), Some(4.0)]);
        assert_eq!(m, Some(2.5));
        // Sample variance: (2.25 + 0.25 + 0.25 + 2.25) / 3 = 5/3.
        assert!((s.unwrap() - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
