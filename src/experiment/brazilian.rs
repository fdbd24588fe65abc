//! The Brazilian splitting test (ASTM C496, EN 12390-6): a disc compressed along its vertical
//! diameter between the platens, optionally through bearing strips
//! (`experiment.bearing_strip_mm`). It runs the loop of [`super::uniaxial`] (settling,
//! platens, ramp, recording, checkpoints, the stop rule after the peak); what differs is the
//! stress the loop follows: the splitting tensile stress 2P/(pi D t) at the disc's centre of
//! the elastic closed form, P the mean platen force. Its strain measure is the platen
//! approach over the diameter (`axial_strain`).

/// Splitting tensile stress (Pa) 2P/(pi D t): P the mean of the two platen forces (N), D the
/// disc diameter and t the thickness (m).
pub fn splitting_stress(bottom_force: f64, top_force: f64, diameter: f64, thickness: f64) -> f64 {
    let p = 0.5 * (bottom_force.abs() + top_force.abs());
    2.0 * p / (std::f64::consts::PI * diameter * thickness)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitting_stress_is_two_p_over_pi_d_t() {
        // P = 100 kN per m, D = 0.1 m, t = 1 m: 2e5 / (pi 0.1) Pa.
        let s = splitting_stress(9e4, 1.1e5, 0.1, 1.0);
        assert!((s - 2e5 / (std::f64::consts::PI * 0.1)).abs() < 1e-6);
    }
}
