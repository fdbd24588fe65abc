//! Glue between the log reader and the analysis: open a run log, pick the settings (the
//! `[analysis]` table of the pipeline stored in the log, or `--config`), analyse, write the
//! report and figures. Frames are loaded one at a time through the log's index.
use super::curve::Curve;
use super::failure::{BondModel, FailureIndexReport, Survival, failure_index};
use super::{AnalysisConfig, FrameSource, Report, RunData};
use crate::error::{Error, Result};
use crate::proto;
use crate::record::{FrameRef, LogChain};
use std::path::{Path, PathBuf};

/// Particle frames served from a chain of log segments, one at a time.
struct LogFrames<'a> {
    chain: &'a LogChain,
    index: Vec<(usize, FrameRef)>,
}

impl FrameSource for LogFrames<'_> {
    fn frame_steps(&self) -> Vec<u64> {
        self.index.iter().map(|f| f.1.step).collect()
    }

    fn load(&mut self, step: u64) -> Result<proto::ParticleFrame> {
        let (segment, frame) = self
            .index
            .iter()
            .find(|f| f.1.step == step)
            .ok_or_else(|| Error::Log {
                path: self.chain.segments()[0].path().to_path_buf(),
                message: format!("no /particles frame at step {step}"),
            })?;
        self.chain.particle_frame(*segment, frame)
    }
}

/// Settings from the `[analysis]` table of a pipeline's TOML text (defaults when absent).
pub fn config_from_pipeline_text(text: &str, source: &str) -> Result<AnalysisConfig> {
    let table: toml::Table = match text.parse() {
        Ok(t) => t,
        // A log whose stored pipeline does not parse still gets the default analysis.
        Err(_) => return AnalysisConfig::load(None),
    };
    match table.get("analysis") {
        None => AnalysisConfig::load(None),
        Some(section) => {
            let mut wrapper = toml::Table::new();
            wrapper.insert("analysis".into(), section.clone());
            AnalysisConfig::from_toml(&wrapper.to_string(), source)
        }
    }
}

/// Analyse the log at `path` into `out_dir` (report.json, report.md, figures). `path` is a
/// log file, or a run folder whose segments (`run.mcap`, `run.1.mcap`, ...) are read as one
/// chain. `config` overrides the settings stored with the log's pipeline.
pub fn analyze_log(path: &Path, config: Option<&Path>, out_dir: &Path) -> Result<Report> {
    let chain = if path.is_dir() {
        LogChain::open_dir(path)?
    } else {
        LogChain::open(&[path.to_path_buf()])?
    };
    analyze_chain(&chain, config, out_dir)
}

/// Analyse the log segments `paths` (in order, see [`LogChain`]) as one run.
pub fn analyze_logs(paths: &[PathBuf], config: Option<&Path>, out_dir: &Path) -> Result<Report> {
    analyze_chain(&LogChain::open(paths)?, config, out_dir)
}

fn analyze_chain(chain: &LogChain, config: Option<&Path>, out_dir: &Path) -> Result<Report> {
    let specimen = chain.specimen()?;
    let first = chain.segments()[0].path();
    let cfg = match config {
        Some(c) => AnalysisConfig::load(Some(c))?,
        None => config_from_pipeline_text(
            &specimen.pipeline_toml,
            &format!("{} (stored pipeline)", first.display()),
        )?,
    };
    let all = chain.stress()?;
    // The figures draw the test's own stress (the splitting stress of a Brazilian test).
    let stress = super::brazilian::test_samples(&specimen, &all);
    let cracks = chain.cracks()?;
    let run = chain.run_info();
    let data = RunData {
        specimen: &specimen,
        stress: &stress,
        cracks: &cracks,
        run: run.as_ref(),
        truncated: chain.truncated().map(str::to_string),
    };
    let mut frames = LogFrames {
        chain,
        index: chain.particle_frame_index(),
    };
    let mut report = super::analyze(&data, &mut frames, &cfg).map_err(|e| of_log(first, e))?;
    let survival = match bond_diagnostics(chain, &specimen, &stress, &cfg) {
        Ok(Some((f, s))) => {
            report.failure_index = Some(f);
            s
        }
        Ok(None) => Vec::new(),
        Err(e) => {
            report.warnings.push(format!("failure index skipped: {e}"));
            Vec::new()
        }
    };
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    super::report::write_outputs_with(&report, &data, out_dir, &survival)
        .map_err(|e| of_log(first, e))?;
    Ok(report)
}

/// The failure-index distributions at the log's `/bonds` frames before the peak; `None`
/// when there are no such frames.
fn bond_diagnostics(
    chain: &LogChain,
    specimen: &proto::Specimen,
    stress: &[proto::StressSample],
    cfg: &AnalysisConfig,
) -> Result<Option<(FailureIndexReport, Vec<Survival>)>> {
    let Some(curve) = Curve::new(stress, cfg.stages.peak_confirm_drop) else {
        return Ok(None);
    };
    let index = chain.bond_frame_index();
    let peak = curve.peak_point().step;
    let mut steps: Vec<u64> = index.iter().map(|f| f.1.step).collect();
    steps.sort_unstable();
    steps.dedup();
    if !steps.iter().any(|&s| s as f64 <= peak) {
        return Ok(None);
    }
    let model = BondModel::of_specimen(specimen)?;
    let load = |step: u64| {
        let (segment, frame) = index
            .iter()
            .find(|f| f.1.step == step)
            .ok_or_else(|| Error::Other(format!("no /bonds frame at step {step}")))?;
        chain.bond_frame(*segment, frame)
    };
    failure_index(&model, &curve, &steps, load).map(Some)
}

/// An analysis failure caused by what the log holds (no usable curve, values a figure
/// cannot draw), as an error naming the log; reading or writing a file keeps its own path.
fn of_log(log: &Path, e: Error) -> Error {
    match e {
        Error::Other(message) => Error::Log {
            path: log.to_path_buf(),
            message,
        },
        e => e,
    }
}
