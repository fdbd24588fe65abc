//! Stage 5: a recorded run -> the paper's Section 4 results (report.json, report.md, figures).
//!
//! Input is in-memory protobuf messages ([`RunData`]) plus a [`FrameSource`] that loads one
//! particle frame at a time, so memory stays at a few frames whatever the log size. The log
//! reader (record) fills both; nothing here reads files except `write_outputs` writing them.
//!
//! Pipeline: [`curve`] (peak, secant E and nu, stage bounds, states A-E) -> [`cracks`] (counts
//! by stage, class, mode, zone, orientation; clustering) -> [`patterns`] (displacement patterns
//! at each state) -> [`report`] (JSON, Markdown) and [`figures`] (PNG).
//!
//! Inputs may come from foreign logs: array lengths are checked against the specimen, bad
//! values are dropped with a warning in the report, and nothing indexes unchecked.

pub mod brazilian;
pub mod config;
pub mod cracks;
pub mod curve;
pub mod energy;
pub mod failure;
pub mod figures;
pub mod grid;
mod log;
pub mod patterns;
pub mod report;
pub mod thresholds;
pub mod vtk;

pub use config::{AnalysisConfig, DisplacementWindow};
pub use log::{analyze_log, analyze_logs, config_from_pipeline_text};
pub use report::write_outputs;

use crate::error::{Error, Result};
use crate::proto;
use cracks::{CrackCounts, Extent, Orientation, ZoneCounts};
use patterns::{Measurement, PatternSummary};
use serde::{Deserialize, Serialize};

/// Loads particle frames on demand.
pub trait FrameSource {
    /// Steps of every recorded particle frame (any order; duplicates are ignored).
    fn frame_steps(&self) -> Vec<u64>;
    /// The frame recorded at `step` (one of `frame_steps`).
    fn load(&mut self, step: u64) -> Result<proto::ParticleFrame>;
}

/// A frame source with no frames (patterns are then skipped with a warning).
pub struct NoFrames;

impl FrameSource for NoFrames {
    fn frame_steps(&self) -> Vec<u64> {
        Vec::new()
    }
    fn load(&mut self, step: u64) -> Result<proto::ParticleFrame> {
        Err(Error::Other(format!(
            "analysis: no particle frame at step {step}"
        )))
    }
}

/// Frames held in memory (tests, small logs).
pub struct MemoryFrames(pub Vec<proto::ParticleFrame>);

impl FrameSource for MemoryFrames {
    fn frame_steps(&self) -> Vec<u64> {
        self.0.iter().map(|f| f.step).collect()
    }
    fn load(&mut self, step: u64) -> Result<proto::ParticleFrame> {
        self.0
            .iter()
            .find(|f| f.step == step)
            .cloned()
            .ok_or_else(|| Error::Other(format!("analysis: no particle frame at step {step}")))
    }
}

/// Everything of a run except the particle frames.
pub struct RunData<'a> {
    pub specimen: &'a proto::Specimen,
    /// /stress samples, any order.
    pub stress: &'a [proto::StressSample],
    /// /cracks, any order.
    pub cracks: &'a [proto::Crack],
    pub run: Option<&'a proto::RunInfo>,
    /// Set by the reader when the log is incomplete (e.g. no summary, cut-off chunk).
    pub truncated: Option<String>,
}

/// Version of the report.json layout this build writes (bump on an incompatible change).
/// 1: the key was `report_version` and the run's approximations were `run.levers`;
/// 2: `schema_version`, `run.approximations`. Older reports still deserialize (aliases);
/// a newer one is refused by [`report::read_report`].
pub const REPORT_SCHEMA_VERSION: u32 = 2;

/// Stage names in order.
pub const STAGE_NAMES: [&str; 5] = ["I", "II", "III", "IV", "V"];
/// State labels in order.
pub const STATE_LABELS: [&str; 5] = ["A", "B", "C", "D", "E"];

/// One loading stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageReport {
    pub name: String,
    /// What bounds it, e.g. "0.50 -> 0.80 of peak, pre-peak".
    pub definition: String,
    /// The curve reaches the stage's start.
    pub reached: bool,
    /// The curve reaches the stage's end (stage V: the end of the record).
    pub complete: bool,
    pub start_strain: Option<f64>,
    /// End of the stage, or the last sample for a stage the record leaves open.
    pub end_strain: Option<f64>,
    pub end_stress_mpa: Option<f64>,
    pub end_step: Option<f64>,
    /// Cumulative cracks up to the stage's end.
    pub cracks: CrackCounts,
    /// Cracks formed during the stage.
    pub new_cracks: CrackCounts,
    /// Where the new cracks are.
    pub new_by_zone: ZoneCounts,
    /// Orientation of the new cracks relative to the loading axis.
    pub new_orientation: Orientation,
}

/// A representative site drawn in patterns_*.png.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Representative {
    /// 1-based number shown on the figure.
    pub number: u32,
    /// Cracks in the cluster.
    pub cluster_size: u32,
    /// Cluster cracks within half a window of the site.
    pub local_cracks: u32,
    pub measurement: Measurement,
}

/// One state A-E.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateReport {
    pub label: String,
    pub definition: String,
    pub reached: bool,
    /// Interpolated point on the stress curve.
    pub strain: Option<f64>,
    pub stress_mpa: Option<f64>,
    pub step: Option<f64>,
    /// The nearest recorded particle frame, where patterns are measured.
    pub frame_step: Option<u64>,
    pub frame_strain: Option<f64>,
    /// Window start frame (`None` = start of loading).
    pub window_start_step: Option<u64>,
    /// Cracks formed up to the frame.
    pub cracks: u64,
    /// Clusters (macro-cracks and isolated cracks) at the frame.
    pub clusters: u64,
    /// Measured sites: each cluster cut into windows of the segment length.
    pub segments: u64,
    pub largest_cluster: u64,
    /// Pattern counts per cluster segment (raw angles, as in the paper).
    pub patterns: patterns::PatternCounts,
    /// Pattern counts per cluster segment after subtracting the affine field.
    pub patterns_affine: patterns::PatternCounts,
    /// Mean raw divergence angle over classified segments (deg).
    pub mean_angle_deg: Option<f64>,
    pub mean_angle_affine_deg: Option<f64>,
    pub mean_mode_angle_deg: Option<f64>,
    /// The same measured at every single crack (`None` if disabled or not measured).
    pub per_crack: Option<PatternSummary>,
    /// Raw angles of classified segments (deg), for the histogram.
    pub angles_deg: Vec<f64>,
    pub representative: Vec<Representative>,
}

/// RunInfo, if present.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub steps: u64,
    pub wall_seconds: f64,
    pub threads: u32,
    /// Approximations that were on, `name=value` (key `levers` in schema version 1).
    #[serde(alias = "levers")]
    pub approximations: Vec<String>,
    pub end_reason: String,
    pub timestep: f64,
    pub version: String,
    /// MPI ranks of the run (1: one process); `None` (no key) where the log predates the field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ranks: Option<u32>,
    /// The build of the contact loop that ran; `None` (no key) where the log predates it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernel: Option<String>,
}

/// Specimen facts the analysis used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpecimenSummary {
    pub particles: u64,
    pub bonds: u64,
    pub aggregates: u64,
    pub extent: Extent,
    /// Mean particle diameter D (m); lengths in the config are multiples of it.
    pub mean_diameter_m: Option<f64>,
}

/// The analysis result; `report.json` is this, serialised (schemas/report.schema.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// [`REPORT_SCHEMA_VERSION`] when written; a report of schema version 1 has
    /// `report_version: 1` instead, read as 1 (absent: 1 too).
    #[serde(alias = "report_version", default = "report::schema_version_1")]
    pub schema_version: u32,
    /// `null`, or why the record is incomplete (reader message and/or curve cut short).
    pub truncated: Option<String>,
    /// The maximum is confirmed by a later drop; if false, peak_* are the largest recorded.
    pub peak_reached: bool,
    pub peak_stress_mpa: f64,
    pub peak_strain: f64,
    pub peak_step: f64,
    /// Secant modulus between the two configured fractions of peak (2D value, GPa).
    pub youngs_modulus_gpa: Option<f64>,
    /// Lateral over axial strain over the same range (2D value).
    pub poisson_ratio: Option<f64>,
    /// Strains bounding the secant.
    pub modulus_strain_range: Option<[f64; 2]>,
    pub final_strain: f64,
    pub final_stress_mpa: f64,
    pub stress_samples: u64,
    pub particle_frames: u64,
    /// Every crack in the log.
    pub cracks: CrackCounts,
    pub stages: Vec<StageReport>,
    pub states: Vec<StateReport>,
    pub run: Option<RunSummary>,
    pub specimen: SpecimenSummary,
    pub config: AnalysisConfig,
    /// Things skipped or dropped, one line each.
    pub warnings: Vec<String>,
    /// The experiment, for kinds other than uniaxial compression (absent: uniaxial):
    /// "brazilian", "direct_tension" or "biaxial"; its curve is then that kind's stress (see
    /// [`brazilian`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// That kind's strength (absent for uniaxial compression, whose strength is
    /// `peak_stress_mpa`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strength: Option<brazilian::Strength>,
    /// Volumetric strain and the crack thresholds sigma_ci, sigma_cd (absent in older reports).
    #[serde(default)]
    pub thresholds: Option<thresholds::Thresholds>,
    /// Failure-index distributions by class at the `/bonds` frames before the peak (`null`
    /// without frames there, or when analysed without the log).
    #[serde(default)]
    pub failure_index: Option<failure::FailureIndexReport>,
    /// The energy balance of a run recorded with `[recording] energy` (`null` otherwise).
    #[serde(default)]
    pub energy: Option<energy::EnergyBalance>,
}

fn extent_of(s: &proto::Specimen) -> Extent {
    let n = s.x.len().min(s.y.len());
    let (mut e, mut any) = (
        Extent {
            x0: f64::MAX,
            y0: f64::MAX,
            x1: f64::MIN,
            y1: f64::MIN,
        },
        false,
    );
    for i in 0..n {
        let r = s
            .radius
            .get(i)
            .copied()
            .filter(|r| r.is_finite())
            .unwrap_or(0.0);
        let (x, y) = (s.x[i], s.y[i]);
        if x.is_finite() && y.is_finite() {
            any = true;
            e.x0 = e.x0.min(x - r);
            e.y0 = e.y0.min(y - r);
            e.x1 = e.x1.max(x + r);
            e.y1 = e.y1.max(y + r);
        }
    }
    if any && e.width() > 0.0 && e.height() > 0.0 {
        return e;
    }
    let w = if s.width.is_finite() && s.width > 0.0 {
        s.width
    } else {
        1.0
    };
    let h = if s.height.is_finite() && s.height > 0.0 {
        s.height
    } else {
        1.0
    };
    Extent {
        x0: 0.0,
        y0: 0.0,
        x1: w,
        y1: h,
    }
}

/// Reference position of a crack: midpoint of its two parent particles' initial positions (as
/// `ck.fis` re-centres cracks on the ball mid-point), falling back to the recorded contact point.
fn crack_position(c: &proto::Crack, x: &[f64], y: &[f64]) -> [f64; 2] {
    let (i, j) = (c.particle_i as usize, c.particle_j as usize);
    if let (Some(xi), Some(yi), Some(xj), Some(yj)) = (x.get(i), y.get(i), x.get(j), y.get(j)) {
        let p = [0.5 * (xi + xj), 0.5 * (yi + yj)];
        if p[0].is_finite() && p[1].is_finite() {
            return p;
        }
    }
    [c.x, c.y]
}

fn nearest_frame(frames: &[u64], step: f64) -> Option<usize> {
    (0..frames.len()).min_by(|&a, &b| {
        let da = (frames[a] as f64 - step).abs();
        let db = (frames[b] as f64 - step).abs();
        da.total_cmp(&db)
    })
}

/// Load a frame and check its arrays against the particle count.
fn load_checked(frames: &mut dyn FrameSource, step: u64, n: usize) -> Result<proto::ParticleFrame> {
    let f = frames.load(step)?;
    if f.ux.len() != n || f.uy.len() != n {
        return Err(Error::Other(format!(
            "analysis: particle frame at step {step} has {}/{} displacements for {n} particles",
            f.ux.len(),
            f.uy.len()
        )));
    }
    Ok(f)
}

/// Analyse a run. Fails only when there is no usable stress curve; every other defect of the
/// input becomes a warning in the report.
pub fn analyze(
    data: &RunData,
    frames: &mut dyn FrameSource,
    cfg: &AnalysisConfig,
) -> Result<Report> {
    cfg.validate("analysis config")?;
    // Warnings in the order the parts run: curve, specimen, cracks, frames, states, run.
    let mut warnings = Vec::new();
    let kind = brazilian::kind_of(data.specimen);
    let samples = brazilian::test_samples(data.specimen, data.stress);
    let curve = checked_curve(&samples, cfg, &mut warnings)?;
    let truncated = truncation_notes(data, &curve);
    let facts = SpecimenFacts::check(data.specimen, &mut warnings);
    let cracks = sorted_cracks(data.cracks, &mut warnings);
    let b = curve::bounds(&curve, cfg);
    let stages = stage_reports(&curve, &b, &cracks, &facts.extent, cfg);
    let frame_list = frame_steps(frames, &mut warnings);
    let inputs = StateInputs {
        data,
        frame_list: &frame_list,
        curve: &curve,
        cracks: &cracks,
        cfg,
    };
    let states = state_reports(&inputs, &b, &facts, frames, &mut warnings);
    warnings.extend(approximation_warning(data.run));

    let peak = curve.peak_point();
    let last = curve.last();
    let elastic = curve::elastic(&curve, cfg);
    let thresholds = thresholds::thresholds(&curve, &cracks, cfg);
    let sp = data.specimen;
    let strength = match kind {
        Some("brazilian") => Some(brazilian::Strength::Brazilian(brazilian::strength(
            sp,
            peak.stress_mpa,
            peak.step,
            &cracks,
            |c| crack_position(c, &sp.x, &sp.y),
        ))),
        Some("biaxial") => Some(brazilian::Strength::Biaxial(brazilian::biaxial_strength(
            sp,
            &curve,
            data.stress,
        ))),
        Some(_) => Some(brazilian::Strength::Tension(brazilian::tension_strength(
            &curve,
            brazilian::free_length(sp),
            elastic.map(|e| e.youngs_modulus_gpa),
        ))),
        None => None,
    };
    Ok(Report {
        schema_version: REPORT_SCHEMA_VERSION,
        truncated: (!truncated.is_empty()).then(|| truncated.join("; ")),
        peak_reached: curve.peak_reached,
        peak_stress_mpa: peak.stress_mpa,
        peak_strain: peak.strain,
        peak_step: peak.step,
        youngs_modulus_gpa: elastic.map(|e| e.youngs_modulus_gpa),
        poisson_ratio: elastic.map(|e| e.poisson_ratio),
        modulus_strain_range: elastic.map(|e| [e.lo.strain, e.hi.strain]),
        final_strain: last.strain,
        final_stress_mpa: last.stress_mpa,
        stress_samples: curve.pts.len() as u64,
        particle_frames: frame_list.len() as u64,
        cracks: CrackCounts::of(cracks.iter().copied()),
        stages,
        states,
        run: data.run.map(RunSummary::of),
        specimen: SpecimenSummary {
            particles: sp.x.len() as u64,
            bonds: sp.bond_i.len() as u64,
            aggregates: sp.aggregates.len() as u64,
            extent: facts.extent,
            mean_diameter_m: facts.mean_d,
        },
        config: cfg.clone(),
        warnings,
        kind: kind.map(str::to_string),
        strength,
        thresholds: Some(thresholds),
        failure_index: None,
        energy: energy::balance(data.stress, peak.step),
    })
}

/// The stress curve without its non-finite samples (a warning counts them); an error when
/// nothing usable is left.
fn checked_curve(
    stress: &[proto::StressSample],
    cfg: &AnalysisConfig,
    warnings: &mut Vec<String>,
) -> Result<curve::Curve> {
    let curve = curve::Curve::new(stress, cfg.stages.peak_confirm_drop).ok_or_else(|| {
        Error::Other("analysis: the log has no stress samples with finite strain and stress".into())
    })?;
    if curve.dropped > 0 {
        warnings.push(format!(
            "{} stress samples with non-finite values dropped",
            curve.dropped
        ));
    }
    Ok(curve)
}

/// Why the record is incomplete: the reader's note, and a curve that ends before its peak.
fn truncation_notes(data: &RunData, curve: &curve::Curve) -> Vec<String> {
    let mut truncated: Vec<String> = data.truncated.iter().cloned().collect();
    if !curve.peak_reached {
        let (peak, last) = (curve.peak_point(), curve.last());
        truncated.push(format!(
            "stress curve ends before a confirmed peak (largest {:.3} MPa at strain {:.3e}, last {:.3} MPa): \
             stage bounds are taken against the largest recorded stress, stages III-V and states A-E are not located",
            peak.stress_mpa, peak.strain, last.stress_mpa
        ));
    }
    truncated
}

/// What the analysis takes from the specimen, after checking it.
struct SpecimenFacts {
    /// The particle arrays agree and are not empty (else no displacement patterns).
    particles_ok: bool,
    extent: Extent,
    /// Mean particle diameter D (m).
    mean_d: Option<f64>,
    /// D when it is small against the specimen, the scale of the pattern windows (else no
    /// displacement patterns).
    pattern_d: Option<f64>,
}

impl SpecimenFacts {
    fn check(sp: &proto::Specimen, warnings: &mut Vec<String>) -> SpecimenFacts {
        let n = sp.x.len();
        let particles_ok = sp.y.len() == n && sp.radius.len() == n && n > 0;
        if !particles_ok {
            warnings.push(format!(
                "specimen particle arrays disagree or are empty (x {}, y {}, radius {}): displacement patterns skipped",
                sp.x.len(),
                sp.y.len(),
                sp.radius.len()
            ));
        }
        let extent = extent_of(sp);
        let mean_d = {
            let (s, k) = sp
                .radius
                .iter()
                .filter(|r| r.is_finite() && **r > 0.0)
                .fold((0.0, 0u64), |(s, k), r| (s + r, k + 1));
            (k > 0).then(|| 2.0 * s / k as f64)
        };
        // Windows and clustering scale with D; a D comparable to the specimen (a foreign or
        // broken log) would make every neighbour query visit everything, so patterns are
        // skipped then.
        let pattern_d = mean_d.filter(|d| *d <= 0.05 * extent.width().min(extent.height()));
        if mean_d.is_some() && pattern_d.is_none() {
            warnings.push(format!(
                "mean particle diameter {:.3e} m exceeds 5 % of the specimen size: displacement patterns skipped",
                mean_d.unwrap_or(0.0)
            ));
        }
        SpecimenFacts {
            particles_ok,
            extent,
            mean_d,
            pattern_d,
        }
    }
}

/// Cracks sorted by step (stable: log order within a step); warnings count those whose class
/// or mode is unknown (they count in the totals only).
fn sorted_cracks<'a>(
    cracks: &'a [proto::Crack],
    warnings: &mut Vec<String>,
) -> Vec<&'a proto::Crack> {
    let mut cracks: Vec<&proto::Crack> = cracks.iter().collect();
    cracks.sort_by_key(|c| c.step);
    let bad_class = cracks.iter().filter(|c| c.contact_class > 6).count();
    if bad_class > 0 {
        warnings.push(format!(
            "{bad_class} cracks with contact class > 6 counted in totals only"
        ));
    }
    let bad_mode = cracks
        .iter()
        .filter(|c| {
            !matches!(
                proto::CrackMode::try_from(c.mode),
                Ok(proto::CrackMode::Tensile | proto::CrackMode::Shear)
            )
        })
        .count();
    if bad_mode > 0 {
        warnings.push(format!(
            "{bad_mode} cracks with unspecified mode counted in totals only"
        ));
    }
    cracks
}

/// Steps of the recorded particle frames, sorted, without duplicates.
fn frame_steps(frames: &dyn FrameSource, warnings: &mut Vec<String>) -> Vec<u64> {
    let mut frame_list = frames.frame_steps();
    frame_list.sort_unstable();
    frame_list.dedup();
    if frame_list.is_empty() {
        warnings.push("no particle frames: displacement patterns skipped".into());
    }
    frame_list
}

/// What the measurement of every state reads.
struct StateInputs<'a> {
    data: &'a RunData<'a>,
    /// Sorted steps of the particle frames.
    frame_list: &'a [u64],
    curve: &'a curve::Curve,
    /// Sorted by step.
    cracks: &'a [&'a proto::Crack],
    cfg: &'a AnalysisConfig,
}

/// States A-E in order: each located on the curve and at its nearest frame, with the
/// displacement patterns measured there (a failed measurement is a warning).
fn state_reports(
    inputs: &StateInputs,
    b: &curve::Bounds,
    facts: &SpecimenFacts,
    frames: &mut dyn FrameSource,
    warnings: &mut Vec<String>,
) -> Vec<StateReport> {
    let (curve, cracks, frame_list) = (inputs.curve, inputs.cracks, inputs.frame_list);
    let mut states = Vec::new();
    // The previous state's frame, the start of a `SincePreviousState` window.
    let mut prev_frame: Option<(u64, proto::ParticleFrame)> = None;
    for (k, label) in STATE_LABELS.iter().enumerate() {
        let mut st = StateReport::unreached(label, state_definition(k, inputs.cfg));
        if let Some(p) = b.states[k] {
            st.reached = true;
            st.strain = Some(p.strain);
            st.stress_mpa = Some(p.stress_mpa);
            st.step = Some(p.step);
            st.cracks = cracks.iter().filter(|c| (c.step as f64) <= p.step).count() as u64;
            if let Some(fi) = nearest_frame(frame_list, p.step) {
                let fstep = frame_list[fi];
                st.frame_step = Some(fstep);
                // Replaced by the frame's own strain once it is loaded.
                st.frame_strain = Some(curve.strain_at_step(fstep as f64));
                st.cracks = cracks.iter().filter(|c| c.step <= fstep).count() as u64;
                if facts.particles_ok
                    && let Some(d) = facts.pattern_d
                    && let Err(e) = state_patterns(inputs, frames, fi, &mut prev_frame, d, &mut st)
                {
                    warnings.push(format!("state {label}: patterns skipped: {e}"));
                }
            }
        }
        states.push(st);
    }
    states
}

impl StateReport {
    /// A state not (yet) located: nothing measured.
    fn unreached(label: &str, definition: String) -> StateReport {
        StateReport {
            label: label.to_string(),
            definition,
            reached: false,
            strain: None,
            stress_mpa: None,
            step: None,
            frame_step: None,
            frame_strain: None,
            window_start_step: None,
            cracks: 0,
            clusters: 0,
            segments: 0,
            largest_cluster: 0,
            patterns: Default::default(),
            patterns_affine: Default::default(),
            mean_angle_deg: None,
            mean_angle_affine_deg: None,
            mean_mode_angle_deg: None,
            per_crack: None,
            angles_deg: Vec::new(),
            representative: Vec::new(),
        }
    }
}

/// The warning a run with rigid aggregates gets: their inner bonds were never computed, so
/// its aggregate crack counts mean something else.
fn approximation_warning(run: Option<&proto::RunInfo>) -> Option<String> {
    let r = run?;
    if !r.approximations.iter().any(|l| l == "rigid_aggregates") {
        return None;
    }
    // `aggregate_shell_layers=` is only in logs of older versions (since removed).
    let shell = r
        .approximations
        .iter()
        .any(|l| l.starts_with("aggregate_shell_layers="));
    Some(if shell {
        "rigid aggregate cores (rigid_aggregates with aggregate_shell_layers): bonds \
         inside each core were not computed, so aggregate cracks can occur only in the \
         shell"
            .into()
    } else {
        "rigid aggregates (solver.rigid_aggregates): bonds inside aggregates were not \
         computed, so aggregate cracks cannot occur in this run"
            .into()
    })
}

impl RunSummary {
    fn of(r: &proto::RunInfo) -> RunSummary {
        RunSummary {
            steps: r.steps,
            wall_seconds: r.wall_seconds,
            threads: r.threads,
            approximations: r.approximations.clone(),
            end_reason: r.end_reason.clone(),
            timestep: r.timestep,
            version: r.version.clone(),
            ranks: r.ranks,
            kernel: r.kernel.clone(),
        }
    }
}

fn state_definition(k: usize, cfg: &AnalysisConfig) -> String {
    match k {
        0 => format!("{:.2} of peak, pre-peak", cfg.states.pre_peak),
        1 => "peak".into(),
        _ => format!("{:.2} of peak, post-peak", cfg.states.post_peak[k - 2]),
    }
}

fn stage_reports(
    curve: &curve::Curve,
    b: &curve::Bounds,
    cracks: &[&proto::Crack],
    extent: &Extent,
    cfg: &AnalysisConfig,
) -> Vec<StageReport> {
    let s = &cfg.stages;
    let defs = [
        format!("0 -> {:.2} of peak, pre-peak", s.stage1_end),
        format!(
            "{:.2} -> {:.2} of peak, pre-peak",
            s.stage1_end, s.stage2_end
        ),
        format!("{:.2} of peak -> peak", s.stage2_end),
        format!("peak -> {:.2} of peak, post-peak", s.post_peak_end),
        format!("{:.2} of peak post-peak -> end of record", s.post_peak_end),
    ];
    let last = curve.last();
    let first = curve.pts[0];
    // Effective end step of each started stage: its end, or the last sample if left open.
    let last_started = (0..5).rev().find(|&k| b.stage_started[k]).unwrap_or(0);
    let mut out = Vec::new();
    let mut prev_end: Option<curve::Point> = None;
    for k in 0..5 {
        let reached = b.stage_started[k];
        let complete = b.stage_end[k].is_some();
        let end = b.stage_end[k].or(if reached && k == last_started {
            Some(last)
        } else {
            None
        });
        let start = if k == 0 { Some(first) } else { prev_end };
        let lo = if k == 0 {
            f64::NEG_INFINITY
        } else {
            prev_end.map_or(f64::INFINITY, |p| p.step)
        };
        // The open last stage collects every later crack too.
        let hi = if k == last_started {
            f64::INFINITY
        } else {
            end.map_or(f64::NEG_INFINITY, |p| p.step)
        };
        let in_stage: Vec<&proto::Crack> = if reached {
            cracks
                .iter()
                .copied()
                .filter(|c| (c.step as f64) > lo && (c.step as f64) <= hi)
                .collect()
        } else {
            Vec::new()
        };
        let cum_hi = if reached { hi } else { f64::NEG_INFINITY };
        let cumulative =
            CrackCounts::of(cracks.iter().copied().filter(|c| (c.step as f64) <= cum_hi));
        let mut zones = ZoneCounts::default();
        for c in &in_stage {
            zones.add(cracks::zone(
                extent,
                c.x,
                c.y,
                cfg.zones.platen_band_fraction,
                cfg.zones.centre_fraction,
            ));
        }
        out.push(StageReport {
            name: STAGE_NAMES[k].into(),
            definition: defs[k].clone(),
            reached,
            complete: complete || (reached && k == 4),
            start_strain: if reached {
                start.map(|p| p.strain)
            } else {
                None
            },
            end_strain: end.map(|p| p.strain),
            end_stress_mpa: end.map(|p| p.stress_mpa),
            end_step: end.map(|p| p.step),
            cracks: cumulative,
            new_cracks: CrackCounts::of(in_stage.iter().copied()),
            new_by_zone: zones,
            new_orientation: cracks::orientation(in_stage.iter().copied()),
        });
        prev_end = end;
    }
    out
}

/// Measure the displacement patterns of one state (at frame `frame_list[fi]`, particle
/// diameter `d`) into `st`. `prev_frame` is the previous state's frame; it becomes this one's.
fn state_patterns(
    inputs: &StateInputs,
    frames: &mut dyn FrameSource,
    fi: usize,
    prev_frame: &mut Option<(u64, proto::ParticleFrame)>,
    d: f64,
    st: &mut StateReport,
) -> Result<()> {
    let cfg = inputs.cfg;
    let fstep = inputs.frame_list[fi];
    let (frame, field) = window_field(inputs, frames, fi, prev_frame, d, st)?;
    let params = patterns::Params::new(&cfg.patterns, d);
    let sites = StateSites::at(inputs, fstep, d, params.half_length);
    let ms = patterns::measure_all(&field, &sites.sites, &params);
    let sum = patterns::summarize(&ms);
    st.clusters = sites.members.len() as u64;
    st.segments = sites.sites.len() as u64;
    st.largest_cluster = sites.members.iter().map(|m| m.len()).max().unwrap_or(0) as u64;
    st.patterns = sum.patterns;
    st.patterns_affine = sum.patterns_affine;
    st.mean_angle_deg = sum.mean_angle_deg;
    st.mean_angle_affine_deg = sum.mean_angle_affine_deg;
    st.mean_mode_angle_deg = sum.mean_mode_angle_deg;
    st.angles_deg = ms
        .iter()
        .flatten()
        .filter(|m| m.pattern.is_some())
        .filter_map(|m| m.theta_deg)
        .collect();
    st.representative = sites.representatives(
        &ms,
        params.half_length,
        cfg.patterns.representative_per_state as usize,
    );
    if cfg.patterns.per_crack {
        let per_crack: Vec<patterns::Site> = (0..sites.xs.len())
            .map(|i| patterns::Site {
                centre: [sites.xs[i], sites.ys[i]],
                tangent: sites.tang[i],
            })
            .collect();
        st.per_crack = Some(patterns::summarize(&patterns::measure_all(
            &field, &per_crack, &params,
        )));
    }
    *prev_frame = Some((fstep, frame));
    Ok(())
}

/// The state's frame and the displacement field over its window (start per
/// `cfg.patterns.window`), with the window start and the frame's strain noted in `st`.
fn window_field<'a>(
    inputs: &StateInputs<'a>,
    frames: &mut dyn FrameSource,
    fi: usize,
    prev_frame: &mut Option<(u64, proto::ParticleFrame)>,
    d: f64,
    st: &mut StateReport,
) -> Result<(proto::ParticleFrame, patterns::Field<'a>)> {
    let sp = inputs.data.specimen;
    let (curve, frame_list) = (inputs.curve, inputs.frame_list);
    let n = sp.x.len();
    let fstep = frame_list[fi];
    let frame = load_checked(frames, fstep, n)?;
    if frame.axial_strain.is_finite() {
        st.frame_strain = Some(frame.axial_strain);
    }
    // Window start.
    let start_step: Option<u64> = match inputs.cfg.patterns.window {
        DisplacementWindow::SinceStart => None,
        DisplacementWindow::SincePreviousState => prev_frame.as_ref().map(|p| p.0),
        DisplacementWindow::LastFrames(k) => fi.checked_sub(k as usize).map(|j| frame_list[j]),
    };
    let start_frame = match start_step {
        None => None,
        Some(s) if prev_frame.as_ref().is_some_and(|p| p.0 == s) => prev_frame.take().map(|p| p.1),
        Some(s) => Some(load_checked(frames, s, n)?),
    };
    st.window_start_step = start_step;
    // Strain increments over the window (lateral from the stress samples, axial from frames).
    let (eps_a0, lat0) = match (&start_frame, start_step) {
        (Some(f), Some(s)) => (f.axial_strain, curve.lateral_at_step(s as f64)),
        _ => (0.0, 0.0),
    };
    let eps_l = curve.lateral_at_step(fstep as f64) - lat0;
    let eps_a = frame.axial_strain - eps_a0;
    let field = patterns::Field::new(
        &sp.x,
        &sp.y,
        (&frame.ux, &frame.uy),
        start_frame
            .as_ref()
            .map(|f| (f.ux.as_slice(), f.uy.as_slice())),
        (eps_l, eps_a),
        2.0 * d,
    );
    Ok((frame, field))
}

/// The cracks formed by a state's frame, clustered, and the measuring sites cut from the
/// clusters.
struct StateSites {
    /// Reference positions and crack-line angles of the cracks formed by the frame.
    xs: Vec<f64>,
    ys: Vec<f64>,
    tang: Vec<f64>,
    /// Crack indices of each cluster.
    members: Vec<Vec<usize>>,
    /// Each cluster cut into segments of the window length; each segment is one site.
    sites: Vec<patterns::Site>,
    /// Cluster of each site.
    site_cluster: Vec<usize>,
    /// Cluster cracks near each site.
    site_local: Vec<u32>,
}

impl StateSites {
    fn at(inputs: &StateInputs, fstep: u64, d: f64, half_length: f64) -> StateSites {
        let (sp, cfg) = (inputs.data.specimen, inputs.cfg);
        // Cracks formed by the frame, at their reference positions.
        let at: Vec<&proto::Crack> = inputs
            .cracks
            .iter()
            .copied()
            .filter(|c| c.step <= fstep)
            .collect();
        let pos: Vec<[f64; 2]> = at.iter().map(|c| crack_position(c, &sp.x, &sp.y)).collect();
        let xs: Vec<f64> = pos.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = pos.iter().map(|p| p[1]).collect();
        let tang: Vec<f64> = at
            .iter()
            .map(|c| cracks::tangent_angle(c.normal_angle))
            .collect();
        let labels = cracks::cluster(
            &xs,
            &ys,
            &tang,
            cfg.clustering.distance_diameters * d,
            cfg.clustering.angle_deg.to_radians(),
        );
        let n_clusters = labels.iter().map(|l| *l as usize + 1).max().unwrap_or(0);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_clusters];
        for (i, l) in labels.iter().enumerate() {
            members[*l as usize].push(i);
        }
        let mut sites: Vec<patterns::Site> = Vec::new();
        let mut site_cluster: Vec<usize> = Vec::new();
        let mut site_local: Vec<u32> = Vec::new();
        for (c, m) in members.iter().enumerate() {
            for (site, local) in cluster_sites(m, &xs, &ys, &tang, half_length) {
                sites.push(site);
                site_cluster.push(c);
                site_local.push(local);
            }
        }
        StateSites {
            xs,
            ys,
            tang,
            members,
            sites,
            site_cluster,
            site_local,
        }
    }

    /// Up to `max` classified sites (measurements `ms`) with the most cracks nearby, spread
    /// out by at least four window lengths so one macro-crack does not take every slot.
    fn representatives(
        &self,
        ms: &[Option<Measurement>],
        half_length: f64,
        max: usize,
    ) -> Vec<Representative> {
        let (members, site_cluster, site_local) =
            (&self.members, &self.site_cluster, &self.site_local);
        let mut order: Vec<usize> = (0..self.sites.len())
            .filter(|&k| ms[k].is_some_and(|m| m.pattern.is_some()))
            .collect();
        order.sort_by(|&a, &b| {
            site_local[b]
                .cmp(&site_local[a])
                .then(
                    members[site_cluster[b]]
                        .len()
                        .cmp(&members[site_cluster[a]].len()),
                )
                .then(a.cmp(&b))
        });
        let min_sep = 8.0 * half_length;
        let mut chosen: Vec<usize> = Vec::new();
        for &k in &order {
            if chosen.len() >= max {
                break;
            }
            let [x, y] = self.sites[k].centre;
            if chosen.iter().all(|&j| {
                let [xj, yj] = self.sites[j].centre;
                (x - xj).hypot(y - yj) >= min_sep
            }) {
                chosen.push(k);
            }
        }
        chosen
            .iter()
            .enumerate()
            .filter_map(|(n, &k)| {
                ms[k].map(|m| Representative {
                    number: n as u32 + 1,
                    cluster_size: members[site_cluster[k]].len() as u32,
                    local_cracks: site_local[k],
                    measurement: m,
                })
            })
            .collect()
    }
}

/// A cluster's measuring sites: seeds picked greedily from the member nearest the centroid
/// outwards, each at least one window length (`2 half_length`) from the others, so a small
/// cluster gives one site and a macro-crack one per window along it. Each site's line is fitted
/// to the members within `half_length` of its seed (PCA when elongated, else the mean crack
/// line); the second value is that member count.
fn cluster_sites(
    m: &[usize],
    xs: &[f64],
    ys: &[f64],
    tang: &[f64],
    half_length: f64,
) -> Vec<(patterns::Site, u32)> {
    let k = m.len().max(1) as f64;
    let cx = m.iter().map(|&i| xs[i]).sum::<f64>() / k;
    let cy = m.iter().map(|&i| ys[i]).sum::<f64>() / k;
    let mut by_dist: Vec<usize> = m.to_vec();
    by_dist.sort_by(|&a, &b| {
        let da = (xs[a] - cx).hypot(ys[a] - cy);
        let db = (xs[b] - cx).hypot(ys[b] - cy);
        da.total_cmp(&db).then(a.cmp(&b))
    });
    let spacing = 2.0 * half_length;
    let mut seeds: Vec<usize> = Vec::new();
    for &i in &by_dist {
        if seeds
            .iter()
            .all(|&s| (xs[i] - xs[s]).hypot(ys[i] - ys[s]) >= spacing)
        {
            seeds.push(i);
        }
    }
    seeds
        .iter()
        .map(|&s| {
            let (x0, y0) = (xs[s], ys[s]);
            let near: Vec<usize> = m
                .iter()
                .copied()
                .filter(|&i| (xs[i] - x0).hypot(ys[i] - y0) <= half_length)
                .collect();
            (
                patterns::Site {
                    centre: [x0, y0],
                    tangent: line_direction(&near, xs, ys, tang),
                },
                near.len() as u32,
            )
        })
        .collect()
}

/// Direction (rad) of the line through cracks `near`: the principal axis of their centres when
/// clearly elongated (eigenvalue ratio > 4), else the doubled-angle mean of their crack lines.
fn line_direction(near: &[usize], xs: &[f64], ys: &[f64], tang: &[f64]) -> f64 {
    let (s2, c2) = near.iter().fold((0.0, 0.0), |(s, cc), &i| {
        (s + (2.0 * tang[i]).sin(), cc + (2.0 * tang[i]).cos())
    });
    let mut tangent = 0.5 * s2.atan2(c2);
    if near.len() >= 3 {
        let k = near.len() as f64;
        let mx = near.iter().map(|&i| xs[i]).sum::<f64>() / k;
        let my = near.iter().map(|&i| ys[i]).sum::<f64>() / k;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for &i in near {
            let (dx, dy) = (xs[i] - mx, ys[i] - my);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        let tr = sxx + syy;
        let disc = ((sxx - syy).powi(2) + 4.0 * sxy * sxy).sqrt();
        let (l1, l2) = (0.5 * (tr + disc), 0.5 * (tr - disc));
        if l1 > 0.0 && l1 > 4.0 * l2.max(0.0) {
            tangent = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        }
    }
    tangent
}

#[cfg(test)]
mod tests;
