//! The platen cap (`experiment.platen_cap_mm`): a particle whose gap to a platen at installation
//! is below the cap depth gets a contact that closes at that gap, so it carries load from the
//! first platen movement, `F = k_n delta` with the particle-platen `k_n = 2 E* t`; a particle
//! beyond the depth touches only when the platen has travelled its gap. Closed form, relative
//! tolerance 1e-9 (the platen travel is exact, the particles are held).
use crate::common::{mortar, pipeline, rel, specimen};
use itzdem::config::Pipeline;
use itzdem::engine::{Engine, EngineParams};

const R: f64 = 0.25e-3;
/// Bottom gaps of the five lower disks above the lowest one (m); a sixth disk sets the top.
const GAPS: [f64; 5] = [0.0, 0.02e-3, 0.05e-3, 0.1e-3, 0.3e-3];

fn engine(cap_mm: f64) -> Engine {
    let mut xy: Vec<(f64, f64)> = GAPS
        .iter()
        .enumerate()
        .map(|(k, g)| (k as f64 * 1e-3, R + g))
        .collect();
    xy.push((2e-3, 5e-3));
    let mut p = pipeline();
    p.experiment.platen_cap_mm = cap_mm;
    held_between_platens(&p, &xy)
}

/// Disks of radius R at `xy`, every one held still, between installed platens.
fn held_between_platens(p: &Pipeline, xy: &[(f64, f64)]) -> Engine {
    let r = vec![R; xy.len()];
    let mut e = Engine::new(&specimen(xy, &r, &[]), &EngineParams::from_pipeline(p)).unwrap();
    for k in 0..xy.len() {
        e.fix_velocity(k, 0.0, 0.0, 0.0);
    }
    e.install_platens();
    e
}

/// Bottom platen force after it has travelled `steps` steps at `v`.
fn bottom_force(e: &mut Engine, v: f64, steps: usize) -> f64 {
    e.set_platen_velocity(v);
    for _ in 0..steps {
        e.step().unwrap();
    }
    // The force of the step after the last move is computed from the moved platen.
    e.set_platen_velocity(0.0);
    e.step().unwrap();
    e.platen_forces().0
}

#[test]
fn capped_particles_carry_load_from_the_first_movement() {
    let p = pipeline();
    let kn = 2.0 * mortar(&p).linear_modulus * 1.0;
    let delta = 1e-9;
    for (cap_mm, touching) in [(0.0, 1.0), (0.12, 4.0), (0.5, 5.0)] {
        let mut e = engine(cap_mm);
        let expect_capped = if cap_mm == 0.0 {
            0
        } else {
            touching as usize + 1
        };
        assert_eq!(e.capped_particles(), expect_capped, "cap {cap_mm} mm");
        let v = delta / e.dt();
        let f = bottom_force(&mut e, v, 1);
        let travel = v * e.dt();
        assert!(
            rel(f, touching * kn * travel) < 1e-9,
            "cap {cap_mm} mm: bottom force {f} N, expected {} disks x {} N",
            touching,
            kn * travel
        );
    }
}

#[test]
fn an_uncapped_particle_touches_after_its_gap() {
    // Cap 0.12 mm: the disk 0.3 mm up is not capped; it adds k_n (travel - gap) once the
    // platen has travelled past its gap, as without a cap.
    let p = pipeline();
    let kn = 2.0 * mortar(&p).linear_modulus;
    let mut e = engine(0.12);
    let steps = 100;
    let v = 0.31e-3 / (steps as f64 * e.dt());
    let f = bottom_force(&mut e, v, steps);
    // The bottom platen started at the lowest disk's bottom, y = 0.
    let travel = e.platen_positions().0;
    let capped = 4.0 * travel;
    let far = travel - GAPS[4];
    assert!(
        far > 0.0,
        "platen did not reach the far disk: travel {travel}"
    );
    assert!(
        rel(f, kn * (capped + far)) < 1e-9,
        "bottom force {f}, expected {}",
        kn * (capped + far)
    );
}

#[test]
fn a_particle_entering_a_bearing_strip_starts_force_free() {
    // A bearing strip 1 mm wide about x = 1 mm. The lowest disk starts outside it, so the
    // bottom platen passes into it by `delta` without a force; moved sideways into the strip,
    // it gets its contact at that overlap force-free (as a capped particle), then carries
    // k_n x the platen's further travel. Without that, it would enter at k_n delta at once.
    let mut p = pipeline();
    p.specimen.width_mm = 2.0;
    p.experiment.bearing_strip_mm = 1.0;
    let kn = 2.0 * mortar(&p).linear_modulus;
    let mut e = held_between_platens(&p, &[(0.2e-3, R), (3e-3, 5e-3)]);
    let steps = 100;
    let delta = 0.05e-3;
    let v = delta / (steps as f64 * e.dt());
    let f = bottom_force(&mut e, v, steps);
    assert_eq!(f, 0.0, "outside the strip the disk carries nothing");
    let inside = e.platen_positions().0;
    assert!(inside > 0.9 * delta, "platen travel {inside}");
    // Sideways into the strip (x 0.2 -> 0.8 mm), the platen held.
    e.fix_velocity(0, 0.6e-3 / (steps as f64 * e.dt()), 0.0, 0.0);
    for _ in 0..steps {
        e.step().unwrap();
    }
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    let f = bottom_force(&mut e, 0.0, 1);
    assert!(
        (e.x()[0] - 0.8e-3).abs() < 1e-9,
        "disk at x = {}, not in the strip",
        e.x()[0]
    );
    assert!(
        f.abs() < 1e-9 * kn * delta,
        "entering force {f} N, against k_n delta = {} N",
        kn * delta
    );
    let travel = 1e-9;
    let v = travel / e.dt();
    let f = bottom_force(&mut e, v, 1);
    assert!(
        rel(f, kn * travel) < 1e-9,
        "bottom force {f} N, expected {} N",
        kn * travel
    );
}
