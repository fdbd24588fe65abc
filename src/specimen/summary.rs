//! `specimen.json`: counts, fractions, coordination, overlap and locked-in stress.

use super::aggregates::ClassReport;
use super::{Phase, Specimen};
use crate::config::Pipeline;
use crate::material::{ContactClass, N_CLASSES, class_properties};
use serde::Serialize;

/// Bond counts per contact class.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct BondsByPhase {
    pub aggregate: usize,
    pub itz1: usize,
    pub itz2: usize,
    pub itz3: usize,
    pub itz4: usize,
    pub itz5: usize,
    pub mortar: usize,
}

impl BondsByPhase {
    /// Count of one class.
    pub fn get(&self, c: ContactClass) -> usize {
        [
            self.aggregate,
            self.itz1,
            self.itz2,
            self.itz3,
            self.itz4,
            self.itz5,
            self.mortar,
        ][c as usize]
    }
}

/// What `specimen.json` holds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SpecimenSummary {
    pub name: String,
    pub seed: u64,
    pub width_mm: f64,
    pub height_mm: f64,
    pub particles: usize,
    /// Bonded contacts (= contacts at installation).
    pub contacts: usize,
    pub bonds_by_phase: BondsByPhase,
    /// Particles per ITZ layer: [aggregate, ITZ 1, ITZ 2, ITZ 3, bulk mortar].
    pub particles_by_layer: [usize; 5],
    pub aggregates: usize,
    pub aggregates_by_class: Vec<ClassReport>,
    /// Polygon area over specimen area.
    pub aggregate_area_fraction: f64,
    /// Aggregate particles over all particles.
    pub aggregate_particle_fraction: f64,
    /// sum(pi r^2) / A.
    pub solid_fraction: f64,
    pub target_solid_fraction: f64,
    /// 2 bonds / particles.
    pub mean_coordination: f64,
    /// Mean over bonds of max(0, overlap) / min(R1, R2).
    pub mean_overlap_ratio: f64,
    pub max_overlap_ratio: f64,
    /// Mean over bonds of k_n overlap / (2 R_bar t), in Pa: the linear parts' force at
    /// installation. With `particles.overlap` the bonds take their overlap as the force-free
    /// reference, so this is 0 by construction and the overlap shows in `mean_overlap_ratio`.
    pub locked_in_stress_pa: f64,
    /// `locked_in_stress_pa` over the mortar bond tensile strength.
    pub locked_in_stress_ratio: f64,
    /// Standard deviation over bonds of the same stress (Pa).
    pub locked_in_stress_sd_pa: f64,
    /// Mean and standard deviation over bonds of the linear parts' normal force at
    /// installation, k_n overlap (N, thickness 1): the locked-in contact forces.
    pub locked_in_force_mean_n: f64,
    pub locked_in_force_sd_n: f64,
    /// Hexatic order over the bonded contacts (`order::hexatic`): mean over particles of
    /// |psi6| and the global `|<psi6>|`.
    pub psi6_mean: f64,
    pub psi6_global: f64,
    /// `packing.method`: "constructive" or "relaxed".
    pub packing_method: String,
    /// How the relaxed genesis ended (absent for the constructive packing).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub genesis: Option<super::genesis::GenesisReport>,
    pub radius_min_mm: f64,
    pub radius_max_mm: f64,
    pub bond_gap_mm: f64,
    /// `particles.overlap` (0: packed without overlap).
    pub overlap: f64,
    /// Wall time of the build (not part of the deterministic output).
    pub seconds: f64,
}

/// Bond count, at least 1 (for means).
fn nb_f(s: &Specimen) -> f64 {
    s.bonds.len().max(1) as f64
}

impl SpecimenSummary {
    /// Summarises a built specimen.
    pub fn new(
        s: &Specimen,
        p: &Pipeline,
        aggregates_by_class: Vec<ClassReport>,
        seconds: f64,
    ) -> SpecimenSummary {
        let pt = &s.particles;
        let n = pt.len();
        let props = class_properties(p);
        let mut by = [0usize; N_CLASSES];
        let (mut ov_sum, mut ov_max, mut stress_sum) = (0.0, 0.0f64, 0.0);
        let (mut stress_sq, mut force_sum, mut force_sq) = (0.0, 0.0, 0.0);
        let released = p.overlaps_force_free();
        for k in 0..s.bonds.len() {
            let (i, j) = (s.bonds.i[k] as usize, s.bonds.j[k] as usize);
            let c = s.bonds.class[k];
            by[c as usize] += 1;
            let (ri, rj) = (pt.radius[i], pt.radius[j]);
            let dist = (pt.x[i] - pt.x[j]).hypot(pt.y[i] - pt.y[j]);
            let ov = (ri + rj - dist).max(0.0);
            let rmin = ri.min(rj);
            ov_sum += ov / rmin;
            ov_max = ov_max.max(ov / rmin);
            // Linear part k_n = 2 E* t r_min / (R1 + R2), bond area 2 R_bar t, t = 1.
            let pr = &props[c as usize];
            let kn = 2.0 * pr.linear_modulus * rmin / (ri + rj);
            let r_bar = pr.radius_multiplier * rmin;
            // The linear part's reference gap (engine: `History::g0`) absorbs the overlap.
            let loaded = if released { 0.0 } else { ov };
            let (force, stress) = (kn * loaded, kn * loaded / (2.0 * r_bar));
            stress_sum += stress;
            stress_sq += stress * stress;
            force_sum += force;
            force_sq += force * force;
        }
        let sd = |sum: f64, sq: f64| (sq / nb_f(s) - (sum / nb_f(s)).powi(2)).max(0.0).sqrt();
        let (psi6_mean, psi6_global) = super::order::hexatic(&pt.x, &pt.y, &s.bonds.i, &s.bonds.j);
        let nb = s.bonds.len().max(1) as f64;
        let mut layers = [0usize; 5];
        for &l in &pt.itz_layer {
            layers[(l as usize).min(4)] += 1;
        }
        // A disc's fractions are of the disc.
        let area = p
            .disc_diameter_si()
            .map_or(s.width * s.height, super::shape::disc_area);
        let agg_area: f64 = s
            .aggregates
            .iter()
            .map(|a| super::aggregates::polygon_area(&a.vertices))
            .sum();
        let locked = stress_sum / nb;
        SpecimenSummary {
            name: p.name.clone(),
            seed: s.seed,
            width_mm: s.width * 1e3,
            height_mm: s.height * 1e3,
            particles: n,
            contacts: s.bonds.len(),
            bonds_by_phase: BondsByPhase {
                aggregate: by[0],
                itz1: by[1],
                itz2: by[2],
                itz3: by[3],
                itz4: by[4],
                itz5: by[5],
                mortar: by[6],
            },
            particles_by_layer: layers,
            aggregates: s.aggregates.len(),
            aggregates_by_class,
            aggregate_area_fraction: agg_area / area,
            aggregate_particle_fraction: pt.phase.iter().filter(|&&f| f == Phase::Aggregate).count()
                as f64
                / n.max(1) as f64,
            solid_fraction: pt
                .radius
                .iter()
                .map(|r| std::f64::consts::PI * r * r)
                .sum::<f64>()
                / area,
            target_solid_fraction: p.particles.target_solid_fraction,
            mean_coordination: 2.0 * s.bonds.len() as f64 / n.max(1) as f64,
            mean_overlap_ratio: ov_sum / nb,
            max_overlap_ratio: ov_max,
            locked_in_stress_pa: locked,
            locked_in_stress_ratio: locked / props[ContactClass::Mortar as usize].tensile_strength,
            radius_min_mm: p.particles.radius_min_mm,
            radius_max_mm: p.particles.radius_max_mm,
            bond_gap_mm: p.particles.bond_gap_mm,
            overlap: p.particles.overlap,
            locked_in_stress_sd_pa: sd(stress_sum, stress_sq),
            locked_in_force_mean_n: force_sum / nb,
            locked_in_force_sd_n: sd(force_sum, force_sq),
            psi6_mean,
            psi6_global,
            packing_method: if p.packing.relaxed() {
                "relaxed".into()
            } else {
                "constructive".into()
            },
            genesis: None,
            seconds,
        }
    }
}
