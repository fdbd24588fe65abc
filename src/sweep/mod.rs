//! Parameter sweeps: a sweep file names a base pipeline and axes (seeds, ITZ presets, any
//! pipeline key); their product is a list of runs, each with a stable id and its own folder.
//!
//! ```text
//! sweep.toml --spec::Sweep::load--> runs (id, values, resolved pipeline text)
//!   --Sweep::write_layout--> OUT/runs.json, OUT/runs.txt, OUT/<id>/pipeline.toml
//!   --local::run_local | slurm::write_sbatch + slurm::submit--> OUT/<id>/{run.mcap, report.json, run.log}
//!   --collect::collect--> OUT/sweep.csv, OUT/sweep.json, OUT/sweep.png
//! ```
//!
//! Every run, local or on Slurm, is the same command, `itzdem run OUT/<id>/pipeline.toml --out
//! OUT/<id> --quiet` (on Slurm under `srun` when `[slurm] ntasks` is above 1), so the folders a
//! finished array leaves are the same as a local sweep's.
//! A run is finished when `run.mcap` is a file and `report.json` parses; finished runs are
//! never started again.

pub mod collect;
pub mod envelope;
pub mod local;
pub mod slurm;
pub mod spec;

pub use collect::{GroupStats, MissingRun, RunRow, SweepTable, collect};
pub use local::{LocalOptions, LocalSummary, Outcome, run_local};
pub use slurm::{SlurmScript, sbatch_script, submit, write_sbatch};
pub use spec::{LocalConfig, RunSpec, SlurmConfig, Sweep, SweepIndex};

use std::path::Path;

/// File names inside a sweep's output folder.
pub const SWEEP_JSON: &str = "runs.json";
pub const RUNS_TXT: &str = "runs.txt";
pub const PIPELINE_TOML: &str = "pipeline.toml";
pub const RUN_LOG: &str = "run.log";
pub const REPORT_JSON: &str = "report.json";
pub const RUN_MCAP: &str = "run.mcap";

/// What a run folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    /// `run.mcap` and a readable `report.json` of a run that got to its end.
    Finished,
    /// Analysed, but the run was interrupted (Ctrl-C, SIGTERM, a Slurm time limit): its
    /// report covers only part of the test, so it must run again, not count.
    Interrupted,
    NoLog,
    /// `report.json` missing or unreadable.
    NoReport,
}

/// The state of the run in `dir`.
pub fn run_state(dir: &Path) -> RunState {
    if !dir.join(RUN_MCAP).is_file() {
        return RunState::NoLog;
    }
    let Some(report) = std::fs::read(dir.join(REPORT_JSON))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
    else {
        return RunState::NoReport;
    };
    let end = report
        .get("run")
        .and_then(|r| r.get("end_reason"))
        .and_then(|e| e.as_str());
    if end == Some("interrupted") {
        RunState::Interrupted
    } else {
        RunState::Finished
    }
}

/// True when `dir` holds a finished run ([`RunState::Finished`]).
pub fn is_finished(dir: &Path) -> bool {
    run_state(dir) == RunState::Finished
}

/// A fresh, empty temporary folder for a unit test.
#[cfg(test)]
pub(crate) fn tempdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-sweep-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
