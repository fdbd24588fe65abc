//! The stress-strain curve: peak, secant modulus and Poisson's ratio, stage bounds and the
//! positions of states A-E, all by linear interpolation between recorded stress samples.
//!
//! Conventions (physics.md 4.3): axial stress and strain are compression positive, lateral
//! strain is positive in widening, so the 2D Poisson's ratio is `d eps_l / d eps_a`.
use super::config::AnalysisConfig;
use crate::proto::StressSample;

/// One cleaned stress sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Step as a real number so interpolated points keep their position between samples.
    pub step: f64,
    pub strain: f64,
    pub stress_mpa: f64,
    pub lateral: f64,
}

/// The cleaned curve: finite samples sorted by step.
#[derive(Debug, Clone)]
pub struct Curve {
    pub pts: Vec<Point>,
    /// Index of the maximum stress.
    pub peak: usize,
    /// Whether a later sample confirms the maximum as the peak.
    pub peak_reached: bool,
    /// Samples dropped for non-finite values.
    pub dropped: usize,
}

impl Curve {
    /// Clean `samples`; `None` when nothing finite remains.
    pub fn new(samples: &[StressSample], confirm_drop: f64) -> Option<Curve> {
        let mut pts: Vec<Point> = samples
            .iter()
            .filter(|s| s.axial_strain.is_finite() && s.axial_stress_mpa.is_finite())
            .map(|s| Point {
                step: s.step as f64,
                strain: s.axial_strain,
                stress_mpa: s.axial_stress_mpa,
                lateral: if s.lateral_strain.is_finite() {
                    s.lateral_strain
                } else {
                    0.0
                },
            })
            .collect();
        let dropped = samples.len() - pts.len();
        pts.sort_by(|a, b| a.step.total_cmp(&b.step));
        // First maximum, so a plateau's start is the peak.
        let mut peak = 0;
        for (k, p) in pts.iter().enumerate() {
            if p.stress_mpa > pts.get(peak)?.stress_mpa {
                peak = k;
            }
        }
        let pk = pts.get(peak)?.stress_mpa;
        let peak_reached = pk > 0.0
            && pts[peak..]
                .iter()
                .any(|p| p.stress_mpa <= (1.0 - confirm_drop) * pk);
        Some(Curve {
            pts,
            peak,
            peak_reached,
            dropped,
        })
    }

    /// The peak point.
    pub fn peak_point(&self) -> Point {
        self.pts[self.peak]
    }

    /// The last point.
    pub fn last(&self) -> Point {
        self.pts[self.pts.len() - 1]
    }

    /// First point on the pre-peak branch where the stress reaches `target` (interpolated).
    pub fn rising(&self, target: f64) -> Option<Point> {
        let pre = &self.pts[..=self.peak];
        let k = pre.iter().position(|p| p.stress_mpa >= target)?;
        if k == 0 {
            return Some(pre[0]);
        }
        Some(lerp_at_stress(pre[k - 1], pre[k], target))
    }

    /// First point after the peak where the stress falls to `target` (interpolated).
    pub fn falling(&self, target: f64) -> Option<Point> {
        let post = &self.pts[self.peak..];
        let k = post.iter().position(|p| p.stress_mpa <= target)?;
        if k == 0 {
            return Some(post[0]);
        }
        Some(lerp_at_stress(post[k - 1], post[k], target))
    }

    /// The curve at a (fractional) step, interpolated, clamped to the recorded range.
    pub fn at_step(&self, step: f64) -> Point {
        let k = self.pts.partition_point(|p| p.step < step);
        if k == 0 {
            return self.pts[0];
        }
        if k >= self.pts.len() {
            return self.last();
        }
        let (a, b) = (self.pts[k - 1], self.pts[k]);
        let w = if b.step > a.step {
            (step - a.step) / (b.step - a.step)
        } else {
            1.0
        };
        Point {
            step,
            strain: a.strain + w * (b.strain - a.strain),
            stress_mpa: a.stress_mpa + w * (b.stress_mpa - a.stress_mpa),
            lateral: a.lateral + w * (b.lateral - a.lateral),
        }
    }

    /// Lateral strain at a (fractional) step.
    pub fn lateral_at_step(&self, step: f64) -> f64 {
        self.at_step(step).lateral
    }

    /// Axial strain at a (fractional) step.
    pub fn strain_at_step(&self, step: f64) -> f64 {
        self.at_step(step).strain
    }
}

fn lerp_at_stress(a: Point, b: Point, target: f64) -> Point {
    let ds = b.stress_mpa - a.stress_mpa;
    let w = if ds.abs() > 0.0 {
        ((target - a.stress_mpa) / ds).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Point {
        step: a.step + w * (b.step - a.step),
        strain: a.strain + w * (b.strain - a.strain),
        stress_mpa: a.stress_mpa + w * ds,
        lateral: a.lateral + w * (b.lateral - a.lateral),
    }
}

/// Secant Young's modulus (GPa) and Poisson's ratio between two fractions of peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elastic {
    pub youngs_modulus_gpa: f64,
    pub poisson_ratio: f64,
    pub lo: Point,
    pub hi: Point,
}

/// `None` when the two levels are not both crossed or span no strain.
pub fn elastic(c: &Curve, cfg: &AnalysisConfig) -> Option<Elastic> {
    let pk = c.peak_point().stress_mpa;
    if pk <= 0.0 {
        return None;
    }
    let lo = c.rising(cfg.modulus.lower_fraction * pk)?;
    let hi = c.rising(cfg.modulus.upper_fraction * pk)?;
    let de = hi.strain - lo.strain;
    if de.abs() <= f64::EPSILON * hi.strain.abs().max(1e-12) {
        return None;
    }
    Some(Elastic {
        youngs_modulus_gpa: (hi.stress_mpa - lo.stress_mpa) / de / 1e3,
        poisson_ratio: (hi.lateral - lo.lateral) / de,
        lo,
        hi,
    })
}

/// Stage and state bound: where on the curve, or not reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Ends of stages I..V; `None` when the curve does not reach it. V ends at the last point.
    pub stage_end: [Option<Point>; 5],
    /// Whether the curve reaches the start of each stage.
    pub stage_started: [bool; 5],
    /// States A..E.
    pub states: [Option<Point>; 5],
}

/// Stage ends and states. With no confirmed peak only stages I and II can end (their levels
/// are taken against the largest recorded stress, a lower bound of the true peak), stage III
/// is open and nothing after it, nor any state, is located.
pub fn bounds(c: &Curve, cfg: &AnalysisConfig) -> Bounds {
    let pk = c.peak_point().stress_mpa;
    let s = &cfg.stages;
    let mut stage_end = [None; 5];
    let mut states = [None; 5];
    if pk > 0.0 {
        stage_end[0] = c.rising(s.stage1_end * pk);
        stage_end[1] = c.rising(s.stage2_end * pk);
    }
    if c.peak_reached {
        stage_end[2] = Some(c.peak_point());
        stage_end[3] = c.falling(s.post_peak_end * pk);
        if stage_end[3].is_some() {
            stage_end[4] = Some(c.last());
        }
        states[0] = c.rising(cfg.states.pre_peak * pk);
        states[1] = Some(c.peak_point());
        for k in 0..3 {
            states[2 + k] = c.falling(cfg.states.post_peak[k] * pk);
        }
    }
    // A stage starts when the previous one ended (I always starts).
    let mut stage_started = [true; 5];
    for k in 1..5 {
        stage_started[k] = stage_end[k - 1].is_some();
    }
    Bounds {
        stage_end,
        stage_started,
        states,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A synthetic curve: linear to 40 MPa at strain 0.002, then linear softening to 10 MPa at
    /// 0.004; lateral strain 0.2 x axial. Samples every 1e-5 strain, step = strain x 1e7.
    pub(crate) fn synthetic(n_pre: usize, n_post: usize) -> Vec<StressSample> {
        let mut v = Vec::new();
        for k in 0..=n_pre + n_post {
            let e = k as f64 * 1e-5;
            let s = if k <= n_pre {
                40.0 * e / (n_pre as f64 * 1e-5)
            } else {
                40.0 - 30.0 * (k - n_pre) as f64 / n_post as f64
            };
            v.push(StressSample {
                step: (e * 1e7).round() as u64,
                axial_strain: e,
                axial_stress_mpa: s,
                lateral_strain: 0.2 * e,
                ..Default::default()
            });
        }
        v
    }

    #[test]
    fn peak_modulus_poisson_on_linear_branch() {
        let c = Curve::new(&synthetic(200, 200), 0.02).unwrap();
        assert!(c.peak_reached);
        let p = c.peak_point();
        assert_eq!(p.stress_mpa, 40.0);
        assert!((p.strain - 0.002).abs() < 1e-12);
        let el = elastic(&c, &AnalysisConfig::default()).unwrap();
        // 40 MPa / 0.002 = 20 GPa.
        assert!((el.youngs_modulus_gpa - 20.0).abs() < 1e-9, "{el:?}");
        assert!((el.poisson_ratio - 0.2).abs() < 1e-9);
        assert!((el.lo.stress_mpa - 12.0).abs() < 1e-9);
        assert!((el.hi.stress_mpa - 20.0).abs() < 1e-9);
    }

    #[test]
    fn stage_bounds_and_states_on_synthetic_curve() {
        let c = Curve::new(&synthetic(200, 200), 0.02).unwrap();
        let b = bounds(&c, &AnalysisConfig::default());
        let end = |k: usize| b.stage_end[k].unwrap();
        assert!((end(0).strain - 0.001).abs() < 1e-12);
        assert!((end(0).stress_mpa - 20.0).abs() < 1e-9);
        assert!((end(1).strain - 0.0016).abs() < 1e-12);
        assert!((end(2).strain - 0.002).abs() < 1e-12);
        // 24 MPa on the softening line 40 - 30 (e - 0.002)/0.002 -> e = 0.002 + 0.002 * 16/30.
        assert!((end(3).strain - (0.002 + 0.002 * 16.0 / 30.0)).abs() < 1e-12);
        assert!((end(4).strain - 0.004).abs() < 1e-12);
        assert!(b.stage_started.iter().all(|s| *s));
        let st = |k: usize| b.states[k].unwrap();
        assert!((st(0).strain - 0.0018).abs() < 1e-12);
        assert!((st(1).strain - 0.002).abs() < 1e-12);
        assert!((st(2).stress_mpa - 36.0).abs() < 1e-9);
        assert!((st(4).stress_mpa - 20.0).abs() < 1e-9);
        assert!(st(2).strain < st(3).strain && st(3).strain < st(4).strain);
        // Interpolated step follows the strain (step = strain x 1e7), and back.
        assert!((st(0).step - 18000.0).abs() < 1e-6);
        assert!((c.strain_at_step(18050.0) - 0.001805).abs() < 1e-12);
        assert!((c.lateral_at_step(-5.0)).abs() < 1e-15);
        assert!((c.at_step(1e9).stress_mpa - 10.0).abs() < 1e-9);
    }

    #[test]
    fn curve_cut_before_peak_is_not_a_peak() {
        // Rising only, up to 40 MPa: maximum at the last sample, no confirming drop.
        let c = Curve::new(&synthetic(200, 0), 0.02).unwrap();
        assert!(!c.peak_reached);
        let b = bounds(&c, &AnalysisConfig::default());
        assert!(b.stage_end[0].is_some() && b.stage_end[1].is_some());
        assert!(b.stage_end[2].is_none() && b.stage_end[3].is_none());
        assert!(b.stage_started[2] && !b.stage_started[3] && !b.stage_started[4]);
        assert!(b.states.iter().all(|s| s.is_none()));
    }

    #[test]
    fn non_finite_and_unsorted_samples_are_handled() {
        let mut s = synthetic(10, 10);
        s.reverse();
        s[3].axial_stress_mpa = f64::NAN;
        let c = Curve::new(&s, 0.02).unwrap();
        assert_eq!(c.dropped, 1);
        assert!(c.pts.windows(2).all(|w| w[0].step <= w[1].step));
        assert!(Curve::new(&[], 0.02).is_none());
    }
}
