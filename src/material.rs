//! Contact classes and their resolved (SI) contact-law properties.
//!
//! A contact's class follows the ITZ layer-sum rule (physics reference, section 8.2): the sum
//! of its two particles' layer numbers (aggregate = 0), 0 for contacts inside one aggregate,
//! 1..5 for ITZ contact layers 1..5, and 6 and above for bulk mortar.
use crate::config::{Material, Pipeline};

/// Number of contact classes.
pub const N_CLASSES: usize = 7;

/// Contact class, `repr(u8)` so it packs into the contact arrays and the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum ContactClass {
    Aggregate = 0,
    Itz1 = 1,
    Itz2 = 2,
    Itz3 = 3,
    Itz4 = 4,
    Itz5 = 5,
    Mortar = 6,
}

impl ContactClass {
    /// All classes in index order.
    pub const ALL: [ContactClass; N_CLASSES] = [
        ContactClass::Aggregate,
        ContactClass::Itz1,
        ContactClass::Itz2,
        ContactClass::Itz3,
        ContactClass::Itz4,
        ContactClass::Itz5,
        ContactClass::Mortar,
    ];

    /// The class of a contact between particles of ITZ layers `a` and `b`
    /// (0 = aggregate, 1..3 = ITZ particle layers, >= 4 = bulk mortar).
    pub fn from_layer_sum(a: u8, b: u8) -> ContactClass {
        match a as u16 + b as u16 {
            0 => ContactClass::Aggregate,
            1 => ContactClass::Itz1,
            2 => ContactClass::Itz2,
            3 => ContactClass::Itz3,
            4 => ContactClass::Itz4,
            5 => ContactClass::Itz5,
            _ => ContactClass::Mortar,
        }
    }

    /// From the packed index; out-of-range values (a foreign log) give `None`.
    pub fn from_index(i: u32) -> Option<ContactClass> {
        ContactClass::ALL.get(i as usize).copied()
    }

    /// Key used in reports and JSON (`aggregate`, `itz1`..`itz5`, `mortar`).
    pub fn key(self) -> &'static str {
        [
            "aggregate",
            "itz1",
            "itz2",
            "itz3",
            "itz4",
            "itz5",
            "mortar",
        ][self as usize]
    }
}

/// Contact-law properties of one class, SI units, thickness-independent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactProps {
    /// Linear-component effective modulus E* (Pa).
    pub linear_modulus: f64,
    /// Linear normal-to-shear stiffness ratio kappa*.
    pub linear_stiffness_ratio: f64,
    /// Bond effective modulus E_c (Pa).
    pub bond_modulus: f64,
    /// Bond normal-to-shear stiffness ratio kappa_bar.
    pub bond_stiffness_ratio: f64,
    /// Linear-component friction coefficient mu.
    pub friction: f64,
    /// Bond radius multiplier lambda.
    pub radius_multiplier: f64,
    /// Bond tensile strength sigma_c (Pa).
    pub tensile_strength: f64,
    /// Bond cohesion c (Pa).
    pub cohesion: f64,
    /// tan(phi) of the bond friction angle.
    pub tan_friction_angle: f64,
    /// Moment contribution factor beta.
    pub moment_factor: f64,
}

impl ContactProps {
    fn from_material(m: &Material, ratio: f64) -> ContactProps {
        let e_bond = m.bond_modulus_gpa * 1e9;
        let e_lin = m.linear_modulus_gpa.map_or(e_bond, |e| e * 1e9);
        ContactProps {
            linear_modulus: e_lin * ratio,
            linear_stiffness_ratio: m.stiffness_ratio,
            bond_modulus: e_bond * ratio,
            bond_stiffness_ratio: m.stiffness_ratio,
            friction: m.friction,
            radius_multiplier: m.radius_multiplier,
            tensile_strength: m.tensile_strength_mpa * 1e6 * ratio,
            cohesion: m.cohesion_mpa * 1e6 * ratio,
            tan_friction_angle: m.friction_angle_deg.to_radians().tan(),
            moment_factor: m.moment_factor,
        }
    }
}

/// Properties of every class, indexed by `ContactClass as usize`.
pub fn class_properties(p: &Pipeline) -> [ContactProps; N_CLASSES] {
    let r = p.itz_ratios();
    let mortar = &p.materials.mortar;
    [
        ContactProps::from_material(&p.materials.aggregate, 1.0),
        ContactProps::from_material(mortar, r[0]),
        ContactProps::from_material(mortar, r[1]),
        ContactProps::from_material(mortar, r[2]),
        ContactProps::from_material(mortar, r[3]),
        ContactProps::from_material(mortar, r[4]),
        ContactProps::from_material(mortar, 1.0),
    ]
}

/// Random stream of the master seed for the bond-strength factors; the specimen stages use
/// streams 1 and 2 (`specimen::build`), so scatter never shifts the geometry.
const STREAM_STRENGTH: u64 = 3;
/// Factors below this are redrawn: a bond with no strength is not a bond.
const MIN_STRENGTH_FACTOR: f64 = 0.1;

/// What the per-bond strength factors are drawn from: the master seed and each material's
/// `strength_cov`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrengthScatter {
    pub seed: u64,
    pub cov_mortar: f64,
    pub cov_aggregate: f64,
}

impl StrengthScatter {
    /// The scatter of pipeline `p`.
    pub fn of(p: &Pipeline) -> StrengthScatter {
        StrengthScatter {
            seed: p.seed,
            cov_mortar: p.materials.mortar.strength_cov,
            cov_aggregate: p.materials.aggregate.strength_cov,
        }
    }

    /// Per-bond strength factors (bond order): one Gaussian draw of mean 1 per bond,
    /// multiplying its class's tensile strength and cohesion. The ITZ and mortar classes take
    /// the mortar's scatter. Every bond draws from one seeded stream whatever its class, so
    /// the factors depend only on the seed and the bond order. Empty when neither material
    /// has scatter: every factor would be exactly 1.
    pub fn factors(&self, classes: &[ContactClass]) -> Vec<f64> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let (cov_aggregate, cov_mortar) = (self.cov_aggregate, self.cov_mortar);
        if cov_aggregate == 0.0 && cov_mortar == 0.0 {
            return Vec::new();
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(STREAM_STRENGTH);
        classes
            .iter()
            .map(|&c| {
                let cov = if c == ContactClass::Aggregate {
                    cov_aggregate
                } else {
                    cov_mortar
                };
                loop {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    let f = 1.0 + cov * z;
                    if f >= MIN_STRENGTH_FACTOR {
                        break f;
                    }
                }
            })
            .collect()
    }
}

/// The per-bond strength factors of pipeline `p` ([`StrengthScatter::factors`]).
pub fn bond_strength_factors(p: &Pipeline, classes: &[ContactClass]) -> Vec<f64> {
    StrengthScatter::of(p).factors(classes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pipeline(cov_mortar: f64, cov_aggregate: f64) -> Pipeline {
        let mut p = crate::config::LoadedPipeline::load(None).unwrap().pipeline;
        p.materials.mortar.strength_cov = cov_mortar;
        p.materials.aggregate.strength_cov = cov_aggregate;
        p
    }

    #[test]
    fn no_scatter_gives_no_factors() {
        let classes = vec![ContactClass::Mortar; 10];
        assert!(bond_strength_factors(&pipeline(0.0, 0.0), &classes).is_empty());
    }

    #[test]
    fn factors_have_the_set_mean_and_spread_per_material() {
        let n = 200_000;
        let classes: Vec<ContactClass> = (0..n)
            .map(|k| {
                if k % 2 == 0 {
                    ContactClass::Mortar
                } else {
                    ContactClass::Itz1
                }
            })
            .chain(std::iter::once(ContactClass::Aggregate))
            .collect();
        let f = bond_strength_factors(&pipeline(0.25, 0.0), &classes);
        assert_eq!(f.len(), n + 1);
        // Aggregate bonds keep their strength exactly.
        assert_eq!(f[n], 1.0);
        let m = f[..n].iter().sum::<f64>() / n as f64;
        let sd = (f[..n].iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64).sqrt();
        // Standard error of the mean 0.25 / sqrt(2e5) = 5.6e-4; of the sd about 4e-4.
        assert!((m - 1.0).abs() < 3e-3, "mean {m}");
        assert!((sd - 0.25).abs() < 3e-3, "sd {sd}");
        assert!(f.iter().all(|&x| x >= MIN_STRENGTH_FACTOR));
        // Same seed, same factors; another seed, others.
        assert_eq!(f, bond_strength_factors(&pipeline(0.25, 0.0), &classes));
        let mut q = pipeline(0.25, 0.0);
        q.seed += 1;
        assert_ne!(f, bond_strength_factors(&q, &classes));
    }
}
