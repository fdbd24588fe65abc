//! Packing order: the hexatic bond-orientational order parameter psi6 over the contact
//! network, `psi6_k = 1/n_k sum_j exp(6 i theta_kj)` over the n_k contact neighbours j of
//! particle k (theta_kj the angle of the branch vector k -> j).

/// Mean over particles of |psi6_k| and the global |<psi6_k>| (both over particles with at
/// least one neighbour; 0 when there are none). A perfect triangular (hexagonal) lattice
/// gives 1 and 1; a square lattice with its four contact neighbours gives 0.
pub fn hexatic(x: &[f64], y: &[f64], pair_i: &[u32], pair_j: &[u32]) -> (f64, f64) {
    let n = x.len();
    let mut re = vec![0.0f64; n];
    let mut im = vec![0.0f64; n];
    let mut count = vec![0u32; n];
    for (&i, &j) in pair_i.iter().zip(pair_j) {
        let (i, j) = (i as usize, j as usize);
        let t = (y[j] - y[i]).atan2(x[j] - x[i]);
        // exp(6 i (t + pi)) = exp(6 i t): both ends get the same term.
        let (s, c) = (6.0 * t).sin_cos();
        for k in [i, j] {
            re[k] += c;
            im[k] += s;
            count[k] += 1;
        }
    }
    let (mut mag, mut gre, mut gim, mut m) = (0.0, 0.0, 0.0, 0usize);
    for k in 0..n {
        if count[k] == 0 {
            continue;
        }
        let (a, b) = (re[k] / count[k] as f64, im[k] / count[k] as f64);
        mag += a.hypot(b);
        gre += a;
        gim += b;
        m += 1;
    }
    if m == 0 {
        return (0.0, 0.0);
    }
    let m = m as f64;
    (mag / m, (gre / m).hypot(gim / m))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pairs of points closer than `d`.
    fn pairs_within(x: &[f64], y: &[f64], d: f64) -> (Vec<u32>, Vec<u32>) {
        let (mut pi, mut pj) = (Vec::new(), Vec::new());
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                if (x[j] - x[i]).hypot(y[j] - y[i]) < d {
                    pi.push(i as u32);
                    pj.push(j as u32);
                }
            }
        }
        (pi, pj)
    }

    fn rotated(x: &mut [f64], y: &mut [f64], a: f64) {
        let (s, c) = a.sin_cos();
        for k in 0..x.len() {
            let (u, v) = (x[k], y[k]);
            x[k] = c * u - s * v;
            y[k] = s * u + c * v;
        }
    }

    #[test]
    fn triangular_lattice_is_fully_hexatic_in_any_orientation() {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for r in 0..8 {
            for c in 0..8 {
                x.push(c as f64 + 0.5 * (r % 2) as f64);
                y.push(r as f64 * 3f64.sqrt() / 2.0);
            }
        }
        rotated(&mut x, &mut y, 0.3);
        let (pi, pj) = pairs_within(&x, &y, 1.01);
        // 8 rows of 7 bonds, 7 row gaps of 15.
        assert_eq!(pi.len(), 8 * 7 + 7 * 15);
        let (mean, global) = hexatic(&x, &y, &pi, &pj);
        assert!((mean - 1.0).abs() < 1e-12, "mean |psi6| {mean}");
        assert!((global - 1.0).abs() < 1e-12, "global |psi6| {global}");
    }

    #[test]
    fn square_lattice_has_no_hexatic_order() {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for r in 0..6 {
            for c in 0..6 {
                x.push(c as f64);
                y.push(r as f64);
            }
        }
        rotated(&mut x, &mut y, 0.2);
        let (pi, pj) = pairs_within(&x, &y, 1.01);
        assert_eq!(pi.len(), 2 * 6 * 5);
        // Interior particles: exp(6 i k pi/2) = +1, -1, +1, -1 sums to 0. An edge particle
        // with three neighbours keeps 1/3, a corner's two cancel: mean over 36 particles
        // (16 interior, 16 edge, 4 corners) = 16/3/36.
        let (mean, global) = hexatic(&x, &y, &pi, &pj);
        assert!(
            (mean - 16.0 / 3.0 / 36.0).abs() < 1e-12,
            "mean |psi6| {mean}"
        );
        // Edges along a row give +1/3, edges along a column -1/3 (times one phase): they
        // cancel.
        assert!(global < 1e-12, "global |psi6| {global}");
    }

    #[test]
    fn no_contacts_gives_zero() {
        assert_eq!(hexatic(&[0.0, 1.0], &[0.0, 0.0], &[], &[]), (0.0, 0.0));
    }
}
