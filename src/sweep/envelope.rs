//! The failure envelope of a sweep of biaxial runs: the Mohr-Coulomb line
//! sigma_1 = sigma_c0 + k sigma_3 fitted by least squares over every finished run (seeds
//! pooled), sigma_1 the peak axial stress and sigma_3 the confinement the servo applied at the
//! peak (not the set one), and the same points normalised by the unconfined strength f_c beside
//! Kupfer, Hilsdorf & Ruesch (1969)'s biaxial compression envelope. A 2D model's confinement
//! is the in-plane lateral stress, so it is Kupfer's sigma_2 = a sigma_1 (plane stress, the
//! out-of-plane stress zero).
//!
//! Written into sweep.json (`envelope`), sweep.md and OUT/envelope.png by
//! [`super::collect`](fn@super::collect) when every finished run is of kind `biaxial`.

use crate::analysis::brazilian::BiaxialStrength;
use crate::error::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// OUT/envelope.png.
pub const ENVELOPE_PNG: &str = "envelope.png";

/// One finished biaxial run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvelopePoint {
    pub id: String,
    /// The run's seed, if the sweep has a seed axis.
    pub seed: Option<String>,
    /// The set confining stress (MPa).
    pub confining_set_mpa: f64,
    /// sigma_3: the confinement applied at the peak (MPa).
    pub sigma3_mpa: f64,
    /// sigma_1: the peak axial stress (MPa).
    pub sigma1_mpa: f64,
    /// The servo's largest |applied - set| up to the peak (MPa).
    pub servo_max_error_mpa: f64,
}

impl EnvelopePoint {
    pub fn new(id: &str, seed: Option<String>, b: &BiaxialStrength) -> Self {
        EnvelopePoint {
            id: id.to_string(),
            seed,
            confining_set_mpa: b.confining_set_mpa,
            sigma3_mpa: b.confining_at_peak_mpa,
            sigma1_mpa: b.peak_axial_mpa,
            servo_max_error_mpa: b.confining_max_deviation_to_peak_mpa,
        }
    }
}

/// The least-squares Mohr-Coulomb line and what it implies.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MohrCoulomb {
    /// Intercept sigma_c0 (MPa) and slope k of sigma_1 = sigma_c0 + k sigma_3.
    pub sigma_c0_mpa: f64,
    pub k: f64,
    /// phi from sin phi = (k - 1) / (k + 1) (degrees).
    pub friction_angle_deg: f64,
    /// c = sigma_c0 (1 - sin phi) / (2 cos phi) (MPa).
    pub cohesion_mpa: f64,
    /// 1 - SS_res / SS_tot; None when every sigma_1 is the same.
    pub r_squared: Option<f64>,
    /// Root mean square and largest |sigma_1 - fit| over the runs (MPa).
    pub rms_residual_mpa: f64,
    pub max_residual_mpa: f64,
    /// Runs fitted and their distinct set confinements.
    pub runs: usize,
    pub confinements: usize,
}

/// Why there is no fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvelopeError {
    #[error(
        "{distinct} distinct set confinement(s) over {runs} finished biaxial run(s): a \
         Mohr-Coulomb fit needs at least 2"
    )]
    TooFewConfinements { distinct: usize, runs: usize },
    #[error("run {id}: peak sigma_1 {sigma1} or applied sigma_3 {sigma3} MPa is not finite")]
    NotFinite {
        id: String,
        sigma1: f64,
        sigma3: f64,
    },
    #[error("the {runs} runs applied the same sigma_3 at their peaks: no slope to fit")]
    NoSpread { runs: usize },
    #[error("fitted slope k = {k} is below 1: no friction angle of 0 to 90 degrees")]
    SlopeBelowOne { k: f64 },
}

/// Friction angle (degrees) and cohesion (MPa) of the line sigma_1 = sigma_c0 + k sigma_3,
/// k >= 1.
pub fn mohr_coulomb_parameters(sigma_c0: f64, k: f64) -> (f64, f64) {
    let sin_phi = (k - 1.0) / (k + 1.0);
    let phi = sin_phi.asin();
    (
        phi.to_degrees(),
        sigma_c0 * (1.0 - sin_phi) / (2.0 * phi.cos()),
    )
}

/// The least-squares Mohr-Coulomb fit over `points`.
pub fn fit(points: &[EnvelopePoint]) -> std::result::Result<MohrCoulomb, EnvelopeError> {
    if let Some(p) = points
        .iter()
        .find(|p| !p.sigma1_mpa.is_finite() || !p.sigma3_mpa.is_finite())
    {
        return Err(EnvelopeError::NotFinite {
            id: p.id.clone(),
            sigma1: p.sigma1_mpa,
            sigma3: p.sigma3_mpa,
        });
    }
    let mut set: Vec<f64> = points.iter().map(|p| p.confining_set_mpa).collect();
    set.sort_by(f64::total_cmp);
    set.dedup();
    if set.len() < 2 {
        return Err(EnvelopeError::TooFewConfinements {
            distinct: set.len(),
            runs: points.len(),
        });
    }
    let n = points.len() as f64;
    let xm = points.iter().map(|p| p.sigma3_mpa).sum::<f64>() / n;
    let ym = points.iter().map(|p| p.sigma1_mpa).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.sigma3_mpa - xm).powi(2)).sum();
    let sxy: f64 = points
        .iter()
        .map(|p| (p.sigma3_mpa - xm) * (p.sigma1_mpa - ym))
        .sum();
    let syy: f64 = points.iter().map(|p| (p.sigma1_mpa - ym).powi(2)).sum();
    // Distinct set values with identical applied ones would take a servo that does not work.
    if sxx <= 0.0 {
        return Err(EnvelopeError::NoSpread { runs: points.len() });
    }
    let k = sxy / sxx;
    let sigma_c0 = ym - k * xm;
    if k < 1.0 {
        return Err(EnvelopeError::SlopeBelowOne { k });
    }
    let residuals: Vec<f64> = points
        .iter()
        .map(|p| p.sigma1_mpa - (sigma_c0 + k * p.sigma3_mpa))
        .collect();
    let ss_res: f64 = residuals.iter().map(|r| r * r).sum();
    let (friction_angle_deg, cohesion_mpa) = mohr_coulomb_parameters(sigma_c0, k);
    Ok(MohrCoulomb {
        sigma_c0_mpa: sigma_c0,
        k,
        friction_angle_deg,
        cohesion_mpa,
        r_squared: (syy > 0.0).then(|| 1.0 - ss_res / syy),
        rms_residual_mpa: (ss_res / n).sqrt(),
        max_residual_mpa: residuals.iter().fold(0.0, |m, r| m.max(r.abs())),
        runs: points.len(),
        confinements: set.len(),
    })
}

/// Kupfer, Hilsdorf & Ruesch (1969), biaxial compression: with sigma_2 = a sigma_1,
/// 0 <= a <= 1, the major stress at failure is sigma_1 / f_c = (1 + 3.65 a) / (1 + a)^2
/// (equal biaxial compression, a = 1: 1.16 f_c).
pub fn kupfer_sigma1(a: f64) -> f64 {
    (1.0 + 3.65 * a) / (1.0 + a).powi(2)
}

/// Kupfer's sigma_1 / f_c at the lateral stress sigma_2 / f_c = `x`, where the envelope
/// has it (0 <= x <= 1.1625, a in [0, 1]). sigma_2 / f_c = a (1 + 3.65 a) / (1 + a)^2 rises
/// with a (its derivative is (1 + 6.3 a) / (1 + a)^3), so bisection finds a.
pub fn kupfer_at(x: f64) -> Option<f64> {
    let lateral = |a: f64| a * kupfer_sigma1(a);
    if !(0.0..=lateral(1.0)).contains(&x) {
        return None;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if lateral(mid) < x {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(kupfer_sigma1(0.5 * (lo + hi)))
}

/// A run normalised by the unconfined strength.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NormalisedPoint {
    pub id: String,
    pub sigma3_over_fc: f64,
    pub sigma1_over_fc: f64,
    /// Kupfer's sigma_1 / f_c at the same sigma_3 / f_c, if within his envelope.
    pub kupfer_sigma1_over_fc: Option<f64>,
}

/// The points over f_c.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Normalised {
    pub fc_mpa: f64,
    /// Where f_c comes from: the mean peak of the runs set to 0 MPa, or the fit's intercept.
    pub fc_source: String,
    pub points: Vec<NormalisedPoint>,
}

/// Everything the envelope analysis found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Envelope {
    pub points: Vec<EnvelopePoint>,
    pub fit: Option<MohrCoulomb>,
    /// Why there is no fit, when there is none.
    pub fit_error: Option<String>,
    pub normalised: Option<Normalised>,
    pub png: PathBuf,
}

/// f_c: the mean peak of the runs set to 0 MPa, else the fit's intercept.
fn unconfined(points: &[EnvelopePoint], fit: Option<&MohrCoulomb>) -> Option<(f64, String)> {
    let zero: Vec<f64> = points
        .iter()
        .filter(|p| p.confining_set_mpa == 0.0)
        .map(|p| p.sigma1_mpa)
        .collect();
    if !zero.is_empty() {
        let fc = zero.iter().sum::<f64>() / zero.len() as f64;
        return Some((
            fc,
            format!("mean peak of the {} run(s) set to 0 MPa", zero.len()),
        ));
    }
    fit.map(|f| (f.sigma_c0_mpa, "the fit's intercept sigma_c0".to_string()))
}

/// The fit, the normalised points and OUT/envelope.png for the biaxial runs `points`.
pub fn envelope(out: &Path, points: Vec<EnvelopePoint>) -> Result<Envelope> {
    let (fit, fit_error) = match fit(&points) {
        Ok(f) => (Some(f), None),
        Err(e) => (None, Some(e.to_string())),
    };
    let normalised = unconfined(&points, fit.as_ref())
        .filter(|(fc, _)| fc.is_finite() && *fc > 0.0)
        .map(|(fc, source)| Normalised {
            fc_mpa: fc,
            fc_source: source,
            points: points
                .iter()
                .map(|p| NormalisedPoint {
                    id: p.id.clone(),
                    sigma3_over_fc: p.sigma3_mpa / fc,
                    sigma1_over_fc: p.sigma1_mpa / fc,
                    kupfer_sigma1_over_fc: kupfer_at(p.sigma3_mpa / fc),
                })
                .collect(),
        });
    let env = Envelope {
        points,
        fit,
        fit_error,
        normalised,
        png: out.join(ENVELOPE_PNG),
    };
    plot(&env)?;
    Ok(env)
}

impl Envelope {
    /// The sweep.md section.
    pub fn markdown(&self) -> String {
        let mut s = String::from(
            "\n## Failure envelope (biaxial)\n\nsigma_3: the confinement applied at the peak; \
             sigma_1: the peak axial stress.\n\n| run | seed | set (MPa) | sigma_3 (MPa) | \
             sigma_1 (MPa) | servo's largest error to the peak (MPa) |\n|---|---|---|---|---|---|\n",
        );
        for p in &self.points {
            s.push_str(&format!(
                "| {} | {} | {} | {:.4} | {:.3} | {:.4} |\n",
                p.id,
                p.seed.as_deref().unwrap_or("-"),
                p.confining_set_mpa,
                p.sigma3_mpa,
                p.sigma1_mpa,
                p.servo_max_error_mpa
            ));
        }
        match (&self.fit, &self.fit_error) {
            (Some(f), _) => s.push_str(&format!(
                "\nMohr-Coulomb fit over {} runs ({} confinements): sigma_1 = {:.3} + {:.4} \
                 sigma_3 MPa; friction angle {:.2} deg, cohesion {:.3} MPa; R^2 {}, residual \
                 rms {:.3} MPa, largest {:.3} MPa.\n",
                f.runs,
                f.confinements,
                f.sigma_c0_mpa,
                f.k,
                f.friction_angle_deg,
                f.cohesion_mpa,
                f.r_squared.map_or("-".into(), |r| format!("{r:.5}")),
                f.rms_residual_mpa,
                f.max_residual_mpa
            )),
            (None, e) => s.push_str(&format!(
                "\nNo Mohr-Coulomb fit: {}.\n",
                e.as_deref().unwrap_or("unknown")
            )),
        }
        if let Some(n) = &self.normalised {
            s.push_str(&format!(
                "\nNormalised by f_c = {:.3} MPa ({}), beside Kupfer, Hilsdorf & Ruesch \
                 (1969), sigma_1/f_c = (1 + 3.65 a)/(1 + a)^2 at sigma_2 = a sigma_1:\n\n| run | \
                 sigma_3/f_c | sigma_1/f_c | Kupfer sigma_1/f_c |\n|---|---|---|---|\n",
                n.fc_mpa, n.fc_source
            ));
            for p in &n.points {
                s.push_str(&format!(
                    "| {} | {:.4} | {:.4} | {} |\n",
                    p.id,
                    p.sigma3_over_fc,
                    p.sigma1_over_fc,
                    p.kupfer_sigma1_over_fc
                        .map_or("-".into(), |k| format!("{k:.4}"))
                ));
            }
        }
        s
    }

    /// One line for the summary.
    pub fn summary(&self) -> String {
        match &self.fit {
            Some(f) => format!(
                "  envelope ({} runs): sigma_1 = {:.3} + {:.4} sigma_3 MPa, phi {:.2} deg, c \
                 {:.3} MPa, R^2 {}; {}\n",
                f.runs,
                f.sigma_c0_mpa,
                f.k,
                f.friction_angle_deg,
                f.cohesion_mpa,
                f.r_squared.map_or("-".into(), |r| format!("{r:.4}")),
                self.png.display()
            ),
            None => format!(
                "  envelope: no fit: {}; {}\n",
                self.fit_error.as_deref().unwrap_or("unknown"),
                self.png.display()
            ),
        }
    }
}

/// envelope.png: sigma_1 against sigma_3 with the fit; the same over f_c beside Kupfer's.
fn plot(env: &Envelope) -> Result<()> {
    use plotters::prelude::*;
    crate::plot::ensure_font();
    let path = &env.png;
    let err = |e: String| Error::Other(format!("{}: plot: {e}", path.display()));
    let root = BitMapBackend::new(path, (1300, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (left, right) = root.split_horizontally(650);
    let raw: Vec<(f64, f64)> = env
        .points
        .iter()
        .map(|p| (p.sigma3_mpa, p.sigma1_mpa))
        .collect();
    let line = env.fit.as_ref().map(|f| (f.sigma_c0_mpa, f.k));
    let caption = match &env.fit {
        Some(f) => format!(
            "sigma_1 = {:.2} + {:.3} sigma_3: phi {:.1} deg, c {:.2} MPa",
            f.sigma_c0_mpa, f.k, f.friction_angle_deg, f.cohesion_mpa
        ),
        None => "peak sigma_1 against sigma_3 (no fit)".into(),
    };
    panel(
        &left,
        &caption,
        ("sigma_3 applied at the peak (MPa)", "peak sigma_1 (MPa)"),
        &raw,
        line,
        &[],
    )
    .map_err(err)?;
    if let Some(n) = &env.normalised {
        let pts: Vec<(f64, f64)> = n
            .points
            .iter()
            .map(|p| (p.sigma3_over_fc, p.sigma1_over_fc))
            .collect();
        let kupfer: Vec<(f64, f64)> = (0..=100)
            .map(|i| {
                let a = i as f64 / 100.0;
                (a * kupfer_sigma1(a), kupfer_sigma1(a))
            })
            .collect();
        let line = line.map(|(c0, k)| (c0 / n.fc_mpa, k));
        panel(
            &right,
            &format!("over f_c = {:.2} MPa ({})", n.fc_mpa, n.fc_source),
            ("sigma_3 / f_c (Kupfer: sigma_2 / f_c)", "sigma_1 / f_c"),
            &pts,
            line,
            &kupfer,
        )
        .map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// One panel: the runs, the fit line (intercept, slope) and a reference curve.
fn panel<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    (xdesc, ydesc): (&str, &str),
    pts: &[(f64, f64)],
    line: Option<(f64, f64)>,
    reference: &[(f64, f64)],
) -> std::result::Result<(), String> {
    use plotters::prelude::*;
    let s = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let all = pts.iter().chain(reference);
    let xmax = all.clone().map(|p| p.0).fold(0.0, f64::max).max(1e-3) * 1.1;
    let fit_top = line.map_or(0.0, |(c0, k)| c0 + k * xmax);
    let ymax = all.map(|p| p.1).fold(fit_top, f64::max).max(1e-3) * 1.08;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..xmax, 0.0..ymax)
        .map_err(s)?;
    chart
        .configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(s)?;
    if let Some((c0, k)) = line {
        chart
            .draw_series(LineSeries::new(
                [(0.0, c0), (xmax, c0 + k * xmax)],
                BLUE.stroke_width(2),
            ))
            .map_err(s)?
            .label("Mohr-Coulomb fit")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    }
    if !reference.is_empty() {
        chart
            .draw_series(LineSeries::new(
                reference.iter().copied(),
                RED.stroke_width(2),
            ))
            .map_err(s)?
            .label("Kupfer et al. (1969), biaxial compression")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    }
    chart
        .draw_series(pts.iter().map(|&p| Circle::new(p, 5, BLACK.filled())))
        .map_err(s)?
        .label("runs (peak)")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(s)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(id: &str, set: f64, s3: f64, s1: f64) -> EnvelopePoint {
        EnvelopePoint {
            id: id.into(),
            seed: None,
            confining_set_mpa: set,
            sigma3_mpa: s3,
            sigma1_mpa: s1,
            servo_max_error_mpa: 0.0,
        }
    }

    #[test]
    fn the_fit_recovers_cohesion_and_friction_angle_of_exact_mohr_coulomb_data() {
        // c = 6 MPa, phi = 35 deg: k = (1 + sin)/(1 - sin), sigma_c0 = 2 c cos / (1 - sin).
        let (c, phi) = (6.0f64, 35f64.to_radians());
        let k = (1.0 + phi.sin()) / (1.0 - phi.sin());
        let s0 = 2.0 * c * phi.cos() / (1.0 - phi.sin());
        // Two seeds per confinement, the applied sigma_3 off the set value as a servo's.
        let pts: Vec<EnvelopePoint> = [(0.0, 0.0), (0.0, 0.003), (2.0, 1.98), (2.0, 2.01)]
            .into_iter()
            .chain([(5.0, 5.02), (10.0, 9.97), (10.0, 10.04)])
            .enumerate()
            .map(|(i, (set, s3))| point(&i.to_string(), set, s3, s0 + k * s3))
            .collect();
        let f = fit(&pts).unwrap();
        assert!((f.cohesion_mpa - c).abs() < 1e-9, "{f:?}");
        assert!((f.friction_angle_deg - 35.0).abs() < 1e-9, "{f:?}");
        assert!((f.k - k).abs() < 1e-9 && (f.sigma_c0_mpa - s0).abs() < 1e-9);
        assert!(f.rms_residual_mpa < 1e-9 && f.max_residual_mpa < 1e-9);
        assert!((f.r_squared.unwrap() - 1.0).abs() < 1e-12);
        assert_eq!((f.runs, f.confinements), (7, 4));
    }

    #[test]
    fn the_fit_of_scattered_points_is_least_squares() {
        // x = 0, 1, 2; y = 1, 4, 5: k = 2, intercept 4/3 (means 1 and 10/3), residuals
        // -1/3, 2/3, -1/3: SS_res 2/3, SS_tot 26/3, R^2 = 12/13.
        let pts = [
            point("a", 0.0, 0.0, 1.0),
            point("b", 1.0, 1.0, 4.0),
            point("c", 2.0, 2.0, 5.0),
        ];
        let f = fit(&pts).unwrap();
        assert!((f.k - 2.0).abs() < 1e-12 && (f.sigma_c0_mpa - 4.0 / 3.0).abs() < 1e-12);
        assert!((f.r_squared.unwrap() - 12.0 / 13.0).abs() < 1e-12);
        assert!((f.rms_residual_mpa - (2.0f64 / 9.0).sqrt()).abs() < 1e-12);
        assert!((f.max_residual_mpa - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn one_confinement_is_not_fitted() {
        let pts = [point("a", 2.0, 2.0, 30.0), point("b", 2.0, 2.01, 31.0)];
        assert_eq!(
            fit(&pts),
            Err(EnvelopeError::TooFewConfinements {
                distinct: 1,
                runs: 2
            })
        );
        assert!(matches!(
            fit(&[point("a", 0.0, 0.0, 30.0), point("b", 2.0, 2.0, 29.0)]),
            Err(EnvelopeError::SlopeBelowOne { .. })
        ));
        assert_eq!(
            fit(&[point("a", 0.0, 1.0, 30.0), point("b", 2.0, 1.0, 31.0)]),
            Err(EnvelopeError::NoSpread { runs: 2 })
        );
        let e = fit(&[point("a", 0.0, 0.0, f64::NAN), point("b", 2.0, 2.0, 29.0)]);
        assert!(matches!(e, Err(EnvelopeError::NotFinite { .. })));
    }

    #[test]
    fn kupfers_envelope_closed_forms() {
        assert_eq!(kupfer_sigma1(0.0), 1.0);
        // Equal biaxial compression: 4.65 / 4 = 1.1625 (their 16 % above uniaxial).
        assert!((kupfer_sigma1(1.0) - 1.1625).abs() < 1e-15);
        // a = 0.5: sigma_2/f_c = 0.5 x 2.825/2.25, sigma_1/f_c = 2.825/2.25.
        let x = 0.5 * 2.825 / 2.25;
        assert!((kupfer_at(x).unwrap() - 2.825 / 2.25).abs() < 1e-12);
        assert_eq!(kupfer_at(0.0), Some(1.0));
        assert_eq!(kupfer_at(1.2), None);
    }
}
