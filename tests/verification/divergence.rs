//! The guard: a time step four times the critical estimate makes a loaded bonded patch blow up,
//! and the engine stops with `Error::Diverged` naming the step, a particle and the time step,
//! instead of returning garbage; the same run at the normal time step stays finite.
use crate::common::{hex_patch, pipeline};
use itzdem::Error;
use itzdem::engine::{Engine, EngineParams};

fn loaded(dt_factor: f64) -> itzdem::Result<Engine> {
    let mut p = pipeline();
    p.solver.damping = 0.7;
    let mut e = Engine::new(
        &hex_patch(8, 8, 0.2e-3, 0.4e-3),
        &EngineParams::from_pipeline(&p),
    )?;
    e.set_dt(dt_factor * e.critical_dt());
    e.install_platens();
    e.set_platen_velocity(0.05);
    for _ in 0..3000 {
        e.step()?;
    }
    Ok(e)
}

#[test]
fn too_large_time_step_is_diagnosed() {
    let e = loaded(0.8).unwrap();
    assert!(e.x().iter().chain(e.vx()).all(|v| v.is_finite()));
    match loaded(4.0) {
        Err(Error::Diverged { step, message }) => {
            assert!(step < 3000);
            assert!(message.contains("particle"), "{message}");
            assert!(message.contains("time step"), "{message}");
        }
        Err(other) => panic!("wrong error {other}"),
        Ok(_) => panic!("a 4x critical time step ran 3000 steps without a diagnosis"),
    }
}
