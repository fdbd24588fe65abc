//! Energy accounting (`Engine::set_energy_tracking`, `[recording] energy`): it changes no bit
//! of the run (state digest, bond states and breaks equal with it on and off), and on a loaded,
//! damped specimen of 9,000 disks whose weak bonds break and whose contacts slip, the balance
//! `W = dE_strain + dE_kin + D_damp + D_fric + E_released` closes to 0.2 % of the boundary work (measured: 0.045 %)
//! after 1,500 steps, with every term present.
use crate::common::pipeline;
use itzdem::bench::{bench_specimen, state_digest};
use itzdem::engine::{Engine, EngineParams};

fn run(track: bool) -> (Engine, usize) {
    let mut p = pipeline();
    p.solver.damping = 0.7;
    p.materials.mortar.tensile_strength_mpa = 0.5;
    p.materials.mortar.cohesion_mpa = 0.5;
    let s = bench_specimen(9000, 3);
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    e.set_energy_tracking(track).unwrap();
    e.install_platens();
    e.set_platen_velocity(2.0);
    let mut events = Vec::new();
    for _ in 0..1500 {
        e.step().unwrap();
        e.drain_breaks(&mut events);
    }
    (e, events.len())
}

#[test]
fn energy_tracking_changes_no_bit_and_the_balance_closes() {
    let (off, breaks_off) = run(false);
    let (on, breaks_on) = run(true);
    assert!(off.energy().is_none());
    assert_eq!(state_digest(&off), state_digest(&on));
    assert_eq!(off.bond_states(), on.bond_states());
    assert_eq!(breaks_off, breaks_on);
    assert!(breaks_on > 10, "bonds must break: {breaks_on}");
    let e = on.energy().unwrap();
    let t = e.totals;
    eprintln!(
        "{e:?}\nresidual {:.3e} of W {:.3e}",
        e.residual(),
        t.boundary_work
    );
    assert!(t.boundary_work > 0.0);
    for (name, v) in [
        ("damping", t.damping),
        ("friction", t.friction),
        ("released", t.released),
        ("bond strain", e.strain_bond),
        ("kinetic", e.kinetic_translational),
    ] {
        assert!(v > 0.0, "{name} {v}");
    }
    assert!(
        e.residual().abs() < 0.002 * t.boundary_work,
        "residual {} of W {}",
        e.residual(),
        t.boundary_work
    );
}
