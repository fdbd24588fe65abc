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

/// Particle densities (kg/m^3) by phase: (mortar, aggregate), with the uniform density
/// scaling and the aggregate-only mass scaling applied.
pub fn densities(p: &Pipeline) -> (f64, f64) {
    let s = p.loading.density_scaling;
    (
        p.materials.mortar.density_kg_m3 * s,
        p.materials.aggregate.density_kg_m3 * s * p.loading.aggregate_mass_scaling,
    )
}
