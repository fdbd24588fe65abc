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

/// The inward velocity (m/s) of each lateral wall for the next step.
///
/// The wall's force `force` (N) was computed before the last step moved the wall (at
/// `wall_v`) and its contacts' particles (at `contact_v` away from it), so it is first brought
/// up to date: `force + k (wall_v - contact_v) dt`, `k` the wall's contact stiffness (N/m).
/// The wall then follows its contacts (`contact_v`: a dilating or vibrating specimen does not
/// unload it) and closes `ALPHA` of the remaining error, `alpha (target - force_now) /
/// (k dt)`. That correction is limited to `v_max` or, if larger, to what changes one mean
/// contact's force (`k_contact`) by alpha x the target in a step, so a contact the servo did
/// not count gets no more. `v_max` inward while nothing touches.
pub fn side_servo_velocity(
    (target, force): (f64, f64),
    (k, k_contact): (f64, f64),
    (wall_v, contact_v): (f64, f64),
    dt: f64,
    v_max: f64,
) -> f64 {
    if k <= 0.0 || k_contact <= 0.0 {
        return v_max;
    }
    let now = force + k * (wall_v - contact_v) * dt;
    let v_lim = v_max.max(ALPHA * target.abs() / (k_contact * dt));
    contact_v + (ALPHA * (target - now) / (k * dt)).clamp(-v_lim, v_lim)
}

/// One servo step of the lateral walls towards `sigma3` (Pa): [`side_servo_velocity`] on
/// one wall's mean force and stiffness (half of both walls').
pub fn servo_sides(engine: &mut Engine, sigma3: f64, v_max: f64) {
    let ((fl, fr), k) = engine.side_forces();
    let m = engine.side_contact_motion();
    let (bot, top) = engine.platen_positions();
    let target = sigma3 * (top - bot) * THICKNESS;
    let k_contact = if m.count > 0 { k / m.count as f64 } else { 0.0 };
    let v = side_servo_velocity(
        (target, 0.5 * (fl + fr)),
        (0.5 * k, k_contact),
        (m.wall_velocity, m.contact_velocity),
        engine.dt(),
        v_max,
    );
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

    #[test]
    fn the_side_servo_updates_the_force_follows_its_contacts_and_closes_half_the_error() {
        let (k, dt) = (1e6, 1e-6);
        // At rest, 10 N short: 0.5 x 10 / (1e6 x 1e-6) = 5 m/s inward.
        let v = side_servo_velocity((110.0, 100.0), (k, k), (0.0, 0.0), dt, 1.0);
        assert!((v - 5.0).abs() < 1e-12);
        // The wall moved in at 3 m/s and its contacts away at 1 m/s since the force was
        // computed: it is now 100 + 1e6 x 2 x 1e-6 = 102 N, so 0.5 x 8 = 4 N more, at 4 m/s,
        // on top of following the contacts at 1 m/s.
        let v = side_servo_velocity((110.0, 100.0), (k, k), (3.0, 1.0), dt, 1.0);
        assert!((v - 5.0).abs() < 1e-12, "{v}");
        // On target and up to date: the wall just follows its contacts.
        let v = side_servo_velocity((100.0, 100.0), (k, k), (-2.0, -2.0), dt, 0.1);
        assert!((v + 2.0).abs() < 1e-12);
        // The correction is limited to max(v_max, 0.5 x target / (k_contact dt)): here
        // 0.5 x 20 / (1e7 x 1e-6) = 1 m/s, however large the error.
        let v = side_servo_velocity((20.0, 1e4), (k, 1e7), (0.0, 0.5), dt, 0.1);
        assert!((v - (0.5 - 1.0)).abs() < 1e-12, "{v}");
        // Nothing touches: v_max inward.
        assert_eq!(
            side_servo_velocity((20.0, 0.0), (0.0, 0.0), (0.3, 0.0), dt, 0.1),
            0.1
        );
    }
}
