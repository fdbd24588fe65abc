//! Range and consistency checks on a parsed pipeline. Each failure names the key, the value
//! and the allowed range; nothing here allocates more than a message or loops unboundedly.
use super::{ItzPreset, Material, Pipeline};
use crate::error::{Error, Result};

/// The most particles a specimen may have: the engine's packed contact word holds a particle
/// index in 27 bits.
const MAX_PARTICLES: f64 = crate::engine::MAX_PARTICLES as f64;

/// Largest `solver.timestep_safety`. The per-particle estimate `sqrt(m / K)` sits below the
/// stability limit of central differences (Gershgorin guarantees `sqrt(2)` times it; an undamped
/// hexagonal patch holds up to 2.2, `tests/verification/dynamics.rs`), but a loaded specimen
/// is not a lattice: on `small.toml`, 1.2 matched 0.4 and 0.8 (peak within 1.7 %, E within
/// 0.1 %, same kinetic energy), while 1.6 ran with 100 times the kinetic energy and a 28 %
/// higher peak without tripping any divergence check. So 1.2, and no more.
pub const MAX_TIMESTEP_SAFETY: f64 = 1.2;

struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn fail(&self, key: &str, got: impl std::fmt::Display, allowed: &str) -> Error {
        Error::Config {
            file: self.file.to_string(),
            key: key.to_string(),
            got: got.to_string(),
            allowed: allowed.to_string(),
        }
    }

    /// `lo < v <= hi` style check with inclusive/exclusive ends given in `allowed`.
    fn range(
        &self,
        key: &str,
        v: f64,
        lo: f64,
        hi: f64,
        lo_incl: bool,
        hi_incl: bool,
    ) -> Result<()> {
        let ok_lo = if lo_incl { v >= lo } else { v > lo };
        let ok_hi = if hi_incl { v <= hi } else { v < hi };
        if v.is_finite() && ok_lo && ok_hi {
            return Ok(());
        }
        let allowed = format!(
            "must be in {}{}, {}{}",
            if lo_incl { "[" } else { "(" },
            fmt_num(lo),
            fmt_num(hi),
            if hi_incl { "]" } else { ")" }
        );
        Err(self.fail(key, fmt_num(v), &allowed))
    }

    fn positive(&self, key: &str, v: f64) -> Result<()> {
        self.range(key, v, 0.0, f64::INFINITY, false, false)
    }
}

fn fmt_num(v: f64) -> String {
    if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v}")
    }
}

fn material(c: &Checker, prefix: &str, m: &Material) -> Result<()> {
    c.range(
        &format!("{prefix}.bond_modulus_gpa"),
        m.bond_modulus_gpa,
        0.0,
        1e4,
        false,
        true,
    )?;
    if let Some(e) = m.linear_modulus_gpa {
        c.range(
            &format!("{prefix}.linear_modulus_gpa"),
            e,
            0.0,
            1e4,
            true,
            true,
        )?;
    }
    c.range(
        &format!("{prefix}.stiffness_ratio"),
        m.stiffness_ratio,
        0.0,
        100.0,
        false,
        true,
    )?;
    c.range(
        &format!("{prefix}.friction"),
        m.friction,
        0.0,
        10.0,
        true,
        true,
    )?;
    c.range(
        &format!("{prefix}.radius_multiplier"),
        m.radius_multiplier,
        0.0,
        1.0,
        false,
        true,
    )?;
    c.positive(
        &format!("{prefix}.tensile_strength_mpa"),
        m.tensile_strength_mpa,
    )?;
    c.positive(&format!("{prefix}.cohesion_mpa"), m.cohesion_mpa)?;
    c.range(
        &format!("{prefix}.strength_cov"),
        m.strength_cov,
        0.0,
        0.5,
        true,
        true,
    )?;
    c.range(
        &format!("{prefix}.friction_angle_deg"),
        m.friction_angle_deg,
        0.0,
        90.0,
        true,
        false,
    )?;
    c.range(
        &format!("{prefix}.moment_factor"),
        m.moment_factor,
        0.0,
        1.0,
        true,
        true,
    )?;
    c.range(
        &format!("{prefix}.density_kg_m3"),
        m.density_kg_m3,
        0.0,
        1e6,
        false,
        true,
    )?;
    Ok(())
}

/// Check every field of `p`; `file` names the pipeline in messages.
pub fn validate(p: &Pipeline, file: &str) -> Result<()> {
    let c = Checker { file };
    specimen_and_particles(&c, p)?;
    aggregates(&c, p)?;
    materials_and_itz(&c, p)?;
    experiment(&c, p)?;
    solver(&c, p)?;
    recording(&c, p)
}

/// `[specimen]` and `[particles]`.
fn specimen_and_particles(c: &Checker, p: &Pipeline) -> Result<()> {
    let s = &p.specimen;
    c.range("specimen.width_mm", s.width_mm, 0.0, 10_000.0, false, true)?;
    c.range(
        "specimen.height_mm",
        s.height_mm,
        0.0,
        10_000.0,
        false,
        true,
    )?;
    disc(c, p)?;

    let pt = &p.particles;
    c.positive("particles.radius_min_mm", pt.radius_min_mm)?;
    c.positive("particles.radius_max_mm", pt.radius_max_mm)?;
    if pt.radius_max_mm < pt.radius_min_mm {
        return Err(c.fail(
            "particles.radius_max_mm",
            pt.radius_max_mm,
            &format!("must be >= particles.radius_min_mm ({})", pt.radius_min_mm),
        ));
    }
    let short_side = s.width_mm.min(s.height_mm);
    if pt.radius_max_mm * 20.0 > short_side {
        return Err(c.fail(
            "particles.radius_max_mm",
            pt.radius_max_mm,
            &format!("must be at most 1/20 of the specimen's short side ({short_side} mm)"),
        ));
    }
    // Whether the memory holds the specimen is the specimen stage's check.
    let est_n = p.estimated_particles();
    if est_n > MAX_PARTICLES {
        return Err(c.fail(
            "particles.radius_min_mm",
            pt.radius_min_mm,
            &format!("gives about {est_n:.0} particles; at most {MAX_PARTICLES:.0} are supported"),
        ));
    }
    c.range(
        "particles.target_solid_fraction",
        pt.target_solid_fraction,
        0.5,
        0.95,
        true,
        true,
    )?;
    c.range(
        "particles.bond_gap_mm",
        pt.bond_gap_mm,
        0.0,
        pt.radius_min_mm,
        true,
        true,
    )?;
    c.range("particles.overlap", pt.overlap, 0.0, 0.1, true, false)?;
    packing(c, p)
}

/// `[packing]`.
fn packing(c: &Checker, p: &Pipeline) -> Result<()> {
    let k = &p.packing;
    c.range(
        "packing.installed_stress_mpa",
        k.installed_stress_mpa,
        0.0,
        100.0,
        false,
        true,
    )?;
    c.range(
        "packing.stress_tolerance",
        k.stress_tolerance,
        0.0,
        0.5,
        false,
        true,
    )?;
    c.range(
        "packing.unbalanced_ratio",
        k.unbalanced_ratio,
        0.0,
        0.5,
        false,
        true,
    )?;
    if !(1..=100_000_000).contains(&k.max_cycles) {
        return Err(c.fail("packing.max_cycles", k.max_cycles, "must be in [1, 1e8]"));
    }
    c.range("packing.friction", k.friction, 0.0, 10.0, true, true)?;
    if (!k.lock_in || k.friction > 0.0) && !k.relaxed() {
        return Err(c.fail(
            if k.lock_in {
                "packing.friction"
            } else {
                "packing.lock_in"
            },
            if k.lock_in {
                k.friction.to_string()
            } else {
                k.lock_in.to_string()
            },
            "is for packing.method = \"relaxed\" only",
        ));
    }
    if k.relaxed() && p.particles.overlap > 0.0 {
        return Err(c.fail(
            "particles.overlap",
            p.particles.overlap,
            "must be 0 with packing.method = \"relaxed\" (its overlaps are the relaxed ones)",
        ));
    }
    Ok(())
}

/// A disc specimen: its diameter, and the box it is cut from.
fn disc(c: &Checker, p: &Pipeline) -> Result<()> {
    use crate::config::{ExperimentKind, SpecimenShape};
    let s = &p.specimen;
    match (s.shape, s.diameter_mm) {
        (SpecimenShape::Rectangle, Some(d)) => {
            return Err(c.fail("specimen.diameter_mm", d, "is for shape = \"disc\" only"));
        }
        (SpecimenShape::Disc, None) => {
            return Err(c.fail("specimen.shape", "disc", "needs specimen.diameter_mm"));
        }
        (SpecimenShape::Disc, Some(d)) => {
            c.range("specimen.diameter_mm", d, 0.0, 10_000.0, false, true)?;
            if s.width_mm != d || s.height_mm != d {
                return Err(c.fail(
                    "specimen.width_mm",
                    format!("{} x {}", s.width_mm, s.height_mm),
                    &format!("the box of a disc must be diameter x diameter ({d} x {d} mm)"),
                ));
            }
        }
        (SpecimenShape::Rectangle, None) => {}
    }
    if p.experiment.kind == ExperimentKind::Brazilian && s.shape != SpecimenShape::Disc {
        return Err(c.fail(
            "experiment.kind",
            "brazilian",
            "needs specimen.shape = \"disc\"",
        ));
    }
    Ok(())
}

/// `[aggregates]`.
fn aggregates(c: &Checker, p: &Pipeline) -> Result<()> {
    let s = &p.specimen;
    let pt = &p.particles;
    let short_side = s.width_mm.min(s.height_mm);
    let a = &p.aggregates;
    c.range(
        "aggregates.area_fraction",
        a.area_fraction,
        0.0,
        0.6,
        true,
        true,
    )?;
    if a.class_radius_mm.is_empty() || a.class_radius_mm.len() > 8 {
        return Err(c.fail(
            "aggregates.class_radius_mm",
            format!("{} classes", a.class_radius_mm.len()),
            "must list 1 to 8 classes as [min, max] radii",
        ));
    }
    if a.class_shares.len() != a.class_radius_mm.len() {
        return Err(c.fail(
            "aggregates.class_shares",
            format!("{:?}", a.class_shares),
            &format!(
                "must have one share per class ({})",
                a.class_radius_mm.len()
            ),
        ));
    }
    for (k, share) in a.class_shares.iter().enumerate() {
        c.range(
            &format!("aggregates.class_shares[{k}]"),
            *share,
            0.0,
            1.0,
            true,
            true,
        )?;
    }
    let sum: f64 = a.class_shares.iter().sum();
    if (sum - 1.0).abs() > 1e-6 {
        return Err(c.fail(
            "aggregates.class_shares",
            format!("{:?} (sum {sum})", a.class_shares),
            "must sum to 1",
        ));
    }
    for (k, [lo, hi]) in a.class_radius_mm.iter().enumerate() {
        let key = format!("aggregates.class_radius_mm[{k}]");
        if !(lo.is_finite() && hi.is_finite() && *lo > 0.0 && hi >= lo) {
            return Err(c.fail(
                &key,
                format!("[{lo}, {hi}]"),
                "must be [min, max] with 0 < min <= max",
            ));
        }
        if *lo <= 2.0 * pt.radius_max_mm {
            return Err(c.fail(
                &key,
                format!("[{lo}, {hi}]"),
                &format!(
                    "the smallest aggregate radius must exceed 2 x particles.radius_max_mm ({} mm)",
                    2.0 * pt.radius_max_mm
                ),
            ));
        }
        if 2.0 * (hi + a.boundary_clearance_mm) > short_side {
            return Err(c.fail(
                &key,
                format!("[{lo}, {hi}]"),
                &format!("the largest aggregate (with clearance) must fit the specimen's short side ({short_side} mm)"),
            ));
        }
    }
    c.range("aggregates.spacing_k", a.spacing_k, 1.0, 3.0, true, true)?;
    c.range("aggregates.alpha_min", a.alpha_min, 0.0, 1.0, true, false)?;
    c.range(
        "aggregates.alpha_max",
        a.alpha_max,
        a.alpha_min.max(1.0),
        2.0,
        false,
        true,
    )?;
    let [vmin, vmax] = a.vertices;
    if vmin < 3 || vmax < vmin || vmax > 18 {
        return Err(c.fail(
            "aggregates.vertices",
            format!("[{vmin}, {vmax}]"),
            "must be [min, max] with 3 <= min <= max <= 18",
        ));
    }
    c.range(
        "aggregates.boundary_clearance_mm",
        a.boundary_clearance_mm,
        0.0,
        short_side / 4.0,
        true,
        true,
    )?;
    if a.max_attempts == 0 || a.max_attempts > 10_000_000 {
        return Err(c.fail(
            "aggregates.max_attempts",
            a.max_attempts,
            "must be in [1, 10000000]",
        ));
    }
    Ok(())
}

/// `[materials.*]` and `[itz]`.
fn materials_and_itz(c: &Checker, p: &Pipeline) -> Result<()> {
    material(c, "materials.aggregate", &p.materials.aggregate)?;
    material(c, "materials.mortar", &p.materials.mortar)?;

    match (p.itz.preset, &p.itz.ratios) {
        (ItzPreset::Explicit, None) => {
            return Err(c.fail(
                "itz.ratios",
                "missing",
                "preset = \"explicit\" needs five ratios in (0, 1.5]",
            ));
        }
        (ItzPreset::Explicit, Some(r)) => {
            if r.len() != 5 {
                return Err(c.fail(
                    "itz.ratios",
                    format!("{r:?}"),
                    "must list exactly five ratios (ITZ 1..5)",
                ));
            }
            for (k, v) in r.iter().enumerate() {
                c.range(&format!("itz.ratios[{k}]"), *v, 0.0, 1.5, false, true)?;
            }
        }
        (preset, Some(_)) => {
            return Err(c.fail(
                "itz.ratios",
                "given",
                &format!(
                    "only allowed with preset = \"explicit\" (preset is \"{}\")",
                    preset.name()
                ),
            ));
        }
        _ => {}
    }
    Ok(())
}

/// `[experiment]`.
fn experiment(c: &Checker, p: &Pipeline) -> Result<()> {
    let l = &p.experiment;
    c.range(
        "experiment.platen_velocity_m_s",
        l.platen_velocity_m_s,
        0.0,
        10.0,
        false,
        true,
    )?;
    if l.ramp_steps > 100_000_000 {
        return Err(c.fail(
            "experiment.ramp_steps",
            l.ramp_steps,
            "must be at most 100000000",
        ));
    }
    if l.settle_steps > 100_000_000 {
        return Err(c.fail(
            "experiment.settle_steps",
            l.settle_steps,
            "must be at most 100000000",
        ));
    }
    c.range(
        "experiment.platen_friction",
        l.platen_friction,
        0.0,
        10.0,
        true,
        true,
    )?;
    c.range(
        "experiment.platen_cap_mm",
        l.platen_cap_mm,
        0.0,
        2.0 * p.particles.radius_max_mm,
        true,
        true,
    )?;
    c.range(
        "experiment.stop_post_peak_fraction",
        l.stop_post_peak_fraction,
        0.0,
        1.0,
        true,
        false,
    )?;
    c.range("experiment.max_strain", l.max_strain, 0.0, 0.5, false, true)?;
    // (kind, its name, the key only it takes, value, upper bound, lower bound included)
    let rect_kinds = [
        (
            crate::config::ExperimentKind::DirectTension,
            "direct_tension",
            "experiment.grip_band_mm",
            l.grip_band_mm,
            0.25 * p.specimen.height_mm,
            false,
        ),
        (
            crate::config::ExperimentKind::Biaxial,
            "biaxial",
            "experiment.confining_stress_mpa",
            l.confining_stress_mpa,
            1000.0,
            true,
        ),
    ];
    for (kind, name, key, v, hi, lo_incl) in rect_kinds {
        if l.kind == kind {
            c.range(key, v, 0.0, hi, lo_incl, true)?;
            if p.specimen.shape != crate::config::SpecimenShape::Rectangle {
                return Err(c.fail(
                    "experiment.kind",
                    name,
                    "needs specimen.shape = \"rectangle\"",
                ));
            }
        } else if v != 0.0 {
            return Err(c.fail(key, v, &format!("is for kind = \"{name}\" only")));
        }
    }
    c.range(
        "experiment.bearing_strip_mm",
        l.bearing_strip_mm,
        0.0,
        p.specimen.width_mm,
        true,
        true,
    )?;
    Ok(())
}

/// `[solver]` and `[solver.adaptive_rate]`.
fn solver(c: &Checker, p: &Pipeline) -> Result<()> {
    let l = &p.solver;
    c.range("solver.damping", l.damping, 0.0, 1.0, true, false)?;
    c.range(
        "solver.timestep_safety",
        l.timestep_safety,
        0.0,
        MAX_TIMESTEP_SAFETY,
        false,
        true,
    )?;
    c.range(
        "solver.density_scaling",
        l.density_scaling,
        1.0,
        1e8,
        true,
        true,
    )?;
    c.range(
        "solver.aggregate_mass_scaling",
        l.aggregate_mass_scaling,
        1.0,
        1e4,
        true,
        true,
    )?;
    let a = &l.adaptive_rate;
    c.range(
        "solver.adaptive_rate.max_factor",
        a.max_factor,
        1.0,
        100.0,
        true,
        true,
    )?;
    c.range(
        "solver.adaptive_rate.growth",
        a.growth,
        1.0,
        2.0,
        false,
        true,
    )?;
    if a.window_steps == 0 {
        return Err(c.fail("solver.adaptive_rate.window_steps", 0, "must be at least 1"));
    }
    c.range(
        "solver.adaptive_rate.unbalanced_max",
        a.unbalanced_max,
        0.0,
        1.0,
        false,
        true,
    )?;
    Ok(())
}

/// `[recording]`.
fn recording(c: &Checker, p: &Pipeline) -> Result<()> {
    let r = &p.recording;
    for (key, v) in [
        ("recording.particles_every", r.particles_every),
        ("recording.bonds_every", r.bonds_every),
        ("recording.stress_every", r.stress_every),
    ] {
        if v == 0 {
            return Err(c.fail(key, v, "must be at least 1"));
        }
    }
    // A week at most: a longer period is surely a unit mistake (minutes or ms for seconds).
    c.range(
        "recording.checkpoint_every_seconds",
        r.checkpoint_every_seconds,
        0.0,
        604800.0,
        true,
        true,
    )?;
    Ok(())
}
