//! Particle-platen contact (physics reference 4.1): linear, `k_n = 2 E* t` (the wall has no
//! curvature, so `A = 2 R t` and `L = R`), `k_s = k_n / kappa*`, Coulomb friction
//! `mu_w` (0 = frictionless), never bonded.

/// Normal stiffness of a particle-wall contact (N/m).
#[inline]
pub fn normal_stiffness(modulus: f64, thickness: f64) -> f64 {
    2.0 * modulus * thickness
}

/// Updates one particle-wall contact; same law as the linear part of a particle pair.
/// Returns the normal force (compression positive); `fs` is the shear history.
#[inline]
pub fn update(kn: f64, ks: f64, mu: f64, gap: f64, ds: f64, fs: &mut f64) -> f64 {
    super::linear::update(kn, ks, mu, gap, ds, fs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frictionless_wall_has_no_shear() {
        let kn = normal_stiffness(10e9, 1.0);
        assert_eq!(kn, 2.0e10);
        let mut fs = 0.0;
        let fn_ = update(kn, kn / 1.5, 0.0, -1e-9, 1e-9, &mut fs);
        assert!((fn_ - 20.0).abs() < 1e-9);
        assert_eq!(fs, 0.0);
    }
}
