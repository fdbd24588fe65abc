//! Crack-initiation and crack-damage thresholds of rock and concrete mechanics (Martin &
//! Chandler 1994) from the stress curve, and the crack-count-based initiation beside them.
//!
//! Volumetric (areal, 2D) strain: `eps_v = eps_a - eps_l`, compaction positive, with the
//! project's conventions (physics.md 4.3: `eps_a` positive in shortening, `eps_l` positive in
//! widening). In the tension-positive convention of the literature this is
//! `-(eps_1 + eps_3)`, i.e. `eps_axial + eps_lateral` with both signed as extensions.
//!
//! * `sigma_cd`: axial stress at the reversal of `eps_v` (its maximum, the largest compaction)
//!   before the peak; none when `eps_v` still grows at the peak sample.
//! * `sigma_ci` (crack volumetric strain): a straight line `eps_v = a + b sigma` is fitted (least
//!   squares) to the pre-peak samples between the modulus range's two fractions of the peak
//!   (`[analysis.modulus]`, default 0.30-0.50). The crack volumetric strain is the shortfall
//!   `a + b sigma - eps_v`; `sigma_ci` is the stress at which it passes the tolerance
//!   [`TOLERANCE`] times `|b| sigma_peak` (the line's elastic span) for the last time before the
//!   peak, so it stays above from there to the peak (interpolated between the two samples).
//! * `sigma_ci` (lateral): the same with the line fitted to `eps_l` and the excess
//!   `eps_l - (a + b sigma)` (lateral strain leaving linearity).
//! * Crack counts: the axial stress on the curve at the first crack, and where the cumulative
//!   count reaches 1 % of the count at the peak (at least one crack).
use super::config::AnalysisConfig;
use super::curve::{Curve, Point};
use crate::proto;
use serde::{Deserialize, Serialize};

/// Departure tolerance as a fraction of the fitted line's span from zero to the peak stress.
pub const TOLERANCE: f64 = 0.02;

/// One threshold on the curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    pub stress_mpa: f64,
    pub fraction_of_peak: f64,
    pub strain: f64,
    pub step: f64,
}

impl Threshold {
    fn at(p: Point, peak_mpa: f64) -> Threshold {
        Threshold {
            stress_mpa: p.stress_mpa,
            fraction_of_peak: p.stress_mpa / peak_mpa,
            strain: p.strain,
            step: p.step,
        }
    }
}

/// The thresholds of a run (`report.json` "thresholds"); `None` where the curve does not show
/// one before the peak.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// How each one is defined, in words (conventions and tolerance included).
    pub definition: String,
    /// Fractions of the peak between which the straight lines are fitted.
    pub fit_range: [f64; 2],
    pub tolerance: f64,
    /// Largest volumetric strain before the peak (compaction positive).
    pub max_volumetric_strain: Option<f64>,
    pub sigma_cd: Option<Threshold>,
    pub sigma_ci_volumetric: Option<Threshold>,
    pub sigma_ci_lateral: Option<Threshold>,
    pub first_crack: Option<Threshold>,
    pub one_percent_cracks: Option<Threshold>,
}

/// `eps_v` of a curve point (see the module docs).
pub fn volumetric(p: &Point) -> f64 {
    p.strain - p.lateral
}

/// Least-squares line `y = a + b x`; `None` for fewer than two distinct x.
fn fit(xy: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = xy.len() as f64;
    if xy.len() < 2 {
        return None;
    }
    let mx = xy.iter().map(|p| p.0).sum::<f64>() / n;
    let my = xy.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

/// Where `dev` (per pre-peak point) passes `tol` for the last time before the peak, or `None`
/// when the last point is not above it.
fn departure(pre: &[Point], dev: &[f64], tol: f64) -> Option<Point> {
    let last = *dev.last()?;
    if last <= tol {
        return None;
    }
    let Some(k) = dev.iter().rposition(|&d| d <= tol) else {
        return Some(pre[0]);
    };
    let (a, b) = (pre[k], pre[k + 1]);
    let w = ((tol - dev[k]) / (dev[k + 1] - dev[k])).clamp(0.0, 1.0);
    Some(Point {
        step: a.step + w * (b.step - a.step),
        strain: a.strain + w * (b.strain - a.strain),
        stress_mpa: a.stress_mpa + w * (b.stress_mpa - a.stress_mpa),
        lateral: a.lateral + w * (b.lateral - a.lateral),
    })
}

/// Onset of departure of `y(point)` from its straight line against stress fitted on the
/// fit range; `sign` +1 counts an excess over the line, -1 a shortfall.
fn onset(
    pre: &[Point],
    range: [f64; 2],
    peak: f64,
    y: fn(&Point) -> f64,
    sign: f64,
) -> Option<Point> {
    let xy: Vec<(f64, f64)> = pre
        .iter()
        .filter(|p| p.stress_mpa >= range[0] * peak && p.stress_mpa <= range[1] * peak)
        .map(|p| (p.stress_mpa, y(p)))
        .collect();
    let (a, b) = fit(&xy)?;
    let dev: Vec<f64> = pre
        .iter()
        .map(|p| sign * (y(p) - (a + b * p.stress_mpa)))
        .collect();
    departure(pre, &dev, TOLERANCE * (b * peak).abs())
}

/// The curve point at the `n`-th crack (1-based) of `steps` (sorted), if it is before the peak.
fn at_crack(c: &Curve, steps: &[u64], n: usize, peak_step: f64) -> Option<Point> {
    let s = *steps.get(n.checked_sub(1)?)? as f64;
    (s <= peak_step).then(|| c.at_step(s))
}

/// The thresholds of curve `c` with cracks `cracks` (any order).
pub fn thresholds(c: &Curve, cracks: &[&proto::Crack], cfg: &AnalysisConfig) -> Thresholds {
    let pk = c.peak_point();
    let pre = &c.pts[..=c.peak];
    let range = [cfg.modulus.lower_fraction, cfg.modulus.upper_fraction];
    let th = |p: Point| Threshold::at(p, pk.stress_mpa);
    let (kmax, vmax) = pre
        .iter()
        .enumerate()
        .map(|(k, p)| (k, volumetric(p)))
        .fold((0, f64::NEG_INFINITY), |m, x| if x.1 > m.1 { x } else { m });
    let sigma_cd = (kmax + 1 < pre.len()).then(|| th(pre[kmax]));
    let mut steps: Vec<u64> = cracks.iter().map(|c| c.step).collect();
    steps.sort_unstable();
    let at_peak = steps.partition_point(|&s| s as f64 <= pk.step);
    let one_percent = at_peak.div_ceil(100).max(1);
    Thresholds {
        definition: format!(
            "eps_v = eps_a - eps_l (2D areal strain, compaction positive; eps_a positive in \
             shortening, eps_l in widening). sigma_cd: stress at the largest eps_v before the \
             peak. sigma_ci: stress after which the crack volumetric strain (shortfall of eps_v \
             below its straight line against stress fitted on {:.2}-{:.2} of the peak), or the \
             excess of eps_l over its line, stays above {TOLERANCE} x |slope x peak stress| up \
             to the peak. first_crack / one_percent_cracks: stress on the curve at the first \
             crack and at 1 % of the cracks at the peak (at least one).",
            range[0], range[1]
        ),
        fit_range: range,
        tolerance: TOLERANCE,
        max_volumetric_strain: vmax.is_finite().then_some(vmax),
        sigma_cd,
        sigma_ci_volumetric: onset(pre, range, pk.stress_mpa, volumetric, -1.0).map(th),
        sigma_ci_lateral: onset(pre, range, pk.stress_mpa, |p| p.lateral, 1.0).map(th),
        first_crack: at_crack(c, &steps, 1, pk.step).map(th),
        one_percent_cracks: at_crack(c, &steps, one_percent, pk.step).map(th),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::proto::StressSample;

    const E: f64 = 20e3; // MPa
    const NU: f64 = 0.2;
    const PEAK: f64 = 40.0;
    const S0: f64 = 24.0; // departure starts at 0.6 of the peak
    const A: f64 = 1.0 / 600_000.0; // MPa^-2: sigma_cd at 36 MPa

    /// Linear to PEAK in 400 samples, then 100 falling. Lateral strain: elastic `nu sigma / E`
    /// plus `A (sigma - S0)^2` above S0 (rising), frozen after the peak.
    fn samples() -> Vec<StressSample> {
        let mut v = Vec::new();
        for k in 0..=500u64 {
            let s = if k <= 400 {
                PEAK * k as f64 / 400.0
            } else {
                PEAK - 0.2 * (k - 400) as f64
            };
            let e = if k <= 400 {
                s / E
            } else {
                PEAK / E + (k - 400) as f64 * 1e-6
            };
            let sl = s.min(PEAK);
            let lat = NU * sl / E + A * (sl - S0).max(0.0).powi(2);
            v.push(StressSample {
                step: k * 100,
                axial_strain: e,
                axial_stress_mpa: s,
                lateral_strain: lat,
                ..Default::default()
            });
        }
        v
    }

    #[test]
    fn thresholds_of_a_synthetic_curve_with_known_answers() {
        let c = Curve::new(&samples(), 0.02).unwrap();
        let cracks: Vec<proto::Crack> = (0..300u64)
            .map(|k| proto::Crack {
                // First crack at step 20,000 (20 MPa); 200 before the peak (step 40,000).
                step: 20_000 + k * 100,
                ..Default::default()
            })
            .collect();
        let refs: Vec<&proto::Crack> = cracks.iter().collect();
        let t = thresholds(&c, &refs, &AnalysisConfig::default());
        // eps_v = (1 - nu) s / E - A (s - S0)^2: maximum where (1 - nu)/E = 2 A (s - S0).
        let cd = S0 + (1.0 - NU) / (2.0 * A * E);
        let got = t.sigma_cd.unwrap().stress_mpa;
        // Sampled every 0.1 MPa.
        assert!((got - cd).abs() <= 0.1, "sigma_cd {got} vs {cd}");
        // A (s - S0)^2 = tol x slope x peak.
        let ci_v = S0 + (TOLERANCE * (1.0 - NU) / E * PEAK / A).sqrt();
        let ci_l = S0 + (TOLERANCE * NU / E * PEAK / A).sqrt();
        let v = t.sigma_ci_volumetric.unwrap().stress_mpa;
        let l = t.sigma_ci_lateral.unwrap().stress_mpa;
        // Interpolated within a 0.1 MPa sample of a parabola.
        assert!((v - ci_v).abs() < 0.05, "sigma_ci vol {v} vs {ci_v}");
        assert!((l - ci_l).abs() < 0.05, "sigma_ci lat {l} vs {ci_l}");
        assert!((t.first_crack.unwrap().stress_mpa - 20.0).abs() < 1e-9);
        // 201 cracks at or before step 40,000: 1 % is the 3rd, at step 20,200 (20.2 MPa).
        let p = t.one_percent_cracks.unwrap();
        assert!((p.stress_mpa - 20.2).abs() < 1e-9, "{p:?}");
        assert!((p.fraction_of_peak - 20.2 / PEAK).abs() < 1e-12);
    }

    #[test]
    fn a_linear_curve_has_no_departure_and_no_reversal() {
        let mut s = samples();
        for x in &mut s {
            x.lateral_strain = NU * x.axial_stress_mpa.min(PEAK) / E;
            if x.step > 40_000 {
                // Keep eps_v rising after the peak too: no reversal anywhere.
                x.lateral_strain = 0.0;
            }
        }
        let c = Curve::new(&s, 0.02).unwrap();
        let t = thresholds(&c, &[], &AnalysisConfig::default());
        assert_eq!(t.sigma_cd, None);
        assert_eq!(t.sigma_ci_volumetric, None);
        assert_eq!(t.sigma_ci_lateral, None);
        assert_eq!(t.first_crack, None);
        assert_eq!(t.one_percent_cracks, None);
        assert!((t.max_volumetric_strain.unwrap() - (1.0 - NU) * PEAK / E).abs() < 1e-15);
    }
}
