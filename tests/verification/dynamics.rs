//! Undamped dynamics.
//!
//! * Energy: a hexagonal bonded patch with random initial velocities and no damping conserves
//!   the leapfrog energy `sum 1/2 m v(t-dt/2).v(t+dt/2) + 1/2 I w(t-dt/2) w(t+dt/2) + U(t)`
//!   (exactly conserved by the centred-difference scheme for linear springs); drift < 1 %
//!   over 1e4 steps. The same patch shows the margin of the time-step estimate: stable up to
//!   2.2 times it, unstable at 2.4.
//! * Waves: a bonded chain (spacing a, bond stiffness `k = E_c t` for equal disks, linear part
//!   open) driven at one end at constant velocity carries a front at the long-wave speed
//!   `c = a sqrt(k/m)`; the half-velocity arrival times at particles 100 and 300 differ by
//!   `200 / sqrt(k/m)` within 2 %.
use crate::common::{chain, excite_randomly, hex_patch, mortar, pipeline, rel};
use itzdem::engine::{Engine, EngineParams};

const R: f64 = 0.2e-3;

/// Largest relative drift of the leapfrog energy of a randomly excited, undamped hexagonal
/// bonded patch over `steps` steps at time-step safety factor `safety`, and the largest
/// strain energy seen (so the springs are known to take part).
fn patch_energy_drift(safety: f64, steps: usize) -> (f64, f64, f64) {
    let mut p = pipeline();
    p.solver.timestep_safety = safety;
    let s = hex_patch(6, 6, R, 2.0 * R * (1.0 + 1e-3));
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    let n = e.num_particles();
    excite_randomly(&mut e);
    let inertia: Vec<f64> = (0..n).map(|k| 0.5 * e.mass()[k] * R * R).collect();
    let energy = |e: &mut Engine| {
        let (vx, vy, w) = (e.vx().to_vec(), e.vy().to_vec(), e.omega().to_vec());
        e.step().ok()?;
        let mut ke = 0.0;
        for k in 0..n {
            ke += 0.5 * e.mass()[k] * (vx[k] * e.vx()[k] + vy[k] * e.vy()[k])
                + 0.5 * inertia[k] * w[k] * e.omega()[k];
        }
        Some(ke + e.strain_energy())
    };
    let e0 = energy(&mut e).unwrap();
    let mut worst = 0.0f64;
    let mut max_strain = 0.0f64;
    for _ in 0..steps {
        // A diverging step (the solver's guard) counts as unbounded drift.
        let Some(en) = energy(&mut e) else {
            return (f64::INFINITY, max_strain, e0);
        };
        // NaN (a blow-up the guard did not catch) must not vanish in `max`.
        let d = rel(en, e0);
        worst = if d.is_nan() {
            f64::INFINITY
        } else {
            worst.max(d)
        };
        max_strain = max_strain.max(e.strain_energy());
    }
    assert!(e.bond_states().iter().all(|&b| b == 3));
    (worst, max_strain, e0)
}

#[test]
fn undamped_oscillation_conserves_energy() {
    let (worst, max_strain, e0) = patch_energy_drift(0.8, 10_000);
    assert!(
        max_strain > 0.1 * e0,
        "the springs must take part ({max_strain} vs {e0})"
    );
    assert!(worst < 0.01, "energy drift {worst}");
}

/// The time-step estimate `min sqrt(m / K_t)` is conservative: for central differences on a
/// lattice, Gershgorin's bound puts the highest frequency at most `sqrt(2 K_t / m)`, so the
/// scheme is stable beyond the estimate. On the undamped hexagonal patch the energy is
/// conserved up to 2.2 times the estimate and blows up at 2.4; the largest allowed safety
/// factor, 1.2, conserves it within 1 %. (Loaded specimens have a smaller margin: see
/// `MAX_TIMESTEP_SAFETY`.)
#[test]
fn timestep_estimate_is_conservative_with_a_sharp_stability_limit() {
    for (safety, stable) in [(1.2, true), (2.2, true), (2.4, false)] {
        let (drift, _, _) = patch_energy_drift(safety, 10_000);
        if stable {
            assert!(drift < 0.01, "energy drift {drift} at safety {safety}");
        } else {
            assert!(drift > 1.0, "energy drift only {drift} at safety {safety}");
        }
    }
}

#[test]
fn wave_front_travels_at_long_wave_speed() {
    let p = pipeline();
    let m = mortar(&p);
    let n = 420;
    let mut e = Engine::new(&chain(n, R, 1e-3 * R), &EngineParams::from_pipeline(&p)).unwrap();
    let mass = e.mass()[0];
    let omega0 = (m.bond_modulus / mass).sqrt();
    let v0 = 1e-4;
    let probes = [100usize, 300];
    let mut arrival = [f64::NAN; 2];
    e.fix_velocity(0, v0, 0.0, 0.0);
    for step in 0..20_000 {
        e.step().unwrap();
        for (a, &k) in arrival.iter_mut().zip(&probes) {
            if a.is_nan() && e.vx()[k] >= 0.5 * v0 {
                *a = (step + 1) as f64 * e.dt();
            }
        }
        if arrival.iter().all(|a| !a.is_nan()) {
            break;
        }
    }
    let measured = arrival[1] - arrival[0];
    let expected = (probes[1] - probes[0]) as f64 / omega0;
    assert!(
        rel(measured, expected) < 0.02,
        "{measured:.4e} s vs {expected:.4e} s"
    );
}
