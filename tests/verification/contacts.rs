//! Contact detection and history. New unbonded contacts form as particles approach from beyond
//! the Verlet skin and push with `k_n * overlap` (linear part, absolute mode; relative 1e-9);
//! the linear shear force `-k_s delta_s` and the bond forces survive a neighbour rebuild.
use crate::common::{mortar, pipeline, rel, specimen};
use itzdem::engine::{Engine, EngineParams};

const R: f64 = 0.2e-3;

#[test]
fn unbonded_contact_forms_when_particles_approach() {
    let p = pipeline();
    let m = mortar(&p);
    // Start half a radius apart, five skins (0.1 R_min each): not in the contact list.
    let gap0 = 0.5 * R;
    let mut e = Engine::new(
        &specimen(&[(0.0, 0.0), (2.0 * R + gap0, 0.0)], &[R, R], &[]),
        &EngineParams::from_pipeline(&p),
    )
    .unwrap();
    assert_eq!(e.num_contacts(), 0);
    let v = 0.01 * R / e.dt();
    e.fix_velocity(0, 0.5 * v, 0.0, 0.0);
    e.fix_velocity(1, -0.5 * v, 0.0, 0.0);
    let mut touched = false;
    for _ in 0..200 {
        let overlap = 2.0 * R - (e.x()[1] - e.x()[0]);
        e.step().unwrap();
        if overlap > 0.0 {
            touched = true;
            let kn = 2.0 * m.linear_modulus * R / (2.0 * R);
            assert!(
                rel(e.forces().0[1], kn * overlap) < 1e-9,
                "force {}",
                e.forces().0[1]
            );
        } else {
            assert_eq!(e.forces().0[1], 0.0);
        }
    }
    assert!(touched && e.rebuild_count() > 1);
}

#[test]
fn history_survives_a_rebuild() {
    let p = pipeline();
    let m = mortar(&p);
    let overlap = 1e-7;
    // Particles 0-1 unbonded and overlapped, 2-3 bonded, far apart from each other.
    let s = specimen(
        &[
            (0.0, 0.0),
            (2.0 * R - overlap, 0.0),
            (0.0, 10.0 * R),
            (2.0 * R, 10.0 * R),
        ],
        &[R; 4],
        &[(2, 3)],
    );
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    let delta = 1e-9;
    for k in 0..4 {
        e.fix_velocity(k, 0.0, 0.0, 0.0);
    }
    e.fix_velocity(1, 0.0, delta / e.dt(), 0.0);
    e.fix_velocity(3, delta / e.dt(), delta / e.dt(), 0.0);
    e.step().unwrap();
    e.fix_velocity(1, 0.0, 0.0, 0.0);
    e.fix_velocity(3, 0.0, 0.0, 0.0);
    e.step().unwrap();
    let fs_before = e.forces().1[1];
    let bond_before = e.bond_force(0);
    let kn = m.linear_modulus;
    assert!(
        rel(-fs_before, kn / m.linear_stiffness_ratio * delta) < 1e-3,
        "{fs_before}"
    );
    let rebuilds = e.rebuild_count();
    e.install_platens(); // forces a neighbour rebuild
    assert_eq!(e.rebuild_count(), rebuilds + 1);
    e.step().unwrap();
    assert_eq!(e.forces().1[1], fs_before);
    assert_eq!(e.bond_force(0), bond_before);
    assert!(bond_before.fn_ < 0.0 && bond_before.fs < 0.0);
}
