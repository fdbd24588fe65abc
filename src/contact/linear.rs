//! Linear component of the linearpbond model (physics reference 1.3): `k_n = 2 E* t
//! r_min / (R1 + R2)`, `k_s = k_n / kappa*`, absolute-mode normal force with no tension,
//! incremental shear force with Coulomb slip, zero force while open (reference gap 0).

/// Normal stiffness of a particle-particle contact (N/m).
#[inline]
pub fn normal_stiffness(modulus: f64, thickness: f64, r1: f64, r2: f64) -> f64 {
    2.0 * modulus * thickness * r1.min(r2) / (r1 + r2)
}

/// The same from `R_min` and `1/(R1 + R2)` (no division, for the hot loop).
#[inline]
pub fn normal_stiffness_with_reciprocal(
    modulus: f64,
    thickness: f64,
    r_min: f64,
    inv_sum: f64,
) -> f64 {
    2.0 * modulus * thickness * r_min * inv_sum
}

/// Shear stiffness from the normal one; a zero ratio means no shear stiffness (PFC rule).
#[inline]
pub fn shear_stiffness(kn: f64, ratio: f64) -> f64 {
    if ratio > 0.0 { kn / ratio } else { 0.0 }
}

/// Updates the linear part for surface gap `gap` (negative = overlap) and shear increment `ds`.
/// `fs` is the stored shear force (history); returns the normal force (compression positive).
#[inline]
pub fn update(kn: f64, ks: f64, mu: f64, gap: f64, ds: f64, fs: &mut f64) -> f64 {
    if gap >= 0.0 {
        // Open: PFC zeroes the linear force, history included.
        *fs = 0.0;
        return 0.0;
    }
    let fn_ = -kn * gap;
    let trial = *fs - ks * ds;
    let limit = mu * fn_;
    *fs = if trial.abs() > limit {
        limit.copysign(trial)
    } else {
        trial
    };
    fn_
}

/// Strain energy stored in the linear springs (J per unit thickness times t).
#[inline]
pub fn energy(kn: f64, ks: f64, fn_: f64, fs: f64) -> f64 {
    let mut e = 0.0;
    if kn > 0.0 {
        e += 0.5 * fn_ * fn_ / kn;
    }
    if ks > 0.0 {
        e += 0.5 * fs * fs / ks;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_of_equal_disks_is_e_times_t() {
        let kn = normal_stiffness(10e9, 1.0, 2e-4, 2e-4);
        assert!((kn - 10e9).abs() < 1e-3);
        assert!((shear_stiffness(kn, 1.5) - kn / 1.5).abs() < 1e-3);
        assert_eq!(shear_stiffness(kn, 0.0), 0.0);
    }

    #[test]
    fn no_tension_and_coulomb_cap() {
        let mut fs = 0.0;
        assert_eq!(update(1e6, 5e5, 0.3, 1e-6, 0.0, &mut fs), 0.0);
        let fn_ = update(1e6, 5e5, 0.3, -1e-6, 1e-6, &mut fs);
        assert!((fn_ - 1.0).abs() < 1e-12);
        // -ks ds = -0.5 N, above the cap 0.3 N: slips at -0.3 N.
        assert!((fs + 0.3).abs() < 1e-12);
        // Opening clears the shear history.
        update(1e6, 5e5, 0.3, 1e-9, 0.0, &mut fs);
        assert_eq!(fs, 0.0);
    }
}
