//! Shared by tests/sweep_local.rs and tests/slurm.rs: running `itzdem sweep`, a test double
//! for `itzdem run`, and comparing collected sweeps bit for bit.
#![allow(dead_code)]

use itzdem::sweep::{SweepTable, collect};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn itzdem() -> &'static str {
    env!("CARGO_BIN_EXE_itzdem")
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty temporary folder named after the test.
pub fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-it-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `itzdem sweep ARGS...`, output captured.
pub fn sweep(args: &[&str]) -> Output {
    let out = Command::new(itzdem())
        .arg("sweep")
        .args(args)
        .output()
        .expect("start itzdem");
    eprintln!(
        "itzdem sweep {args:?}: {}\n--- stdout\n{}--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// TEST DOUBLE for `itzdem run PIPELINE --out DIR --quiet`: not the simulator. It reads the
/// seed and ITZ preset from the resolved pipeline, appends DIR's name to DIR/../calls.log,
/// writes DIR/run.mcap (a placeholder) and a report.json whose numbers are a fixed function
/// of seed and preset. Writing run.mcap fails (and so the run) when DIR/run.mcap is a folder,
/// the same trap that makes the real `itzdem run` fail. It exercises only the sweep plumbing
/// (process spawning, logs, skipping, Slurm arrays, collection).
pub fn fake_run_exe(dir: &Path) -> PathBuf {
    let path = dir.join("fake-itzdem-run.sh");
    std::fs::write(
        &path,
        r#"#!/bin/bash
# TEST DOUBLE for `itzdem run` (see tests/sweep_support/mod.rs).
set -euo pipefail
[ "$1" = run ] && [ "$3" = --out ] && [ "$5" = --quiet ] || { echo "bad args: $*" >&2; exit 64; }
pipe="$2"; dir="$4"
echo "fake run of $pipe with RAYON_NUM_THREADS=$RAYON_NUM_THREADS"
echo "$(basename "$dir")" >> "$(dirname "$dir")/calls.log"
seed=$(sed -n 's/^seed = //p' "$pipe")
preset=$(sed -n 's/^preset = "\(.*\)"$/\1/p' "$pipe")
peak=$(awk -v s="$seed" -v n="${#preset}" 'BEGIN { printf "%.17g", 30 + s * 1.25 + n / 7 }')
: > "$dir/run.mcap"
printf '{"peak_stress_mpa": %s, "peak_strain": 0.0025, "youngs_modulus_gpa": 21.5, "poisson_ratio": 0.2, "stages": [{"name": "peak", "cracks": {"total": %d}}], "run": {"threads": %s}}\n' \
  "$peak" "$((seed * 10))" "$RAYON_NUM_THREADS" > "$dir/report.json"
"#,
    )
    .unwrap();
    let status = Command::new("chmod").arg("+x").arg(&path).status().unwrap();
    assert!(status.success());
    path
}

/// What the double reports as peak stress for a seed and preset.
pub fn fake_peak(seed: u64, preset: &str) -> f64 {
    30.0 + seed as f64 * 1.25 + preset.len() as f64 / 7.0
}

/// A copy of pipelines/sweep-tiny.toml whose base points at the repository's tiny.toml.
pub fn tiny_sweep(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("pipelines/sweep-tiny.toml")).unwrap();
    let base = repo().join("pipelines/tiny.toml");
    let text = text.replace(
        "base = \"tiny.toml\"",
        &format!("base = \"{}\"", base.display()),
    );
    assert!(text.contains(&base.display().to_string()));
    let path = dir.join("sweep-tiny.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Run ids in sweep order, from OUT/runs.txt.
pub fn ids(out: &Path) -> Vec<String> {
    std::fs::read_to_string(out.join("runs.txt"))
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

/// Lines of OUT/calls.log (which runs the double ran), sorted.
pub fn calls(out: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_to_string(out.join("calls.log"))
        .unwrap_or_default()
        .lines()
        .map(str::to_string)
        .collect();
    v.sort();
    v
}

/// Rows of two collected sweeps are equal: ids, values, and the f64 bits of every result
/// metric (all columns but `wall_seconds`, which is how long a run took, not what it found).
pub fn assert_same_bits(a: &SweepTable, b: &SweepTable) {
    assert_eq!(a.columns, b.columns);
    assert_eq!(a.rows.len(), b.rows.len());
    let results: Vec<usize> = (0..a.columns.len())
        .filter(|&c| a.columns[c] != "wall_seconds")
        .collect();
    assert!(
        results.len() + 1 == a.columns.len(),
        "a wall_seconds column"
    );
    for (x, y) in a.rows.iter().zip(&b.rows) {
        assert_eq!((x.index, &x.id, &x.values), (y.index, &y.id, &y.values));
        let bits = |m: &[Option<f64>]| {
            results
                .iter()
                .map(|&c| m[c].map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&x.metrics), bits(&y.metrics), "run {}", x.id);
    }
}

pub fn collect_ok(out: &Path) -> SweepTable {
    collect(out).unwrap_or_else(|e| panic!("collect {}: {e}", out.display()))
}
