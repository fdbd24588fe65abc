//! Measurements of a uniaxial test (physics reference 4.3): axial stress from the platen
//! forces, axial strain from the platen separation, lateral strain from gauge particles.

/// Axial stress (Pa, compression positive): mean of the two platen forces over width x t.
pub fn axial_stress(bottom_force: f64, top_force: f64, width: f64, thickness: f64) -> f64 {
    0.5 * (bottom_force.abs() + top_force.abs()) / (width * thickness)
}

/// Axial strain (shortening positive) from the platen separation.
pub fn axial_strain(h0: f64, h: f64) -> f64 {
    (h0 - h) / h0
}

/// Gauge particles on the two free sides: in each of `bands` height bands between 10 % and
/// 90 % of the height, the `per_band` particles with the smallest x - r (left) and the
/// largest x + r (right). Lateral width = mean right x - mean left x.
#[derive(Debug, Clone)]
pub struct LateralGauge {
    left: Vec<u32>,
    right: Vec<u32>,
    w0: f64,
}

impl LateralGauge {
    /// Pick gauge particles from the current configuration and record the initial width.
    pub fn new(x: &[f64], y: &[f64], r: &[f64], bands: usize, per_band: usize) -> LateralGauge {
        let (ymin, ymax) = y
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let h = ymax - ymin;
        let mut band_members: Vec<Vec<u32>> = vec![Vec::new(); bands.max(1)];
        for (k, &yk) in y.iter().enumerate() {
            let rel = (yk - ymin) / h;
            if !(0.1..0.9).contains(&rel) {
                continue;
            }
            let b = (((rel - 0.1) / 0.8) * bands as f64) as usize;
            band_members[b.min(bands - 1)].push(k as u32);
        }
        let mut left = Vec::new();
        let mut right = Vec::new();
        for members in &mut band_members {
            // Sort by the outer edge; ties by index keep the choice deterministic.
            members.sort_by(|&a, &b| {
                let ea = x[a as usize] - r[a as usize];
                let eb = x[b as usize] - r[b as usize];
                ea.total_cmp(&eb).then(a.cmp(&b))
            });
            left.extend(members.iter().take(per_band));
            members.sort_by(|&a, &b| {
                let ea = x[a as usize] + r[a as usize];
                let eb = x[b as usize] + r[b as usize];
                eb.total_cmp(&ea).then(a.cmp(&b))
            });
            right.extend(members.iter().take(per_band));
        }
        let mut g = LateralGauge {
            left,
            right,
            w0: 0.0,
        };
        g.w0 = g.width(x);
        g
    }

    /// The gauge particles, left then right.
    pub fn particles(&self) -> impl Iterator<Item = u32> + '_ {
        self.left.iter().chain(&self.right).copied()
    }

    /// Current gauge width.
    pub fn width(&self, x: &[f64]) -> f64 {
        let mean = |ids: &[u32]| {
            if ids.is_empty() {
                0.0
            } else {
                ids.iter().map(|&k| x[k as usize]).sum::<f64>() / ids.len() as f64
            }
        };
        mean(&self.right) - mean(&self.left)
    }

    /// Lateral strain (widening positive).
    pub fn strain(&self, x: &[f64]) -> f64 {
        if self.w0 > 0.0 {
            (self.width(x) - self.w0) / self.w0
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stress_and_strain_formulas() {
        assert_eq!(axial_stress(-3.0e6, 5.0e6, 0.1, 1.0), 4.0e7);
        assert!((axial_strain(0.3, 0.297) - 0.01).abs() < 1e-12);
    }

    #[test]
    fn lateral_gauge_follows_an_affine_stretch() {
        // A 20 x 40 grid of disks; stretch x by 1 %: the gauge must read 1 %.
        let (mut x, mut y, mut r) = (vec![], vec![], vec![]);
        for i in 0..20 {
            for j in 0..40 {
                x.push(i as f64 + 0.5 * (j % 2) as f64);
                y.push(j as f64);
                r.push(0.5);
            }
        }
        let g = LateralGauge::new(&x, &y, &r, 5, 3);
        assert!(g.strain(&x).abs() < 1e-15);
        let stretched: Vec<f64> = x.iter().map(|v| v * 1.01).collect();
        assert!(
            (g.strain(&stretched) - 0.01).abs() < 1e-3,
            "{}",
            g.strain(&stretched)
        );
        // Only the sides count: moving an interior particle changes nothing.
        let mut moved = x.clone();
        moved[20 * 20 + 10] += 5.0;
        assert_eq!(g.strain(&moved), g.strain(&x));
    }
}
