//! Trial runs as child processes: `EXE run DIR/pipeline.toml --out DIR --quiet [--specimen F]`
//! with stdout/stderr in DIR/run.log and RAYON_NUM_THREADS = cores / jobs, like the sweep's
//! local runner; the peak is read back from DIR/report.json, E and nu from the log's stress
//! curve over its first loading branch ([`super::measure`]); a tensile run's strength from
//! report.json's `strength` (splitting or direct tensile strength).
use super::solver::Response;
use crate::analysis::Report;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// One trial to run.
#[derive(Debug, Clone)]
pub struct TrialRun {
    pub dir: PathBuf,
    /// The complete pipeline text written to DIR/pipeline.toml.
    pub pipeline_toml: String,
    /// A saved specimen every trial shares, so trials differ only by parameters.
    pub specimen: Option<PathBuf>,
    /// What the run measures.
    pub measure: Measure,
}

/// What a trial run measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Uniaxial compression: E, peak, nu.
    Compression,
    /// A Brazilian or direct tension run: its tensile strength only (the other fields 0 /
    /// None).
    Tensile,
}

/// Run `runs`, `jobs` at a time, each with `threads` rayon threads; results in input order.
pub fn run_batch(
    exe: &Path,
    runs: &[TrialRun],
    jobs: usize,
    threads: usize,
) -> Vec<Result<(Response, f64)>> {
    let jobs = jobs.max(1);
    let mut out: Vec<Result<(Response, f64)>> = Vec::with_capacity(runs.len());
    for chunk in runs.chunks(jobs) {
        let results: Vec<Result<(Response, f64)>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunk
                .iter()
                .map(|r| s.spawn(move || run_one(exe, r, threads)))
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(Error::Other("a trial thread panicked".into())))
                })
                .collect()
        });
        out.extend(results);
    }
    out
}

/// Run one trial and read what it measures (E, peak and nu, or the tensile strength).
pub fn run_one(exe: &Path, run: &TrialRun, threads: usize) -> Result<(Response, f64)> {
    let dir = &run.dir;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let toml_path = dir.join("pipeline.toml");
    std::fs::write(&toml_path, &run.pipeline_toml).map_err(|e| Error::io(&toml_path, e))?;
    let log = dir.join("run.log");
    let file = std::fs::File::create(&log).map_err(|e| Error::io(&log, e))?;
    let file2 = file.try_clone().map_err(|e| Error::io(&log, e))?;
    let t0 = Instant::now();
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg(&toml_path)
        .arg("--out")
        .arg(dir)
        .arg("--quiet");
    if let Some(s) = &run.specimen {
        cmd.arg("--specimen").arg(s);
    }
    let status = cmd
        .env("RAYON_NUM_THREADS", threads.max(1).to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::from(file))
        .stderr(Stdio::from(file2))
        .status()
        .map_err(|e| Error::Other(format!("cannot start {}: {e}", exe.display())))?;
    let seconds = t0.elapsed().as_secs_f64();
    if !status.success() {
        let why = status.code().map_or("killed by a signal".to_string(), |c| {
            format!("exit code {c}")
        });
        return Err(Error::Other(format!("{why}, see {}", log.display())));
    }
    let report_path = dir.join("report.json");
    let bytes = std::fs::read(&report_path).map_err(|e| Error::io(&report_path, e))?;
    let report: Report = serde_json::from_slice(&bytes)
        .map_err(|e| Error::Other(format!("{}: {e}", report_path.display())))?;
    match run.measure {
        Measure::Compression => Ok((compression_response(dir, &report)?, seconds)),
        Measure::Tensile => Ok((tensile_response(&report_path, &report)?, seconds)),
    }
}

/// The tensile strength of a Brazilian or direct tension report.
fn tensile_response(report_path: &Path, report: &Report) -> Result<Response> {
    use crate::analysis::brazilian::Strength;
    let ft = match &report.strength {
        Some(Strength::Brazilian(b)) => b.splitting_tensile_mpa,
        Some(Strength::Tension(t)) => t.tensile_strength_mpa,
        _ => {
            return Err(Error::Other(format!(
                "{}: no splitting or direct tensile strength (kind {})",
                report_path.display(),
                report.kind.as_deref().unwrap_or("uniaxial_compression")
            )));
        }
    };
    Ok(Response {
        youngs_modulus_gpa: 0.0,
        peak_stress_mpa: 0.0,
        poisson_ratio: None,
        tensile_strength_mpa: Some(ft),
    })
}

/// E and nu from the first loading branch of DIR/run.mcap, the peak from `report`.
fn compression_response(dir: &Path, report: &Report) -> Result<Response> {
    let log_path = dir.join("run.mcap");
    let samples = crate::record::LogReader::open(&log_path)?.stress()?;
    let curve = crate::analysis::curve::Curve::new(&samples, 0.1)
        .ok_or_else(|| Error::Other(format!("{}: no stress samples", log_path.display())))?;
    let m = &report.config.modulus;
    let (e, nu, _) = super::measure::first_branch_elastic(
        &curve.pts,
        m.lower_fraction,
        m.upper_fraction,
        FIRST_BRANCH_DROP,
    )
    .ok_or_else(|| {
        Error::Other(format!(
            "no Young's modulus in {} (the curve never crossed the modulus range)",
            log_path.display()
        ))
    })?;
    Ok(Response {
        youngs_modulus_gpa: e,
        peak_stress_mpa: report.peak_stress_mpa,
        poisson_ratio: Some(nu),
        tensile_strength_mpa: None,
    })
}

/// A stress drop of more than this fraction of the running maximum ends the first loading
/// branch (smaller dips are dynamic noise).
pub const FIRST_BRANCH_DROP: f64 = 0.1;
