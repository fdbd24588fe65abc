//! A bond installed across an overlap (`particles.overlap` > 0) takes that overlap as the
//! force-free state of its linear part (reference gap `g0 = gap at installation`, PFC's
//! `rgap`): at rest nothing is locked in; compressed by delta, the pair carries
//! `(k_n + kb_n A) delta`; after the bond breaks the linear part still closes at `g0`, so it
//! pushes back only while the gap is below `g0`. Without the option the same geometry locks in
//! `k_n |g0|`. Relative tolerance 1e-6 (one small increment).
use crate::common::{mortar, pair, pipeline, rel};
use itzdem::engine::{Engine, EngineParams};

const R1: f64 = 0.20e-3;
const R2: f64 = 0.25e-3;
/// The installed overlap (m): 10 % of R1, about what `particles.overlap = 0.05` gives.
const G0: f64 = -0.02e-3;

fn settled_force(e: &mut Engine) -> f64 {
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.fix_velocity(1, 0.0, 0.0, 0.0);
    e.step().unwrap();
    e.forces().0[1]
}

#[test]
fn installed_overlap_is_force_free_and_stiffness_is_unchanged() {
    let mut p = pipeline();
    p.particles.overlap = 0.05;
    let m = mortar(&p);
    let kn_lin = 2.0 * m.linear_modulus * R1 / (R1 + R2);
    let kn_a = m.bond_modulus / (R1 + R2) * 2.0 * m.radius_multiplier * R1;

    let mut e = Engine::new(&pair(R1, R2, G0), &EngineParams::from_pipeline(&p)).unwrap();
    assert_eq!(
        settled_force(&mut e),
        0.0,
        "nothing locked in at installation"
    );
    let delta = 1e-10;
    e.fix_velocity(1, -delta / e.dt(), 0.0, 0.0);
    e.step().unwrap();
    let f = settled_force(&mut e);
    // Force on particle 2 (at +x) pushes it back: +x.
    assert!(
        rel(f, (kn_lin + kn_a) * delta) < 1e-6,
        "force {f} N, expected {} N",
        (kn_lin + kn_a) * delta
    );

    // Without the option the installed overlap loads the linear part.
    let mut q = pipeline();
    q.particles.overlap = 0.0;
    let mut e = Engine::new(&pair(R1, R2, G0), &EngineParams::from_pipeline(&q)).unwrap();
    let f = settled_force(&mut e);
    assert!(rel(f, -kn_lin * G0) < 1e-6, "locked-in {f} N");
}

#[test]
fn after_the_bond_breaks_the_linear_part_closes_at_its_reference() {
    let mut p = pipeline();
    p.particles.overlap = 0.05;
    // A weak bond: pulled apart, it breaks in tension within a few steps.
    p.materials.mortar.tensile_strength_mpa = 1e-3;
    let m = mortar(&p);
    let kn_lin = 2.0 * m.linear_modulus * R1 / (R1 + R2);
    let mut e = Engine::new(&pair(R1, R2, G0), &EngineParams::from_pipeline(&p)).unwrap();
    let pull = 1e-9;
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.fix_velocity(1, pull / e.dt(), 0.0, 0.0);
    e.step().unwrap();
    e.step().unwrap();
    let mut events = Vec::new();
    e.drain_breaks(&mut events);
    assert_eq!(events.len(), 1, "the bond broke");
    // Opened 2 nm beyond the reference: no force although the disks still overlap.
    assert!(e.x()[1] - e.x()[0] < R1 + R2, "still overlapping");
    assert_eq!(settled_force(&mut e), 0.0, "open relative to g0");
    // Pushed back 5 nm: 3 nm inside the reference.
    e.fix_velocity(1, -5.0 * pull / e.dt(), 0.0, 0.0);
    e.step().unwrap();
    let closure = (R1 + R2 + G0) - (e.x()[1] - e.x()[0]);
    let f = settled_force(&mut e);
    assert!(rel(closure, 3e-9) < 1e-6, "closure {closure}");
    assert!(rel(f, kn_lin * closure) < 1e-6, "force {f} N");
}
