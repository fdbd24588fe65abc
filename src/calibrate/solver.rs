//! The update rule: a structured quasi-Newton root finder in log space.
//!
//! Unknowns `z = [ln modulus factor, ln strength factor, ln g(kappa), ln tensile factor]`,
//! responses `r = [ln E, ln peak, ln nu, ln f_t]`, with `g(kappa) = (kappa - 1) / (3 kappa +
//! 1)`, the Poisson's ratio of a bonded hexagonal lattice (so nu ~ proportional to g). Only
//! the targeted ones are active: nu with a Poisson's ratio target, f_t (the splitting or
//! direct tensile strength) with a tensile target, which unties the bond tensile strength
//! (tensile factor) from the cohesion (strength factor). The initial Jacobian is the
//! identity: E proportional to the moduli, peak to the strengths (the cohesion when untied),
//! nu to g, f_t to the bond tensile strength, each independent of the others (a secant
//! through the origin). Every trial measures all
//! responses, so one trial updates all unknowns at once; after each trial the Jacobian is
//! refitted by least squares through all trials (a multi-secant update), regularised towards
//! that diagonal model, so it learns the real exponents and, once the moves show it, the
//! coupling (e.g. peak moving with the moduli). Steps are
//! clamped to a factor per trial and kept inside per-unknown brackets once a residual has
//! changed sign. Only the first round can run trials in parallel (the start point plus one
//! finite-difference probe per unknown); every later point needs the previous result.
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// What the calibration aims at.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Targets {
    pub youngs_modulus_gpa: f64,
    pub peak_stress_mpa: f64,
    pub poisson_ratio: Option<f64>,
    /// A tensile strength target, measured on the tensile pipeline's specimen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tensile: Option<TensileTarget>,
}

/// Which test measures the tensile strength.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TensileKind {
    /// The Brazilian splitting strength 2P/(pi D t) (`experiment.kind = "brazilian"`).
    Splitting,
    /// The direct tensile strength (`experiment.kind = "direct_tension"`).
    Direct,
}

impl TensileKind {
    /// The `experiment.kind` of the pipeline that measures it.
    pub fn experiment(self) -> crate::config::ExperimentKind {
        match self {
            TensileKind::Splitting => crate::config::ExperimentKind::Brazilian,
            TensileKind::Direct => crate::config::ExperimentKind::DirectTension,
        }
    }
}

/// A target tensile strength (MPa) and the test that measures it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct TensileTarget {
    pub kind: TensileKind,
    pub strength_mpa: f64,
}

/// The measured response of one trial.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Response {
    pub youngs_modulus_gpa: f64,
    pub peak_stress_mpa: f64,
    pub poisson_ratio: Option<f64>,
    /// The tensile strength of the trial's tensile run (only with a tensile target).
    #[serde(default)]
    pub tensile_strength_mpa: Option<f64>,
}

/// A point in parameter space: factors on the start moduli and strengths, and the mortar's
/// normal-to-shear stiffness ratio.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Point {
    pub modulus_factor: f64,
    /// On the cohesion, and on the bond tensile strength too while `tensile_factor` is None.
    pub strength_factor: f64,
    pub stiffness_ratio: f64,
    /// The bond tensile strength's own factor (untied from the cohesion).
    #[serde(default)]
    pub tensile_factor: Option<f64>,
}

/// Why a trial was run.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum TrialKind {
    /// The pipeline's own parameters.
    Start,
    /// A finite-difference probe run next to the start point in the first round.
    Probe,
    /// A quasi-Newton step.
    Update,
}

/// One evaluated point.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Trial {
    pub kind: TrialKind,
    pub point: Point,
    pub response: Response,
    pub seconds: f64,
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    /// Converged when every relative error is at most this.
    pub tolerance: f64,
    /// Evaluations in all, probes included.
    pub max_trials: usize,
    /// The largest factor away from the start a modulus or strength may need ("sane range").
    pub max_factor: f64,
    /// The largest factor one step may change a modulus or strength (or g) by.
    pub max_step_factor: f64,
    /// Probe factor of the first-round finite differences.
    pub probe_factor: f64,
    /// Below this log-log slope of a response against its own unknown the response counts
    /// as saturated (e.g. friction-dominated failure ignores the bond strength).
    pub min_slope: f64,
    /// Run the probes of the first round (worth it only when they run in parallel).
    pub probes: bool,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            tolerance: 0.03,
            max_trials: 8,
            max_factor: 10.0,
            max_step_factor: 3.0,
            probe_factor: 1.25,
            min_slope: 0.2,
            probes: false,
        }
    }
}

/// How the solver ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Every trial, in order.
    pub trials: Vec<Trial>,
    /// Index of the trial with the smallest largest relative error.
    pub best: usize,
    pub converged: bool,
    /// Why it stopped early (unreachable target, failed trial), one line.
    pub stopped: Option<String>,
}

/// The largest Poisson's ratio the g mapping can ask for (kappa ~ 45).
const G_MAX: f64 = 0.32;

/// Unknowns (and responses) in all: moduli/E, strength/peak, g/nu, tensile factor/f_t.
const N: usize = 4;
type Vec4 = [f64; N];
type Mat4 = [[f64; N]; N];

/// The lattice Poisson's ratio of stiffness ratio `kappa`.
pub fn lattice_g(kappa: f64) -> f64 {
    (kappa - 1.0) / (3.0 * kappa + 1.0)
}

/// The stiffness ratio whose lattice Poisson's ratio is `g` (inverse of [`lattice_g`]).
pub fn kappa_of_g(g: f64) -> f64 {
    (1.0 + g) / (1.0 - 3.0 * g)
}

/// Relative errors (response / target - 1) of E, peak and, if targeted, nu and the tensile
/// strength, in that order (see [`error_names`]).
pub fn relative_errors(r: &Response, t: &Targets) -> Vec<f64> {
    let mut e = vec![
        r.youngs_modulus_gpa / t.youngs_modulus_gpa - 1.0,
        r.peak_stress_mpa / t.peak_stress_mpa - 1.0,
    ];
    if let Some(nu_t) = t.poisson_ratio {
        e.push(r.poisson_ratio.map_or(f64::INFINITY, |nu| nu / nu_t - 1.0));
    }
    if let Some(tt) = t.tensile {
        e.push(
            r.tensile_strength_mpa
                .map_or(f64::INFINITY, |ft| ft / tt.strength_mpa - 1.0),
        );
    }
    e
}

/// Short names of [`relative_errors`]' entries.
pub fn error_names(t: &Targets) -> Vec<&'static str> {
    let mut v = vec!["E", "peak"];
    if t.poisson_ratio.is_some() {
        v.push("nu");
    }
    if t.tensile.is_some() {
        v.push("f_t");
    }
    v
}

fn worst(r: &Response, t: &Targets) -> f64 {
    relative_errors(r, t)
        .into_iter()
        .map(f64::abs)
        .fold(0.0, f64::max)
}

const NAMES: [&str; N] = [
    "Young's modulus",
    "peak stress",
    "Poisson's ratio",
    "tensile strength",
];
const UNITS: [&str; N] = ["GPa", "MPa", "", "MPa"];

/// The smallest and largest of `v` (infinite when empty).
fn span(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    })
}

/// "E 7.1-9.9 GPa, peak 10.2-15.0 MPa" over the trials so far (with nu, and the tensile
/// strength and compressive-to-tensile ratio when measured).
pub fn reachable_range(trials: &[Trial]) -> String {
    if trials.is_empty() {
        return "none (no trial finished)".into();
    }
    let rs = || trials.iter().map(|t| t.response);
    let (e0, e1) = span(rs().map(|r| r.youngs_modulus_gpa));
    let (p0, p1) = span(rs().map(|r| r.peak_stress_mpa));
    let mut s = format!("E {e0:.2}-{e1:.2} GPa, peak {p0:.2}-{p1:.2} MPa");
    let (n0, n1) = span(rs().filter_map(|r| r.poisson_ratio));
    if n0.is_finite() {
        s.push_str(&format!(", nu {n0:.3}-{n1:.3}"));
    }
    let (t0, t1) = span(rs().filter_map(|r| r.tensile_strength_mpa));
    if t0.is_finite() {
        let (q0, q1) =
            span(rs().filter_map(|r| r.tensile_strength_mpa.map(|ft| r.peak_stress_mpa / ft)));
        s.push_str(&format!(
            ", tensile {t0:.2}-{t1:.2} MPa, peak/tensile {q0:.2}-{q1:.2}"
        ));
    }
    s
}

struct State {
    targets: Targets,
    /// The active unknowns (= responses), indices into the 4-vectors.
    act: Vec<usize>,
    rt: Vec4,
}

impl State {
    fn new(targets: &Targets) -> State {
        let mut act = vec![0, 1];
        if targets.poisson_ratio.is_some() {
            act.push(2);
        }
        if targets.tensile.is_some() {
            act.push(3);
        }
        State {
            targets: *targets,
            act,
            rt: [
                targets.youngs_modulus_gpa.ln(),
                targets.peak_stress_mpa.ln(),
                targets.poisson_ratio.map_or(0.0, f64::ln),
                targets.tensile.map_or(0.0, |t| t.strength_mpa.ln()),
            ],
        }
    }
    fn on(&self, i: usize) -> bool {
        self.act.contains(&i)
    }
    fn z(&self, p: &Point) -> Vec4 {
        [
            p.modulus_factor.ln(),
            p.strength_factor.ln(),
            lattice_g(p.stiffness_ratio).max(1e-12).ln(),
            p.tensile_factor.unwrap_or(p.strength_factor).ln(),
        ]
    }
    fn point(&self, z: &Vec4, kappa0: f64) -> Point {
        Point {
            modulus_factor: z[0].exp(),
            strength_factor: z[1].exp(),
            stiffness_ratio: if self.on(2) {
                kappa_of_g(z[2].exp())
            } else {
                kappa0
            },
            tensile_factor: self.on(3).then(|| z[3].exp()),
        }
    }
    /// Log responses; None when a targeted response is missing or not positive.
    fn r(&self, resp: &Response) -> Option<Vec4> {
        let pos = |v: f64| (v > 0.0 && v.is_finite()).then(|| v.ln());
        let opt = |on: bool, v: Option<f64>| if on { pos(v?) } else { Some(0.0) };
        Some([
            pos(resp.youngs_modulus_gpa)?,
            pos(resp.peak_stress_mpa)?,
            opt(self.on(2), resp.poisson_ratio)?,
            opt(self.on(3), resp.tensile_strength_mpa)?,
        ])
    }
    fn target(&self, i: usize) -> f64 {
        match i {
            0 => self.targets.youngs_modulus_gpa,
            1 => self.targets.peak_stress_mpa,
            2 => self.targets.poisson_ratio.unwrap_or(0.0),
            _ => self.targets.tensile.map_or(0.0, |t| t.strength_mpa),
        }
    }
    /// What unknown `i` moves.
    fn knob(&self, i: usize) -> &'static str {
        match i {
            0 => "the moduli",
            1 if self.on(3) => "the cohesion",
            1 => "the bond strengths",
            2 => "the stiffness ratio",
            _ => "the bond tensile strength",
        }
    }
    /// "E and peak", "E, peak and nu", ... the responses a trial must measure.
    fn measured(&self) -> String {
        let names = error_names(&self.targets);
        match names.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
            _ => names.join(""),
        }
    }
}

/// A response and the wall seconds it took.
pub type Evaluated = (Response, f64);

/// Runs a batch of points, in parallel if it can, returning them in order.
pub type BatchEval<'a> = dyn FnMut(&[Point]) -> Result<Vec<Evaluated>> + 'a;

/// Solve `a x = b` on the rows and columns `act` (Gaussian elimination with partial
/// pivoting); the other entries of x are 0. None when singular.
fn solve_linear(a: &Mat4, b: &Vec4, act: &[usize]) -> Option<Vec4> {
    let n = act.len();
    let mut m = [[0.0; N]; N];
    let mut x = [0.0; N];
    for (r, &i) in act.iter().enumerate() {
        x[r] = b[i];
        for (c, &j) in act.iter().enumerate() {
            m[r][c] = a[i][j];
        }
    }
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c].abs() < 1e-9 {
            return None;
        }
        m.swap(c, p);
        x.swap(c, p);
        for r in c + 1..n {
            let f = m[r][c] / m[c][c];
            let pivot_row = m[c];
            for (v, pv) in m[r][c..n].iter_mut().zip(&pivot_row[c..n]) {
                *v -= f * pv;
            }
            x[r] -= f * x[c];
        }
    }
    for c in (0..n).rev() {
        let s: f64 = (c + 1..n).map(|k| m[c][k] * x[k]).sum();
        x[c] = (x[c] - s) / m[c][c];
    }
    let mut out = [0.0; N];
    for (r, &i) in act.iter().enumerate() {
        out[i] = x[r];
    }
    Some(out)
}

/// Run the calibration from `start`. `eval` runs a batch of points (in parallel if it can)
/// and returns each response with its wall time; an `Err` stops the solver with the reason.
pub fn solve(
    start: Point,
    targets: &Targets,
    cfg: &SolverConfig,
    eval: &mut BatchEval<'_>,
) -> Solution {
    let st = State::new(targets);
    if let Some(problem) = target_problem(&start, targets, &st) {
        return finish(Vec::new(), Some(problem), targets, cfg);
    }
    let kappa0 = start.stiffness_ratio;
    let z0 = st.z(&start);
    let (mut trials, mut rs) = match first_round(&st, start, cfg, eval) {
        Ok(round) => round,
        Err((trials, msg)) => return finish(trials, Some(msg), targets, cfg),
    };
    let prior = first_jacobian(&rs, trials.len(), &st, cfg);
    let mut j = prior;
    let mut cur_z = z0;
    let mut cur_r = rs[0];
    loop {
        if trials
            .iter()
            .any(|t| worst(&t.response, targets) <= cfg.tolerance)
        {
            return finish(trials, None, targets, cfg);
        }
        if trials.len() >= cfg.max_trials {
            let msg = format!(
                "calibrate: not converged within {} trials (tolerance {}); reachable so far: {}",
                cfg.max_trials,
                cfg.tolerance,
                reachable_range(&trials)
            );
            return finish(trials, Some(msg), targets, cfg);
        }
        let f: Vec4 = std::array::from_fn(|i| if st.on(i) { cur_r[i] - st.rt[i] } else { 0.0 });
        if let Some(msg) = saturated_target(&st, &j, &f, cfg, &trials) {
            return finish(trials, Some(msg), targets, cfg);
        }
        let dz = newton_step(&j, &f, &st.act, cfg);
        if let Some(msg) = step_out_of_range(&st, &cur_z, &dz, &z0, cfg, &trials) {
            return finish(trials, Some(msg), targets, cfg);
        }
        let z_new = safeguarded_step(&st, &cur_z, &dz, &f, &trials, &rs, cfg);
        let r_new = match evaluate_update(&st, st.point(&z_new, kappa0), eval, &mut trials) {
            Ok(r) => r,
            Err(msg) => return finish(trials, Some(msg), targets, cfg),
        };
        rs.push(r_new);
        cur_z = z_new;
        cur_r = r_new;
        j = fit_jacobian(&trials, &rs, &st, &cur_z, &cur_r, &prior);
    }
}

/// The solution of `trials`: the best one, whether it converged, and why the solver stopped
/// (only when it did not converge).
fn finish(
    trials: Vec<Trial>,
    stopped: Option<String>,
    targets: &Targets,
    cfg: &SolverConfig,
) -> Solution {
    let best = (0..trials.len())
        .min_by(|&a, &b| {
            worst(&trials[a].response, targets).total_cmp(&worst(&trials[b].response, targets))
        })
        .unwrap_or(0);
    let converged = trials
        .get(best)
        .is_some_and(|t| worst(&t.response, targets) <= cfg.tolerance);
    Solution {
        trials,
        best,
        converged,
        stopped: if converged { None } else { stopped },
    }
}

/// "calibrate: WHAT; reachable so far: ..." for a trial that failed after `trials`.
fn failed(trials: &[Trial], what: String) -> String {
    format!(
        "calibrate: {what}; reachable so far: {}",
        reachable_range(trials)
    )
}

/// Why the targets (or the start's stiffness ratio for a Poisson's ratio target) cannot be
/// calibrated to, if they cannot.
fn target_problem(start: &Point, targets: &Targets, st: &State) -> Option<String> {
    let bad_target = |what: &str| format!("calibrate: {what}");
    let tensile_ok = targets.tensile.is_none_or(|t| t.strength_mpa > 0.0);
    if !(targets.youngs_modulus_gpa > 0.0 && targets.peak_stress_mpa > 0.0 && tensile_ok) {
        return Some(bad_target("targets must be positive"));
    }
    if let Some(nu) = targets.poisson_ratio
        && !(nu > 0.0 && nu < G_MAX)
    {
        return Some(bad_target(&format!(
            "target Poisson's ratio {nu} is outside (0, {G_MAX}), the range a bonded disk packing reaches"
        )));
    }
    if st.on(2) && start.stiffness_ratio <= 1.0 {
        return Some(bad_target(
            "stiffness_ratio must exceed 1 to calibrate Poisson's ratio (nu ~ (kappa-1)/(3 kappa+1))",
        ));
    }
    if st.on(3) && start.tensile_factor.is_none() {
        return Some(bad_target(
            "a tensile target needs a start point with its own tensile factor",
        ));
    }
    None
}

/// Trials and their log responses, in order.
type Round = (Vec<Trial>, Vec<Vec4>);

/// Round 1: the start point, plus one probe per unknown when they run in parallel. Returns
/// the trials and their log responses, or the trials so far and why the solver stops.
fn first_round(
    st: &State,
    start: Point,
    cfg: &SolverConfig,
    eval: &mut BatchEval<'_>,
) -> std::result::Result<Round, (Vec<Trial>, String)> {
    let (kappa0, z0) = (start.stiffness_ratio, st.z(&start));
    let mut batch = vec![(TrialKind::Start, start)];
    if cfg.probes {
        for &i in &st.act {
            let mut z = z0;
            z[i] += cfg.probe_factor.ln();
            batch.push((TrialKind::Probe, st.point(&z, kappa0)));
        }
    }
    let batch = &batch[..batch.len().min(cfg.max_trials.max(1))];
    let mut trials: Vec<Trial> = Vec::new();
    let points: Vec<Point> = batch.iter().map(|b| b.1).collect();
    let results = match eval(&points) {
        Ok(r) => r,
        Err(e) => {
            let msg = failed(&trials, format!("trial 1 failed: {e}"));
            return Err((trials, msg));
        }
    };
    for ((kind, point), (response, seconds)) in batch.iter().zip(results) {
        trials.push(Trial {
            kind: *kind,
            point: *point,
            response,
            seconds,
        });
    }
    let mut rs = Vec::new();
    for (k, t) in trials.iter().enumerate() {
        match st.r(&t.response) {
            Some(r) => rs.push(r),
            None => {
                let msg = format!(
                    "trial {} measured no positive {} (E {:.3} GPa, peak {:.3} MPa, nu {:?}, tensile {:?} MPa)",
                    k + 1,
                    st.measured(),
                    t.response.youngs_modulus_gpa,
                    t.response.peak_stress_mpa,
                    t.response.poisson_ratio,
                    t.response.tensile_strength_mpa
                );
                let msg = failed(&trials, msg);
                return Err((trials, msg));
            }
        }
    }
    Ok((trials, rs))
}

/// The Jacobian the solver starts from, and regularises towards: the identity, with the
/// diagonal measured by the first round's probes when they ran.
fn first_jacobian(rs: &[Vec4], trials: usize, st: &State, cfg: &SolverConfig) -> Mat4 {
    let mut j: Mat4 = std::array::from_fn(|r| std::array::from_fn(|c| f64::from(r == c)));
    if cfg.probes && trials == st.act.len() + 1 {
        let h = cfg.probe_factor.ln();
        // Only the diagonal: on a small specimen the cross terms of one probe are mostly
        // crack-sequence noise (tiny: moduli x1.25 moved the peak by +35 %).
        for (k, &c) in st.act.iter().enumerate() {
            j[c][c] = ((rs[k + 1][c] - rs[0][c]) / h).clamp(cfg.min_slope, 3.0);
        }
    }
    j
}

/// A response that does not follow its own knob (log residuals `f`, Jacobian `j`) cannot
/// be steered to the target: the message saying so, if one does not.
fn saturated_target(
    st: &State,
    j: &Mat4,
    f: &Vec4,
    cfg: &SolverConfig,
    trials: &[Trial],
) -> Option<String> {
    let i = st
        .act
        .iter()
        .copied()
        .find(|&i| j[i][i] < cfg.min_slope && f[i].abs() > cfg.tolerance)?;
    let dir = if f[i] < 0.0 { "rise" } else { "fall" };
    Some(format!(
        "calibrate: target {} {} {} is out of reach: it does not {dir} with {} (log-log slope {:.2}, saturated); reachable so far: {}",
        NAMES[i],
        st.target(i),
        UNITS[i],
        st.knob(i),
        j[i][i],
        reachable_range(trials)
    ))
}

/// The full Newton step `j dz = -f` over the active unknowns `act`.
fn newton_step(j: &Mat4, f: &Vec4, act: &[usize], cfg: &SolverConfig) -> Vec4 {
    let neg_f: Vec4 = std::array::from_fn(|i| -f[i]);
    solve_linear(j, &neg_f, act).unwrap_or_else(|| {
        // Singular learned model: fall back to the diagonal (proportional) one.
        std::array::from_fn(|i| {
            if act.contains(&i) {
                neg_f[i] / j[i][i].max(cfg.min_slope)
            } else {
                0.0
            }
        })
    })
}

/// The full Newton point `cur_z + dz` must stay within the sane range of factors around
/// the start `z0` (and below the largest lattice Poisson's ratio): the message saying what
/// a target would need, if it does not.
fn step_out_of_range(
    st: &State,
    cur_z: &Vec4,
    dz: &Vec4,
    z0: &Vec4,
    cfg: &SolverConfig,
    trials: &[Trial],
) -> Option<String> {
    let out = |i: usize| {
        let z_new = cur_z[i] + dz[i];
        if i != 2 {
            (z_new - z0[i]).abs() > cfg.max_factor.ln()
        } else {
            z_new.exp() >= G_MAX
        }
    };
    let i = st.act.iter().copied().find(|&i| out(i))?;
    let z_new = cur_z[i] + dz[i];
    let need = if i != 2 {
        format!(
            "a factor of about {:.2} on {} (allowed 1/{}..{})",
            (z_new - z0[i]).exp(),
            st.knob(i),
            cfg.max_factor,
            cfg.max_factor
        )
    } else {
        format!("a stiffness ratio beyond {:.0}", kappa_of_g(G_MAX))
    };
    Some(format!(
        "calibrate: target {} {} {} is out of reach: it needs {need}; reachable so far: {}",
        NAMES[i],
        st.target(i),
        UNITS[i],
        reachable_range(trials)
    ))
}

/// The next point: the Newton step clamped to a factor per trial, and kept between the
/// closest trials on either side of an unknown's target once its residual changed sign.
fn safeguarded_step(
    st: &State,
    cur_z: &Vec4,
    dz: &Vec4,
    f: &Vec4,
    trials: &[Trial],
    rs: &[Vec4],
    cfg: &SolverConfig,
) -> Vec4 {
    let mut z_new = *cur_z;
    for &i in &st.act {
        let step = dz[i].clamp(-cfg.max_step_factor.ln(), cfg.max_step_factor.ln());
        z_new[i] = cur_z[i] + step;
        // Safeguard: once the residual of unknown i changed sign, stay between the two
        // closest points on either side (bisect if the step leaves the bracket).
        let lo = trials
            .iter()
            .zip(rs)
            .filter(|(_, r)| r[i] < st.rt[i])
            .map(|(t, _)| st.z(&t.point)[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = trials
            .iter()
            .zip(rs)
            .filter(|(_, r)| r[i] > st.rt[i])
            .map(|(t, _)| st.z(&t.point)[i])
            .fold(f64::INFINITY, f64::min);
        // A residual already within half the tolerance moves only to compensate the
        // coupling; bisecting it would throw away a converged unknown.
        let settled = f[i].abs() <= 0.5 * cfg.tolerance;
        if !settled
            && lo.is_finite()
            && hi.is_finite()
            && lo < hi
            && !(z_new[i] > lo && z_new[i] < hi)
        {
            z_new[i] = 0.5 * (lo + hi);
        }
    }
    z_new
}

/// Run one update trial at `point`, appended to `trials`; its log responses, or why the
/// solver stops (the trial failed, or measured no positive response).
fn evaluate_update(
    st: &State,
    point: Point,
    eval: &mut BatchEval<'_>,
    trials: &mut Vec<Trial>,
) -> std::result::Result<Vec4, String> {
    let result = eval(&[point]).and_then(|mut v| {
        v.pop()
            .ok_or_else(|| crate::Error::Other("no result".into()))
    });
    let (response, seconds) = match result {
        Ok(r) => r,
        Err(e) => {
            return Err(failed(
                trials,
                format!("trial {} failed: {e}", trials.len() + 1),
            ));
        }
    };
    trials.push(Trial {
        kind: TrialKind::Update,
        point,
        response,
        seconds,
    });
    st.r(&response).ok_or_else(|| {
        failed(
            trials,
            format!(
                "trial {} measured no positive {}",
                trials.len(),
                st.measured()
            ),
        )
    })
}

/// Ridge weights pulling the fitted Jacobian towards the prior: weak on the diagonal
/// (the data decides the exponents), stronger off it (coupling only when the trials show it).
const RIDGE_DIAG: f64 = 1e-3;
const RIDGE_OFF: f64 = 2e-2;

/// Least-squares Jacobian through the current point from the differences to every other
/// trial (a multi-secant fit), regularised towards `prior`. With one move along a diagonal
/// it attributes the change mostly to the diagonal terms, which is what the proportional
/// model expects; enough moves in independent directions reveal the coupling.
fn fit_jacobian(
    trials: &[Trial],
    rs: &[Vec4],
    st: &State,
    cur_z: &Vec4,
    cur_r: &Vec4,
    prior: &Mat4,
) -> Mat4 {
    let act = &st.act;
    let diffs: Vec<(Vec4, Vec4)> = trials
        .iter()
        .zip(rs)
        .map(|(t, r)| {
            let z = st.z(&t.point);
            (
                std::array::from_fn(|c| z[c] - cur_z[c]),
                std::array::from_fn(|c| r[c] - cur_r[c]),
            )
        })
        .filter(|(dz, _)| act.iter().any(|&c| dz[c].abs() > 1e-9))
        .collect();
    // Both strengths break the same bonds (bonded disks fail in tension under compression
    // too), so the peak's dependence on the tensile strength, and f_t's on the cohesion, is
    // real coupling, not crack-sequence noise: within that pair the change is spread evenly
    // (Broyden's minimal change for one secant). Pulling those cross terms to 0 put the whole
    // peak change of a "cohesion up, tensile strength down" step on the cohesion and took
    // the peak for saturated (small: +53 % cohesion, -45 % tensile, peak -16 %).
    let strength = |k: usize| k == 1 || k == 3;
    let mut j = *prior;
    for &i in act {
        let mut a = [[0.0; N]; N];
        let mut b = [0.0; N];
        for &c in act {
            let coupled = c == i || (strength(c) && strength(i));
            let lam = if coupled { RIDGE_DIAG } else { RIDGE_OFF };
            a[c][c] += lam;
            b[c] += lam * prior[i][c];
        }
        for (dz, dr) in &diffs {
            for &c in act {
                for &d in act {
                    a[c][d] += dz[c] * dz[d];
                }
                b[c] += dz[c] * dr[i];
            }
        }
        if let Some(row) = solve_linear(&a, &b, act) {
            for &c in act {
                j[i][c] = row[c];
            }
        }
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;

    const START: Point = Point {
        modulus_factor: 1.0,
        strength_factor: 1.0,
        stiffness_ratio: 1.5,
        tensile_factor: None,
    };

    /// E = a m^1.05 (kappa/1.5)^-0.1, peak = b s^0.95 m^0.05, nu = c g(kappa)^0.9 m^0.02,
    /// with m, s the mortar modulus (GPa) and strength (MPa); starts at tiny's 7.6 GPa and
    /// 10.6 MPa for m = 10, s = 20.
    fn model(p: &Point) -> Response {
        let m = 10.0 * p.modulus_factor;
        let s = 20.0 * p.strength_factor;
        let a = 7.6 / 10f64.powf(1.05);
        let b = 10.6 / (20f64.powf(0.95) * 10f64.powf(0.05));
        let c = 0.12 / lattice_g(1.5).powf(0.9) / 10f64.powf(0.02);
        Response {
            youngs_modulus_gpa: a * m.powf(1.05) * (p.stiffness_ratio / 1.5).powf(-0.1),
            peak_stress_mpa: b * s.powf(0.95) * m.powf(0.05),
            poisson_ratio: Some(c * lattice_g(p.stiffness_ratio).powf(0.9) * m.powf(0.02)),
            tensile_strength_mpa: None,
        }
    }

    fn run(t: &Targets, cfg: &SolverConfig, f: &dyn Fn(&Point) -> Response) -> Solution {
        let mut eval = |ps: &[Point]| Ok(ps.iter().map(|p| (f(p), 0.0)).collect());
        solve(START, t, cfg, &mut eval)
    }

    #[test]
    fn lattice_map_inverts() {
        for k in [1.1, 1.5, 2.0, 4.0, 10.0] {
            assert!((kappa_of_g(lattice_g(k)) - k).abs() < 1e-12);
        }
        // The closed form of the hexagonal lattice at kappa = 4: 3/13.
        assert!((lattice_g(4.0) - 3.0 / 13.0).abs() < 1e-15);
    }

    #[test]
    fn converges_within_3_percent_in_8_across_the_target_range() {
        let cfg = SolverConfig::default();
        let mut most = 0;
        for e in [20.0, 30.0, 45.0] {
            for pk in [20.0, 40.0, 60.0] {
                let t = Targets {
                    youngs_modulus_gpa: e,
                    peak_stress_mpa: pk,
                    poisson_ratio: None,
                    tensile: None,
                };
                let sol = run(&t, &cfg, &model);
                assert!(sol.converged, "E {e} peak {pk}: {:?}", sol.stopped);
                assert!(sol.trials.len() <= 8);
                let best = &sol.trials[sol.best];
                for r in relative_errors(&best.response, &t) {
                    assert!(r.abs() <= 0.03, "E {e} peak {pk}: {r}");
                }
                most = most.max(sol.trials.len());
            }
        }
        // The proportional start and Broyden should need far fewer than 8 here.
        assert!(most <= 5, "worst case {most} trials");
    }

    #[test]
    fn converges_with_poisson_target_and_with_probes() {
        for probes in [false, true] {
            let cfg = SolverConfig {
                probes,
                ..SolverConfig::default()
            };
            for nu in [0.08, 0.15, 0.2] {
                let t = Targets {
                    youngs_modulus_gpa: 30.0,
                    peak_stress_mpa: 40.0,
                    poisson_ratio: Some(nu),
                    tensile: None,
                };
                let sol = run(&t, &cfg, &model);
                assert!(sol.converged, "nu {nu} probes {probes}: {:?}", sol.stopped);
                assert!(sol.trials.len() <= 8, "{}", sol.trials.len());
                let k = sol.trials[sol.best].point.stiffness_ratio;
                assert!(k > 1.0 && k.is_finite());
            }
        }
    }

    #[test]
    fn exact_power_laws_converge_tightly_in_four() {
        // Uncoupled pure power laws, linear in log space: the first step is the proportional
        // guess, the fitted model is then nearly exact, so 1e-6 is reached in four.
        let f = |p: &Point| Response {
            youngs_modulus_gpa: 7.0 * p.modulus_factor.powf(1.2),
            peak_stress_mpa: 10.0 * p.strength_factor.powf(0.8),
            poisson_ratio: None,
            tensile_strength_mpa: None,
        };
        let t = Targets {
            youngs_modulus_gpa: 14.0,
            peak_stress_mpa: 20.0,
            poisson_ratio: None,
            tensile: None,
        };
        let cfg = SolverConfig {
            tolerance: 1e-6,
            ..SolverConfig::default()
        };
        let sol = run(&t, &cfg, &f);
        assert!(sol.converged, "{:?}", sol.stopped);
        assert!(sol.trials.len() <= 4, "{}", sol.trials.len());
        let p = sol.trials[sol.best].point;
        assert!((p.modulus_factor - 2f64.powf(1.0 / 1.2)).abs() < 1e-5);
        assert!((p.strength_factor - 2f64.powf(1.0 / 0.8)).abs() < 1e-5);
    }

    #[test]
    fn saturated_peak_is_reported_with_the_reachable_range() {
        // Friction-dominated failure: the peak stops rising above 1.3 x the start strength.
        let f = |p: &Point| {
            let mut r = model(p);
            r.peak_stress_mpa = 10.6 * p.strength_factor.min(1.3).powf(0.95);
            r
        };
        let t = Targets {
            youngs_modulus_gpa: 9.0,
            peak_stress_mpa: 30.0,
            poisson_ratio: None,
            tensile: None,
        };
        let sol = run(&t, &SolverConfig::default(), &f);
        assert!(!sol.converged);
        let msg = sol.stopped.expect("a reason");
        assert!(msg.contains("peak stress 30 MPa is out of reach"), "{msg}");
        assert!(msg.contains("reachable so far: E "), "{msg}");
        assert!(msg.contains("peak 10.60-13."), "{msg}");
        assert!(!msg.contains('\n'));
        assert!(sol.trials.len() < 8, "stopped early: {}", sol.trials.len());
    }

    #[test]
    fn a_target_beyond_the_factor_range_stops_at_once() {
        let t = Targets {
            youngs_modulus_gpa: 7.6 * 50.0,
            peak_stress_mpa: 10.6,
            poisson_ratio: None,
            tensile: None,
        };
        let sol = run(&t, &SolverConfig::default(), &model);
        let msg = sol.stopped.expect("a reason");
        assert!(
            msg.contains("Young's modulus") && msg.contains("factor of about"),
            "{msg}"
        );
        assert_eq!(sol.trials.len(), 1);
    }

    #[test]
    fn a_failed_trial_stops_with_the_range_so_far() {
        let t = Targets {
            youngs_modulus_gpa: 20.0,
            peak_stress_mpa: 20.0,
            poisson_ratio: None,
            tensile: None,
        };
        let mut calls = 0;
        let mut eval = |ps: &[Point]| {
            calls += 1;
            if calls > 1 {
                Err(crate::Error::Other("exit code 2".into()))
            } else {
                Ok(ps.iter().map(|p| (model(p), 1.0)).collect())
            }
        };
        let sol = solve(START, &t, &SolverConfig::default(), &mut eval);
        let msg = sol.stopped.expect("a reason");
        assert!(msg.contains("trial 2 failed: exit code 2"), "{msg}");
        assert!(
            msg.contains("E 7.60-7.60 GPa, peak 10.60-10.60 MPa"),
            "{msg}"
        );
    }

    const TENSILE_START: Point = Point {
        tensile_factor: Some(1.0),
        ..START
    };

    /// A closed form with the two strengths untied: E = 7.6 m, peak = 0.9 c + 0.35 t,
    /// splitting = 0.315 t (MPa), with c = 20 x the strength factor and t = 20 x the tensile
    /// factor; small's 24.9 MPa peak and 6.3 MPa splitting at the start.
    fn two_strengths(p: &Point) -> Response {
        let c = 20.0 * p.strength_factor;
        let t = 20.0 * p.tensile_factor.expect("untied");
        Response {
            youngs_modulus_gpa: 7.6 * p.modulus_factor,
            peak_stress_mpa: 0.9 * c + 0.35 * t,
            poisson_ratio: None,
            tensile_strength_mpa: Some(0.315 * t),
        }
    }

    fn c30(strength_mpa: f64) -> Targets {
        Targets {
            youngs_modulus_gpa: 30.0,
            peak_stress_mpa: 38.0,
            poisson_ratio: None,
            tensile: Some(TensileTarget {
                kind: TensileKind::Splitting,
                strength_mpa,
            }),
        }
    }

    fn run_from(
        start: Point,
        t: &Targets,
        cfg: &SolverConfig,
        f: &dyn Fn(&Point) -> Response,
    ) -> Solution {
        let mut eval = |ps: &[Point]| Ok(ps.iter().map(|p| (f(p), 0.0)).collect());
        solve(start, t, cfg, &mut eval)
    }

    #[test]
    fn two_strength_update_reaches_the_exact_closed_form_answer() {
        // Exact answer: t = 3.5 / 0.315, c = (38 - 0.35 t) / 0.9, m = 30 / 7.6.
        let t_exact = 3.5 / 0.315;
        let c_exact = (38.0 - 0.35 * t_exact) / 0.9;
        let cfg = SolverConfig {
            tolerance: 1e-7,
            max_trials: 12,
            ..SolverConfig::default()
        };
        let sol = run_from(TENSILE_START, &c30(3.5), &cfg, &two_strengths);
        assert!(sol.converged, "{:?}", sol.stopped);
        assert!(sol.trials.len() <= 8, "{} trials", sol.trials.len());
        let p = sol.trials[sol.best].point;
        assert!(
            (20.0 * p.strength_factor / c_exact - 1.0).abs() < 1e-6,
            "{p:?}"
        );
        assert!((20.0 * p.tensile_factor.unwrap() / t_exact - 1.0).abs() < 1e-6);
        assert!((7.6 * p.modulus_factor / 30.0 - 1.0).abs() < 1e-6);
        // The two strengths moved apart: cohesion up, tensile strength down.
        assert!(p.strength_factor > 1.8 && p.tensile_factor.unwrap() < 0.6);
    }

    #[test]
    fn two_strength_update_converges_within_5_percent_across_tensile_targets() {
        let cfg = SolverConfig {
            tolerance: 0.05,
            ..SolverConfig::default()
        };
        for ft in [2.5, 3.5, 5.0, 8.0] {
            let sol = run_from(TENSILE_START, &c30(ft), &cfg, &two_strengths);
            assert!(sol.converged, "f_t {ft}: {:?}", sol.stopped);
            let best = &sol.trials[sol.best];
            let errs = relative_errors(&best.response, &c30(ft));
            assert_eq!(errs.len(), 3);
            assert!(errs.iter().all(|e| e.abs() <= 0.05), "f_t {ft}: {errs:?}");
            assert!(sol.trials.len() <= 6, "f_t {ft}: {}", sol.trials.len());
        }
    }

    #[test]
    fn a_ratio_the_model_cannot_reach_stops_with_the_ratio_range() {
        // Bonded disks failing in tension also under compression: the peak follows the
        // tensile strength only, so peak / f_t stays at 4 whatever the cohesion.
        let f = |p: &Point| {
            let t = 20.0 * p.tensile_factor.unwrap();
            Response {
                youngs_modulus_gpa: 7.6 * p.modulus_factor,
                peak_stress_mpa: 1.25 * t,
                poisson_ratio: None,
                tensile_strength_mpa: Some(0.3125 * t),
            }
        };
        let sol = run_from(TENSILE_START, &c30(3.5), &SolverConfig::default(), &f);
        assert!(!sol.converged);
        let msg = sol.stopped.expect("a reason");
        assert!(msg.contains("is out of reach"), "{msg}");
        assert!(msg.contains("peak/tensile 4.00-4.00"), "{msg}");
        assert!(!msg.contains('\n'));
        assert!(sol.trials.len() < 8, "stopped early: {}", sol.trials.len());
    }

    #[test]
    fn a_tensile_target_without_an_untied_start_or_not_positive_is_refused() {
        let sol = run_from(START, &c30(3.5), &SolverConfig::default(), &two_strengths);
        assert!(sol.stopped.unwrap().contains("own tensile factor"));
        assert!(sol.trials.is_empty());
        let sol = run_from(
            TENSILE_START,
            &c30(0.0),
            &SolverConfig::default(),
            &two_strengths,
        );
        assert!(sol.stopped.unwrap().contains("targets must be positive"));
    }

    #[test]
    fn a_peak_that_follows_both_strengths_is_not_taken_for_saturated() {
        // Bonded disks break in tension under compression too: the peak follows the tensile
        // strength as much as the cohesion (power laws 0.5 and 0.4). The first update, cohesion
        // up and tensile strength down, then leaves the peak almost where it was; that is
        // coupling, not a saturated peak. Answer: cohesion x3.93, tensile strength x0.520.
        let f = |p: &Point| {
            let (c, t) = (p.strength_factor, p.tensile_factor.unwrap());
            Response {
                youngs_modulus_gpa: 24.2 * p.modulus_factor,
                peak_stress_mpa: 24.89 * c.powf(0.5) * t.powf(0.4),
                poisson_ratio: None,
                tensile_strength_mpa: Some(6.31 * t.powf(0.9)),
            }
        };
        let cfg = SolverConfig {
            tolerance: 0.05,
            ..SolverConfig::default()
        };
        let sol = run_from(TENSILE_START, &c30(3.5), &cfg, &f);
        assert!(sol.converged, "{:?}", sol.stopped);
        let p = sol.trials[sol.best].point;
        assert!((p.strength_factor / 3.93 - 1.0).abs() < 0.15, "{p:?}");
        assert!(sol.trials.len() <= 8);
    }
}
