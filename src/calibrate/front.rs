//! The front scan: when a tensile target is out of reach (or on request), the best trial's
//! moduli and cohesion are run at a few bond tensile-strength-to-cohesion ratios, each
//! measuring the compressive peak and the tensile strength. The compressive-to-tensile
//! ratios they reach are the front the model can reach with its mortar strengths alone:
//! bonded disks are known to stall near 4 where concrete has 10-12.
use super::{CalibrateOptions, Calibration, Point, Trial, TrialRunner};
use crate::config::Materials;
use crate::error::Result;
use serde::Serialize;

/// Concrete's compressive-to-splitting strength ratio, for the report.
pub const CONCRETE_RATIO: (f64, f64) = (10.0, 12.0);

/// One point of the front scan.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct FrontPoint {
    /// Mortar bond tensile strength over cohesion of the point.
    pub tensile_to_cohesion: f64,
    /// The mortar bond tensile strength and cohesion it ran with (MPa).
    pub bond_tensile_strength_mpa: f64,
    pub cohesion_mpa: f64,
    pub youngs_modulus_gpa: f64,
    pub peak_stress_mpa: f64,
    /// The splitting or direct tensile strength its tensile run measured (MPa).
    pub tensile_strength_mpa: f64,
    /// peak / tensile strength.
    pub compressive_to_tensile: f64,
    /// Wall time of its two runs, summed.
    pub seconds: f64,
}

/// Run the front of `cal`'s best trial `best` (at its moduli, cohesion and stiffness ratio)
/// over `opts.front_ratios`, into `cal.front` (failed points into `cal.front_failures`),
/// with a one-line summary in `cal.front_summary`.
pub(super) fn scan(
    opts: &CalibrateOptions,
    trials: &mut TrialRunner<'_>,
    best: &Trial,
    start: &Materials,
    cal: &mut Calibration,
    progress: &mut dyn FnMut(&str),
) -> Result<()> {
    let cohesion = start.mortar.cohesion_mpa * best.point.strength_factor;
    let t0 = start.mortar.tensile_strength_mpa;
    let pts: Vec<Point> = opts
        .front_ratios
        .iter()
        .map(|r| Point {
            tensile_factor: Some(r * cohesion / t0),
            ..best.point
        })
        .collect();
    progress(&format!(
        "front: {} tensile/cohesion ratios at the best trial's moduli (x{:.4}) and cohesion {cohesion:.3} MPa",
        pts.len(),
        best.point.modulus_factor
    ));
    let results = trials.run_each(&pts, progress);
    for (&ratio, res) in opts.front_ratios.iter().zip(results) {
        match res {
            Ok((r, seconds)) => {
                let ft = r.tensile_strength_mpa.unwrap_or(f64::NAN);
                cal.front.push(FrontPoint {
                    tensile_to_cohesion: ratio,
                    bond_tensile_strength_mpa: ratio * cohesion,
                    cohesion_mpa: cohesion,
                    youngs_modulus_gpa: r.youngs_modulus_gpa,
                    peak_stress_mpa: r.peak_stress_mpa,
                    tensile_strength_mpa: ft,
                    compressive_to_tensile: r.peak_stress_mpa / ft,
                    seconds,
                });
            }
            Err(e) => cal
                .front_failures
                .push(format!("tensile/cohesion {ratio}: {e}")),
        }
    }
    let target = opts
        .targets
        .tensile
        .map(|t| opts.targets.peak_stress_mpa / t.strength_mpa);
    cal.front_summary = Some(summary(&cal.front, target));
    for line in table(&cal.front) {
        progress(&line);
    }
    if let Some(s) = &cal.front_summary {
        progress(s);
    }
    Ok(())
}

/// The front as a Markdown table, one line each.
pub fn table(front: &[FrontPoint]) -> Vec<String> {
    let mut v = vec![
        "| tensile / cohesion | bond tensile strength (MPa) | E (GPa) | peak (MPa) | tensile strength (MPa) | peak / tensile |".to_string(),
        "|---|---|---|---|---|---|".to_string(),
    ];
    for p in front {
        v.push(format!(
            "| {} | {:.3} | {:.2} | {:.2} | {:.3} | {:.2} |",
            p.tensile_to_cohesion,
            p.bond_tensile_strength_mpa,
            p.youngs_modulus_gpa,
            p.peak_stress_mpa,
            p.tensile_strength_mpa,
            p.compressive_to_tensile
        ));
    }
    v
}

/// "front: peak/tensile 3.94-6.10 (tensile/cohesion 1 .. 0.1); the target 10.86 is out of
/// reach (concrete: 10-12)".
pub fn summary(front: &[FrontPoint], target_ratio: Option<f64>) -> String {
    let ok: Vec<&FrontPoint> = front
        .iter()
        .filter(|p| p.compressive_to_tensile.is_finite())
        .collect();
    let by = |a: &&&FrontPoint, b: &&&FrontPoint| {
        a.compressive_to_tensile
            .total_cmp(&b.compressive_to_tensile)
    };
    let (Some(lo), Some(hi)) = (ok.iter().min_by(by), ok.iter().max_by(by)) else {
        return "front: no point finished".into();
    };
    let verdict = match target_ratio {
        Some(t) if t >= lo.compressive_to_tensile && t <= hi.compressive_to_tensile => {
            format!("the target {t:.2} lies within it")
        }
        Some(t) => format!("the target {t:.2} is out of reach"),
        None => "no target ratio".into(),
    };
    format!(
        "front: peak/tensile {:.2}-{:.2} (lowest at tensile/cohesion {}, highest at {}); {verdict} (concrete: {}-{})",
        lo.compressive_to_tensile,
        hi.compressive_to_tensile,
        lo.tensile_to_cohesion,
        hi.tensile_to_cohesion,
        CONCRETE_RATIO.0,
        CONCRETE_RATIO.1
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(ratio: f64, peak: f64, ft: f64) -> FrontPoint {
        FrontPoint {
            tensile_to_cohesion: ratio,
            bond_tensile_strength_mpa: 20.0 * ratio,
            cohesion_mpa: 20.0,
            youngs_modulus_gpa: 30.0,
            peak_stress_mpa: peak,
            tensile_strength_mpa: ft,
            compressive_to_tensile: peak / ft,
            seconds: 1.0,
        }
    }

    #[test]
    fn summary_names_the_reachable_ratios_and_the_verdict() {
        let front = [pt(0.1, 10.0, 1.0), pt(0.5, 20.0, 4.0), pt(1.0, 24.0, 6.0)];
        let s = summary(&front, Some(10.86));
        assert!(s.contains("peak/tensile 4.00-10.00"), "{s}");
        assert!(
            s.contains("lowest at tensile/cohesion 1, highest at 0.1"),
            "{s}"
        );
        assert!(s.contains("the target 10.86 is out of reach"), "{s}");
        let s = summary(&front, Some(5.0));
        assert!(s.contains("lies within it"), "{s}");
        assert_eq!(summary(&[], Some(5.0)), "front: no point finished");
        let t = table(&front);
        assert_eq!(t.len(), 5);
        assert_eq!(t[2], "| 0.1 | 2.000 | 30.00 | 10.00 | 1.000 | 10.00 |");
    }
}
