//! convergence.png: |relative error| of E, peak (and nu) against the trial number, log scale,
//! with the tolerance as a dashed line.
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
    let series: Vec<Series> = ["E", "peak", "nu"]
        .iter()
        .zip([BLUE, RED, RGBColor(0, 140, 0)])
        .enumerate()
        .filter(|(i, _)| *i < 2 || cal.targets.poisson_ratio.is_some())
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
                    .map_or(String::new(), |nu| format!(", nu {nu}")),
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
