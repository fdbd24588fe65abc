//! Saving and restoring the solver state (`Engine::save_state`, `Engine::restore`): a restored
//! engine takes exactly the steps the saved one would have taken, through neighbour rebuilds,
//! bond breaks, platen caps, installed overlaps, strength scatter and rigid aggregates, and a
//! state of another specimen is refused.
use itzdem::config::LoadedPipeline;
use itzdem::engine::{Engine, EngineParams};
use itzdem::specimen::{Bonds, Particles, Phase, Specimen};

/// A bonded 12 x 24 lattice of two materials, small enough for a unit test.
fn lattice() -> (Specimen, LoadedPipeline) {
    let lp = LoadedPipeline::load(Some(std::path::Path::new("pipelines/tiny.toml"))).unwrap();
    let r = 0.5e-3;
    let mut p = Particles::default();
    let (nx, ny) = (12usize, 24usize);
    for j in 0..ny {
        for i in 0..nx {
            p.x.push((2 * i + j % 2) as f64 * r);
            p.y.push(j as f64 * r * 3f64.sqrt());
            p.radius
                .push(r * (1.0 - 0.02 * ((i * 7 + j * 3) % 5) as f64));
            p.phase.push(if (i + j) % 4 == 0 {
                Phase::Aggregate
            } else {
                Phase::Mortar
            });
            p.itz_layer.push(4);
            p.aggregate_id.push(-1);
        }
    }
    let mut b = Bonds::default();
    let n = p.x.len();
    for a in 0..n {
        for c in a + 1..n {
            let d = (p.x[c] - p.x[a]).hypot(p.y[c] - p.y[a]);
            if d < p.radius[a] + p.radius[c] + 1e-5 {
                b.i.push(a as u32);
                b.j.push(c as u32);
                b.class.push(itzdem::material::ContactClass::Mortar);
            }
        }
    }
    let s = Specimen {
        width: nx as f64 * 2.0 * r,
        height: ny as f64 * r * 3f64.sqrt(),
        seed: 0,
        pipeline_toml: lp.text.clone(),
        particles: p,
        bonds: b,
        aggregates: Vec::new(),
    };
    (s, lp)
}

fn run(e: &mut Engine, steps: usize) {
    for _ in 0..steps {
        e.step().unwrap();
    }
}

/// A restored engine continues exactly like the original, through neighbour rebuilds and
/// bond breaks, and the state survives the protobuf round trip.
#[test]
fn restored_engine_continues_bit_for_bit() {
    round_trip(0.0);
}

/// The same with a platen cap: the capped particles and their reference gaps survive.
#[test]
fn restored_engine_with_platen_cap_continues_bit_for_bit() {
    round_trip(0.05);
}

/// The same with bonds installed across overlaps (`particles.overlap`): their reference
/// gaps survive, including those of contacts whose bond has broken.
#[test]
fn restored_engine_with_installed_overlaps_continues_bit_for_bit() {
    let (mut s, mut lp) = lattice();
    // Squeezed by 3 % (radii are 0.92-1 of the half spacing) and bonded again, so that
    // most bonds are installed across an overlap.
    for v in s.particles.x.iter_mut().chain(s.particles.y.iter_mut()) {
        *v *= 0.97;
    }
    let p = &s.particles;
    let mut b = Bonds::default();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = (p.x[j] - p.x[i]).hypot(p.y[j] - p.y[i]);
            if d < p.radius[i] + p.radius[j] + 1e-5 {
                b.i.push(i as u32);
                b.j.push(j as u32);
                b.class.push(itzdem::material::ContactClass::Mortar);
            }
        }
    }
    s.bonds = b;
    lp.pipeline.particles.overlap = 0.02;
    let (mut a, mut b, state, _) = save_restore_continue(&s, &lp.pipeline);
    let referenced = state.reference_gap.iter().filter(|&&g| g < 0.0).count();
    assert!(
        referenced > 100,
        "{referenced} contacts with a reference gap"
    );
    assert!(a.bond_states().iter().any(|&st| st != 3), "bonds broke");
    assert_same_run(&mut a, &mut b);
}

/// The same with scattered bond strengths: the restored engine draws the same factors
/// from the seed, so it breaks the same bonds at the same steps.
#[test]
fn restored_engine_with_strength_scatter_continues_bit_for_bit() {
    let (s, mut lp) = lattice();
    lp.pipeline.materials.mortar.strength_cov = 0.3;
    let (mut a, mut b, _, _) = save_restore_continue(&s, &lp.pipeline);
    assert!(a.bond_states().iter().any(|&st| st != 3), "bonds broke");
    assert_same_run(&mut a, &mut b);
}

/// Asserts that two engines hold the same state and have reported the same breaks.
fn assert_same_run(a: &mut Engine, b: &mut Engine) {
    assert_eq!(a.save_state(), b.save_state());
    let (mut ea, mut eb) = (Vec::new(), Vec::new());
    a.drain_breaks(&mut ea);
    b.drain_breaks(&mut eb);
    assert_eq!(ea, eb);
}

/// Loads `s` under `p` past a neighbour rebuild and bond breaks, saves the state through
/// the protobuf round trip, restores it, and steps both engines on. Returns the original,
/// the restored engine, the decoded state and the rebuild count at the save.
fn save_restore_continue(
    s: &Specimen,
    p: &itzdem::config::Pipeline,
) -> (Engine, Engine, itzdem::proto::EngineState, u64) {
    use prost::Message;
    let mut a = Engine::new(s, &EngineParams::from_pipeline(p)).unwrap();
    run(&mut a, 50);
    a.install_platens();
    // Fast enough to break bonds and move past the skin within the test.
    a.set_platen_velocity(2.0);
    run(&mut a, 300);
    a.drain_breaks(&mut Vec::new());
    let saved = a.save_state().encode_to_vec();
    let rebuilds = a.rebuild_count();
    let state = itzdem::proto::EngineState::decode(&saved[..]).unwrap();
    let mut b = Engine::restore(s, &EngineParams::from_pipeline(p), &state).unwrap();
    run(&mut a, 1500);
    run(&mut b, 1500);
    (a, b, state, rebuilds)
}

fn round_trip(cap_mm: f64) {
    let (s, mut lp) = lattice();
    lp.pipeline.experiment.platen_cap_mm = cap_mm;
    let (mut a, mut b, state, rebuilds) = save_restore_continue(&s, &lp.pipeline);
    // Lowest-row radii differ by up to 8 %, so a cap of a fraction of r takes several.
    assert_eq!(
        state.cap_particle.len() > 1,
        cap_mm > 0.0,
        "capped particles"
    );
    assert!(
        a.rebuild_count() > rebuilds,
        "the test must cross a rebuild"
    );
    let broken = a.bond_states().iter().filter(|&&st| st != 3).count();
    assert!(broken > 0, "the test must break bonds");
    assert_eq!(a.save_state(), b.save_state());
    let mut ea = Vec::new();
    let mut eb = Vec::new();
    a.drain_breaks(&mut ea);
    b.drain_breaks(&mut eb);
    assert_eq!(ea, eb);
}

/// The same with rigid aggregates: the bodies' state is saved and restored too.
#[test]
fn restored_engine_with_rigid_aggregates_continues_bit_for_bit() {
    let (mut s, mut lp) = lattice();
    let p = &mut s.particles;
    for k in 0..p.len() {
        let (i, j) = (k % 12, k / 12);
        let id = match (i, j) {
            (0..4, 2..8) => 0,
            (6..11, 12..18) => 1,
            _ => -1,
        };
        p.aggregate_id[k] = id;
        p.phase[k] = if id >= 0 {
            Phase::Aggregate
        } else {
            Phase::Mortar
        };
    }
    lp.pipeline.solver.rigid_aggregates = true;
    assert_eq!(
        Engine::new(&s, &EngineParams::from_pipeline(&lp.pipeline))
            .unwrap()
            .num_rigid_bodies(),
        2
    );
    let (a, b, state, _) = save_restore_continue(&s, &lp.pipeline);
    assert_eq!(state.body_x.len(), 2);
    assert!(
        a.bond_states().iter().any(|&st| st != 3),
        "bonds must break"
    );
    assert_eq!(a.save_state(), b.save_state());
    // A body state does not restore into a pipeline without bodies.
    let mut off = lp.pipeline.clone();
    off.solver.rigid_aggregates = false;
    let err = Engine::restore(&s, &EngineParams::from_pipeline(&off), &state)
        .err()
        .unwrap();
    assert!(err.to_string().contains("rigid"), "{err}");
}

#[test]
fn restore_rejects_a_state_of_another_specimen() {
    let (s, lp) = lattice();
    let a = Engine::new(&s, &EngineParams::from_pipeline(&lp.pipeline)).unwrap();
    let mut state = a.save_state();
    state.x.pop();
    let err = Engine::restore(&s, &EngineParams::from_pipeline(&lp.pipeline), &state)
        .err()
        .unwrap();
    assert!(err.to_string().contains("`x`"), "{err}");
    let mut state = a.save_state();
    state.pair_j[0] = u32::MAX;
    let err = Engine::restore(&s, &EngineParams::from_pipeline(&lp.pipeline), &state)
        .err()
        .unwrap();
    assert!(err.to_string().contains("contact 0"), "{err}");
}
