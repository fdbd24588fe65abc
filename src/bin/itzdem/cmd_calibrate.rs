//! `itzdem calibrate [PIPELINE] --target-e GPA --target-peak MPA [--target-poisson NU]
//! [--splitting-mpa MPA | --tension-mpa MPA --tensile-pipeline FILE] --out DIR`: fit the
//! mortar moduli, bond strengths (and stiffness ratio) to targets with short trial runs;
//! writes DIR/calibrated.toml, calibration.json, convergence.png (and front.png).
use itzdem::calibrate::{
    self, CalibrateOptions, DEFAULT_FRONT_RATIOS, SolverConfig, Targets, TensileKind, TensileTarget,
};
use itzdem::config::LoadedPipeline;
use itzdem::{Error, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// Pipeline TOML whose materials are calibrated (default: the embedded small pipeline).
    pub pipeline: Option<PathBuf>,
    /// Target Young's modulus (GPa, the 2D secant value `analyze` reports).
    #[arg(long)]
    pub target_e: f64,
    /// Target peak stress (MPa).
    #[arg(long)]
    pub target_peak: f64,
    /// Target Poisson's ratio (also calibrates the stiffness ratio).
    #[arg(long)]
    pub target_poisson: Option<f64>,
    /// Target splitting tensile strength 2P/(pi D t) (MPa), measured on --tensile-pipeline (a
    /// Brazilian pipeline); fits the bond tensile strength apart from the cohesion.
    #[arg(long, conflicts_with = "tension_mpa", requires = "tensile_pipeline")]
    pub splitting_mpa: Option<f64>,
    /// Target direct tensile strength (MPa), measured on --tensile-pipeline (a direct
    /// tension pipeline); fits the bond tensile strength apart from the cohesion.
    #[arg(long, requires = "tensile_pipeline")]
    pub tension_mpa: Option<f64>,
    /// The pipeline of the tensile target's test (its specimen, experiment and seed; the
    /// calibrated materials replace its own), e.g. pipelines/brazilian-small.toml.
    #[arg(long)]
    pub tensile_pipeline: Option<PathBuf>,
    /// Bond tensile-strength-to-cohesion ratios of the front scan run when a tensile target
    /// is out of reach (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_FRONT_RATIOS)]
    pub front_ratios: Vec<f64>,
    /// Run the front scan even when the calibration converges.
    #[arg(long)]
    pub front: bool,
    /// Never run the front scan.
    #[arg(long, conflicts_with = "front")]
    pub no_front: bool,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// A smaller pipeline whose specimen (geometry, particles, loading, seed) the trials use.
    #[arg(long)]
    pub specimen_pipeline: Option<PathBuf>,
    /// Trial processes at a time; with more than the number of targets the first round runs
    /// the start point and one probe per knob in parallel.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Trial runs in all (probes included).
    #[arg(long, default_value_t = 8)]
    pub max_trials: usize,
    /// Converged when every relative error is at most this.
    #[arg(long, default_value_t = 0.03)]
    pub tolerance: f64,
    /// Override a value of every pipeline this command reads (the calibrated one, the
    /// specimen pipeline and the transfer pipeline), e.g. `--set
    /// experiment.platen_velocity_m_s=0.02` (repeatable, applied in order).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run the calibrated parameters once on this pipeline's specimen and report the change.
    #[arg(long)]
    pub transfer: Option<PathBuf>,
}

pub fn run(a: CalibrateArgs) -> Result<()> {
    if !(a.tolerance > 0.0 && a.tolerance < 1.0) {
        return Err(Error::Other(format!(
            "calibrate: --tolerance {} must be in (0, 1)",
            a.tolerance
        )));
    }
    if a.max_trials == 0 {
        return Err(Error::Other(
            "calibrate: --max-trials must be at least 1".into(),
        ));
    }
    let tensile = match (a.splitting_mpa, a.tension_mpa) {
        (Some(v), _) => Some(TensileTarget {
            kind: TensileKind::Splitting,
            strength_mpa: v,
        }),
        (None, Some(v)) => Some(TensileTarget {
            kind: TensileKind::Direct,
            strength_mpa: v,
        }),
        (None, None) => None,
    };
    let targets = Targets {
        youngs_modulus_gpa: a.target_e,
        peak_stress_mpa: a.target_peak,
        poisson_ratio: a.target_poisson,
        tensile,
    };
    let tensile_pipeline = a
        .tensile_pipeline
        .as_deref()
        .map(|p| LoadedPipeline::load(Some(p))?.with_overrides(&a.set))
        .transpose()?;
    calibrate::check_settings(&targets, tensile_pipeline.as_ref(), &a.front_ratios)?;
    let pipeline = LoadedPipeline::load(a.pipeline.as_deref())?.with_overrides(&a.set)?;
    let specimen_pipeline = a
        .specimen_pipeline
        .as_deref()
        .map(|p| LoadedPipeline::load(Some(p))?.with_overrides(&a.set))
        .transpose()?;
    let transfer = a
        .transfer
        .as_deref()
        .map(|p| LoadedPipeline::load(Some(p))?.with_overrides(&a.set))
        .transpose()?;
    crate::cmd_run::prepare_out_dir(&a.out)?;
    let exe = std::env::current_exe()
        .map_err(|e| Error::Other(format!("calibrate: cannot find the itzdem executable: {e}")))?;
    let opts = CalibrateOptions {
        pipeline,
        specimen_pipeline,
        targets,
        solver: SolverConfig {
            tolerance: a.tolerance,
            max_trials: a.max_trials,
            ..SolverConfig::default()
        },
        jobs: a.jobs,
        cores: None,
        exe,
        out: a.out.clone(),
        transfer,
        tensile_pipeline,
        front_ratios: if a.no_front {
            Vec::new()
        } else {
            a.front_ratios
        },
        force_front: a.front,
    };
    let cal = calibrate::calibrate(&opts, &mut |s| eprintln!("{s}"))?;
    println!(
        "calibration: {} after {} trials in {:.1} s (best: trial {})",
        if cal.converged {
            "converged"
        } else {
            "not converged"
        },
        cal.trials.len(),
        cal.total_seconds,
        cal.best_trial
    );
    println!(
        "calibrated pipeline: {}",
        a.out.join("calibrated.toml").display()
    );
    println!("record: {}", a.out.join("calibration.json").display());
    if let Some(f) = &cal.front_summary {
        println!("{f}");
    }
    match cal.stopped {
        Some(why) => Err(Error::Other(why)),
        None if !cal.converged => Err(Error::Other("calibrate: not converged".into())),
        None => Ok(()),
    }
}
