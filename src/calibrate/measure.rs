//! The elastic constants a calibration steers: the secant E and nu between two fractions of
//! the *first loading branch's* maximum. `analyze` takes the fractions of the global peak;
//! on a small specimen a local failure can drop the stress early and the curve reloads to a
//! higher peak later, so the global-peak levels land on the reloading branch and E comes out
//! several times too low (seen on tiny with moduli x1.25: 1.7 instead of ~9.5 GPa). When no
//! drop larger than `drop` from a maximum of at least [`MIN_BRANCH_FRACTION`] of the peak
//! precedes the peak, this is exactly `analyze`'s value.
use crate::analysis::curve::Point;

/// A first-branch maximum below this fraction of the global peak is not a branch end.
pub const MIN_BRANCH_FRACTION: f64 = 0.4;

/// (E in GPa, nu, the reference stress in MPa), or None if the levels are not crossed.
pub fn first_branch_elastic(pts: &[Point], lo: f64, hi: f64, drop: f64) -> Option<(f64, f64, f64)> {
    // Dips while the stress is still low are loading-start dynamics, not damage.
    let global = pts.iter().map(|p| p.stress_mpa).fold(0.0, f64::max);
    let mut imax = 0;
    for (k, p) in pts.iter().enumerate() {
        let m = pts[imax].stress_mpa;
        if m >= MIN_BRANCH_FRACTION * global && p.stress_mpa < (1.0 - drop) * m {
            break;
        }
        if p.stress_mpa > m {
            imax = k;
        }
    }
    let branch = &pts[..=imax];
    let reference = branch.last()?.stress_mpa;
    if reference <= 0.0 {
        return None;
    }
    let cross = |level: f64| -> Option<Point> {
        let k = branch.iter().position(|p| p.stress_mpa >= level)?;
        if k == 0 {
            return Some(branch[0]);
        }
        let (a, b) = (branch[k - 1], branch[k]);
        let w = (level - a.stress_mpa) / (b.stress_mpa - a.stress_mpa);
        Some(Point {
            step: a.step + w * (b.step - a.step),
            strain: a.strain + w * (b.strain - a.strain),
            stress_mpa: level,
            lateral: a.lateral + w * (b.lateral - a.lateral),
        })
    };
    let (a, b) = (cross(lo * reference)?, cross(hi * reference)?);
    let de = b.strain - a.strain;
    if de.abs() <= f64::EPSILON * b.strain.abs().max(1e-12) {
        return None;
    }
    Some((
        (b.stress_mpa - a.stress_mpa) / de / 1e3,
        (b.lateral - a.lateral) / de,
        reference,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(k: usize, strain: f64, stress: f64, nu: f64) -> Point {
        Point {
            step: k as f64,
            strain,
            stress_mpa: stress,
            lateral: nu * strain,
        }
    }

    #[test]
    fn an_early_drop_does_not_move_the_modulus_onto_the_reloading_branch() {
        // 10 GPa (= 1e4 MPa per unit strain) to 7 MPa, drop to 3, reload at 2 GPa to 14.
        let mut pts = Vec::new();
        let mut k = 0;
        for i in 0..=70 {
            let e = i as f64 * 1e-5;
            pts.push(pt(k, e, 1e4 * e, 0.2));
            k += 1;
        }
        let e0 = 7e-4;
        pts.push(pt(k, e0 + 1e-5, 3.0, 0.2));
        k += 1;
        for i in 1..=55 {
            let e = e0 + 1e-5 + i as f64 * 1e-4;
            pts.push(pt(k, e, 3.0 + 2e3 * (e - e0 - 1e-5), 0.6));
            k += 1;
        }
        let (e, nu, r) = first_branch_elastic(&pts, 0.3, 0.5, 0.1).unwrap();
        assert!((e - 10.0).abs() < 1e-6, "{e}");
        // A start-up dip at 1 MPa (7 % of the peak) does not end the branch.
        let mut dipped = pts.clone();
        dipped[10].stress_mpa = 0.5;
        let (e2, _, r2) = first_branch_elastic(&dipped, 0.3, 0.5, 0.1).unwrap();
        assert_eq!((e2, r2), (e, r));
        assert!((nu - 0.2).abs() < 1e-9, "{nu}");
        assert!((r - 7.0).abs() < 1e-9);
    }

    #[test]
    fn a_monotone_curve_matches_the_analysis_secant() {
        // Hardening then softening, no drop before the peak.
        let pts: Vec<Point> = (0..200)
            .map(|i| {
                let e = i as f64 * 2e-5;
                pt(i, e, 2e4 * e * (1.0 - e / 4e-3), 0.15)
            })
            .collect();
        let (e, nu, r) = first_branch_elastic(&pts, 0.3, 0.5, 0.1).unwrap();
        let peak = pts.iter().map(|p| p.stress_mpa).fold(0.0, f64::max);
        assert_eq!(r, peak);
        // Secant between the exact crossings of the parabola s = 2e4 e (1 - e / 4e-3).
        let inv = |s: f64| 2e-3 * (1.0 - (1.0 - s / 20.0).sqrt());
        let want = (0.2 * peak) / (inv(0.5 * peak) - inv(0.3 * peak)) / 1e3;
        assert!((e / want - 1.0).abs() < 2e-3, "{e} vs {want}");
        assert!((nu - 0.15).abs() < 1e-9);
    }
}
