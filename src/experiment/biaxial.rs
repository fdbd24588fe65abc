//! The biaxial test: the prism between the platens and two rigid frictionless lateral walls
//! whose servo holds the confining stress (`experiment.confining_stress_mpa`). Before the
//! axial loading all four walls are servo-controlled to the confining stress (isotropic
//! confinement); then the platens load at the platen velocity while the lateral walls keep
//! servoing. It runs the loop of [`super::uniaxial`]; the axial stress is sigma_1 (the
//! platens' mean force over the initial width), and every /stress sample records the
//! confinement actually applied.
use crate::engine::{Engine, THICKNESS};

/// A servo's gain as a fraction of the force error closed per step (PFC's alpha).
const ALPHA: f64 = 0.5;

/// The inward velocity (m/s) of each of two opposite walls that brings their mean force
/// `force` (N) towards `target` (N): `alpha (target - force) / (k dt)` with `k` the normal
/// stiffness of one wall's contacts (N/m), limited to `v_max`; `v_max` inward while no
/// particle touches.
pub fn servo_velocity(target: f64, force: f64, k: f64, dt: f64, v_max: f64) -> f64 {
    if k <= 0.0 {
        return v_max;
    }
    (ALPHA * (target - force) / (k * dt)).clamp(-v_max, v_max)
}

/// The lateral walls' mean force (N) and the confining stress they apply (Pa) over the
/// current platen separation.
pub fn confinement(engine: &Engine) -> (f64, f64) {
    let ((fl, fr), _) = engine.side_forces();
    let (bot, top) = engine.platen_positions();
    let f = 0.5 * (fl + fr);
    (f, f / ((top - bot) * THICKNESS))
}

/// One servo step of the lateral walls towards `sigma3` (Pa).
pub fn servo_sides(engine: &mut Engine, sigma3: f64, v_max: f64) {
    let ((fl, fr), k) = engine.side_forces();
    let (bot, top) = engine.platen_positions();
    let target = sigma3 * (top - bot) * THICKNESS;
    let v = servo_velocity(target, 0.5 * (fl + fr), 0.5 * k, engine.dt(), v_max);
    engine.set_side_velocity(v);
}

/// One servo step of the platens towards `sigma3` (Pa) over the walls' width.
pub fn servo_platens(engine: &mut Engine, sigma3: f64, v_max: f64) {
    let (fb, ft) = engine.platen_forces();
    let (l, r) = engine.side_positions().unwrap_or((0.0, 0.0));
    let target = sigma3 * (r - l) * THICKNESS;
    let k = platen_stiffness(engine);
    let v = servo_velocity(target, 0.5 * (fb + ft), k, engine.dt(), v_max);
    engine.set_platen_velocity(v);
}

/// The normal stiffness of one platen's loaded contacts (N/m): half of both platens'.
fn platen_stiffness(engine: &Engine) -> f64 {
    0.5 * engine.platen_stiffness()
}

/// Isotropic confinement: all four walls servo to `sigma3` (Pa) until both the lateral and
/// the axial stress are within 1 % (or 0.01 MPa) of it for 200 steps in a row, at most
/// `max_steps`. Returns the steps taken, or the solver's error.
pub fn confine(
    engine: &mut Engine,
    sigma3: f64,
    width: f64,
    v_max: f64,
    max_steps: u64,
) -> crate::error::Result<u64> {
    let tol = (0.01 * sigma3).max(1e4);
    let mut held = 0;
    for k in 0..max_steps {
        servo_sides(engine, sigma3, v_max);
        servo_platens(engine, sigma3, v_max);
        engine.step()?;
        let (_, s3) = confinement(engine);
        let (fb, ft) = engine.platen_forces();
        let s1 = 0.5 * (fb + ft) / (width * THICKNESS);
        held = if (s3 - sigma3).abs() < tol && (s1 - sigma3).abs() < tol {
            held + 1
        } else {
            0
        };
        if held >= 200 {
            engine.set_platen_velocity(0.0);
            return Ok(k + 1);
        }
    }
    engine.set_platen_velocity(0.0);
    Ok(max_steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_servo_closes_half_the_error_per_step_within_its_limit() {
        // k = 1e6 N/m, dt = 1e-6 s: an error of 10 N asks 0.5 x 10 / 1 = 5 m/s, capped at 2.
        assert_eq!(servo_velocity(110.0, 100.0, 1e6, 1e-6, 10.0), 5.0);
        assert_eq!(servo_velocity(110.0, 100.0, 1e6, 1e-6, 2.0), 2.0);
        assert_eq!(servo_velocity(90.0, 100.0, 1e6, 1e-6, 2.0), -2.0);
        assert_eq!(servo_velocity(90.0, 100.0, 0.0, 1e-6, 2.0), 2.0);
    }
}
