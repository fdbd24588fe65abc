//! PNG figures (plotters, bitmap backend, DejaVu Sans registered as "sans-serif"):
//!
//! * `stress_strain.png`: stress and cumulative cracks vs strain, stage bands, A-E (paper Fig. 5);
//! * `cracks_I.png` .. `cracks_V.png`: cumulative crack maps over the aggregate outlines,
//!   coloured by phase and mode (Fig. 6);
//! * `patterns_A.png` .. `patterns_E.png`: crack map with the two sides' mean displacement
//!   arrows at the representative clusters, coloured by pattern (Figs. 7-8);
//! * `angles.png`: histogram of the raw divergence angle per state;
//! * `volumetric.png`: stress vs axial, lateral and volumetric strain with sigma_ci, sigma_cd;
//! * `failure_index.png`: log10(1 - CDF) of the bonds' failure index per class at the
//!   frames nearest 50 % and 80 % of the peak and the last before it.
use super::curve::Curve;
use super::patterns::Pattern;
use super::{Report, RunData, STAGE_NAMES};
use crate::error::{Error, Result};
use crate::proto::{self, CrackMode};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

type DynResult<T = ()> = std::result::Result<T, Box<dyn std::error::Error>>;

use crate::plot::FONT;

/// Register the embedded font once; plotters' ab_glyph backend has no system fonts.
fn ensure_font() -> Result<()> {
    if crate::plot::ensure_font() {
        Ok(())
    } else {
        Err(Error::Other(
            "figures: could not register the DejaVu Sans font".into(),
        ))
    }
}

/// An axis range plotters can draw. Its tick search steps from `lo` to `hi` and never ends
/// when the step is below the rounding of the values (a 1e-5 span at 1e20) or the values are
/// not finite, which corrupt logs produce; such a figure is refused instead.
fn axis(lo: f64, hi: f64, what: &str) -> DynResult<std::ops::Range<f64>> {
    let mag = lo.abs().max(hi.abs());
    if lo.is_finite() && hi.is_finite() && hi > lo && mag < 1e12 && hi - lo > 1e-9 * mag {
        Ok(lo..hi)
    } else {
        Err(format!("{what} range [{lo:e}, {hi:e}] cannot be drawn (corrupt values?)").into())
    }
}

fn wrap(path: &Path, r: DynResult) -> Result<()> {
    r.map_err(|e| Error::Other(format!("{}: {e}", path.display())))
}

const STAGE_COLOURS: [RGBColor; 5] = [
    RGBColor(120, 200, 120),
    RGBColor(120, 170, 230),
    RGBColor(240, 200, 90),
    RGBColor(240, 140, 90),
    RGBColor(200, 120, 200),
];

/// Colour of a crack by phase group and mode.
fn crack_colour(c: &proto::Crack) -> RGBColor {
    let shear = CrackMode::try_from(c.mode) == Ok(CrackMode::Shear);
    match (c.contact_class, shear) {
        (1..=5, false) => RGBColor(220, 30, 30),
        (1..=5, true) => RGBColor(255, 150, 0),
        (6, false) => RGBColor(30, 80, 220),
        (6, true) => RGBColor(0, 190, 220),
        (0, false) => RGBColor(20, 140, 20),
        (0, true) => RGBColor(150, 200, 0),
        _ => RGBColor(0, 0, 0),
    }
}

const CRACK_LEGEND: [(&str, RGBColor); 6] = [
    ("ITZ tensile", RGBColor(220, 30, 30)),
    ("ITZ shear", RGBColor(255, 150, 0)),
    ("mortar tensile", RGBColor(30, 80, 220)),
    ("mortar shear", RGBColor(0, 190, 220)),
    ("aggregate tensile", RGBColor(20, 140, 20)),
    ("aggregate shear", RGBColor(150, 200, 0)),
];

pub fn pattern_colour(p: Pattern) -> RGBColor {
    match p {
        Pattern::TensileCompliant => RGBColor(20, 160, 20),
        Pattern::TensileOpposite => RGBColor(30, 80, 220),
        Pattern::MixedTensileShear => RGBColor(240, 140, 0),
        Pattern::ShearOpposite => RGBColor(210, 20, 20),
    }
}

/// Write every figure into `dir`; returns the file names written.
pub fn write_all(report: &Report, data: &RunData, dir: &Path) -> Result<Vec<String>> {
    ensure_font()?;
    let mut written = Vec::new();
    let curve = Curve::new(data.stress, report.config.stages.peak_confirm_drop);
    let mut cracks: Vec<&proto::Crack> = data.cracks.iter().collect();
    cracks.sort_by_key(|c| c.step);
    if let Some(curve) = &curve {
        let p = dir.join("stress_strain.png");
        wrap(&p, stress_strain(&p, report, curve, &cracks))?;
        written.push("stress_strain.png".to_string());
        if report.thresholds.is_some() {
            let p = dir.join("volumetric.png");
            wrap(&p, volumetric(&p, report, curve))?;
            written.push("volumetric.png".to_string());
        }
    }
    for (k, st) in report.stages.iter().enumerate() {
        let Some(end) = st.end_step else { continue };
        let name = format!("cracks_{}.png", STAGE_NAMES[k]);
        let p = dir.join(&name);
        let title = format!(
            "Stage {}: cracks up to strain {:.3} % ({} cracks)",
            st.name,
            st.end_strain.unwrap_or(0.0) * 100.0,
            st.cracks.total
        );
        let upto: Vec<&proto::Crack> = cracks
            .iter()
            .copied()
            .filter(|c| (c.step as f64) <= end)
            .collect();
        wrap(&p, crack_map(&p, report, data, &upto, &title, None))?;
        written.push(name);
    }
    for st in &report.states {
        let Some(fs) = st.frame_step else { continue };
        let name = format!("patterns_{}.png", st.label);
        let p = dir.join(&name);
        let title = format!(
            "State {} ({}): strain {:.3} %, {:.1} MPa, {} cracks",
            st.label,
            st.definition,
            st.frame_strain.unwrap_or(0.0) * 100.0,
            st.stress_mpa.unwrap_or(0.0),
            st.cracks
        );
        let upto: Vec<&proto::Crack> = cracks.iter().copied().filter(|c| c.step <= fs).collect();
        wrap(&p, crack_map(&p, report, data, &upto, &title, Some(st)))?;
        written.push(name);
    }
    if report.states.iter().any(|s| s.reached) {
        let p = dir.join("angles.png");
        wrap(&p, angles(&p, report))?;
        written.push("angles.png".to_string());
    }
    Ok(written)
}

fn stress_strain(path: &Path, r: &Report, c: &Curve, cracks: &[&proto::Crack]) -> DynResult {
    let root = BitMapBackend::new(path, (1200, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let xmax = c
        .pts
        .iter()
        .map(|p| p.strain)
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 100.0
        * 1.02;
    let xmin = c.pts.iter().map(|p| p.strain).fold(0.0f64, f64::min) * 100.0;
    let ymax = c
        .pts
        .iter()
        .map(|p| p.stress_mpa)
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 1.1;
    let ymin = c.pts.iter().map(|p| p.stress_mpa).fold(0.0f64, f64::min);
    let cmax = (cracks.len() as f64).max(1.0) * 1.1;
    // A Brazilian test's curve is its splitting stress against the platen approach over D.
    let (stress_name, strain_name) = match r.kind.as_deref() {
        Some("brazilian") => ("splitting stress 2P/(pi D t)", "platen approach / D"),
        Some("direct_tension") => ("tensile stress", "elongation / height"),
        _ => ("axial stress", "axial strain"),
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Stress, cracks and stages vs {strain_name}"),
            (FONT, 28),
        )
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .right_y_label_area_size(90)
        .build_cartesian_2d(
            axis(xmin, xmax, "strain axis")?,
            axis(ymin, ymax, "stress axis")?,
        )?
        .set_secondary_coord(axis(xmin, xmax, "strain axis")?, 0.0..cmax);
    chart
        .configure_mesh()
        .x_desc(format!("{strain_name} (%)"))
        .y_desc(format!("{stress_name} (MPa)"))
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;
    chart
        .configure_secondary_axes()
        .y_desc("cumulative cracks")
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;
    // Stage bands.
    let mut lo = xmin;
    for (k, st) in r.stages.iter().enumerate() {
        let Some(end) = st.end_strain else { break };
        let hi = end * 100.0;
        let col = STAGE_COLOURS[k];
        chart.draw_series(std::iter::once(Rectangle::new(
            [(lo, ymin), (hi, ymax)],
            col.mix(0.18).filled(),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            st.name.clone(),
            (0.5 * (lo + hi), ymax * 0.97),
            (FONT, 20).into_font().color(&BLACK),
        )))?;
        lo = hi;
    }
    chart
        .draw_series(LineSeries::new(
            c.pts.iter().map(|p| (p.strain * 100.0, p.stress_mpa)),
            BLUE.stroke_width(2),
        ))?
        .label(stress_name)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    // Cumulative cracks as a step curve on crack strains.
    let mut cum = Vec::with_capacity(cracks.len() + 1);
    cum.push((xmin, 0.0));
    for (k, cr) in cracks.iter().enumerate() {
        if cr.axial_strain.is_finite() {
            let e = cr.axial_strain * 100.0;
            cum.push((e, k as f64));
            cum.push((e, (k + 1) as f64));
        }
    }
    cum.push((xmax, cracks.len() as f64));
    chart
        .draw_secondary_series(LineSeries::new(cum, RED.stroke_width(2)))?
        .label("cumulative cracks")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    for st in r.states.iter().filter(|s| s.reached) {
        let (Some(e), Some(s)) = (st.strain, st.stress_mpa) else {
            continue;
        };
        chart.draw_series(std::iter::once(
            EmptyElement::at((e * 100.0, s))
                + Circle::new((0, 0), 6, BLACK.filled())
                + Text::new(st.label.clone(), (8, -24), (FONT, 22).into_font()),
        ))?;
    }
    series_legend(&mut chart, SeriesLabelPosition::UpperLeft, 18)?;
    root.present()?;
    Ok(())
}

/// The legend of a chart's labelled series, on a light box.
fn series_legend<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    at: SeriesLabelPosition,
    font_px: u32,
) -> DynResult {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, font_px))
        .draw()?;
    Ok(())
}

fn draw_legend(
    root: &DrawingArea<BitMapBackend, Shift>,
    items: &[(&str, RGBColor)],
    x: i32,
    y: i32,
) -> DynResult {
    for (k, (name, col)) in items.iter().enumerate() {
        let yy = y + 22 * k as i32;
        root.draw(&Rectangle::new([(x, yy), (x + 16, yy + 14)], col.filled()))?;
        root.draw(&Text::new(
            name.to_string(),
            (x + 22, yy - 1),
            (FONT, 16).into_font(),
        ))?;
    }
    Ok(())
}

/// The crack map's chart: specimen coordinates in mm.
type MapChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn crack_map(
    path: &Path,
    r: &Report,
    data: &RunData,
    cracks: &[&proto::Crack],
    title: &str,
    state: Option<&super::StateReport>,
) -> DynResult {
    let e = r.specimen.extent;
    let (w, h) = (e.width() * 1e3, e.height() * 1e3);
    let plot_h = 1100u32;
    let plot_w = ((plot_h as f64 * w / h).round() as u32).clamp(200, 2400);
    let legend_w = 230u32;
    let root = BitMapBackend::new(path, (plot_w + legend_w + 90, plot_h + 110)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(plot_w + 90);
    let mut chart = ChartBuilder::on(&left)
        .caption(title, (FONT, 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(
            axis(e.x0 * 1e3, e.x1 * 1e3, "specimen x")?,
            axis(e.y0 * 1e3, e.y1 * 1e3, "specimen y")?,
        )?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (mm)")
        .y_desc("y (mm)")
        .label_style((FONT, 14))
        .draw()?;
    draw_aggregate_outlines(&mut chart, data)?;
    let mm_per_px = h / plot_h as f64;
    draw_crack_segments(&mut chart, cracks, mm_per_px, state.is_some())?;
    if let Some(st) = state {
        draw_site_arrows(&mut chart, st, h)?;
        draw_site_legend(&right, st)?;
    } else {
        draw_legend(&right, &CRACK_LEGEND, 10, 60)?;
    }
    root.present()?;
    Ok(())
}

/// The aggregates as grey polygons with a darker outline.
fn draw_aggregate_outlines(chart: &mut MapChart, data: &RunData) -> DynResult {
    let grey = RGBColor(225, 225, 225);
    for a in &data.specimen.aggregates {
        let n = a.vx.len().min(a.vy.len());
        if n < 3 {
            continue;
        }
        let pts: Vec<(f64, f64)> = (0..n).map(|i| (a.vx[i] * 1e3, a.vy[i] * 1e3)).collect();
        chart.draw_series(std::iter::once(Polygon::new(pts.clone(), grey.filled())))?;
        let mut closed = pts;
        closed.push(closed[0]);
        chart.draw_series(std::iter::once(PathElement::new(
            closed,
            RGBColor(150, 150, 150),
        )))?;
    }
    Ok(())
}

/// Crack segments: true length, at least ~3 px so single cracks stay visible; coloured by
/// phase and mode, or all grey when `dim` (under the pattern arrows).
fn draw_crack_segments(
    chart: &mut MapChart,
    cracks: &[&proto::Crack],
    mm_per_px: f64,
    dim: bool,
) -> DynResult {
    chart.draw_series(
        cracks
            .iter()
            .filter(|c| c.x.is_finite() && c.y.is_finite())
            .map(|c| {
                let len = (c.width * 1e3).max(3.0 * mm_per_px);
                let t = super::cracks::tangent_angle(c.normal_angle);
                let (dx, dy) = (0.5 * len * t.cos(), 0.5 * len * t.sin());
                let (x, y) = (c.x * 1e3, c.y * 1e3);
                let col = if dim {
                    RGBColor(110, 110, 110)
                } else {
                    crack_colour(c)
                };
                PathElement::new(
                    vec![(x - dx, y - dy), (x + dx, y + dy)],
                    col.stroke_width(2),
                )
            }),
    )?;
    Ok(())
}

/// At each representative site the two sides' mean displacement arrows and a numbered dot,
/// coloured by pattern; the longest mean vector becomes 6 % of the height `h` (mm).
fn draw_site_arrows(chart: &mut MapChart, st: &super::StateReport, h: f64) -> DynResult {
    let umax = st
        .representative
        .iter()
        .flat_map(|r| [r.measurement.mean_a, r.measurement.mean_b])
        .map(|u| u[0].hypot(u[1]))
        .fold(0.0f64, f64::max);
    let scale = if umax > 0.0 {
        0.06 * h / (umax * 1e3)
    } else {
        0.0
    };
    for rep in &st.representative {
        let m = &rep.measurement;
        let col = m.pattern.map_or(BLACK, pattern_colour);
        for (c, u) in [(m.centroid_a, m.mean_a), (m.centroid_b, m.mean_b)] {
            let (x0, y0) = (c[0] * 1e3, c[1] * 1e3);
            let (x1, y1) = (x0 + u[0] * 1e3 * scale, y0 + u[1] * 1e3 * scale);
            draw_arrow(chart, (x0, y0), (x1, y1), col, h)?;
        }
        chart.draw_series(std::iter::once(
            EmptyElement::at((m.centre[0] * 1e3, m.centre[1] * 1e3))
                + Circle::new((0, 0), 5, col.filled())
                + Text::new(
                    rep.number.to_string(),
                    (7, -18),
                    (FONT, 18).into_font().color(&col),
                ),
        ))?;
    }
    Ok(())
}

/// An arrow from `(x0, y0)` to `(x1, y1)`: the shaft and, if it has a length, a head of 30 %
/// of it, at most 1.5 % of the height `h`.
fn draw_arrow(
    chart: &mut MapChart,
    (x0, y0): (f64, f64),
    (x1, y1): (f64, f64),
    col: RGBColor,
    h: f64,
) -> DynResult {
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(x0, y0), (x1, y1)],
        col.stroke_width(3),
    )))?;
    let (ax, ay) = (x1 - x0, y1 - y0);
    let l = ax.hypot(ay);
    if l > 0.0 {
        let hl = (0.3 * l).min(0.015 * h);
        let (ux, uy) = (ax / l, ay / l);
        for s in [-1.0, 1.0] {
            let (hx, hy) = (
                x1 - hl * (ux * 0.866 - s * uy * 0.5),
                y1 - hl * (uy * 0.866 + s * ux * 0.5),
            );
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x1, y1), (hx, hy)],
                col.stroke_width(3),
            )))?;
        }
    }
    Ok(())
}

/// The pattern colours and, per representative site, its cluster size, local crack count
/// and angle.
fn draw_site_legend(
    right: &DrawingArea<BitMapBackend, Shift>,
    st: &super::StateReport,
) -> DynResult {
    let items: Vec<(&str, RGBColor)> = Pattern::ALL
        .iter()
        .map(|p| (p.name(), pattern_colour(*p)))
        .collect();
    draw_legend(right, &items, 10, 60)?;
    let mut y = 60 + 22 * 5;
    right.draw(&Text::new(
        "sites (cluster/local cracks, theta):",
        (10, y),
        (FONT, 15).into_font(),
    ))?;
    for rep in &st.representative {
        y += 20;
        let m = &rep.measurement;
        let txt = format!(
            "{}: {}/{} {:.0} deg",
            rep.number,
            rep.cluster_size,
            rep.local_cracks,
            m.theta_deg.unwrap_or(f64::NAN)
        );
        right.draw(&Text::new(txt, (10, y), (FONT, 15).into_font()))?;
    }
    Ok(())
}

fn angles(path: &Path, r: &Report) -> DynResult {
    let root = BitMapBackend::new(path, (1500, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, r.states.len().max(1)));
    let t = r.config.patterns.angle_thresholds_deg;
    for (st, area) in r.states.iter().zip(panels.iter()) {
        let mut bins = [0u32; 18];
        for a in &st.angles_deg {
            if a.is_finite() {
                bins[((a / 10.0).floor() as usize).min(17)] += 1;
            }
        }
        let ymax = bins.iter().copied().max().unwrap_or(0).max(1) as f64 * 1.1;
        let cap = match st.mean_angle_deg {
            Some(m) => format!("{}: n={}, mean {:.0} deg", st.label, st.angles_deg.len(), m),
            None => format!("{}: no classified sites", st.label),
        };
        let mut chart = ChartBuilder::on(area)
            .caption(cap, (FONT, 18))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..180.0, 0.0..ymax)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("theta (deg)")
            .y_desc("clusters")
            .x_labels(7)
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        chart.draw_series(bins.iter().enumerate().map(|(k, &n)| {
            let mid = k as f64 * 10.0 + 5.0;
            let col = if mid < t[0] {
                pattern_colour(Pattern::TensileCompliant)
            } else if mid < t[1] {
                pattern_colour(Pattern::TensileOpposite)
            } else if mid < t[2] {
                pattern_colour(Pattern::MixedTensileShear)
            } else {
                pattern_colour(Pattern::ShearOpposite)
            };
            Rectangle::new(
                [
                    (k as f64 * 10.0 + 0.5, 0.0),
                    (k as f64 * 10.0 + 9.5, n as f64),
                ],
                col.mix(0.8).filled(),
            )
        }))?;
        for th in t {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(th, 0.0), (th, ymax)],
                BLACK.stroke_width(1),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Colours of the contact classes in index order (aggregate, ITZ 1-5, mortar).
const CLASS_COLOURS: [RGBColor; 7] = [
    RGBColor(20, 140, 20),
    RGBColor(220, 30, 30),
    RGBColor(240, 110, 20),
    RGBColor(230, 170, 0),
    RGBColor(170, 90, 200),
    RGBColor(120, 60, 30),
    RGBColor(30, 80, 220),
];

/// `failure_index.png`: per drawn frame, log10 of the share of intact bonds of each class
/// whose failure index is at least x (log10(1 - CDF)), against x.
pub fn failure_index(path: &Path, frames: &[super::failure::Survival]) -> Result<()> {
    ensure_font()?;
    wrap(path, failure_index_panels(path, frames))
}

fn failure_index_panels(path: &Path, frames: &[super::failure::Survival]) -> DynResult {
    let n = frames.len().max(1) as u32;
    let root = BitMapBackend::new(path, (620 * n, 620)).into_drawing_area();
    root.fill(&WHITE)?;
    let most = frames
        .iter()
        .flat_map(|f| f.sorted.iter().map(Vec::len))
        .max()
        .unwrap_or(1)
        .max(2);
    let ymin = -(most as f64).log10().ceil();
    let xmax = frames
        .iter()
        .flat_map(|f| f.sorted.iter().filter_map(|v| v.last().copied()))
        .filter(|x| x.is_finite())
        .fold(1.0f64, f64::max);
    for (panel, fr) in root.split_evenly((1, n as usize)).iter().zip(frames) {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "step {}: {:.0} % of peak",
                    fr.step,
                    fr.fraction_of_peak * 100.0
                ),
                (FONT, 22),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(
                axis(0.0, xmax, "failure index")?,
                axis(ymin, 0.0, "log share")?,
            )?;
        chart
            .configure_mesh()
            .x_desc("failure index")
            .y_desc("log10(1 - CDF)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        for (k, v) in fr.sorted.iter().enumerate() {
            if v.is_empty() {
                continue;
            }
            let len = v.len();
            // Every point of the last 2,000 (the tail), a thinned rest.
            let stride = (len / 2000).max(1);
            let pts = v
                .iter()
                .enumerate()
                .filter(|(i, x)| x.is_finite() && (i % stride == 0 || i + 2000 >= len))
                .map(|(i, &x)| (x, (((len - i) as f64) / len as f64).log10()));
            let col = CLASS_COLOURS[k];
            let name = crate::material::ContactClass::ALL[k].key();
            chart
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))?
                .label(format!("{name} ({len})"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                });
        }
        series_legend(&mut chart, SeriesLabelPosition::LowerLeft, 15)?;
    }
    root.present()?;
    Ok(())
}

/// A strain of a curve point.
type StrainOf = fn(&super::curve::Point) -> f64;

/// `volumetric.png`: axial stress against axial, lateral and volumetric strain (2D,
/// `eps_v = eps_a - eps_l`, compaction positive) up to the end of the record, with sigma_ci
/// and sigma_cd as horizontal lines.
fn volumetric(path: &Path, r: &Report, c: &Curve) -> DynResult {
    let Some(t) = &r.thresholds else {
        return Ok(());
    };
    let root = BitMapBackend::new(path, (1200, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let series: [(&str, RGBColor, StrainOf); 3] = [
        ("axial", BLUE, |p| p.strain),
        ("lateral", RGBColor(0, 150, 0), |p| p.lateral),
        ("volumetric", RED, super::thresholds::volumetric),
    ];
    let xs = c
        .pts
        .iter()
        .flat_map(|p| series.iter().map(move |s| (s.2)(p) * 100.0));
    let (xmin, xmax) = xs.fold((0.0f64, 0.0f64), |m, x| (m.0.min(x), m.1.max(x)));
    let ymax = c
        .pts
        .iter()
        .map(|p| p.stress_mpa)
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 1.1;
    let ymin = c.pts.iter().map(|p| p.stress_mpa).fold(0.0f64, f64::min);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Axial stress vs axial, lateral and volumetric strain",
            (FONT, 28),
        )
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(
            axis(xmin * 1.05, xmax * 1.05, "strain axis")?,
            axis(ymin, ymax, "stress axis")?,
        )?;
    chart
        .configure_mesh()
        .x_desc("strain (%): axial shortening, lateral widening, volumetric compaction positive")
        .y_desc("axial stress (MPa)")
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 18))
        .draw()?;
    for (name, col, f) in series {
        chart
            .draw_series(LineSeries::new(
                c.pts.iter().map(|p| (f(p) * 100.0, p.stress_mpa)),
                col.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    let marks = [
        ("sigma_ci (vol)", t.sigma_ci_volumetric),
        ("sigma_ci (lat)", t.sigma_ci_lateral),
        ("sigma_cd", t.sigma_cd),
        ("1 % cracks", t.one_percent_cracks),
    ];
    for (k, (name, th)) in marks.iter().enumerate() {
        let Some(th) = th else { continue };
        let col = [BLACK, RGBColor(110, 110, 110), MAGENTA, CYAN][k];
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(xmin * 1.05, th.stress_mpa), (xmax * 1.05, th.stress_mpa)],
            col.stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("{name} {:.1} MPa", th.stress_mpa),
            (xmin * 1.05 + 0.02 * (xmax - xmin), th.stress_mpa),
            (FONT, 16).into_font().color(&col),
        )))?;
    }
    series_legend(&mut chart, SeriesLabelPosition::LowerRight, 18)?;
    root.present()?;
    Ok(())
}
