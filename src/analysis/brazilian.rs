//! What `analyze` does differently for the kinds other than uniaxial compression (`[experiment]
//! kind` in the log's stored pipeline). A Brazilian splitting test's curve is the splitting
//! stress 2P/(pi D t) against the platen approach over the diameter, a direct tension test's
//! the tensile stress against the elongation over the height; the peak, the stages and states
//! (as fractions of the peak) and the figures are then of that stress. The report says the
//! kind and carries its strength: for the Brazilian test the splitting tensile strength and
//! where the cracks up to the peak are relative to the loaded diameter, for direct tension
//! the tensile strength, E, the fracture energy and the characteristic length.
use crate::proto;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Cracks within this fraction of the diameter of the loaded (vertical) diameter count as
/// on it: the Brazilian test's splitting crack.
pub const CENTRAL_BAND: f64 = 0.1;

/// The strength of a non-uniaxial test, `strength` in report.json: the keys of its kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Strength {
    Brazilian(BrazilianStrength),
    Tension(TensionStrength),
    Biaxial(BiaxialStrength),
}

/// Biaxial compression.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiaxialStrength {
    /// The peak axial stress sigma_1 (MPa) and the deviator sigma_1 - sigma_3 there.
    pub peak_axial_mpa: f64,
    pub peak_deviator_mpa: f64,
    /// The set confining stress and the applied one at the peak (MPa).
    pub confining_set_mpa: f64,
    pub confining_at_peak_mpa: f64,
    /// The largest |applied - set| over the samples up to the peak (MPa).
    pub confining_max_deviation_to_peak_mpa: f64,
}

/// Direct tension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensionStrength {
    /// Tensile strength f_t, the peak tensile stress (MPa).
    pub tensile_strength_mpa: f64,
    /// Tensile E: the secant modulus of the report (2D value, GPa).
    pub tensile_modulus_gpa: Option<f64>,
    /// Fracture energy G_F (N/m): the work of the grips per ligament area, the area under
    /// the stress-elongation curve to the end of the record (the softening branch cut at
    /// `final_fraction_of_peak`).
    pub fracture_energy_n_per_m: f64,
    /// The part of it after the peak (N/m).
    pub post_peak_energy_n_per_m: f64,
    /// Characteristic length l_ch = E G_F / f_t^2 (m).
    pub characteristic_length_m: Option<f64>,
    /// The last stress over the peak: where the softening branch ends.
    pub final_fraction_of_peak: f64,
}

/// The Brazilian test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrazilianStrength {
    /// Splitting tensile strength f_t = 2P/(pi D t) at the peak load P (MPa).
    pub splitting_tensile_mpa: f64,
    /// The peak load P (N per m of thickness) and the disc diameter D (m).
    pub peak_load_n_per_m: f64,
    pub diameter_m: f64,
    /// Cracks up to the peak, and the share of them within 0.1 D of the loaded diameter
    /// (`None` without cracks).
    pub cracks_to_peak: u64,
    pub central_crack_share_to_peak: Option<f64>,
}

/// The experiment kind stored in the log's pipeline: `Some("brazilian")`, or `None` for
/// uniaxial compression (also when the text does not parse: old logs are uniaxial).
pub fn kind_of(specimen: &proto::Specimen) -> Option<&'static str> {
    let table = specimen.pipeline_toml.parse::<toml::Table>().ok()?;
    let kind = table.get("experiment")?.get("kind")?.as_str()?;
    ["brazilian", "direct_tension", "biaxial"]
        .into_iter()
        .find(|k| *k == kind)
}

/// The samples whose `axial_stress_mpa` is the test's stress: for a Brazilian test the
/// splitting stress, in direct tension the tensile stress (idempotent), otherwise the samples
/// as they are.
pub fn test_samples<'a>(
    specimen: &proto::Specimen,
    stress: &'a [proto::StressSample],
) -> Cow<'a, [proto::StressSample]> {
    let pick: fn(&proto::StressSample) -> f64 = match kind_of(specimen) {
        None | Some("biaxial") => return Cow::Borrowed(stress),
        Some("brazilian") => |s| s.splitting_stress_mpa,
        Some(_) => |s| s.tensile_stress_mpa,
    };
    Cow::Owned(
        stress
            .iter()
            .map(|s| proto::StressSample {
                axial_stress_mpa: pick(s),
                ..s.clone()
            })
            .collect(),
    )
}

/// The free length between the grips (m) of a direct tension log, from its specimen's
/// particles and the bands of its stored pipeline (the run takes it after settling, which
/// moves the particles by far less); the specimen height if the pipeline does not parse.
pub fn free_length(specimen: &proto::Specimen) -> f64 {
    let Ok(p) = crate::config::Pipeline::from_stored_toml(&specimen.pipeline_toml, "log") else {
        return specimen.height;
    };
    if specimen.y.is_empty() || specimen.y.len() != specimen.radius.len() {
        return specimen.height;
    }
    crate::experiment::tension::free_length(&specimen.y, &specimen.radius, &p)
}

/// The direct tension strength of `curve` whose strain is the elongation over `height` (m,
/// the free length), with the secant modulus `e_gpa`.
pub fn tension_strength(
    curve: &super::curve::Curve,
    height: f64,
    e_gpa: Option<f64>,
) -> TensionStrength {
    let peak = curve.peak_point();
    let (mut total, mut post) = (0.0, 0.0);
    for (k, w) in curve.pts.windows(2).enumerate() {
        let area =
            0.5 * (w[0].stress_mpa + w[1].stress_mpa) * 1e6 * (w[1].strain - w[0].strain) * height;
        total += area;
        if k >= curve.peak {
            post += area;
        }
    }
    let ft = peak.stress_mpa * 1e6;
    TensionStrength {
        tensile_strength_mpa: peak.stress_mpa,
        tensile_modulus_gpa: e_gpa,
        fracture_energy_n_per_m: total,
        post_peak_energy_n_per_m: post,
        characteristic_length_m: e_gpa
            .filter(|_| ft > 0.0)
            .map(|e| e * 1e9 * total / (ft * ft)),
        final_fraction_of_peak: if ft > 0.0 {
            curve.last().stress_mpa / peak.stress_mpa
        } else {
            0.0
        },
    }
}

/// The Brazilian strength of a curve with peak `peak_mpa` at `peak_step`, with the cracks
/// (sorted by step) positioned by `position`.
pub fn strength(
    specimen: &proto::Specimen,
    peak_mpa: f64,
    peak_step: f64,
    cracks: &[&proto::Crack],
    position: impl Fn(&proto::Crack) -> [f64; 2],
) -> BrazilianStrength {
    let d = specimen.width;
    let xc = 0.5 * d;
    let to_peak: Vec<[f64; 2]> = cracks
        .iter()
        .filter(|c| c.step as f64 <= peak_step)
        .map(|c| position(c))
        .collect();
    let central = to_peak
        .iter()
        .filter(|p| (p[0] - xc).abs() <= CENTRAL_BAND * d)
        .count();
    BrazilianStrength {
        splitting_tensile_mpa: peak_mpa,
        peak_load_n_per_m: peak_mpa * 1e6 * std::f64::consts::PI * d * crate::engine::THICKNESS
            / 2.0,
        diameter_m: d,
        cracks_to_peak: to_peak.len() as u64,
        central_crack_share_to_peak: (!to_peak.is_empty())
            .then(|| central as f64 / to_peak.len() as f64),
    }
}

/// The biaxial strength of `curve` from the `/stress` samples (any order) and the set
/// confining stress of the log's stored pipeline.
pub fn biaxial_strength(
    specimen: &proto::Specimen,
    curve: &super::curve::Curve,
    stress: &[proto::StressSample],
) -> BiaxialStrength {
    let set = crate::config::Pipeline::from_stored_toml(&specimen.pipeline_toml, "log")
        .map_or(0.0, |p| p.experiment.confining_stress_mpa);
    let peak = curve.peak_point();
    let to_peak = stress.iter().filter(|s| s.step as f64 <= peak.step);
    let max_dev = to_peak
        .map(|s| (s.confining_stress_mpa - set).abs())
        .fold(0.0, f64::max);
    let at_peak = stress
        .iter()
        .min_by(|a, b| {
            (a.step as f64 - peak.step)
                .abs()
                .total_cmp(&(b.step as f64 - peak.step).abs())
        })
        .map_or(0.0, |s| s.confining_stress_mpa);
    BiaxialStrength {
        peak_axial_mpa: peak.stress_mpa,
        peak_deviator_mpa: peak.stress_mpa - at_peak,
        confining_set_mpa: set,
        confining_at_peak_mpa: at_peak,
        confining_max_deviation_to_peak_mpa: max_dev,
    }
}
