//! The update rule: a structured quasi-Newton root finder in log space.
//!
//! Unknowns `z = [ln modulus factor, ln strength factor, ln g(kappa)]`, responses
//! `r = [ln E, ln peak, ln nu]`, with `g(kappa) = (kappa - 1) / (3 kappa + 1)`, the Poisson's
//! ratio of a bonded hexagonal lattice (so nu ~ proportional to g). The initial Jacobian is
//! the identity: E proportional to the moduli, peak to the strengths, nu to g, each
//! independent of the others (a secant through the origin). Every trial measures all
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
}

/// The measured response of one trial.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Response {
    pub youngs_modulus_gpa: f64,
    pub peak_stress_mpa: f64,
    pub poisson_ratio: Option<f64>,
}

/// A point in parameter space: factors on the start moduli and strengths, and the mortar's
/// normal-to-shear stiffness ratio.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Point {
    pub modulus_factor: f64,
    pub strength_factor: f64,
    pub stiffness_ratio: f64,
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

/// The lattice Poisson's ratio of stiffness ratio `kappa`.
pub fn lattice_g(kappa: f64) -> f64 {
    (kappa - 1.0) / (3.0 * kappa + 1.0)
}

/// The stiffness ratio whose lattice Poisson's ratio is `g` (inverse of [`lattice_g`]).
pub fn kappa_of_g(g: f64) -> f64 {
    (1.0 + g) / (1.0 - 3.0 * g)
}

/// Relative errors (response / target - 1) of E, peak and (if targeted) nu.
pub fn relative_errors(r: &Response, t: &Targets) -> Vec<f64> {
    let mut e = vec![
        r.youngs_modulus_gpa / t.youngs_modulus_gpa - 1.0,
        r.peak_stress_mpa / t.peak_stress_mpa - 1.0,
    ];
    if let Some(nu_t) = t.poisson_ratio {
        e.push(r.poisson_ratio.map_or(f64::INFINITY, |nu| nu / nu_t - 1.0));
    }
    e
}

fn worst(r: &Response, t: &Targets) -> f64 {
    relative_errors(r, t)
        .into_iter()
        .map(f64::abs)
        .fold(0.0, f64::max)
}

const NAMES: [&str; 3] = ["Young's modulus", "peak stress", "Poisson's ratio"];
const UNITS: [&str; 3] = ["GPa", "MPa", ""];
const KNOBS: [&str; 3] = ["the moduli", "the bond strengths", "the stiffness ratio"];

/// "E 7.1-9.9 GPa, peak 10.2-15.0 MPa" over the trials so far.
pub fn reachable_range(trials: &[Trial]) -> String {
    let range = |f: &dyn Fn(&Response) -> Option<f64>| {
        let v: Vec<f64> = trials.iter().filter_map(|t| f(&t.response)).collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    if trials.is_empty() {
        return "none (no trial finished)".into();
    }
    let (e0, e1) = range(&|r| Some(r.youngs_modulus_gpa));
    let (p0, p1) = range(&|r| Some(r.peak_stress_mpa));
    let mut s = format!("E {e0:.2}-{e1:.2} GPa, peak {p0:.2}-{p1:.2} MPa");
    let (n0, n1) = range(&|r| r.poisson_ratio);
    if n0.is_finite() {
        s.push_str(&format!(", nu {n0:.3}-{n1:.3}"));
    }
    s
}

struct State {
    targets: Targets,
    n: usize,
    rt: [f64; 3],
}

impl State {
    fn z(&self, p: &Point) -> [f64; 3] {
        [
            p.modulus_factor.ln(),
            p.strength_factor.ln(),
            lattice_g(p.stiffness_ratio).max(1e-12).ln(),
        ]
    }
    fn point(&self, z: &[f64; 3], kappa0: f64) -> Point {
        Point {
            modulus_factor: z[0].exp(),
            strength_factor: z[1].exp(),
            stiffness_ratio: if self.n == 3 {
                kappa_of_g(z[2].exp())
            } else {
                kappa0
            },
        }
    }
    /// Log responses; None when a targeted response is missing or not positive.
    fn r(&self, resp: &Response) -> Option<[f64; 3]> {
        let pos = |v: f64| (v > 0.0 && v.is_finite()).then(|| v.ln());
        let nu = if self.n == 3 {
            pos(resp.poisson_ratio?)?
        } else {
            0.0
        };
        Some([
            pos(resp.youngs_modulus_gpa)?,
            pos(resp.peak_stress_mpa)?,
            nu,
        ])
    }
    fn target(&self, i: usize) -> f64 {
        match i {
            0 => self.targets.youngs_modulus_gpa,
            1 => self.targets.peak_stress_mpa,
            _ => self.targets.poisson_ratio.unwrap_or(0.0),
        }
    }
}

/// A response and the wall seconds it took.
pub type Evaluated = (Response, f64);

/// Runs a batch of points, in parallel if it can, returning them in order.
pub type BatchEval<'a> = dyn FnMut(&[Point]) -> Result<Vec<Evaluated>> + 'a;

/// Solve `a x = b` for the leading `n` x `n` block (Gaussian elimination with partial
/// pivoting); None when singular.
fn solve_linear(a: &[[f64; 3]; 3], b: &[f64; 3], n: usize) -> Option<[f64; 3]> {
    let mut m = *a;
    let mut x = *b;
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
    Some(x)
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
    if let Some(problem) = target_problem(&start, targets, st.n) {
        return finish(Vec::new(), Some(problem), targets, cfg);
    }
    let kappa0 = start.stiffness_ratio;
    let z0 = st.z(&start);
    let (mut trials, mut rs) = match first_round(&st, start, cfg, eval) {
        Ok(round) => round,
        Err((trials, msg)) => return finish(trials, Some(msg), targets, cfg),
    };
    let prior = first_jacobian(&rs, trials.len(), st.n, cfg);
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
        let f: [f64; 3] = std::array::from_fn(|i| if i < st.n { cur_r[i] - st.rt[i] } else { 0.0 });
        if let Some(msg) = saturated_target(&st, &j, &f, cfg, &trials) {
            return finish(trials, Some(msg), targets, cfg);
        }
        let dz = newton_step(&j, &f, st.n, cfg);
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

impl State {
    fn new(targets: &Targets) -> State {
        State {
            targets: *targets,
            n: if targets.poisson_ratio.is_some() {
                3
            } else {
                2
            },
            rt: [
                targets.youngs_modulus_gpa.ln(),
                targets.peak_stress_mpa.ln(),
                targets.poisson_ratio.map_or(0.0, f64::ln),
            ],
        }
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
/// calibrated to, if they cannot; `n` is the number of unknowns.
fn target_problem(start: &Point, targets: &Targets, n: usize) -> Option<String> {
    let bad_target = |what: &str| format!("calibrate: {what}");
    if !(targets.youngs_modulus_gpa > 0.0 && targets.peak_stress_mpa > 0.0) {
        return Some(bad_target("targets must be positive"));
    }
    if let Some(nu) = targets.poisson_ratio
        && !(nu > 0.0 && nu < G_MAX)
    {
        return Some(bad_target(&format!(
            "target Poisson's ratio {nu} is outside (0, {G_MAX}), the range a bonded disk packing reaches"
        )));
    }
    if n == 3 && start.stiffness_ratio <= 1.0 {
        return Some(bad_target(
            "stiffness_ratio must exceed 1 to calibrate Poisson's ratio (nu ~ (kappa-1)/(3 kappa+1))",
        ));
    }
    None
}

/// Trials and their log responses, in order.
type Round = (Vec<Trial>, Vec<[f64; 3]>);

/// Round 1: the start point, plus one probe per unknown when they run in parallel. Returns
/// the trials and their log responses, or the trials so far and why the solver stops.
fn first_round(
    st: &State,
    start: Point,
    cfg: &SolverConfig,
    eval: &mut BatchEval<'_>,
) -> std::result::Result<Round, (Vec<Trial>, String)> {
    let n = st.n;
    let (kappa0, z0) = (start.stiffness_ratio, st.z(&start));
    let mut batch = vec![(TrialKind::Start, start)];
    if cfg.probes {
        for i in 0..n {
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
                    "trial {} measured no positive {} (E {:.3} GPa, peak {:.3} MPa, nu {:?})",
                    k + 1,
                    if n == 3 {
                        "E, peak and nu"
                    } else {
                        "E and peak"
                    },
                    t.response.youngs_modulus_gpa,
                    t.response.peak_stress_mpa,
                    t.response.poisson_ratio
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
fn first_jacobian(rs: &[[f64; 3]], trials: usize, n: usize, cfg: &SolverConfig) -> [[f64; 3]; 3] {
    let mut j = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if cfg.probes && trials == n + 1 {
        let h = cfg.probe_factor.ln();
        // Only the diagonal: on a small specimen the cross terms of one probe are mostly
        // crack-sequence noise (tiny: moduli x1.25 moved the peak by +35 %).
        for (c, row) in j.iter_mut().enumerate().take(n) {
            row[c] = ((rs[c + 1][c] - rs[0][c]) / h).clamp(cfg.min_slope, 3.0);
        }
    }
    j
}

/// A response that does not follow its own knob (log residuals `f`, Jacobian `j`) cannot
/// be steered to the target: the message saying so, if one does not.
fn saturated_target(
    st: &State,
    j: &[[f64; 3]; 3],
    f: &[f64; 3],
    cfg: &SolverConfig,
    trials: &[Trial],
) -> Option<String> {
    let i = (0..st.n).find(|&i| j[i][i] < cfg.min_slope && f[i].abs() > cfg.tolerance)?;
    let dir = if f[i] < 0.0 { "rise" } else { "fall" };
    Some(format!(
        "calibrate: target {} {} {} is out of reach: it does not {dir} with {} (log-log slope {:.2}, saturated); reachable so far: {}",
        NAMES[i],
        st.target(i),
        UNITS[i],
        KNOBS[i],
        j[i][i],
        reachable_range(trials)
    ))
}

/// The full Newton step `j dz = -f` over the leading `n` unknowns.
fn newton_step(j: &[[f64; 3]; 3], f: &[f64; 3], n: usize, cfg: &SolverConfig) -> [f64; 3] {
    let neg_f = [-f[0], -f[1], -f[2]];
    solve_linear(j, &neg_f, n).unwrap_or_else(|| {
        // Singular learned model: fall back to the diagonal (proportional) one.
        std::array::from_fn(|i| {
            if i < n {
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
    cur_z: &[f64; 3],
    dz: &[f64; 3],
    z0: &[f64; 3],
    cfg: &SolverConfig,
    trials: &[Trial],
) -> Option<String> {
    let out = |i: usize| {
        let z_new = cur_z[i] + dz[i];
        if i < 2 {
            (z_new - z0[i]).abs() > cfg.max_factor.ln()
        } else {
            z_new.exp() >= G_MAX
        }
    };
    let i = (0..st.n).find(|&i| out(i))?;
    let z_new = cur_z[i] + dz[i];
    let need = if i < 2 {
        format!(
            "a factor of about {:.2} on {} (allowed 1/{}..{})",
            (z_new - z0[i]).exp(),
            KNOBS[i],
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
    cur_z: &[f64; 3],
    dz: &[f64; 3],
    f: &[f64; 3],
    trials: &[Trial],
    rs: &[[f64; 3]],
    cfg: &SolverConfig,
) -> [f64; 3] {
    let mut z_new = *cur_z;
    for i in 0..st.n {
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
) -> std::result::Result<[f64; 3], String> {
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
                "trial {} measured no positive E/peak{}",
                trials.len(),
                if st.n == 3 { "/nu" } else { "" }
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
    rs: &[[f64; 3]],
    st: &State,
    cur_z: &[f64; 3],
    cur_r: &[f64; 3],
    prior: &[[f64; 3]; 3],
) -> [[f64; 3]; 3] {
    let n = st.n;
    let diffs: Vec<([f64; 3], [f64; 3])> = trials
        .iter()
        .zip(rs)
        .map(|(t, r)| {
            let z = st.z(&t.point);
            (
                std::array::from_fn(|c| z[c] - cur_z[c]),
                std::array::from_fn(|c| r[c] - cur_r[c]),
            )
        })
        .filter(|(dz, _)| dz[..n].iter().any(|v| v.abs() > 1e-9))
        .collect();
    let mut j = *prior;
    for i in 0..n {
        let mut a = [[0.0; 3]; 3];
        let mut b = [0.0; 3];
        for c in 0..n {
            let lam = if c == i { RIDGE_DIAG } else { RIDGE_OFF };
            a[c][c] += lam;
            b[c] += lam * prior[i][c];
        }
        for (dz, dr) in &diffs {
            for c in 0..n {
                for d in 0..n {
                    a[c][d] += dz[c] * dz[d];
                }
                b[c] += dz[c] * dr[i];
            }
        }
        if let Some(row) = solve_linear(&a, &b, n) {
            j[i][..n].copy_from_slice(&row[..n]);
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
        };
        let t = Targets {
            youngs_modulus_gpa: 14.0,
            peak_stress_mpa: 20.0,
            poisson_ratio: None,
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
}
