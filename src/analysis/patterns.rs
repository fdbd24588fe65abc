//! Displacement patterns around cracks (paper 4.2, physics.md 9.3).
//!
//! For a crack site (centre x_k, line tangent t, normal n) the particles within a window of
//! length L along t and up to w on each side form side A (`(x - x_k).n < 0`) and side B.
//! From their window displacements we take:
//!
//! * the mean vectors u_A, u_B (the paper's arrows) and the divergence angle
//!   `theta = acos(u_A.u_B / |u_A||u_B|)`, raw and after subtracting the homogeneous (affine)
//!   field `u_aff(x) = u_mean + diag(eps_l, -eps_a) (x - x_mean)` built from the recorded lateral
//!   and axial strains;
//! * the crack-line jump: each side's displacement is fitted by an affine field
//!   `u = a + G (x - x_side)` and both fits are evaluated at x_k; `jump = u_B(x_k) - u_A(x_k)`,
//!   with opening `delta_n = jump.n`, sliding `delta_s = jump.t` and mode angle
//!   `psi = atan2(|delta_s|, delta_n)`. The jump is blind to rigid translation, rigid rotation
//!   and any homogeneous strain, so it says whether the crack itself moves.
//!
//! Classification: no jump (below `min_jump`) means no crack kinematics (unclassified), then
//! theta < t0 tensile compliant (only if opening), < t1 tensile opposite, < t2 mixed
//! tensile-shear, else opposite vectors split by psi into shear opposite (sliding) and opposed
//! opening (counted as tensile opposite).
use super::config::PatternConfig;
use super::grid::Grid;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The four displacement patterns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    TensileCompliant,
    TensileOpposite,
    MixedTensileShear,
    ShearOpposite,
}

impl Pattern {
    pub const ALL: [Pattern; 4] = [
        Pattern::TensileCompliant,
        Pattern::TensileOpposite,
        Pattern::MixedTensileShear,
        Pattern::ShearOpposite,
    ];
    /// Human name.
    pub fn name(self) -> &'static str {
        match self {
            Pattern::TensileCompliant => "tensile compliant",
            Pattern::TensileOpposite => "tensile opposite",
            Pattern::MixedTensileShear => "mixed tensile-shear",
            Pattern::ShearOpposite => "shear opposite",
        }
    }
}

/// Counts per pattern.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatternCounts {
    pub tensile_compliant: u64,
    pub tensile_opposite: u64,
    pub mixed_tensile_shear: u64,
    pub shear_opposite: u64,
    /// Too few particles on a side, no crack-line jump, or parallel vectors without a
    /// mostly-opening jump.
    pub unclassified: u64,
    /// Of `unclassified`: a side had too few particles.
    pub too_few_particles: u64,
    /// Of `unclassified`: the crack-line jump is below `min_jump` (rigid or homogeneous motion).
    pub no_relative_motion: u64,
    /// Of `tensile_opposite`: opposite vectors whose jump is mostly opening.
    pub opposed_opening: u64,
}

impl PatternCounts {
    /// Count one site (`None` = too few particles); `affine` picks the corrected pattern.
    pub fn add(&mut self, m: Option<&Measurement>, affine: bool) {
        let Some(m) = m else {
            self.unclassified += 1;
            self.too_few_particles += 1;
            return;
        };
        let p = if affine { m.pattern_affine } else { m.pattern };
        match p {
            Some(Pattern::TensileCompliant) => self.tensile_compliant += 1,
            Some(Pattern::TensileOpposite) => self.tensile_opposite += 1,
            Some(Pattern::MixedTensileShear) => self.mixed_tensile_shear += 1,
            Some(Pattern::ShearOpposite) => self.shear_opposite += 1,
            None => {
                self.unclassified += 1;
                if !m.moving {
                    self.no_relative_motion += 1;
                }
            }
        }
        let opp = if affine {
            m.opposed_opening_affine
        } else {
            m.opposed_opening
        };
        if opp && p == Some(Pattern::TensileOpposite) {
            self.opposed_opening += 1;
        }
    }
    pub fn get(&self, p: Pattern) -> u64 {
        match p {
            Pattern::TensileCompliant => self.tensile_compliant,
            Pattern::TensileOpposite => self.tensile_opposite,
            Pattern::MixedTensileShear => self.mixed_tensile_shear,
            Pattern::ShearOpposite => self.shear_opposite,
        }
    }
    pub fn classified(&self) -> u64 {
        Pattern::ALL.iter().map(|p| self.get(*p)).sum()
    }
}

/// The homogeneous displacement field over the window, evaluated at reference positions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Affine {
    pub mean_u: [f64; 2],
    pub mean_x: [f64; 2],
    /// Lateral strain increment (widening positive) -> du_x/dx.
    pub exx: f64,
    /// Axial strain increment (shortening positive) -> du_y/dy = -eps_a.
    pub eps_a: f64,
}

impl Affine {
    fn at(&self, x: f64, y: f64) -> [f64; 2] {
        [
            self.mean_u[0] + self.exx * (x - self.mean_x[0]),
            self.mean_u[1] - self.eps_a * (y - self.mean_x[1]),
        ]
    }
}

/// Particle reference positions and window displacements at one state, with a grid for
/// queries. All geometry (sides, fits, crack centres) is in the reference (initial)
/// configuration: which side of a crack a particle belongs to is a material property, and the
/// jump is then the displacement discontinuity at a material point of the crack line.
pub struct Field<'a> {
    pub xref: &'a [f64],
    pub yref: &'a [f64],
    /// Displacement over the window.
    pub ux: Vec<f64>,
    pub uy: Vec<f64>,
    pub affine: Affine,
    grid: Grid,
}

impl<'a> Field<'a> {
    /// Build from reference positions, the state's total displacement and the window's start
    /// displacement (`None` = start of loading). Extra entries of longer slices are ignored
    /// (the caller validates lengths); `eps` = (lateral, axial) strain increments over the window.
    pub fn new(
        xref: &'a [f64],
        yref: &'a [f64],
        state_u: (&[f32], &[f32]),
        start_u: Option<(&[f32], &[f32])>,
        eps: (f64, f64),
        cell: f64,
    ) -> Field<'a> {
        let n = xref
            .len()
            .min(yref.len())
            .min(state_u.0.len())
            .min(state_u.1.len());
        let n = start_u.map_or(n, |(a, b)| n.min(a.len()).min(b.len()));
        let (xref, yref) = (&xref[..n], &yref[..n]);
        let mut ux = Vec::with_capacity(n);
        let mut uy = Vec::with_capacity(n);
        let (mut su, mut sx, mut cnt) = ([0.0f64; 2], [0.0f64; 2], 0u64);
        for i in 0..n {
            let (sx_i, sy_i) = (state_u.0[i] as f64, state_u.1[i] as f64);
            let (dx, dy) = match start_u {
                Some((a, b)) => (sx_i - a[i] as f64, sy_i - b[i] as f64),
                None => (sx_i, sy_i),
            };
            ux.push(dx);
            uy.push(dy);
            if dx.is_finite() && dy.is_finite() && xref[i].is_finite() && yref[i].is_finite() {
                su[0] += dx;
                su[1] += dy;
                sx[0] += xref[i];
                sx[1] += yref[i];
                cnt += 1;
            }
        }
        let c = cnt.max(1) as f64;
        let affine = Affine {
            mean_u: [su[0] / c, su[1] / c],
            mean_x: [sx[0] / c, sx[1] / c],
            exx: eps.0,
            eps_a: eps.1,
        };
        let grid = Grid::new(xref, yref, cell);
        Field {
            xref,
            yref,
            ux,
            uy,
            affine,
            grid,
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.ux.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.ux.is_empty()
    }
}

/// Where to measure: crack-line centre (reference configuration) and tangent angle (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    pub centre: [f64; 2],
    pub tangent: f64,
}

/// Window geometry and classification settings, in metres and degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub half_length: f64,
    pub side_width: f64,
    pub thresholds_deg: [f64; 3],
    pub split_deg: f64,
    pub min_side: u32,
    pub min_jump: f64,
}

impl Params {
    /// From the config and the mean particle diameter `d` (m).
    pub fn new(p: &PatternConfig, d: f64) -> Params {
        Params {
            half_length: 0.5 * p.segment_length_diameters * d,
            side_width: p.radius_diameters * d,
            thresholds_deg: p.angle_thresholds_deg,
            split_deg: p.opening_sliding_split_deg,
            min_side: p.min_side_particles,
            min_jump: p.min_jump_diameters * d,
        }
    }
}

/// One measured site.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    pub centre: [f64; 2],
    /// Crack-line direction from +x (deg, 0..180).
    pub tangent_deg: f64,
    pub particles_a: u32,
    pub particles_b: u32,
    /// Mean reference positions of the two sides (m).
    pub centroid_a: [f64; 2],
    pub centroid_b: [f64; 2],
    /// Mean window displacements of the two sides (m), raw.
    pub mean_a: [f64; 2],
    pub mean_b: [f64; 2],
    /// Divergence angle of the raw mean vectors (deg); `None` if a vector is zero.
    pub theta_deg: Option<f64>,
    /// Divergence angle after subtracting the affine field (deg).
    pub theta_affine_deg: Option<f64>,
    /// Crack-line jump: opening (> 0 opens) and sliding (m).
    pub opening: f64,
    pub sliding: f64,
    /// psi = atan2(|sliding|, opening) (deg): 0 pure opening, 90 pure sliding.
    pub mode_angle_deg: f64,
    /// The jump reaches `min_jump` (otherwise both patterns are `None`).
    pub moving: bool,
    pub pattern: Option<Pattern>,
    pub pattern_affine: Option<Pattern>,
    /// Opposite vectors with mostly opening (reported as tensile opposite), raw and affine.
    pub opposed_opening: bool,
    pub opposed_opening_affine: bool,
}

#[derive(Default, Clone, Copy)]
struct Side {
    n: u32,
    sr: [f64; 2],
    su: [f64; 2],
    sua: [f64; 2],
    // Second moments for the affine fit: sum r r^T (xx, xy, yy) and sum u r^T (row-major).
    rr: [f64; 3],
    ur: [f64; 4],
}

impl Side {
    fn add(&mut self, r: [f64; 2], u: [f64; 2], ua: [f64; 2]) {
        self.n += 1;
        for k in 0..2 {
            self.sr[k] += r[k];
            self.su[k] += u[k];
            self.sua[k] += ua[k];
        }
        self.rr[0] += r[0] * r[0];
        self.rr[1] += r[0] * r[1];
        self.rr[2] += r[1] * r[1];
        self.ur[0] += u[0] * r[0];
        self.ur[1] += u[0] * r[1];
        self.ur[2] += u[1] * r[0];
        self.ur[3] += u[1] * r[1];
    }
    fn mean(&self, s: [f64; 2]) -> [f64; 2] {
        let n = self.n.max(1) as f64;
        [s[0] / n, s[1] / n]
    }
    /// Affine fit evaluated at r = 0 (the crack centre); falls back to the mean when the
    /// positions are (nearly) collinear.
    fn at_centre(&self) -> [f64; 2] {
        let n = self.n as f64;
        let rm = self.mean(self.sr);
        let um = self.mean(self.su);
        if self.n < 3 {
            return um;
        }
        let cxx = self.rr[0] - n * rm[0] * rm[0];
        let cxy = self.rr[1] - n * rm[0] * rm[1];
        let cyy = self.rr[2] - n * rm[1] * rm[1];
        let det = cxx * cyy - cxy * cxy;
        let tr = cxx + cyy;
        if det.is_nan() || det <= 1e-6 * tr * tr {
            return um;
        }
        // S = sum (u - um)(r - rm)^T; G = S C^-1.
        let s = [
            self.ur[0] - n * um[0] * rm[0],
            self.ur[1] - n * um[0] * rm[1],
            self.ur[2] - n * um[1] * rm[0],
            self.ur[3] - n * um[1] * rm[1],
        ];
        let inv = [cyy / det, -cxy / det, -cxy / det, cxx / det];
        let g = [
            s[0] * inv[0] + s[1] * inv[2],
            s[0] * inv[1] + s[1] * inv[3],
            s[2] * inv[0] + s[3] * inv[2],
            s[2] * inv[1] + s[3] * inv[3],
        ];
        // u(0) = um + G (0 - rm).
        [
            um[0] - g[0] * rm[0] - g[1] * rm[1],
            um[1] - g[2] * rm[0] - g[3] * rm[1],
        ]
    }
}

fn angle_deg(a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    let na = a[0].hypot(a[1]);
    let nb = b[0].hypot(b[1]);
    if !(na > 0.0 && nb > 0.0 && na.is_finite() && nb.is_finite()) {
        return None;
    }
    let c = ((a[0] * b[0] + a[1] * b[1]) / (na * nb)).clamp(-1.0, 1.0);
    Some(c.acos().to_degrees())
}

/// Classify from the divergence angle and the crack-line jump.
pub fn classify(
    theta: Option<f64>,
    opening: f64,
    mode_angle_deg: f64,
    p: &Params,
) -> (Option<Pattern>, bool) {
    let Some(theta) = theta else {
        return (None, false);
    };
    let t = p.thresholds_deg;
    if theta < t[0] {
        // Parallel vectors are a tensile pattern only when the sides separate.
        if opening > 0.0 && mode_angle_deg < p.split_deg {
            (Some(Pattern::TensileCompliant), false)
        } else {
            (None, false)
        }
    } else if theta < t[1] {
        (Some(Pattern::TensileOpposite), false)
    } else if theta < t[2] {
        (Some(Pattern::MixedTensileShear), false)
    } else if mode_angle_deg >= p.split_deg {
        (Some(Pattern::ShearOpposite), false)
    } else {
        (Some(Pattern::TensileOpposite), true)
    }
}

/// Measure one site; `None` when a side has too few particles.
pub fn measure(f: &Field, site: Site, p: &Params) -> Option<Measurement> {
    let [cx, cy] = site.centre;
    if !(cx.is_finite() && cy.is_finite() && site.tangent.is_finite()) {
        return None;
    }
    let t = [site.tangent.cos(), site.tangent.sin()];
    let nrm = [-t[1], t[0]];
    let reach = p.half_length.hypot(p.side_width);
    let mut sides = [Side::default(); 2];
    f.grid
        .for_each_in_box(cx - reach, cy - reach, cx + reach, cy + reach, |i| {
            let r = [f.xref[i] - cx, f.yref[i] - cy];
            let a = r[0] * t[0] + r[1] * t[1];
            let b = r[0] * nrm[0] + r[1] * nrm[1];
            if a.abs() > p.half_length || b == 0.0 || b.abs() > p.side_width {
                return;
            }
            let u = [f.ux[i], f.uy[i]];
            if !(u[0].is_finite() && u[1].is_finite()) {
                return;
            }
            let aff = f.affine.at(f.xref[i], f.yref[i]);
            let side = usize::from(b > 0.0);
            sides[side].add(r, u, [u[0] - aff[0], u[1] - aff[1]]);
        });
    let [sa, sb] = sides;
    if sa.n < p.min_side || sb.n < p.min_side {
        return None;
    }
    let (ma, mb) = (sa.mean(sa.su), sb.mean(sb.su));
    let (ja, jb) = (sa.at_centre(), sb.at_centre());
    let jump = [jb[0] - ja[0], jb[1] - ja[1]];
    let opening = jump[0] * nrm[0] + jump[1] * nrm[1];
    let sliding = jump[0] * t[0] + jump[1] * t[1];
    let mode_angle_deg = sliding.abs().atan2(opening).to_degrees();
    let theta = angle_deg(ma, mb);
    let theta_aff = angle_deg(sa.mean(sa.sua), sb.mean(sb.sua));
    let moving = jump[0].hypot(jump[1]) >= p.min_jump;
    let (pattern, opp) = if moving {
        classify(theta, opening, mode_angle_deg, p)
    } else {
        (None, false)
    };
    let (pattern_affine, opp_aff) = if moving {
        classify(theta_aff, opening, mode_angle_deg, p)
    } else {
        (None, false)
    };
    let ca = sa.mean(sa.sr);
    let cb = sb.mean(sb.sr);
    Some(Measurement {
        centre: site.centre,
        tangent_deg: site.tangent.to_degrees().rem_euclid(180.0),
        particles_a: sa.n,
        particles_b: sb.n,
        centroid_a: [cx + ca[0], cy + ca[1]],
        centroid_b: [cx + cb[0], cy + cb[1]],
        mean_a: ma,
        mean_b: mb,
        theta_deg: theta,
        theta_affine_deg: theta_aff,
        opening,
        sliding,
        mode_angle_deg,
        pattern,
        pattern_affine,
        moving,
        opposed_opening: opp,
        opposed_opening_affine: opp_aff,
    })
}

/// Measure many sites in parallel (order preserved).
pub fn measure_all(f: &Field, sites: &[Site], p: &Params) -> Vec<Option<Measurement>> {
    sites.par_iter().map(|s| measure(f, *s, p)).collect()
}

/// Counts and mean angles over a set of measurements (`None` = too few particles).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PatternSummary {
    pub sites: u64,
    pub patterns: PatternCounts,
    pub patterns_affine: PatternCounts,
    /// Mean raw divergence angle over classified sites (deg).
    pub mean_angle_deg: Option<f64>,
    /// Mean affine-corrected angle over sites classified after correction (deg).
    pub mean_angle_affine_deg: Option<f64>,
    /// Mean mode angle psi over classified sites (deg).
    pub mean_mode_angle_deg: Option<f64>,
}

pub fn summarize(ms: &[Option<Measurement>]) -> PatternSummary {
    let mut s = PatternSummary {
        sites: ms.len() as u64,
        ..Default::default()
    };
    let (mut a, mut na, mut b, mut nb, mut psi) = (0.0, 0u64, 0.0, 0u64, 0.0);
    for m in ms {
        match m {
            None => {
                s.patterns.add(None, false);
                s.patterns_affine.add(None, true);
            }
            Some(m) => {
                s.patterns.add(Some(m), false);
                s.patterns_affine.add(Some(m), true);
                if let (Some(_), Some(t)) = (m.pattern, m.theta_deg) {
                    a += t;
                    psi += m.mode_angle_deg;
                    na += 1;
                }
                if let (Some(_), Some(t)) = (m.pattern_affine, m.theta_affine_deg) {
                    b += t;
                    nb += 1;
                }
            }
        }
    }
    if na > 0 {
        s.mean_angle_deg = Some(a / na as f64);
        s.mean_mode_angle_deg = Some(psi / na as f64);
    }
    if nb > 0 {
        s.mean_angle_affine_deg = Some(b / nb as f64);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const D: f64 = 1.0;

    type Lattice = (Vec<f64>, Vec<f64>, Vec<f32>, Vec<f32>, (f64, f64));

    /// A square lattice of unit spacing over [-20, 20]^2 and a displacement rule.
    fn field(u: impl Fn(f64, f64) -> [f64; 2], eps: (f64, f64)) -> Lattice {
        let (mut xs, mut ys, mut ux, mut uy) = (vec![], vec![], vec![], vec![]);
        for j in -20..=20 {
            for i in -20..=20 {
                // Offset by a quarter so no particle lies exactly on a crack line.
                let (x, y) = (i as f64 + 0.25, j as f64 + 0.25);
                let d = u(x, y);
                xs.push(x);
                ys.push(y);
                ux.push(d[0] as f32);
                uy.push(d[1] as f32);
            }
        }
        (xs, ys, ux, uy, eps)
    }

    fn params() -> Params {
        Params::new(&PatternConfig::default(), D)
    }

    /// Measure a crack through the origin with tangent angle `phi`.
    fn run(u: impl Fn(f64, f64) -> [f64; 2], phi: f64, eps: (f64, f64)) -> Measurement {
        let (xs, ys, ux, uy, eps) = field(u, eps);
        let f = Field::new(&xs, &ys, (&ux, &uy), None, eps, 2.0);
        measure(
            &f,
            Site {
                centre: [0.0, 0.0],
                tangent: phi,
            },
            &params(),
        )
        .unwrap()
    }

    fn frame(phi: f64) -> ([f64; 2], [f64; 2]) {
        let t = [phi.cos(), phi.sin()];
        (t, [-t[1], t[0]])
    }

    /// Side B is where (x . n) > 0.
    fn piecewise(phi: f64, ua: [f64; 2], ub: [f64; 2]) -> impl Fn(f64, f64) -> [f64; 2] {
        let (_, n) = frame(phi);
        move |x, y| if x * n[0] + y * n[1] > 0.0 { ub } else { ua }
    }

    #[test]
    fn pure_symmetric_opening_is_opposed_opening() {
        let phi = 0.3;
        let (_, n) = frame(phi);
        let d = 1e-3;
        let m = run(
            piecewise(phi, [-d * n[0], -d * n[1]], [d * n[0], d * n[1]]),
            phi,
            (0.0, 0.0),
        );
        assert!((m.theta_deg.unwrap() - 180.0).abs() < 1e-3, "{m:?}");
        assert!((m.opening - 2.0 * d).abs() < 1e-6 * d.max(1.0), "{m:?}");
        assert!(m.sliding.abs() < 1e-6);
        assert!(m.mode_angle_deg.abs() < 0.1);
        assert_eq!(m.pattern, Some(Pattern::TensileOpposite));
        assert!(m.opposed_opening);
    }

    #[test]
    fn opening_under_common_translation_is_tensile_compliant() {
        let phi = 1.2;
        let (_, n) = frame(phi);
        let (d, big) = (1e-3, [0.02, -0.01]);
        let m = run(
            piecewise(phi, big, [big[0] + d * n[0], big[1] + d * n[1]]),
            phi,
            (0.0, 0.0),
        );
        assert!(m.theta_deg.unwrap() < 20.0);
        assert!((m.opening - d).abs() < 1e-6, "{m:?}");
        assert_eq!(m.pattern, Some(Pattern::TensileCompliant));
    }

    #[test]
    fn sliding_under_common_translation_is_not_tensile() {
        let phi = 0.5;
        let (t, _) = frame(phi);
        let (d, big) = (1e-3, [0.03, 0.01]);
        let m = run(
            piecewise(phi, big, [big[0] + d * t[0], big[1] + d * t[1]]),
            phi,
            (0.0, 0.0),
        );
        assert!(m.theta_deg.unwrap() < 20.0);
        assert!((m.mode_angle_deg - 90.0).abs() < 0.1, "{m:?}");
        assert!(m.moving);
        assert_eq!(m.pattern, None);
    }

    #[test]
    fn pure_sliding_is_shear_opposite() {
        let phi = -0.7;
        let (t, _) = frame(phi);
        let d = 1e-3;
        let m = run(
            piecewise(phi, [-d * t[0], -d * t[1]], [d * t[0], d * t[1]]),
            phi,
            (0.0, 0.0),
        );
        assert!((m.theta_deg.unwrap() - 180.0).abs() < 1e-3);
        assert!((m.sliding - 2.0 * d).abs() < 1e-6, "{m:?}");
        assert!(m.opening.abs() < 1e-6);
        assert!((m.mode_angle_deg - 90.0).abs() < 0.1);
        assert_eq!(m.pattern, Some(Pattern::ShearOpposite));
        assert!(!m.opposed_opening);
    }

    #[test]
    fn right_angle_vectors_are_mixed() {
        let phi = 0.0;
        let (t, n) = frame(phi);
        let d = 1e-3;
        let m = run(
            piecewise(phi, [d * t[0], d * t[1]], [d * n[0], d * n[1]]),
            phi,
            (0.0, 0.0),
        );
        assert!((m.theta_deg.unwrap() - 90.0).abs() < 1e-3);
        assert!((m.mode_angle_deg - 45.0).abs() < 0.1);
        assert_eq!(m.pattern, Some(Pattern::MixedTensileShear));
    }

    #[test]
    fn rigid_translation_has_no_crack_motion() {
        let m = run(|_, _| [3e-3, -1e-3], 0.4, (0.0, 0.0));
        assert!(m.theta_deg.unwrap().abs() < 1e-3);
        assert!(m.opening.abs() < 1e-7 && m.sliding.abs() < 1e-7);
        assert_eq!(m.pattern, None);
        assert_eq!(m.pattern_affine, None);
    }

    #[test]
    fn rigid_rotation_looks_opposite_but_has_no_jump() {
        let w = 1e-4;
        // u = w z x (x, y)
        let m = run(|x, y| [-w * y, w * x], 0.9, (0.0, 0.0));
        // The side means point in (nearly) opposite directions (the frame pitfall of
        // physics.md 9.3); not exactly, as the lattice is not symmetric about the site...
        assert!(m.theta_deg.unwrap() > 150.0, "{m:?}");
        // ...but the affine fits agree at the crack line.
        assert!(m.opening.hypot(m.sliding) < 1e-8, "{m:?}");
        assert_eq!(m.pattern, None);
    }

    #[test]
    fn affine_correction_removes_homogeneous_compression() {
        // Uniaxial compression eps_a = 1e-3 with lateral widening 2e-4, plus sliding on a
        // vertical crack. Raw side means are dominated by the homogeneous field.
        let (ea, el) = (1e-3, 2e-4);
        let phi = std::f64::consts::FRAC_PI_2;
        let (t, _) = frame(phi);
        let d = 2e-4;
        let slide = piecewise(phi, [-d * t[0], -d * t[1]], [d * t[0], d * t[1]]);
        let m = run(
            move |x, y| {
                let s = slide(x, y);
                [el * x + s[0], -ea * y + s[1]]
            },
            phi,
            (el, ea),
        );
        assert!((m.sliding.abs() - 2.0 * d).abs() < 1e-7, "{m:?}");
        assert!((m.theta_affine_deg.unwrap() - 180.0).abs() < 1.0, "{m:?}");
        assert_eq!(m.pattern_affine, Some(Pattern::ShearOpposite));
    }

    #[test]
    fn too_few_particles_is_none_and_summary_counts() {
        let (xs, ys, ux, uy, eps) = field(|_, _| [0.0, 0.0], (0.0, 0.0));
        let f = Field::new(&xs, &ys, (&ux, &uy), None, eps, 2.0);
        let far = Site {
            centre: [500.0, 0.0],
            tangent: 0.0,
        };
        assert!(measure(&f, far, &params()).is_none());
        let phi = 0.3;
        let (t, _) = frame(phi);
        let m = run(
            piecewise(
                phi,
                [-1e-3 * t[0], -1e-3 * t[1]],
                [1e-3 * t[0], 1e-3 * t[1]],
            ),
            phi,
            (0.0, 0.0),
        );
        let still = run(|_, _| [1e-3, 0.0], 0.3, (0.0, 0.0));
        let s = summarize(&[None, Some(m), Some(m), Some(still)]);
        assert_eq!(s.sites, 4);
        assert_eq!(s.patterns.shear_opposite, 2);
        assert_eq!(s.patterns.unclassified, 2);
        assert_eq!(s.patterns.too_few_particles, 1);
        assert_eq!(s.patterns.no_relative_motion, 1);
        assert_eq!(s.patterns_affine.no_relative_motion, 1);
        assert!((s.mean_angle_deg.unwrap() - 180.0).abs() < 1e-3);
    }
}
