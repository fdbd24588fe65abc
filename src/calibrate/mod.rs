//! `itzdem calibrate`: tune the mortar moduli, the bond strengths and (optionally) the
//! normal-to-shear stiffness ratio so that a uniaxial run hits target E, peak stress and
//! Poisson's ratio.
//!
//! Knobs (factors on the pipeline's start values):
//! - modulus factor: mortar `bond_modulus_gpa` and `linear_modulus_gpa` together, and the
//!   aggregate moduli by the same factor. Keeping the aggregate/mortar contrast makes E
//!   proportional to the factor (a linear-elastic network whose stiffnesses all scale by f
//!   has E scaled by f exactly), which is what the proportional update assumes; scaling the
//!   mortar alone would saturate towards the aggregate skeleton's stiffness. The ITZ layers
//!   follow the mortar through their ratios.
//! - strength factor: mortar `tensile_strength_mpa` and `cohesion_mpa` together (their ratio
//!   kept); the ITZ ratios are unchanged; the aggregate strengths are left alone (aggregates
//!   barely break).
//! - stiffness ratio kappa of the mortar, the aggregate's kept in proportion (only with a
//!   Poisson's ratio target).
//!
//! Every trial runs the same saved specimen (built once from the calibration recipe and
//! seed), as a child `itzdem run` process in OUT/trial-N/; see [`solver`] for the update rule
//! and why only the first round runs in parallel.
pub mod measure;
pub mod plot;
pub mod runner;
pub mod solver;

pub use solver::{Point, Response, Solution, SolverConfig, Targets, Trial, TrialKind};

use crate::config::{LoadedPipeline, Materials, Pipeline};
use crate::error::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Everything a calibration needs.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// The pipeline whose materials are calibrated (written back as calibrated.toml).
    pub pipeline: LoadedPipeline,
    /// The specimen recipe (geometry, particles, aggregates, loading, seed) of the trials;
    /// `None`: the pipeline's own.
    pub specimen_pipeline: Option<LoadedPipeline>,
    pub targets: Targets,
    pub solver: SolverConfig,
    /// Trial processes at a time (the first round's probes run only when >= 1 + unknowns).
    pub jobs: usize,
    /// Cores shared among the jobs (default: available parallelism).
    pub cores: Option<usize>,
    /// The `itzdem` executable (normally `std::env::current_exe()`).
    pub exe: PathBuf,
    pub out: PathBuf,
    /// Run the calibrated parameters once on this pipeline's specimen and report the change.
    pub transfer: Option<LoadedPipeline>,
}

/// Concrete parameter values of a trial, as calibration.json lists them.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Parameters {
    pub mortar_bond_modulus_gpa: f64,
    pub mortar_linear_modulus_gpa: f64,
    pub tensile_strength_mpa: f64,
    pub cohesion_mpa: f64,
    pub stiffness_ratio: f64,
    pub aggregate_bond_modulus_gpa: f64,
    pub aggregate_stiffness_ratio: f64,
    pub modulus_factor: f64,
    pub strength_factor: f64,
}

/// One row of calibration.json's `trials`.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRecord {
    pub trial: usize,
    pub kind: TrialKind,
    pub parameters: Parameters,
    pub youngs_modulus_gpa: f64,
    pub poisson_ratio: Option<f64>,
    pub peak_stress_mpa: f64,
    pub seconds: f64,
    /// measured / target - 1, for E, peak and (if targeted) nu.
    pub relative_errors: Vec<f64>,
}

/// The transfer run of the calibrated parameters on another specimen.
#[derive(Debug, Clone, Serialize)]
pub struct Transfer {
    pub pipeline: String,
    pub youngs_modulus_gpa: f64,
    pub peak_stress_mpa: f64,
    pub poisson_ratio: Option<f64>,
    /// transfer / calibrated trial - 1.
    pub youngs_modulus_change: f64,
    pub peak_stress_change: f64,
    pub seconds: f64,
}

/// calibration.json.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    pub pipeline: String,
    pub specimen_pipeline: String,
    pub targets: Targets,
    pub tolerance: f64,
    pub max_trials: usize,
    pub converged: bool,
    /// Index (1-based) of the trial whose parameters are in calibrated.toml.
    pub best_trial: usize,
    /// Why it stopped without converging, if it did.
    pub stopped: Option<String>,
    pub jobs: usize,
    pub threads_per_trial: usize,
    pub total_seconds: f64,
    pub trials: Vec<TrialRecord>,
    pub transfer: Option<Transfer>,
}

/// The start point of `p`: factors 1 and its mortar stiffness ratio.
pub fn start_point(p: &Pipeline) -> Point {
    Point {
        modulus_factor: 1.0,
        strength_factor: 1.0,
        stiffness_ratio: p.materials.mortar.stiffness_ratio,
    }
}

/// `start` with the point's factors applied (see the module doc for what moves).
pub fn apply(start: &Materials, pt: &Point) -> Materials {
    let mut m = start.clone();
    let f = pt.modulus_factor;
    let s = pt.strength_factor;
    let k = pt.stiffness_ratio / start.mortar.stiffness_ratio;
    for mat in [&mut m.mortar, &mut m.aggregate] {
        mat.bond_modulus_gpa *= f;
        mat.linear_modulus_gpa = mat.linear_modulus_gpa.map(|e| e * f);
    }
    m.mortar.tensile_strength_mpa *= s;
    m.mortar.cohesion_mpa *= s;
    m.mortar.stiffness_ratio = pt.stiffness_ratio;
    m.aggregate.stiffness_ratio *= k;
    m
}

/// The concrete values of `pt` on `start`.
pub fn parameters(start: &Materials, pt: &Point) -> Parameters {
    let m = apply(start, pt);
    Parameters {
        mortar_bond_modulus_gpa: m.mortar.bond_modulus_gpa,
        mortar_linear_modulus_gpa: m
            .mortar
            .linear_modulus_gpa
            .unwrap_or(m.mortar.bond_modulus_gpa),
        tensile_strength_mpa: m.mortar.tensile_strength_mpa,
        cohesion_mpa: m.mortar.cohesion_mpa,
        stiffness_ratio: m.mortar.stiffness_ratio,
        aggregate_bond_modulus_gpa: m.aggregate.bond_modulus_gpa,
        aggregate_stiffness_ratio: m.aggregate.stiffness_ratio,
        modulus_factor: pt.modulus_factor,
        strength_factor: pt.strength_factor,
    }
}

/// `recipe` with `materials` (and the ITZ rule of `itz_from`), as validated TOML text.
pub fn pipeline_text(
    recipe: &Pipeline,
    itz_from: &Pipeline,
    materials: Materials,
    header: &str,
    quiet_viz: bool,
) -> Result<String> {
    let mut p = recipe.clone();
    p.materials = materials;
    p.itz = itz_from.itz.clone();
    if quiet_viz {
        p.recording.viz = false; // trials need the stress curve, not the viewer channels
    }
    let body = toml::to_string(&p).map_err(|e| Error::Other(format!("calibrate: {e}")))?;
    let text = format!("{header}{body}");
    Pipeline::from_toml(&text, "calibrate")?;
    Ok(text)
}

/// Run the calibration, write OUT/calibrated.toml, calibration.json and convergence.png,
/// and return what calibration.json holds. A target out of reach is not an `Err`: the
/// outputs are written and `stopped` says why (the CLI turns it into a non-zero exit).
pub fn calibrate(opts: &CalibrateOptions, progress: &mut dyn FnMut(&str)) -> Result<Calibration> {
    let t0 = std::time::Instant::now();
    let out = &opts.out;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let base = &opts.pipeline.pipeline;
    let recipe_lp = opts.specimen_pipeline.as_ref().unwrap_or(&opts.pipeline);
    let recipe = &recipe_lp.pipeline;
    let start_mats = base.materials.clone();

    // One specimen for every trial.
    let spec_dir = out.join("specimen");
    let (spec, summary) = crate::specimen::build(recipe_lp)?;
    crate::specimen::write_outputs(&spec, &summary, &spec_dir)?;
    let spec_file = spec_dir.join("specimen.pb.zst");
    progress(&format!(
        "calibrate: specimen from {} (seed {}): {} particles, {} bonds",
        recipe_lp.source, recipe.seed, summary.particles, summary.contacts
    ));

    let cores = opts
        .cores
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let n_unknowns = if opts.targets.poisson_ratio.is_some() {
        3
    } else {
        2
    };
    let mut cfg = opts.solver;
    // Parallel trials exist only in the first round (start + probes); without probes every
    // trial waits for the previous one, so it gets all the cores instead.
    cfg.probes = cfg.probes || opts.jobs.min(cores) > n_unknowns;
    let (jobs, threads) = if cfg.probes {
        crate::sweep::local::share_cores(opts.jobs, cores)
    } else {
        (1, cores.max(1))
    };
    progress(&format!(
        "calibrate: {jobs} trial(s) at a time x {threads} thread(s){}",
        if cfg.probes {
            ", first round: start + one probe per unknown in parallel"
        } else {
            ""
        }
    ));

    let mut count = 0usize;
    let mut eval = |pts: &[Point]| -> Result<Vec<(Response, f64)>> {
        let mut runs = Vec::new();
        for pt in pts {
            count += 1;
            let header = format!(
                "# itzdem calibrate trial {count}: modulus x{:.4}, strength x{:.4}, kappa {:.4}\n",
                pt.modulus_factor, pt.strength_factor, pt.stiffness_ratio
            );
            runs.push(runner::TrialRun {
                dir: out.join(format!("trial-{count}")),
                pipeline_toml: pipeline_text(recipe, base, apply(&start_mats, pt), &header, true)?,
                specimen: Some(spec_file.clone()),
            });
        }
        let first = count + 1 - pts.len();
        let results = runner::run_batch(&opts.exe, &runs, jobs, threads);
        let mut v = Vec::new();
        for (k, r) in results.into_iter().enumerate() {
            let (resp, secs) = r?;
            progress(&format!(
                "trial {}: E {:.3} GPa, peak {:.3} MPa, nu {} ({:.1} s)",
                first + k,
                resp.youngs_modulus_gpa,
                resp.peak_stress_mpa,
                resp.poisson_ratio
                    .map_or("-".into(), |nu| format!("{nu:.4}")),
                secs
            ));
            v.push((resp, secs));
        }
        Ok(v)
    };
    let sol = solver::solve(start_point(base), &opts.targets, &cfg, &mut eval);

    let mut cal = Calibration {
        pipeline: opts.pipeline.source.clone(),
        specimen_pipeline: recipe_lp.source.clone(),
        targets: opts.targets,
        tolerance: cfg.tolerance,
        max_trials: cfg.max_trials,
        converged: sol.converged,
        best_trial: sol.best + 1,
        stopped: sol.stopped.clone(),
        jobs,
        threads_per_trial: threads,
        total_seconds: 0.0,
        trials: sol
            .trials
            .iter()
            .enumerate()
            .map(|(k, t)| TrialRecord {
                trial: k + 1,
                kind: t.kind,
                parameters: parameters(&start_mats, &t.point),
                youngs_modulus_gpa: t.response.youngs_modulus_gpa,
                poisson_ratio: t.response.poisson_ratio,
                peak_stress_mpa: t.response.peak_stress_mpa,
                seconds: t.seconds,
                relative_errors: solver::relative_errors(&t.response, &opts.targets),
            })
            .collect(),
        transfer: None,
    };

    if let Some(best) = sol.trials.get(sol.best) {
        let header = format!(
            "# {} calibrated by `itzdem calibrate` (trial {} of {}; {}): target E {} GPa, peak {} MPa{}\n# start: {}\n",
            base.name,
            sol.best + 1,
            sol.trials.len(),
            if sol.converged {
                "converged"
            } else {
                "NOT converged"
            },
            opts.targets.youngs_modulus_gpa,
            opts.targets.peak_stress_mpa,
            opts.targets
                .poisson_ratio
                .map_or(String::new(), |nu| format!(", nu {nu}")),
            opts.pipeline.source
        );
        let mats = apply(&start_mats, &best.point);
        let text = pipeline_text(base, base, mats.clone(), &header, false)?;
        let path = out.join("calibrated.toml");
        std::fs::write(&path, &text).map_err(|e| Error::io(&path, e))?;

        if let Some(tlp) = &opts.transfer {
            let dir = out.join("transfer");
            let run = runner::TrialRun {
                dir: dir.clone(),
                pipeline_toml: pipeline_text(
                    &tlp.pipeline,
                    base,
                    mats,
                    "# itzdem calibrate transfer run\n",
                    true,
                )?,
                specimen: None,
            };
            progress(&format!("transfer: running on {}", tlp.source));
            let (r, secs) = runner::run_one(&opts.exe, &run, cores)?;
            let tr = Transfer {
                pipeline: tlp.source.clone(),
                youngs_modulus_gpa: r.youngs_modulus_gpa,
                peak_stress_mpa: r.peak_stress_mpa,
                poisson_ratio: r.poisson_ratio,
                youngs_modulus_change: r.youngs_modulus_gpa / best.response.youngs_modulus_gpa
                    - 1.0,
                peak_stress_change: r.peak_stress_mpa / best.response.peak_stress_mpa - 1.0,
                seconds: secs,
            };
            progress(&format!(
                "transfer: E {:.3} GPa ({:+.1} %), peak {:.3} MPa ({:+.1} %) against the calibration specimen ({:.1} s)",
                tr.youngs_modulus_gpa,
                100.0 * tr.youngs_modulus_change,
                tr.peak_stress_mpa,
                100.0 * tr.peak_stress_change,
                secs
            ));
            cal.transfer = Some(tr);
        }
    }
    cal.total_seconds = t0.elapsed().as_secs_f64();
    write_json(&out.join("calibration.json"), &cal)?;
    if !cal.trials.is_empty() {
        plot::convergence(&out.join("convergence.png"), &cal)?;
    }
    Ok(cal)
}

fn write_json(path: &Path, cal: &Calibration) -> Result<()> {
    let s = serde_json::to_string_pretty(cal).map_err(|e| Error::Other(e.to_string()))?;
    std::fs::write(path, s).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Pipeline {
        let text = include_str!("../../pipelines/tiny.toml");
        Pipeline::from_toml(text, "tiny").unwrap()
    }

    #[test]
    fn apply_scales_the_named_values_and_keeps_ratios() {
        let p = tiny();
        let pt = Point {
            modulus_factor: 2.0,
            strength_factor: 1.5,
            stiffness_ratio: 3.0,
        };
        let m = apply(&p.materials, &pt);
        let s = &p.materials;
        assert_eq!(m.mortar.bond_modulus_gpa, 2.0 * s.mortar.bond_modulus_gpa);
        assert_eq!(
            m.aggregate.bond_modulus_gpa,
            2.0 * s.aggregate.bond_modulus_gpa
        );
        assert_eq!(
            m.mortar.tensile_strength_mpa,
            1.5 * s.mortar.tensile_strength_mpa
        );
        assert_eq!(m.mortar.cohesion_mpa, 1.5 * s.mortar.cohesion_mpa);
        assert_eq!(
            m.aggregate.tensile_strength_mpa,
            s.aggregate.tensile_strength_mpa
        );
        assert_eq!(m.mortar.stiffness_ratio, 3.0);
        assert_eq!(m.aggregate.stiffness_ratio, 3.0);
        assert_eq!(m.mortar.friction, s.mortar.friction);
        let par = parameters(&p.materials, &pt);
        assert_eq!(par.mortar_linear_modulus_gpa, 20.0);
        // The SI properties the engine sees: ITZ layers follow the mortar.
        let mut q = p.clone();
        q.materials = m;
        let a = crate::material::class_properties(&p);
        let b = crate::material::class_properties(&q);
        for c in 0..crate::material::N_CLASSES {
            let ra = b[c].bond_modulus / a[c].bond_modulus;
            assert!((ra - 2.0).abs() < 1e-12, "class {c}: {ra}");
        }
    }

    #[test]
    fn calibrated_text_round_trips_through_the_validator() {
        let p = tiny();
        let pt = Point {
            modulus_factor: 1.3,
            strength_factor: 0.7,
            stiffness_ratio: 1.5,
        };
        let text = pipeline_text(&p, &p, apply(&p.materials, &pt), "# h\n", true).unwrap();
        let q = Pipeline::from_toml(&text, "t").unwrap();
        assert!((q.materials.mortar.bond_modulus_gpa - 13.0).abs() < 1e-12);
        assert!(!q.recording.viz);
        assert_eq!(q.seed, p.seed);
        assert_eq!(q.specimen, p.specimen);
    }
}
