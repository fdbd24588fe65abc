//! report.json (schema: `schemas/report.schema.json`) and report.md with tables and the
//! figures embedded.
use super::cracks::CrackCounts;
use super::patterns::PatternCounts;
use super::{RunData, figures};
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::path::Path;

use super::{REPORT_SCHEMA_VERSION, Report};

/// serde default of [`Report::schema_version`]: a report without the key predates it.
pub(crate) fn schema_version_1() -> u32 {
    1
}

/// The schema version a parsed report.json declares: `schema_version`, else the
/// `report_version` of version 1, else 1.
pub fn schema_version_of(report: &serde_json::Value) -> Option<u64> {
    match report
        .get("schema_version")
        .or_else(|| report.get("report_version"))
    {
        None => Some(1),
        Some(v) => v.as_u64(),
    }
}

/// Refuses a parsed report.json (read from `path`) whose schema version is not a number or
/// newer than [`REPORT_SCHEMA_VERSION`].
pub fn check_schema_version(report: &serde_json::Value, path: &Path) -> Result<()> {
    match schema_version_of(report) {
        Some(v) if v <= u64::from(REPORT_SCHEMA_VERSION) => Ok(()),
        Some(v) => Err(Error::Other(format!(
            "{}: report schema_version {v} is newer than this build reads \
             ({REPORT_SCHEMA_VERSION}); read it with a newer itzdem",
            path.display()
        ))),
        None => Err(Error::Other(format!(
            "{}: report schema_version is not a whole number",
            path.display()
        ))),
    }
}

/// Read a report.json written by this or an older version (`levers` is read as
/// `approximations`, `report_version` as `schema_version`). A report of a newer schema
/// version, or one that does not parse, is an error naming the file.
pub fn read_report(path: &Path) -> Result<Report> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let value: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| Error::Other(format!("{}: not JSON: {e}", path.display())))?;
    check_schema_version(&value, path)?;
    serde_json::from_value(value)
        .map_err(|e| Error::Other(format!("{}: not an itzdem report: {e}", path.display())))
}

/// Write `report.json`, the PNG figures and `report.md` into `out_dir` (created if missing).
pub fn write_outputs(report: &Report, data: &RunData, out_dir: &Path) -> Result<()> {
    write_outputs_with(report, data, out_dir, &[])
}

/// [`write_outputs`], and `failure_index.png` of the frames `survival` (none: no figure).
pub fn write_outputs_with(
    report: &Report,
    data: &RunData,
    out_dir: &Path,
    survival: &[super::failure::Survival],
) -> Result<()> {
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let json = serde_json::to_string_pretty(report)
        .map_err(|e| Error::Other(format!("report.json: {e}")))?;
    let p = out_dir.join("report.json");
    std::fs::write(&p, json + "\n").map_err(|e| Error::io(&p, e))?;
    let mut figs = figures::write_all(report, data, out_dir)?;
    if !survival.is_empty() {
        figures::failure_index(&out_dir.join("failure_index.png"), survival)?;
        figs.push("failure_index.png".to_string());
    }
    let p = out_dir.join("report.md");
    std::fs::write(&p, markdown(report, &figs)).map_err(|e| Error::io(&p, e))?;
    Ok(())
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.prec$}"),
        _ => "-".into(),
    }
}

fn pct(v: Option<f64>) -> String {
    opt(v.map(|x| x * 100.0), 4)
}

fn counts_cells(c: &CrackCounts) -> String {
    format!(
        "{} | {} | {} | {} | {} | {} | {} | {} | {} | {}",
        c.total, c.tensile, c.shear, c.aggregate, c.itz1, c.itz2, c.itz3, c.itz4, c.itz5, c.mortar
    )
}

fn pattern_cells(p: &PatternCounts) -> String {
    format!(
        "{} | {} | {} | {} | {} | {}",
        p.tensile_compliant,
        p.tensile_opposite,
        p.mixed_tensile_shear,
        p.shear_opposite,
        p.unclassified,
        p.no_relative_motion
    )
}

/// A table header row and its separator.
fn header(s: &mut String, row: &str) {
    let cols = row.matches('|').count().saturating_sub(1);
    let _ = writeln!(s, "{row}\n|{}", "---|".repeat(cols));
}

/// The Markdown report; `figures` are the PNG names written beside it.
pub fn markdown(r: &Report, figures: &[String]) -> String {
    let mut s = String::new();
    curve_table(&mut s, r);
    threshold_table(&mut s, r);
    stage_tables(&mut s, r);
    failure_index_tables(&mut s, r);
    energy_table(&mut s, r);
    state_tables(&mut s, r);
    run_table(&mut s, r);
    warnings_and_figures(&mut s, r, figures);
    s
}

/// Title, the incomplete-record note and the curve's headline numbers.
fn curve_table(s: &mut String, r: &Report) {
    let _ = writeln!(s, "# itzdem run analysis\n");
    if let Some(t) = &r.truncated {
        let _ = writeln!(s, "> **Incomplete record:** {t}\n");
    }
    let _ = writeln!(s, "## Stress-strain curve\n");
    use super::brazilian::Strength;
    match &r.strength {
        Some(Strength::Brazilian(b)) => {
            let _ = writeln!(
                s,
                "Brazilian splitting test: the stress is 2P/(pi D t), the strain the platen \
                 approach over D = {:.1} mm.\n",
                b.diameter_m * 1e3
            );
        }
        Some(Strength::Biaxial(b)) => {
            let _ = writeln!(
                s,
                "Biaxial compression at a set confining stress of {:.3} MPa: the stress is \
                 sigma_1; at the peak the walls applied {:.3} MPa (deviator {:.3} MPa), and up \
                 to it at most {:.4} MPa off the set value.\n",
                b.confining_set_mpa,
                b.confining_at_peak_mpa,
                b.peak_deviator_mpa,
                b.confining_max_deviation_to_peak_mpa
            );
        }
        Some(Strength::Tension(_)) => {
            let _ = writeln!(
                s,
                "Direct tension: the stress is the grips' mean pull over width x t, the strain \
                 their separation change over the free length between them.\n"
            );
        }
        None => {}
    }
    let _ = writeln!(s, "| quantity | value |\n|---|---|");
    if let Some(Strength::Tension(t)) = &r.strength {
        let opt =
            |v: Option<f64>, scale: f64| v.map_or("-".to_string(), |v| format!("{:.3}", v * scale));
        let _ = writeln!(
            s,
            "| tensile strength f_t (MPa) | {:.3} |\n| tensile E (GPa) | {} |\n\
             | fracture energy G_F (N/m), after the peak | {:.2}, {:.2} |\n\
             | characteristic length E G_F / f_t^2 (mm) | {} |\n\
             | softening branch ends at (x peak) | {:.3} |",
            t.tensile_strength_mpa,
            opt(t.tensile_modulus_gpa, 1.0),
            t.fracture_energy_n_per_m,
            t.post_peak_energy_n_per_m,
            opt(t.characteristic_length_m, 1e3),
            t.final_fraction_of_peak
        );
    }
    if let Some(Strength::Brazilian(b)) = &r.strength {
        let _ = writeln!(
            s,
            "| splitting tensile strength f_t (MPa) | {:.3} |\n| peak load P (kN per m) | {:.1} |",
            b.splitting_tensile_mpa,
            b.peak_load_n_per_m * 1e-3
        );
        let share = b
            .central_crack_share_to_peak
            .map_or("-".to_string(), |v| format!("{:.1} %", v * 100.0));
        let _ = writeln!(
            s,
            "| cracks up to the peak; within 0.1 D of the loaded diameter | {}; {share} |",
            b.cracks_to_peak
        );
    }
    let _ = writeln!(
        s,
        "| peak stress (MPa) | {:.3}{} |",
        r.peak_stress_mpa,
        if r.peak_reached {
            ""
        } else {
            " (largest recorded; peak not reached)"
        }
    );
    let _ = writeln!(s, "| peak strain (%) | {:.4} |", r.peak_strain * 100.0);
    let m = &r.config.modulus;
    let _ = writeln!(
        s,
        "| Young's modulus, 2D secant {:.0}-{:.0} % of peak (GPa) | {} |",
        m.lower_fraction * 100.0,
        m.upper_fraction * 100.0,
        opt(r.youngs_modulus_gpa, 2)
    );
    let _ = writeln!(
        s,
        "| Poisson's ratio, 2D, same range | {} |",
        opt(r.poisson_ratio, 3)
    );
    let _ = writeln!(
        s,
        "| final strain (%) / stress (MPa) | {:.4} / {:.3} |",
        r.final_strain * 100.0,
        r.final_stress_mpa
    );
    let _ = writeln!(
        s,
        "| stress samples / particle frames | {} / {} |",
        r.stress_samples, r.particle_frames
    );
    let _ = writeln!(
        s,
        "| cracks: total / tensile / shear | {} / {} / {} |\n",
        r.cracks.total, r.cracks.tensile, r.cracks.shear
    );
}

/// Stages I-V: cumulative cracks at each end, then the new cracks of each stage.
/// sigma_ci, sigma_cd and the crack-count initiation.
fn threshold_table(s: &mut String, r: &Report) {
    let Some(t) = &r.thresholds else { return };
    let _ = writeln!(s, "\n## Crack thresholds (Martin & Chandler 1994)\n");
    header(
        s,
        "| threshold | stress (MPa) | of peak | axial strain (%) |",
    );
    let rows = [
        ("sigma_ci, crack volumetric strain", t.sigma_ci_volumetric),
        ("sigma_ci, lateral strain", t.sigma_ci_lateral),
        ("sigma_cd, volumetric reversal", t.sigma_cd),
        ("first crack", t.first_crack),
        ("1 % of the cracks at the peak", t.one_percent_cracks),
    ];
    for (name, th) in rows {
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            opt(th.map(|x| x.stress_mpa), 2),
            opt(th.map(|x| x.fraction_of_peak), 3),
            pct(th.map(|x| x.strain))
        );
    }
    let _ = writeln!(
        s,
        "\nLargest volumetric strain before the peak: {} %. {}",
        pct(t.max_volumetric_strain),
        t.definition
    );
}

/// The failure-index distributions of the frames [`super::failure::table_frames`] picks.
fn failure_index_tables(s: &mut String, r: &Report) {
    let Some(f) = &r.failure_index else { return };
    let _ = writeln!(s, "\n## Bond failure index before the peak\n");
    let _ = writeln!(
        s,
        "{} /bonds frames at or before the peak (all in report.json); shown: those bracketing \
         50 % and 80 % of the peak and the last. {}.\n",
        f.frames.len(),
        f.definition
    );
    for k in super::failure::table_frames(f) {
        let fr = &f.frames[k];
        let _ = writeln!(
            s,
            "Step {}, {:.2} MPa = {:.3} of the peak:\n",
            fr.step, fr.stress_mpa, fr.fraction_of_peak
        );
        header(
            s,
            "| class | intact | q0.5 | q0.9 | q0.99 | q0.999 | max | > 0.5 | > 0.8 | > 0.9 |",
        );
        for c in &fr.classes {
            let q = |i: usize| opt(c.quantiles.get(i).copied(), 3);
            let sh = |i: usize| format!("{:.2e}", c.share_above.get(i).copied().unwrap_or(0.0));
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                c.class,
                c.intact_bonds,
                q(0),
                q(1),
                q(2),
                q(3),
                opt(c.max, 3),
                sh(0),
                sh(1),
                sh(2)
            );
        }
        let _ = writeln!(s);
    }
}

/// The energy balance at the peak and at the end.
fn energy_table(s: &mut String, r: &Report) {
    let Some(e) = &r.energy else { return };
    let _ = writeln!(s, "\n## Energy balance (J for the thickness)\n");
    header(
        s,
        "| at | step | W boundary | strain linear | strain bond | kinetic | damping | friction | bond breaks | residual |",
    );
    for (name, t) in [("peak", &e.at_peak), ("end", &e.at_end)] {
        let _ = writeln!(
            s,
            "| {name} | {} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {:.3e} |",
            t.step,
            t.boundary_work,
            t.strain_linear,
            t.strain_bond,
            t.kinetic,
            t.damping,
            t.friction,
            t.released,
            t.residual
        );
    }
    let _ = writeln!(
        s,
        "\nStrain and kinetic energy at the start {:.4e} J; residual W - (dE_strain + dE_kin + \
         D_damp + D_fric + E_released) at most {:.2e} of W over {} samples (those with W >= 1 % \
         of the final W).",
        e.initial, e.max_relative_residual, e.samples
    );
}

fn stage_tables(s: &mut String, r: &Report) {
    let _ = writeln!(s, "## Stages (paper 4.1)\n");
    let _ = writeln!(s, "Cumulative cracks at the end of each stage:\n");
    header(
        s,
        "| stage | bounds | end strain (%) | end stress (MPa) | total | tensile | shear | aggregate | itz1 | itz2 | itz3 | itz4 | itz5 | mortar |",
    );
    for st in &r.stages {
        let name = if !st.reached {
            format!("{} (not reached)", st.name)
        } else if !st.complete {
            format!("{} (open)", st.name)
        } else {
            st.name.clone()
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} |",
            st.definition,
            pct(st.end_strain),
            opt(st.end_stress_mpa, 2),
            counts_cells(&st.cracks)
        );
    }
    let _ = writeln!(
        s,
        "\nNew cracks per stage, their zone and orientation (angle of the crack line to the loading axis y; 0 = parallel, isotropic = 45):\n"
    );
    header(
        s,
        "| stage | total | tensile | shear | aggregate | itz1 | itz2 | itz3 | itz4 | itz5 | mortar | centre | near platens | elsewhere | mean angle (deg) | within 30 deg |",
    );
    for st in &r.stages {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            st.name,
            counts_cells(&st.new_cracks),
            st.new_by_zone.centre,
            st.new_by_zone.near_platens,
            st.new_by_zone.elsewhere,
            opt(st.new_orientation.mean_angle_to_load_deg, 1),
            opt(st.new_orientation.fraction_within_30deg_of_load, 2)
        );
    }
}

/// States A-E and their displacement patterns (per segment, then per crack).
fn state_tables(s: &mut String, r: &Report) {
    let _ = writeln!(s, "\n## States A-E and displacement patterns (paper 4.2)\n");
    let p = &r.config.patterns;
    let _ = writeln!(
        s,
        "Window: {:?}; side width {} D, segment {} D; thresholds {:?} deg; opposite vectors split at psi = {} deg. \
         Clusters are cut into segments of the window length; counts are per segment (TC tensile compliant, TO tensile opposite, M mixed tensile-shear, SO shear opposite, U unclassified, of which R: no crack-line jump).\n",
        p.window,
        p.radius_diameters,
        p.segment_length_diameters,
        p.angle_thresholds_deg,
        p.opening_sliding_split_deg
    );
    header(
        s,
        "| state | definition | strain (%) | stress (MPa) | frame step | cracks | clusters | segments | TC | TO | M | SO | U | R | mean theta (deg) | affine TC | affine TO | affine M | affine SO | affine U | affine R | mean affine theta | mean psi |",
    );
    for st in &r.states {
        let _ = writeln!(
            s,
            "| {}{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            st.label,
            if st.reached { "" } else { " (not reached)" },
            st.definition,
            pct(st.strain),
            opt(st.stress_mpa, 2),
            st.frame_step.map_or("-".into(), |v| v.to_string()),
            st.cracks,
            st.clusters,
            st.segments,
            pattern_cells(&st.patterns),
            opt(st.mean_angle_deg, 1),
            pattern_cells(&st.patterns_affine),
            opt(st.mean_angle_affine_deg, 1),
            opt(st.mean_mode_angle_deg, 1),
        );
    }
    if r.states.iter().any(|s| s.per_crack.is_some()) {
        let _ = writeln!(s, "\nThe same at every single crack:\n");
        header(
            s,
            "| state | sites | TC | TO | M | SO | U | R | mean theta (deg) | mean psi (deg) |",
        );
        for st in &r.states {
            if let Some(pc) = &st.per_crack {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} |",
                    st.label,
                    pc.sites,
                    pattern_cells(&pc.patterns),
                    opt(pc.mean_angle_deg, 1),
                    opt(pc.mean_mode_angle_deg, 1)
                );
            }
        }
    }
}

/// The run's metadata, when the log has it.
fn run_table(s: &mut String, r: &Report) {
    if let Some(run) = &r.run {
        let _ = writeln!(s, "\n## Run\n");
        let _ = writeln!(
            s,
            "| steps | wall (s) | threads | approximations | end | timestep (s) | version |\n|---|---|---|---|---|---|---|"
        );
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {} | {} | {:.3e} | {} |",
            run.steps,
            run.wall_seconds,
            {
                let mut t = match run.ranks {
                    Some(n) if n > 1 => format!("{n} ranks x {}", run.threads),
                    _ => run.threads.to_string(),
                };
                if let Some(k) = &run.kernel {
                    t += &format!(" ({k})");
                }
                t
            },
            if run.approximations.is_empty() {
                "-".into()
            } else {
                run.approximations.join(", ")
            },
            run.end_reason,
            run.timestep,
            run.version
        );
    }
}

/// The warnings, then the figures embedded.
fn warnings_and_figures(s: &mut String, r: &Report, figures: &[String]) {
    if !r.warnings.is_empty() {
        let _ = writeln!(s, "\n## Warnings\n");
        for w in &r.warnings {
            let _ = writeln!(s, "- {w}");
        }
    }
    if !figures.is_empty() {
        let _ = writeln!(s, "\n## Figures\n");
        for f in figures {
            let _ = writeln!(s, "![{f}]({f})\n");
        }
    }
}
