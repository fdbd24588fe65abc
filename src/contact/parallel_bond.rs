//! Parallel bond of the linearpbond model in 2D (physics reference 1.4-1.5).
//!
//! Geometry: `R = lambda min(R1, R2)`, `A = 2 R t`, `I = 2/3 R^3 t`; stiffness
//! `kb_n = E_c / (R1 + R2)`, `kb_s = kb_n / kappa`. Forces are incremental from zero at
//! installation. Failure: peripheral `sigma = -F_n/A + beta |M| R / I >= sigma_c` is tensile,
//! otherwise `tau = |F_s|/A >= c - min(-F_n/A, sigma_c) tan(phi)` is shear.
use super::{FailureMode, Increments};
use crate::material::ContactProps;

/// Per-contact bond constants, derived from the class properties and the two radii.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondGeometry {
    /// Bond radius R (m).
    pub radius: f64,
    /// Cross-section A = 2 R t (m^2).
    pub area: f64,
    /// Second moment I = 2/3 R^3 t (m^4).
    pub inertia: f64,
    /// Normal stiffness kb_n A (N/m).
    pub kn_a: f64,
    /// Shear stiffness kb_s A (N/m).
    pub ks_a: f64,
    /// Rotational stiffness kb_n I (N m / rad).
    pub kn_i: f64,
}

impl BondGeometry {
    /// Bond constants of a particle pair with radii `r1`, `r2` and thickness `t`.
    #[inline]
    pub fn new(p: &ContactProps, t: f64, r1: f64, r2: f64) -> BondGeometry {
        let inv_kappa = if p.bond_stiffness_ratio > 0.0 {
            1.0 / p.bond_stiffness_ratio
        } else {
            0.0
        };
        Self::with_reciprocals(p, t, r1.min(r2), 1.0 / (r1 + r2), inv_kappa)
    }

    /// The same from `R_min`, `1/(R1+R2)` and `1/kappa` (0 for no shear stiffness), without
    /// divisions, for the hot loop.
    #[inline]
    pub fn with_reciprocals(
        p: &ContactProps,
        t: f64,
        r_min: f64,
        inv_sum: f64,
        inv_kappa: f64,
    ) -> BondGeometry {
        let radius = p.radius_multiplier * r_min;
        let area = 2.0 * radius * t;
        let inertia = 2.0 / 3.0 * radius * radius * radius * t;
        let kn = p.bond_modulus * inv_sum;
        let ks = kn * inv_kappa;
        BondGeometry {
            radius,
            area,
            inertia,
            kn_a: kn * area,
            ks_a: ks * area,
            kn_i: kn * inertia,
        }
    }
}

/// The bond's force state (history): normal force (compression positive), shear force, moment.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct BondForces {
    pub fn_: f64,
    pub fs: f64,
    pub m: f64,
}

/// A failure found by [`update`]: the mode and the stresses that caused it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Failure {
    pub mode: FailureMode,
    /// Peripheral normal stress, tension positive (Pa).
    pub sigma: f64,
    /// Shear stress (Pa).
    pub tau: f64,
}

/// Peripheral normal stress (tension positive) and shear stress of a bond (Pa).
#[inline]
pub fn stresses(g: &BondGeometry, beta: f64, f: &BondForces) -> (f64, f64) {
    let sigma = -f.fn_ / g.area + beta * f.m.abs() * g.radius / g.inertia;
    let tau = f.fs.abs() / g.area;
    (sigma, tau)
}

/// Shear strength at average normal stress `sigma_avg` (tension positive), capped in tension.
#[inline]
pub fn shear_strength(p: &ContactProps, sigma_avg: f64) -> f64 {
    p.cohesion - sigma_avg.min(p.tensile_strength) * p.tan_friction_angle
}

/// The two failure tests of [`update`] as load and limit, multiplied through by A (and R) so
/// the common, intact case divides nothing: R A / I = 3 / R, so `sigma >= sigma_c` is
/// `-F_n R + 3 beta |M| >= sigma_c A R`, and `tau >= c - min(sigma, sigma_c) tan(phi)` is
/// `|F_s| >= c A - min(-F_n, sigma_c A) tan(phi)`. Strengths are the class's times `strength`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondLoads {
    /// `-F_n R + 3 beta |M|` (N m).
    pub tension: f64,
    /// `sigma_c A R` (N m).
    pub tension_limit: f64,
    /// `|F_s|` (N).
    pub shear: f64,
    /// `c A - min(-F_n, sigma_c A) tan(phi)` (N).
    pub shear_limit: f64,
}

impl BondLoads {
    /// The bond fails (tension or shear): what [`update`] decides.
    #[inline]
    pub fn fails(&self) -> bool {
        self.tension >= self.tension_limit || self.shear >= self.shear_limit
    }

    /// Failure index: the larger of load over limit of the two tests, so that the bond fails
    /// when it reaches 1 (up to the rounding of the division). A limit at or below zero (only
    /// the shear limit, in tension past the cap) counts as infinite use when it is reached.
    #[inline]
    pub fn index(&self) -> f64 {
        let ratio = |load: f64, limit: f64| {
            if limit > 0.0 {
                load / limit
            } else if load >= limit {
                f64::INFINITY
            } else {
                0.0
            }
        };
        ratio(self.tension, self.tension_limit).max(ratio(self.shear, self.shear_limit))
    }
}

/// The failure loads and limits of an intact bond with forces `f` ([`BondLoads`]); the test
/// [`update`] applies after every force update.
#[inline]
pub fn loads(p: &ContactProps, g: &BondGeometry, strength: f64, f: &BondForces) -> BondLoads {
    let sigma_c = p.tensile_strength * strength;
    // min(-F_n, sigma_c A) as a compare and select (`f64::min` adds a NaN fix-up; for a NaN
    // force both give sigma_c A).
    let compression = -f.fn_;
    let cap = sigma_c * g.area;
    let capped = if compression < cap { compression } else { cap };
    BondLoads {
        tension: -f.fn_ * g.radius + 3.0 * p.moment_factor * f.m.abs(),
        tension_limit: sigma_c * g.area * g.radius,
        shear: f.fs.abs(),
        shear_limit: p.cohesion * strength * g.area - capped * p.tan_friction_angle,
    }
}

/// Failure index of an intact bond ([`BondLoads::index`]): the engine's own criterion, for
/// diagnostics.
#[inline]
pub fn failure_index(p: &ContactProps, g: &BondGeometry, strength: f64, f: &BondForces) -> f64 {
    loads(p, g, strength, f).index()
}

/// Applies one step's increments to an intact bond and tests it against the class strengths
/// times the bond's `strength` factor (1 without strength scatter; `x * 1.0 == x`, so the
/// factor changes nothing then). On failure the forces are zeroed (the bond is gone) and the
/// failure is returned; the caller marks the bond broken.
#[inline]
pub fn update(
    p: &ContactProps,
    g: &BondGeometry,
    inc: &Increments,
    strength: f64,
    f: &mut BondForces,
) -> Option<Failure> {
    f.fn_ -= g.kn_a * inc.dn;
    f.fs -= g.ks_a * inc.ds;
    f.m -= g.kn_i * inc.dtheta;
    let l = loads(p, g, strength, f);
    let tension = l.tension >= l.tension_limit;
    let shear = l.shear >= l.shear_limit;
    if !(tension || shear) {
        return None;
    }
    let (sigma, tau) = stresses(g, p.moment_factor, f);
    let mode = if tension {
        FailureMode::Tensile
    } else {
        FailureMode::Shear
    };
    *f = BondForces::default();
    Some(Failure { mode, sigma, tau })
}

/// Strain energy of the bond springs.
#[inline]
pub fn energy(g: &BondGeometry, f: &BondForces) -> f64 {
    let mut e = 0.0;
    if g.kn_a > 0.0 {
        e += 0.5 * f.fn_ * f.fn_ / g.kn_a + 0.5 * f.m * f.m / g.kn_i;
    }
    if g.ks_a > 0.0 {
        e += 0.5 * f.fs * f.fs / g.ks_a;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props() -> ContactProps {
        ContactProps {
            linear_modulus: 10e9,
            linear_stiffness_ratio: 1.5,
            bond_modulus: 10e9,
            bond_stiffness_ratio: 1.5,
            friction: 0.3,
            radius_multiplier: 1.0,
            tensile_strength: 20e6,
            cohesion: 20e6,
            tan_friction_angle: 1.0,
            moment_factor: 1.0,
        }
    }

    #[test]
    fn geometry_matches_formulas() {
        let g = BondGeometry::new(&props(), 1.0, 2e-4, 3e-4);
        assert!((g.radius - 2e-4).abs() < 1e-18);
        assert!((g.area - 4e-4).abs() < 1e-18);
        assert!((g.inertia - 2.0 / 3.0 * 8e-12).abs() < 1e-24);
        assert!((g.kn_a - 10e9 / 5e-4 * 4e-4).abs() < 1e-3);
        assert!((g.ks_a - g.kn_a / 1.5).abs() < 1e-3);
    }

    #[test]
    fn tension_breaks_at_strength_and_compression_raises_shear_strength() {
        let p = props();
        let g = BondGeometry::new(&p, 1.0, 2e-4, 2e-4);
        let mut f = BondForces::default();
        // Just below sigma_c A: intact.
        let dn = 0.999 * p.tensile_strength * g.area / g.kn_a;
        assert!(
            update(
                &p,
                &g,
                &Increments {
                    dn,
                    ..Default::default()
                },
                1.0,
                &mut f
            )
            .is_none()
        );
        let more = 0.002 * p.tensile_strength * g.area / g.kn_a;
        let br = update(
            &p,
            &g,
            &Increments {
                dn: more,
                ..Default::default()
            },
            1.0,
            &mut f,
        )
        .unwrap();
        assert_eq!(br.mode, FailureMode::Tensile);
        assert_eq!(f, BondForces::default());
        // 10 MPa compression: shear strength 30 MPa with tan(phi) = 1.
        assert!((shear_strength(&p, -10e6) - 30e6).abs() < 1e-6);
        assert!((shear_strength(&p, 50e6) - 0.0).abs() < 1e-6);
    }

    #[test]
    fn failure_index_reaches_one_where_update_breaks() {
        let p = props();
        let g = BondGeometry::new(&p, 1.0, 2e-4, 3e-4);
        // Tension just below and at sigma_c; shear with 5 MPa compression (tau_c = 25 MPa).
        for (frac, breaks) in [(0.999, false), (1.001, true)] {
            let dn = frac * p.tensile_strength * g.area / g.kn_a;
            let inc = Increments {
                dn,
                ..Default::default()
            };
            let mut f = BondForces::default();
            let idx = {
                let mut probe = f;
                probe.fn_ -= g.kn_a * dn;
                failure_index(&p, &g, 1.0, &probe)
            };
            // Past sigma_c the capped shear strength (c - sigma_c tan phi) is 0 here: infinite.
            assert!(
                if breaks {
                    idx >= 1.0
                } else {
                    (idx - frac).abs() < 1e-9
                },
                "index {idx}"
            );
            assert_eq!(update(&p, &g, &inc, 1.0, &mut f).is_some(), breaks);
        }
        let f = BondForces {
            fn_: 5e6 * g.area,
            fs: 12.5e6 * g.area,
            m: 0.0,
        };
        assert!((failure_index(&p, &g, 1.0, &f) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn strength_factor_scales_both_failure_limits() {
        let p = props();
        let g = BondGeometry::new(&p, 1.0, 2e-4, 2e-4);
        let s = 0.6;
        // Intact at 0.999 of the scaled limit, broken just past it, in the expected mode and
        // at the scaled stress. Tension: s sigma_c A; shear with no normal force: s c A.
        let check = |limit: f64, stiffness: f64, along_normal: bool, mode: FailureMode| {
            let step = |frac: f64| {
                let d = frac * s * limit * g.area / stiffness;
                if along_normal {
                    Increments {
                        dn: d,
                        ..Default::default()
                    }
                } else {
                    Increments {
                        ds: d,
                        ..Default::default()
                    }
                }
            };
            let mut f = BondForces::default();
            assert!(update(&p, &g, &step(0.999), s, &mut f).is_none());
            let br = update(&p, &g, &step(0.002), s, &mut f).unwrap();
            assert_eq!(br.mode, mode);
            let stress = if along_normal { br.sigma } else { br.tau };
            assert!((stress / (s * limit) - 1.0).abs() < 2e-3);
        };
        check(p.tensile_strength, g.kn_a, true, FailureMode::Tensile);
        check(p.cohesion, g.ks_a, false, FailureMode::Shear);
    }
}
