//! The bonds' stress state at rest (the locked-in state a test starts from): read-only, so
//! nothing here changes a run's bits.

use super::{Engine, THICKNESS};
use crate::contact::{BOND_INTACT, BondForces, BondGeometry, parallel_bond};

/// Mean and spread of the intact bonds' peripheral normal stress, and their failure index
/// (`parallel_bond::failure_index`, the engine's own test) at the current state.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct BondStressState {
    pub intact_bonds: usize,
    /// Peripheral normal stress, tension positive (Pa): mean and standard deviation.
    pub sigma_mean_pa: f64,
    pub sigma_sd_pa: f64,
    /// Failure index: mean, standard deviation, largest, and the bonds at or above 0.5.
    pub index_mean: f64,
    pub index_sd: f64,
    pub index_max: f64,
    pub index_above_half: usize,
}

impl Engine {
    /// The intact bonds' stress state now (rigid aggregates' inner bonds left out). On
    /// several ranks a collective whose result is rank 0's (the others get the default): each
    /// bond's forces come there from its owner.
    pub fn bond_stress_state(&mut self) -> BondStressState {
        let here = self.is_root();
        let mut forces = vec![BondForces::default(); if here { self.bond_state.len() } else { 0 }];
        self.visit_bond_forces(|k, f| forces[k] = f);
        if !here {
            return BondStressState::default();
        }
        let (mut n, mut s1, mut s2, mut i1, mut i2, mut imax, mut half) =
            (0usize, 0.0, 0.0, 0.0, 0.0, 0.0f64, 0usize);
        for (k, &f) in forces.iter().enumerate() {
            if self.bond_state[k] != BOND_INTACT || super::is_rigid_bond(&self.bond_rigid, k) {
                continue;
            }
            let [i, j] = self.bond_pairs[k];
            let p = &self.props[self.bond_class[k] as usize];
            let g = BondGeometry::new(
                p,
                THICKNESS,
                self.radius[i as usize],
                self.radius[j as usize],
            );
            let strength = self.bond_strength.get(k).copied().unwrap_or(1.0);
            let (sigma, _) = parallel_bond::stresses(&g, p.moment_factor, &f);
            let idx = parallel_bond::failure_index(p, &g, strength, &f);
            n += 1;
            s1 += sigma;
            s2 += sigma * sigma;
            i1 += idx;
            i2 += idx * idx;
            imax = imax.max(idx);
            half += usize::from(idx >= 0.5);
        }
        let m = n.max(1) as f64;
        let sd = |a: f64, b: f64| (b / m - (a / m) * (a / m)).max(0.0).sqrt();
        BondStressState {
            intact_bonds: n,
            sigma_mean_pa: s1 / m,
            sigma_sd_pa: sd(s1, s2),
            index_mean: i1 / m,
            index_sd: sd(i1, i2),
            index_max: imax,
            index_above_half: half,
        }
    }
}
