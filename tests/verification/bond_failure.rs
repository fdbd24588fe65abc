//! Bond failure of two bonded disks driven kinematically (both fixed at prescribed velocities).
//!
//! * Tension: breaks when `-F_n / A = sigma_c`, i.e. at `F = sigma_c 2 R t` (within 0.5 %).
//! * Shear under held compression `sigma_n`: breaks at `tau = c + sigma_n tan(phi)` (0.5 %).
//! * Bending: breaks when `beta |M| R / I = sigma_c`, i.e. `|M| = sigma_c I / (beta R)` with
//!   `I = 2/3 R^3 t`, checked for beta = 1 and 0.5 (0.5 %).
//! * After a shear break, the linear part slides at `|F_s| = mu F_n` (0.5 %).
use crate::common::{mortar, pair, pipeline, rel};
use itzdem::engine::{BreakEvent, Engine, EngineParams, FailureMode};

const R: f64 = 0.2e-3;

/// Steps with prescribed velocities until a break or `max` steps; returns the event and the
/// bond forces of the last step before the break.
fn drive_until_break(
    e: &mut Engine,
    max: usize,
    mut vel: impl FnMut(&Engine) -> [(f64, f64, f64); 2],
) -> (BreakEvent, itzdem::contact::BondForces) {
    let mut events = Vec::new();
    let mut last = e.bond_force(0);
    for _ in 0..max {
        let v = vel(e);
        for (k, (vx, vy, w)) in v.iter().enumerate() {
            e.fix_velocity(k, *vx, *vy, *w);
        }
        e.step().unwrap();
        e.drain_breaks(&mut events);
        if let Some(ev) = events.first() {
            return (ev.clone(), last);
        }
        last = e.bond_force(0);
    }
    panic!("no break within {max} steps");
}

/// Pulls two bonded disks of radius R apart under `p` in 2,000 equal force increments to the
/// predicted break load `strength x sigma_c 2 R t` (`strength` is the bond's scatter factor,
/// 1 without scatter). Returns the engine, the event, the bond forces of the step before and
/// the predicted load; checks the mode and both the stress and the load within 0.5 %.
fn tension_test(
    p: &itzdem::config::Pipeline,
    strength: f64,
) -> (Engine, BreakEvent, itzdem::contact::BondForces, f64) {
    let m = mortar(p);
    let mut e = Engine::new(&pair(R, R, 0.0), &EngineParams::from_pipeline(p)).unwrap();
    let area = 2.0 * R;
    let f_t = strength * m.tensile_strength * area;
    let kn_a = m.bond_modulus / (2.0 * R) * area;
    let v = f_t / 2000.0 / kn_a / e.dt();
    let (ev, before) = drive_until_break(&mut e, 10_000, |_| {
        [(-0.5 * v, 0.0, 0.0), (0.5 * v, 0.0, 0.0)]
    });
    assert_eq!(ev.mode, FailureMode::Tensile);
    assert!(
        rel(ev.sigma, strength * m.tensile_strength) < 5e-3,
        "sigma {}",
        ev.sigma
    );
    assert!(
        rel(-before.fn_, f_t) < 5e-3,
        "force before break {}",
        before.fn_
    );
    assert!(-before.fn_ < f_t);
    (e, ev, before, f_t)
}

#[test]
fn tension_breaks_at_sigma_c_times_area() {
    let (e, ev, _, _) = tension_test(&pipeline(), 1.0);
    assert_eq!(e.bond_states()[0], 1);
    assert!((ev.width - 2.0 * R).abs() < 1e-15);
    assert!(ev.normal_angle.abs() < 1e-12);
    // Contact point in the middle of the (opened) gap.
    assert!(rel(ev.x, R + 0.5 * (e.x()[1] - e.x()[0] - 2.0 * R)) < 1e-2);
    // Broken for good: pushing the disks together again gives only the linear force.
    assert_eq!(e.bond_force(0), Default::default());
}

/// With strength scatter the bond breaks at its own factor times sigma_c A (0.5 %).
#[test]
fn tension_with_strength_scatter_breaks_at_the_bond_factor() {
    let mut p = pipeline();
    p.materials.mortar.strength_cov = 0.3;
    let spec = pair(R, R, 0.0);
    let factor = itzdem::material::bond_strength_factors(&p, &spec.bonds.class)[0];
    assert!(
        (factor - 1.0).abs() > 0.01,
        "a factor away from 1: {factor}"
    );
    tension_test(&p, factor);
}

/// Compresses the pair to bond normal stress `sigma_n`, then shears along the current
/// contact tangent until a break; returns the engine, the event, and the shear velocity.
fn shear_test(sigma_n: f64) -> (Engine, BreakEvent, f64) {
    let p = pipeline();
    let m = mortar(&p);
    let mut e = Engine::new(&pair(R, R, 0.0), &EngineParams::from_pipeline(&p)).unwrap();
    let dt = e.dt();
    let delta = sigma_n * 2.0 * R / m.bond_modulus;
    let steps = 200;
    let vc = delta / (steps as f64 * dt);
    for _ in 0..steps {
        e.fix_velocity(0, 0.5 * vc, 0.0, 0.0);
        e.fix_velocity(1, -0.5 * vc, 0.0, 0.0);
        e.step().unwrap();
    }
    let tau_c = m.cohesion + sigma_n * m.tan_friction_angle;
    let ks_a = m.bond_modulus / (2.0 * R) / m.bond_stiffness_ratio * 2.0 * R;
    let vs = tau_c * 2.0 * R / 2000.0 / ks_a / dt;
    let (ev, _) = drive_until_break(&mut e, 10_000, |e| {
        // Along the current t: no normal increment, so sigma_n stays exactly as installed.
        let (dx, dy) = (e.x()[1] - e.x()[0], e.y()[1] - e.y()[0]);
        let d = dx.hypot(dy);
        let (tx, ty) = (-dy / d, dx / d);
        [
            (-0.5 * vs * tx, -0.5 * vs * ty, 0.0),
            (0.5 * vs * tx, 0.5 * vs * ty, 0.0),
        ]
    });
    (e, ev, vs)
}

#[test]
fn shear_breaks_at_mohr_coulomb_strength() {
    let m = mortar(&pipeline());
    for sigma_n in [0.0, 10e6] {
        let (e, ev, _) = shear_test(sigma_n);
        assert_eq!(ev.mode, FailureMode::Shear);
        assert_eq!(e.bond_states()[0], 2);
        let tau_c = m.cohesion + sigma_n * m.tan_friction_angle;
        assert!(rel(ev.tau, tau_c) < 5e-3, "tau {} vs {tau_c}", ev.tau);
        // Peripheral stress = average normal stress (no moment): -sigma_n.
        assert!(
            (ev.sigma + sigma_n).abs() < 5e-3 * m.cohesion,
            "sigma {}",
            ev.sigma
        );
    }
}

#[test]
fn coulomb_slip_after_shear_failure() {
    let m = mortar(&pipeline());
    let (mut e, _, vs) = shear_test(10e6);
    for _ in 0..50 {
        let (dx, dy) = (e.x()[1] - e.x()[0], e.y()[1] - e.y()[0]);
        let d = dx.hypot(dy);
        let (tx, ty) = (-dy / d, dx / d);
        e.fix_velocity(0, -0.5 * vs * tx, -0.5 * vs * ty, 0.0);
        e.fix_velocity(1, 0.5 * vs * tx, 0.5 * vs * ty, 0.0);
        e.step().unwrap();
    }
    // Force on particle 1 in the frame of the last contact evaluation.
    let (dx, dy) = (e.x()[1] - e.x()[0], e.y()[1] - e.y()[0]);
    let d = dx.hypot(dy);
    let (nx, ny) = (dx / d, dy / d);
    let (fx, fy, _) = e.forces();
    let fn_ = fx[1] * nx + fy[1] * ny;
    let fs = -fx[1] * ny + fy[1] * nx;
    assert!(fn_ > 0.0, "still in compression");
    assert!(rel(fs.abs(), m.friction * fn_) < 5e-3, "fs {fs} fn {fn_}");
    assert!(fs < 0.0, "shear force resists the sliding");
}

#[test]
fn bending_breaks_with_the_moment_term() {
    for beta in [1.0, 0.5] {
        let mut p = pipeline();
        p.materials.mortar.moment_factor = beta;
        let m = mortar(&p);
        let mut e = Engine::new(&pair(R, R, 0.0), &EngineParams::from_pipeline(&p)).unwrap();
        let inertia = 2.0 / 3.0 * R * R * R;
        let m_break = m.tensile_strength * inertia / (beta * R);
        let kn_i = m.bond_modulus / (2.0 * R) * inertia;
        let w = m_break / 2000.0 / kn_i / e.dt() / 2.0;
        let (ev, before) = drive_until_break(&mut e, 10_000, |_| [(0.0, 0.0, -w), (0.0, 0.0, w)]);
        assert_eq!(ev.mode, FailureMode::Tensile);
        assert!(
            rel(before.m.abs(), m_break) < 5e-3,
            "beta {beta}: M {}",
            before.m
        );
        assert!(before.m < 0.0, "moment resists the relative rotation");
        assert!(
            before.fs.abs() < 1e-9 * m_break / R,
            "pure bending: no shear"
        );
        assert!(rel(ev.sigma, m.tensile_strength) < 5e-3);
    }
}
