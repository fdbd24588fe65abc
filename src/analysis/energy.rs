//! The energy balance of a run recorded with `[recording] energy` (`report.json` "energy").
//! Changes since tracking started (J for the thickness t): `W = dE_strain + dE_kin + D_damp +
//! D_fric + E_released`, with the residual `W - (...)` per `/stress` sample.
use crate::proto::StressSample;
use serde::{Deserialize, Serialize};

/// The terms at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnergyTerms {
    pub step: u64,
    pub boundary_work: f64,
    /// Strain energy now minus at the start: linear parts and bonds.
    pub strain_linear: f64,
    pub strain_bond: f64,
    /// Kinetic energy now (translational plus rotational).
    pub kinetic: f64,
    pub damping: f64,
    pub friction: f64,
    pub released: f64,
    /// `W - (strain + kinetic - initial + damping + friction + released)`.
    pub residual: f64,
}

impl EnergyTerms {
    fn of(s: &StressSample) -> EnergyTerms {
        let stored = s.strain_energy_linear
            + s.strain_energy_bond
            + s.kinetic_translational
            + s.kinetic_rotational;
        EnergyTerms {
            step: s.step,
            boundary_work: s.boundary_work,
            strain_linear: s.strain_energy_linear,
            strain_bond: s.strain_energy_bond,
            kinetic: s.kinetic_translational + s.kinetic_rotational,
            damping: s.damping_dissipation,
            friction: s.friction_dissipation,
            released: s.bond_break_energy,
            residual: s.boundary_work
                - (stored - s.energy_initial
                    + s.damping_dissipation
                    + s.friction_dissipation
                    + s.bond_break_energy),
        }
    }
}

/// `report.json` "energy".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnergyBalance {
    pub samples: u64,
    /// Strain plus kinetic energy when tracking started.
    pub initial: f64,
    pub at_peak: EnergyTerms,
    pub at_end: EnergyTerms,
    /// Largest |residual| / W over the samples with W at least 1 % of the final W.
    pub max_relative_residual: f64,
}

/// The balance of the samples with energy tracked; `None` without any. `peak_step`: the
/// sample at or before it is `at_peak`.
pub fn balance(stress: &[StressSample], peak_step: f64) -> Option<EnergyBalance> {
    let mut s: Vec<&StressSample> = stress.iter().filter(|s| s.energy_tracked).collect();
    s.sort_by_key(|s| s.step);
    let last = *s.last()?;
    let peak = s
        .iter()
        .rev()
        .find(|x| x.step as f64 <= peak_step)
        .copied()
        .unwrap_or(s[0]);
    let w_end = last.boundary_work.abs();
    let max_relative_residual = s
        .iter()
        .filter(|x| x.boundary_work.abs() >= 0.01 * w_end && x.boundary_work != 0.0)
        .map(|x| (EnergyTerms::of(x).residual / x.boundary_work).abs())
        .fold(0.0, f64::max);
    Some(EnergyBalance {
        samples: s.len() as u64,
        initial: last.energy_initial,
        at_peak: EnergyTerms::of(peak),
        at_end: EnergyTerms::of(last),
        max_relative_residual,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_and_its_largest_share() {
        let sample = |step: u64, w: f64, err: f64| StressSample {
            step,
            energy_tracked: true,
            boundary_work: w,
            energy_initial: 1.0,
            strain_energy_linear: 1.0 + 0.25 * w,
            strain_energy_bond: 0.25 * w,
            kinetic_translational: 0.1 * w,
            damping_dissipation: 0.2 * w,
            friction_dissipation: 0.1 * w,
            bond_break_energy: 0.1 * w - err,
            ..Default::default()
        };
        let s = vec![
            sample(0, 0.0, 0.0),
            sample(10, 0.001, 0.5),
            sample(20, 1.0, 0.01),
            sample(30, 2.0, 0.01),
        ];
        let b = balance(&s, 25.0).unwrap();
        assert_eq!(b.samples, 4);
        assert_eq!(b.at_peak.step, 20);
        assert!((b.at_end.residual - 0.01).abs() < 1e-12);
        // The sample at W = 0.001 (under 1 % of the final 2) does not count.
        assert!((b.max_relative_residual - 0.01).abs() < 1e-12);
        assert!(balance(&[StressSample::default()], 0.0).is_none());
    }
}
