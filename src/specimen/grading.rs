//! Walraven's 3D-to-2D grading (paper Eq. 4; physics reference, section 6.1).
//!
//! `P_c(D < D0) = P_k [1.065 x^0.5 - 0.053 x^4 - 0.012 x^6 - 0.0045 x^8 + 0.0025 x^10]`,
//! x = D0 / D_max, is the *area* fraction of a section covered by aggregate sections finer
//! than D0. So the area in [D, D + dD] is proportional to dP/dD, and the *number* of sections
//! to dP/dD / D^2 (each covers an area proportional to D^2). Sizes are drawn by number from
//! that density, restricted to a class range, so the class's area follows Eq. 4.

use rand::Rng;

/// The bracket of Eq. 4 (P_c / P_k) at x = D / D_max, for x in [0, 1].
pub fn walraven_bracket(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    let x2 = x * x;
    let x4 = x2 * x2;
    let x6 = x4 * x2;
    let x8 = x4 * x4;
    let x10 = x8 * x2;
    1.065 * x.sqrt() - 0.053 * x4 - 0.012 * x6 - 0.0045 * x8 + 0.0025 * x10
}

/// Derivative of the bracket with respect to x.
fn walraven_density(x: f64) -> f64 {
    let x = x.max(1e-12);
    0.5325 / x.sqrt() - 0.212 * x.powi(3) - 0.072 * x.powi(5) - 0.036 * x.powi(7)
        + 0.025 * x.powi(9)
}

/// Area share of each class (diameter ranges `[lo, hi]`, any order) that Eq. 4 gives, relative
/// to the whole range the classes span; D_max is the largest `hi`.
pub fn walraven_class_split(diameters: &[[f64; 2]]) -> Vec<f64> {
    let d_max = diameters.iter().map(|d| d[1]).fold(0.0, f64::max);
    if d_max <= 0.0 {
        return vec![0.0; diameters.len()];
    }
    let parts: Vec<f64> = diameters
        .iter()
        .map(|[lo, hi]| walraven_bracket(hi / d_max) - walraven_bracket(lo / d_max))
        .collect();
    let total: f64 = parts.iter().sum();
    parts.iter().map(|p| p / total.max(1e-300)).collect()
}

/// Inverse-CDF sampler of diameters in one class, by number, from dP/dD / D^2.
pub struct ClassSampler {
    d: Vec<f64>,
    cdf: Vec<f64>,
}

impl ClassSampler {
    const BINS: usize = 1024;

    /// Class diameter range [lo, hi] and the grading's D_max.
    pub fn new(lo: f64, hi: f64, d_max: f64) -> ClassSampler {
        let n = Self::BINS;
        let d: Vec<f64> = (0..=n)
            .map(|k| lo + (hi - lo) * k as f64 / n as f64)
            .collect();
        let f: Vec<f64> = d
            .iter()
            .map(|&di| walraven_density(di / d_max) / (di * di).max(1e-300))
            .collect();
        let mut cdf = vec![0.0; n + 1];
        for k in 1..=n {
            cdf[k] = cdf[k - 1] + 0.5 * (f[k] + f[k - 1]) * (d[k] - d[k - 1]);
        }
        let total = cdf[n];
        if total > 0.0 {
            for c in &mut cdf {
                *c /= total;
            }
        }
        ClassSampler { d, cdf }
    }

    /// Diameter for a uniform u in [0, 1).
    pub fn diameter_at(&self, u: f64) -> f64 {
        let n = self.cdf.len() - 1;
        if self.d[n] <= self.d[0] {
            return self.d[0];
        }
        let k = self.cdf.partition_point(|&c| c <= u).clamp(1, n);
        let (c0, c1) = (self.cdf[k - 1], self.cdf[k]);
        let t = if c1 > c0 { (u - c0) / (c1 - c0) } else { 0.0 };
        self.d[k - 1] + t.clamp(0.0, 1.0) * (self.d[k] - self.d[k - 1])
    }

    /// A random diameter.
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        self.diameter_at(rng.random::<f64>())
    }
}
