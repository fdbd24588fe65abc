//! Contact stiffnesses against the formulas of physics reference 1.3-1.4 for unequal disks
//! (R1 = 0.20 mm, R2 = 0.25 mm): bond `kb_n A = E_c/(R1+R2) * 2 lambda R_min t`,
//! `kb_s A = kb_n A / kappa`, `kb_n I = E_c/(R1+R2) * 2/3 (lambda R_min)^3 t`, linear
//! `k_n = 2 E* t R_min/(R1+R2)`, and the particle-platen `k_n = 2 E* t`. Relative tolerance
//! 1e-6 (one small increment, geometry change negligible).
use crate::common::{mortar, pair, pipeline, rel};
use itzdem::engine::{Engine, EngineParams};

const R1: f64 = 0.20e-3;
const R2: f64 = 0.25e-3;

#[test]
fn bond_and_linear_stiffness_match_formulas() {
    let mut p = pipeline();
    p.materials.mortar.linear_modulus_gpa = Some(4.0);
    p.materials.mortar.radius_multiplier = 0.8;
    let m = mortar(&p);
    let rbar = 0.8 * R1;
    let kb = m.bond_modulus / (R1 + R2);
    let kn_a = kb * 2.0 * rbar;
    let ks_a = kn_a / m.bond_stiffness_ratio;
    let kn_i = kb * 2.0 / 3.0 * rbar.powi(3);
    let kn_lin = 2.0 * m.linear_modulus * R1 / (R1 + R2);
    let delta = 1e-10;

    // Normal: compress by delta in one step; bond and linear part act in parallel.
    let mut e = Engine::new(&pair(R1, R2, 0.0), &EngineParams::from_pipeline(&p)).unwrap();
    let v = delta / e.dt();
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.fix_velocity(1, -v, 0.0, 0.0);
    e.step().unwrap();
    // The linear part is absolute (from the geometry); the bond incremental (from velocities).
    let overlap = R1 + R2 - (e.x()[1] - e.x()[0]);
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.fix_velocity(1, 0.0, 0.0, 0.0);
    e.step().unwrap();
    let b = e.bond_force(0);
    assert!(rel(b.fn_, kn_a * delta) < 1e-6, "bond normal {}", b.fn_);
    let (fx, _, _) = e.forces();
    assert!(rel(overlap, delta) < 1e-3, "overlap {overlap}");
    assert!(
        rel(fx[1], kn_a * delta + kn_lin * overlap) < 1e-6,
        "total normal {}",
        fx[1]
    );

    // Shear: move particle 2 along t = +y by delta (no rotation).
    let mut e = Engine::new(&pair(R1, R2, 1e-9), &EngineParams::from_pipeline(&p)).unwrap();
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.fix_velocity(1, 0.0, delta / e.dt(), 0.0);
    e.step().unwrap();
    let b = e.bond_force(0);
    assert!(rel(-b.fs, ks_a * delta) < 1e-6, "bond shear {}", b.fs);

    // Rotation: relative rotation theta, torque = -kb_n I theta on particle 2.
    let mut e = Engine::new(&pair(R1, R2, 1e-9), &EngineParams::from_pipeline(&p)).unwrap();
    let theta = 1e-7;
    // Spins with w1 a1 = -w2 a2 (a = R + gap/2): the contact points do not slide.
    let (a1, a2) = (R1 + 0.5e-9, R2 + 0.5e-9);
    e.fix_velocity(0, 0.0, 0.0, -theta * a2 / (a1 + a2) / e.dt());
    e.fix_velocity(1, 0.0, 0.0, theta * a1 / (a1 + a2) / e.dt());
    e.step().unwrap();
    let b = e.bond_force(0);
    assert!(rel(-b.m, kn_i * theta) < 1e-6, "bond moment {}", b.m);
    assert!(
        b.fs.abs() < 1e-9 * b.m.abs() / R1,
        "equal-and-opposite spins: no shear"
    );
}

#[test]
fn platen_stiffness_is_two_e_t() {
    let p = pipeline();
    let m = mortar(&p);
    let s = crate::common::specimen(&[(0.0, 0.0)], &[R1], &[]);
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    e.install_platens();
    assert_eq!(e.platen_positions(), (-R1, R1));
    let delta = 1e-10;
    e.fix_velocity(0, 0.0, -delta / e.dt(), 0.0);
    e.step().unwrap(); // moves the particle into the bottom platen
    let overlap = -(e.y()[0] - R1 - e.platen_positions().0);
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.step().unwrap();
    let (bottom, top) = e.platen_forces();
    assert!(top == 0.0);
    assert!(rel(overlap, delta) < 1e-3, "overlap {overlap}");
    assert!(
        rel(bottom, 2.0 * m.linear_modulus * overlap) < 1e-6,
        "{bottom}"
    );
}
