//! convergence.png: |relative error| of E, peak (and nu, tensile strength) against the trial
//! number, log scale, with the tolerance as a dashed line; front.png: the compressive-to-
//! tensile strength ratio of the front scan against the bond tensile-to-cohesion ratio.
use super::Calibration;
use crate::error::{Error, Result};
use std::path::Path;

/// Name, colour, (trial, |relative error|) points.
type Series = (&'static str, plotters::style::RGBColor, Vec<(f64, f64)>);

/// Draw the convergence figure of `cal` into `path`.
pub fn convergence(path: &Path, cal: &Calibration) -> Result<()> {
    use plotters::prelude::*;
    // A font that fails to register only loses the labels.
    crate::plot::ensure_font();
    let err = |e: String| Error::Other(format!("{}: plot: {e}", path.display()));
    let floor = 1e-4;
    let n = cal.trials.len();
    let colors = [BLUE, RED, RGBColor(0, 140, 0), RGBColor(200, 120, 0)];
    let names = super::solver::error_names(&cal.targets);
    let series: Vec<Series> = names
        .iter()
        .zip(colors)
        .enumerate()
        .map(|(i, (name, color))| {
            let pts = cal
                .trials
                .iter()
                .filter_map(|t| {
                    let e = t.relative_errors.get(i)?.abs();
                    e.is_finite().then_some((t.trial as f64, e.max(floor)))
                })
                .collect();
            (*name, color, pts)
        })
        .collect();
    let top = series
        .iter()
        .flat_map(|s| s.2.iter().map(|p| p.1))
        .fold(cal.tolerance, f64::max)
        * 2.0;
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Calibration: target E {} GPa, peak {} MPa{} ({})",
                cal.targets.youngs_modulus_gpa,
                cal.targets.peak_stress_mpa,
                cal.targets
                    .poisson_ratio
                    .map_or(String::new(), |nu| format!(", nu {nu}"))
                    + &cal
                        .targets
                        .tensile
                        .map_or(String::new(), |t| format!(", f_t {}", t.strength_mpa)),
                if cal.converged {
                    "converged"
                } else {
                    "not converged"
                }
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.5..n as f64 + 0.5, (floor..top).log_scale())
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("trial")
        .y_desc("|measured / target - 1|")
        .x_labels(n.min(20))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    chart
        .draw_series(DashedLineSeries::new(
            vec![(0.5, cal.tolerance), (n as f64 + 0.5, cal.tolerance)],
            6,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(|e| err(e.to_string()))?
        .label(format!("tolerance {}", cal.tolerance))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for (name, color, pts) in series {
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .map_err(|e| err(e.to_string()))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Draw the front scan of `cal` into `path`: peak / tensile strength against the bond
/// tensile-to-cohesion ratio (log scale), the target ratio dashed, concrete's 10-12 shaded.
pub fn front(path: &Path, cal: &Calibration) -> Result<()> {
    use plotters::prelude::*;
    crate::plot::ensure_font();
    let err = |e: String| Error::Other(format!("{}: plot: {e}", path.display()));
    let pts: Vec<(f64, f64)> = cal
        .front
        .iter()
        .filter(|p| p.compressive_to_tensile.is_finite())
        .map(|p| (p.tensile_to_cohesion, p.compressive_to_tensile))
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let target = cal
        .targets
        .tensile
        .map(|t| cal.targets.peak_stress_mpa / t.strength_mpa);
    let (c_lo, c_hi) = super::front::CONCRETE_RATIO;
    let x0 = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min) / 1.3;
    let x1 = pts.iter().map(|p| p.0).fold(0.0, f64::max) * 1.3;
    let y1 = pts.iter().map(|p| p.1).chain(target).fold(c_hi, f64::max) * 1.15;
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Reachable compressive / tensile strength ratio",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((x0..x1).log_scale(), 0.0..y1)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("mortar bond tensile strength / cohesion")
        .y_desc("compressive peak / tensile strength")
        .x_labels(6)
        // Log-scale ticks come out as 0.30000000000000004 unformatted.
        .x_label_formatter(&|x| format!("{x:.2}"))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x0, c_lo), (x1, c_hi)],
            RGBColor(200, 200, 200).mix(0.5).filled(),
        )))
        .map_err(|e| err(e.to_string()))?
        .label(format!("concrete {c_lo}-{c_hi}"))
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 5), (x + 20, y + 5)],
                RGBColor(200, 200, 200).filled(),
            )
        });
    if let Some(t) = target {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, t), (x1, t)],
                6,
                4,
                RED.stroke_width(1),
            ))
            .map_err(|e| err(e.to_string()))?
            .label(format!("target {t:.2}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    }
    chart
        .draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?
        .label("front (model)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(pts.iter().map(|&p| Circle::new(p, 4, BLUE.filled())))
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::{FrontPoint, Targets, TensileKind, TensileTarget};

    fn calibration(front: Vec<FrontPoint>) -> Calibration {
        Calibration {
            pipeline: "p".into(),
            specimen_pipeline: "p".into(),
            targets: Targets {
                youngs_modulus_gpa: 30.0,
                peak_stress_mpa: 38.0,
                poisson_ratio: None,
                tensile: Some(TensileTarget {
                    kind: TensileKind::Splitting,
                    strength_mpa: 3.5,
                }),
            },
            tolerance: 0.05,
            max_trials: 6,
            converged: false,
            best_trial: 1,
            stopped: None,
            jobs: 1,
            threads_per_trial: 1,
            total_seconds: 0.0,
            trials: Vec::new(),
            transfer: None,
            tensile_pipeline: None,
            front,
            front_failures: Vec::new(),
            front_summary: None,
        }
    }

    #[test]
    fn the_front_figure_is_drawn_and_skips_points_without_a_ratio() {
        let pt = |r: f64, q: f64| FrontPoint {
            tensile_to_cohesion: r,
            bond_tensile_strength_mpa: 30.0 * r,
            cohesion_mpa: 30.0,
            youngs_modulus_gpa: 30.0,
            peak_stress_mpa: 4.0 * q,
            tensile_strength_mpa: 4.0,
            compressive_to_tensile: q,
            seconds: 1.0,
        };
        let dir = std::env::temp_dir().join(format!("itzdem-front-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("front.png");
        let cal = calibration(vec![pt(0.1, 5.4), pt(0.35, 5.1), pt(1.0, 3.9)]);
        front(&path, &cal).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 10_000);
        // Only points without a finite ratio: nothing to draw, no file, no error.
        let none = dir.join("none.png");
        front(&none, &calibration(vec![pt(0.5, f64::NAN)])).unwrap();
        assert!(!none.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
