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
//!   barely break). With a tensile target the two come apart: the strength factor moves the
//!   cohesion, a tensile factor the bond tensile strength, each measured by its own test
//!   (the compressive peak, the splitting or direct tensile strength).
//! - stiffness ratio kappa of the mortar, the aggregate's kept in proportion (only with a
//!   Poisson's ratio target).
//!
//! Every trial runs the same saved specimen (built once from the calibration recipe and
//! seed), as a child `itzdem run` process in OUT/trial-N/; with a tensile target also the
//! tensile pipeline's specimen (built once from its recipe and seed, the calibrated
//! materials put in) in OUT/trial-N-tensile/. See [`solver`] for the update rule and why only
//! the first round runs in parallel, [`front`] for the scan of tensile-to-cohesion ratios
//! run when a tensile target is out of reach.
pub mod front;
pub mod measure;
pub mod plot;
pub mod runner;
pub mod solver;

pub use front::FrontPoint;
pub use solver::{
    Point, Response, Solution, SolverConfig, Targets, TensileKind, TensileTarget, Trial, TrialKind,
};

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
    /// The pipeline whose specimen and experiment (Brazilian or direct tension, as the
    /// tensile target says) measure the tensile strength; needed with a tensile target.
    pub tensile_pipeline: Option<LoadedPipeline>,
    /// The tensile-to-cohesion ratios of the front scan (empty: no scan).
    pub front_ratios: Vec<f64>,
    /// Run the front scan even when the calibration converged.
    pub force_front: bool,
}

/// The front scan's default tensile-to-cohesion ratios.
pub const DEFAULT_FRONT_RATIOS: [f64; 5] = [0.1, 0.2, 0.35, 0.5, 1.0];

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
    /// The bond tensile strength's own factor (with a tensile target).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tensile_factor: Option<f64>,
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
    /// The splitting or direct tensile strength of the trial's tensile run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tensile_strength_mpa: Option<f64>,
    /// Wall time of the trial's runs, summed (compression and tensile).
    pub seconds: f64,
    /// measured / target - 1, for E, peak and (if targeted) nu and the tensile strength.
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
    /// The tensile pipeline (with a tensile target).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tensile_pipeline: Option<String>,
    /// The front scan: what each tensile-to-cohesion ratio reaches (when it ran).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub front: Vec<FrontPoint>,
    /// Front points whose runs failed, one line each.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub front_failures: Vec<String>,
    /// One line on the reachable compressive-to-tensile ratios of the front.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub front_summary: Option<String>,
}

/// The start point of `p`: factors 1 and its mortar stiffness ratio; the tensile factor
/// untied (1) with a tensile target.
pub fn start_point(p: &Pipeline, targets: &Targets) -> Point {
    Point {
        modulus_factor: 1.0,
        strength_factor: 1.0,
        stiffness_ratio: p.materials.mortar.stiffness_ratio,
        tensile_factor: targets.tensile.map(|_| 1.0),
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
    m.mortar.tensile_strength_mpa *= pt.tensile_factor.unwrap_or(s);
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
        tensile_factor: pt.tensile_factor,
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

/// Check the settings against each other and the pipelines they name: a tensile target
/// needs a tensile pipeline of the matching `experiment.kind`, and the front ratios must be
/// positive.
pub fn check_settings(
    targets: &Targets,
    tensile_pipeline: Option<&LoadedPipeline>,
    front_ratios: &[f64],
) -> Result<()> {
    let bad = |setting: &str, got: String, allowed: &str| Error::Calibrate {
        setting: setting.into(),
        got,
        allowed: allowed.into(),
    };
    match (targets.tensile, tensile_pipeline) {
        (Some(t), _) if !(t.strength_mpa > 0.0 && t.strength_mpa.is_finite()) => {
            let flag = match t.kind {
                TensileKind::Splitting => "--splitting-mpa",
                TensileKind::Direct => "--tension-mpa",
            };
            return Err(bad(
                flag,
                t.strength_mpa.to_string(),
                "must be a positive MPa value",
            ));
        }
        (Some(t), None) => {
            return Err(bad(
                "--tensile-pipeline",
                "(none)".into(),
                &format!(
                    "a {:?} tensile target needs a pipeline of experiment.kind {}",
                    t.kind,
                    kind_name(t.kind.experiment())
                ),
            ));
        }
        (Some(t), Some(lp)) if lp.pipeline.experiment.kind != t.kind.experiment() => {
            return Err(Error::Config {
                file: lp.source.clone(),
                key: "experiment.kind".into(),
                got: kind_name(lp.pipeline.experiment.kind).into(),
                allowed: format!(
                    "the tensile pipeline of a {:?} target must be {}",
                    t.kind,
                    kind_name(t.kind.experiment())
                ),
            });
        }
        (None, Some(lp)) => {
            return Err(bad(
                "--tensile-pipeline",
                lp.source.clone(),
                "needs a tensile target (--splitting-mpa or --tension-mpa)",
            ));
        }
        _ => {}
    }
    if let Some(r) = front_ratios.iter().find(|r| !(**r > 0.0 && r.is_finite())) {
        return Err(bad(
            "--front-ratios",
            r.to_string(),
            "each ratio must be positive",
        ));
    }
    Ok(())
}

fn kind_name(k: crate::config::ExperimentKind) -> &'static str {
    use crate::config::ExperimentKind as K;
    match k {
        K::UniaxialCompression => "\"uniaxial_compression\"",
        K::Brazilian => "\"brazilian\"",
        K::DirectTension => "\"direct_tension\"",
        K::Biaxial => "\"biaxial\"",
    }
}

/// Run the calibration, write OUT/calibrated.toml, calibration.json and convergence.png
/// (and front.png after a front scan), and return what calibration.json holds. A target out
/// of reach is not an `Err`: the outputs are written and `stopped` says why (the CLI turns
/// it into a non-zero exit).
pub fn calibrate(opts: &CalibrateOptions, progress: &mut dyn FnMut(&str)) -> Result<Calibration> {
    let t0 = std::time::Instant::now();
    check_settings(
        &opts.targets,
        opts.tensile_pipeline.as_ref(),
        &opts.front_ratios,
    )?;
    let out = &opts.out;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let base = &opts.pipeline.pipeline;
    let recipe_lp = opts.specimen_pipeline.as_ref().unwrap_or(&opts.pipeline);
    let start_mats = base.materials.clone();
    let spec_file = trial_specimen(recipe_lp, &out.join("specimen"), progress)?;
    let tensile = match &opts.tensile_pipeline {
        Some(lp) => Some((
            &lp.pipeline,
            trial_specimen(lp, &out.join("tensile-specimen"), progress)?,
        )),
        None => None,
    };
    let plan = TrialPlan::new(opts);
    progress(&plan.describe());
    let mut trials = TrialRunner {
        opts,
        recipe: &recipe_lp.pipeline,
        start_mats: &start_mats,
        spec_file: &spec_file,
        tensile: tensile.as_ref().map(|(p, f)| (*p, f.as_path())),
        plan: &plan,
        prefix: "trial",
        count: 0,
    };
    let sol = {
        let mut eval = |pts: &[Point]| trials.run(pts, progress);
        solver::solve(
            start_point(base, &opts.targets),
            &opts.targets,
            &plan.cfg,
            &mut eval,
        )
    };
    let mut cal = calibration_record(opts, recipe_lp, &plan, &sol, &start_mats);

    if let Some(best) = sol.trials.get(sol.best) {
        let mats = apply(&start_mats, &best.point);
        write_calibrated(opts, &sol, mats.clone())?;
        let scan = opts.targets.tensile.is_some()
            && !opts.front_ratios.is_empty()
            && (opts.force_front || !sol.converged);
        if scan {
            trials.prefix = "front";
            trials.count = 0;
            front::scan(opts, &mut trials, best, &start_mats, &mut cal, progress)?;
        }
        if let Some(tlp) = &opts.transfer {
            cal.transfer = Some(transfer_run(opts, tlp, mats, best, plan.cores, progress)?);
        }
    }
    cal.total_seconds = t0.elapsed().as_secs_f64();
    write_json(&out.join("calibration.json"), &cal)?;
    if !cal.trials.is_empty() {
        plot::convergence(&out.join("convergence.png"), &cal)?;
    }
    if !cal.front.is_empty() {
        plot::front(&out.join("front.png"), &cal)?;
    }
    Ok(cal)
}

/// Build the one specimen of `recipe_lp` (its seed) that every trial runs into `spec_dir`;
/// its saved file.
fn trial_specimen(
    recipe_lp: &LoadedPipeline,
    spec_dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<PathBuf> {
    let (spec, summary) = crate::specimen::build(recipe_lp)?;
    crate::specimen::write_outputs(&spec, &summary, spec_dir)?;
    progress(&format!(
        "calibrate: specimen from {} (seed {}): {} particles, {} bonds",
        recipe_lp.source, recipe_lp.pipeline.seed, summary.particles, summary.contacts
    ));
    Ok(spec_dir.join("specimen.pb.zst"))
}

/// How the trials share the machine.
struct TrialPlan {
    /// The solver settings, with `probes` on when the first round can run in parallel.
    cfg: SolverConfig,
    cores: usize,
    /// Runs at a time, and threads of each.
    jobs: usize,
    threads: usize,
    /// Runs per trial: 2 with a tensile target (compression and tensile).
    runs_per_trial: usize,
}

impl TrialPlan {
    fn new(opts: &CalibrateOptions) -> TrialPlan {
        let cores = opts
            .cores
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let t = &opts.targets;
        let n_unknowns =
            2 + usize::from(t.poisson_ratio.is_some()) + usize::from(t.tensile.is_some());
        let runs_per_trial = 1 + usize::from(t.tensile.is_some());
        let mut cfg = opts.solver;
        // Parallel trials exist only in the first round (start + probes); without probes
        // every trial waits for the previous one, so its runs get all the cores instead
        // (split between its compression and tensile runs when it has both).
        cfg.probes = cfg.probes || opts.jobs.min(cores) > n_unknowns * runs_per_trial;
        let (jobs, threads) = if cfg.probes {
            crate::sweep::local::share_cores(opts.jobs, cores)
        } else {
            crate::sweep::local::share_cores(opts.jobs.min(runs_per_trial), cores)
        };
        TrialPlan {
            cfg,
            cores,
            jobs,
            threads,
            runs_per_trial,
        }
    }

    fn describe(&self) -> String {
        format!(
            "calibrate: {} run(s) at a time x {} thread(s){}{}",
            self.jobs,
            self.threads,
            if self.runs_per_trial == 2 {
                ", each trial a compression and a tensile run"
            } else {
                ""
            },
            if self.cfg.probes {
                ", first round: start + one probe per unknown in parallel"
            } else {
                ""
            }
        )
    }
}

/// Runs the solver's points as child runs in OUT/PREFIX-N/ (and OUT/PREFIX-N-tensile/),
/// numbered in order.
struct TrialRunner<'a> {
    opts: &'a CalibrateOptions,
    recipe: &'a Pipeline,
    start_mats: &'a Materials,
    spec_file: &'a Path,
    /// The tensile pipeline and its saved specimen, with a tensile target.
    tensile: Option<(&'a Pipeline, &'a Path)>,
    plan: &'a TrialPlan,
    prefix: &'static str,
    /// Trials started so far.
    count: usize,
}

impl TrialRunner<'_> {
    /// Run `pts` (a batch, `plan.jobs` runs at a time) and report each result; the first
    /// failed trial fails the batch.
    fn run(
        &mut self,
        pts: &[Point],
        progress: &mut dyn FnMut(&str),
    ) -> Result<Vec<(Response, f64)>> {
        self.run_each(pts, progress).into_iter().collect()
    }

    /// The runs of the points `pts`: one compression run each, and a tensile run beside
    /// it with a tensile target.
    fn trial_runs(&mut self, pts: &[Point]) -> Result<Vec<runner::TrialRun>> {
        let base = &self.opts.pipeline.pipeline;
        let mut runs = Vec::new();
        for pt in pts {
            self.count += 1;
            let header = format!(
                "# itzdem calibrate {} {}: modulus x{:.4}, strength x{:.4}, kappa {:.4}{}\n",
                self.prefix,
                self.count,
                pt.modulus_factor,
                pt.strength_factor,
                pt.stiffness_ratio,
                pt.tensile_factor
                    .map_or(String::new(), |f| format!(", tensile x{f:.4}"))
            );
            let mats = apply(self.start_mats, pt);
            let dir = self
                .opts
                .out
                .join(format!("{}-{}", self.prefix, self.count));
            runs.push(runner::TrialRun {
                dir: dir.clone(),
                pipeline_toml: pipeline_text(self.recipe, base, mats.clone(), &header, true)?,
                specimen: Some(self.spec_file.to_path_buf()),
                measure: runner::Measure::Compression,
            });
            if let Some((recipe, spec)) = self.tensile {
                runs.push(runner::TrialRun {
                    dir: dir.with_file_name(format!("{}-{}-tensile", self.prefix, self.count)),
                    pipeline_toml: pipeline_text(recipe, base, mats, &header, true)?,
                    specimen: Some(spec.to_path_buf()),
                    measure: runner::Measure::Tensile,
                });
            }
        }
        Ok(runs)
    }

    /// Run `pts` and report each result, one `Result` per point.
    fn run_each(
        &mut self,
        pts: &[Point],
        progress: &mut dyn FnMut(&str),
    ) -> Vec<Result<(Response, f64)>> {
        let runs = match self.trial_runs(pts) {
            Ok(r) => r,
            Err(e) => return vec![Err(e)],
        };
        let first = self.count + 1 - pts.len();
        let per = self.plan.runs_per_trial;
        let mut results =
            runner::run_batch(&self.opts.exe, &runs, self.plan.jobs, self.plan.threads).into_iter();
        let mut v = Vec::new();
        for k in 0..pts.len() {
            let mut merged = results
                .next()
                .unwrap_or_else(|| Err(Error::Other("no result".into())));
            if per == 2 {
                let tensile = results
                    .next()
                    .unwrap_or_else(|| Err(Error::Other("no result".into())));
                merged = merged.and_then(|(mut r, s1)| {
                    let (t, s2) = tensile.map_err(|e| Error::Other(format!("tensile run: {e}")))?;
                    r.tensile_strength_mpa = t.tensile_strength_mpa;
                    Ok((r, s1 + s2))
                });
            }
            if let Ok((resp, secs)) = &merged {
                progress(&format!(
                    "{} {}: E {:.3} GPa, peak {:.3} MPa, nu {}{} ({:.1} s)",
                    self.prefix,
                    first + k,
                    resp.youngs_modulus_gpa,
                    resp.peak_stress_mpa,
                    resp.poisson_ratio
                        .map_or("-".into(), |nu| format!("{nu:.4}")),
                    resp.tensile_strength_mpa
                        .map_or(String::new(), |ft| format!(
                            ", tensile {ft:.3} MPa (peak/tensile {:.2})",
                            resp.peak_stress_mpa / ft
                        )),
                    secs
                ));
            }
            v.push(merged);
        }
        v
    }
}

/// What calibration.json holds, but the transfer run and the total time.
fn calibration_record(
    opts: &CalibrateOptions,
    recipe_lp: &LoadedPipeline,
    plan: &TrialPlan,
    sol: &Solution,
    start_mats: &Materials,
) -> Calibration {
    Calibration {
        pipeline: opts.pipeline.source.clone(),
        specimen_pipeline: recipe_lp.source.clone(),
        targets: opts.targets,
        tolerance: plan.cfg.tolerance,
        max_trials: plan.cfg.max_trials,
        converged: sol.converged,
        best_trial: sol.best + 1,
        stopped: sol.stopped.clone(),
        jobs: plan.jobs,
        threads_per_trial: plan.threads,
        total_seconds: 0.0,
        trials: sol
            .trials
            .iter()
            .enumerate()
            .map(|(k, t)| TrialRecord {
                trial: k + 1,
                kind: t.kind,
                parameters: parameters(start_mats, &t.point),
                youngs_modulus_gpa: t.response.youngs_modulus_gpa,
                poisson_ratio: t.response.poisson_ratio,
                peak_stress_mpa: t.response.peak_stress_mpa,
                tensile_strength_mpa: t.response.tensile_strength_mpa,
                seconds: t.seconds,
                relative_errors: solver::relative_errors(&t.response, &opts.targets),
            })
            .collect(),
        transfer: None,
        tensile_pipeline: opts.tensile_pipeline.as_ref().map(|lp| lp.source.clone()),
        front: Vec::new(),
        front_failures: Vec::new(),
        front_summary: None,
    }
}

/// OUT/calibrated.toml: the base pipeline with the best trial's materials `mats`.
fn write_calibrated(opts: &CalibrateOptions, sol: &Solution, mats: Materials) -> Result<()> {
    let base = &opts.pipeline.pipeline;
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
            .map_or(String::new(), |nu| format!(", nu {nu}"))
            + &opts.targets.tensile.map_or(String::new(), |t| format!(
                ", {:?} tensile strength {} MPa",
                t.kind, t.strength_mpa
            )),
        opts.pipeline.source
    );
    let text = pipeline_text(base, base, mats, &header, false)?;
    let path = opts.out.join("calibrated.toml");
    std::fs::write(&path, &text).map_err(|e| Error::io(&path, e))
}

/// Run the calibrated materials `mats` on the transfer pipeline `tlp` (its own specimen,
/// every core) and compare with the best trial.
fn transfer_run(
    opts: &CalibrateOptions,
    tlp: &LoadedPipeline,
    mats: Materials,
    best: &Trial,
    cores: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Transfer> {
    let run = runner::TrialRun {
        dir: opts.out.join("transfer"),
        pipeline_toml: pipeline_text(
            &tlp.pipeline,
            &opts.pipeline.pipeline,
            mats,
            "# itzdem calibrate transfer run\n",
            true,
        )?,
        specimen: None,
        measure: runner::Measure::Compression,
    };
    progress(&format!("transfer: running on {}", tlp.source));
    let (r, secs) = runner::run_one(&opts.exe, &run, cores)?;
    let tr = Transfer {
        pipeline: tlp.source.clone(),
        youngs_modulus_gpa: r.youngs_modulus_gpa,
        peak_stress_mpa: r.peak_stress_mpa,
        poisson_ratio: r.poisson_ratio,
        youngs_modulus_change: r.youngs_modulus_gpa / best.response.youngs_modulus_gpa - 1.0,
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
    Ok(tr)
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
            tensile_factor: None,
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
            tensile_factor: None,
        };
        let text = pipeline_text(&p, &p, apply(&p.materials, &pt), "# h\n", true).unwrap();
        let q = Pipeline::from_toml(&text, "t").unwrap();
        assert!((q.materials.mortar.bond_modulus_gpa - 13.0).abs() < 1e-12);
        assert!(!q.recording.viz);
        assert_eq!(q.seed, p.seed);
        assert_eq!(q.specimen, p.specimen);
    }
}
