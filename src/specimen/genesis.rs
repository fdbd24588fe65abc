//! PFC-style specimen genesis (physics reference 2.2, P&C 2004 steps 1-3), the
//! `packing.method = "relaxed"` alternative to the constructive packing.
//!
//! A random assembly (radii drawn uniform in [r_min, r_max], centres uniform in the box,
//! overlaps allowed, as PFC's `ball distribute`) is cycled in a box of four rigid
//! frictionless walls with frictionless linear contacts (`k_n = 2 E* t r_min / (R1 + R2)`,
//! walls `2 E* t`, the same law as the engine's linear part, so the contact forces it leaves
//! are the ones the engine computes from the same overlaps). Every radius is scaled by one
//! factor (PFC's radius expansion) under a servo: the assembly grows as a gas until it
//! carries load, then every cycle the scale moves in proportion to the gap between the mean
//! wall stress and the installed isotropic stress (`servo`), while FIRE (`Fire`) damps the
//! motion, until that stress is the installed one within the tolerance with the mean
//! unbalanced-force ratio below the set one and no floater left: near sigma_0 each disk with
//! fewer than 3 contacts (walls counted) grows on its own until it has 3 (P&C 2004).
//! The solid fraction is what results. A contact's E* is the aggregate's when both particles
//! lie in one aggregate polygon (phases as `phases::assign_phases` gives them, refreshed at
//! every neighbour rebuild), else the mortar's; the ITZ layers' 0.80-0.98 scaling of E* is
//! left to the settling before the test. Sequential and seeded: bit-identical for a seed.

use super::Aggregate;
use super::packing::{Disks, Grid};
use super::phases::assign_phases;
use crate::contact::linear;
use crate::error::{Error, Result};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Solid fraction the particle count is chosen for (sum pi r^2 / A at the drawn radii). The
/// frictionless relaxation jams near 0.83 and about a tenth of the disks are floaters, so
/// with this count the radius scale it ends at stays within a few per cent of 1
/// (`GenesisReport::radius_scale`; 1.036 with 0.85 on `pipelines/tiny.toml`).
const PHI_NOMINAL: f64 = 0.90;
/// Solid fraction of the initial random placement (radii scaled down to it), well below
/// random sequential addition's jamming limit (0.547 in 2D).
const PHI_START: f64 = 0.4;
/// Random positions tried per disk of the initial placement.
const PLACE_TRIES: usize = 10_000;
/// Time step over sqrt(m_min / E*_mortar) (masses scale with E*): a single spring's
/// critical step is 2 sqrt(m/k), and a particle has up to about six.
const DT_FACTOR: f64 = 0.3;
/// Velocity cap: at most this fraction of r_min per cycle (the random start's deep
/// overlaps would otherwise throw disks across the box).
const MAX_STEP: f64 = 0.005;
/// FIRE: initial mixing, steps of P > 0 before the step grows, largest step over the
/// stable one.
const FIRE_ALPHA: f64 = 0.1;
const FIRE_N_MIN: u32 = 5;
const FIRE_DT_MAX: f64 = 1.5;
/// Radius growth per cycle while the assembly is a gas (below a tenth of sigma_0): about
/// 2,000 cycles from the random start to jamming.
const GROWTH_RATE: f64 = 2e-4;
/// Servo gain: the scale's relative change per cycle over (sigma_0 - sigma) / E*. Radius
/// expansion loads every contact at once (no wave has to cross the box), and the affine
/// stress of a disk packing rises by about 2 E* per unit of scale, so 0.1 takes about a
/// fifth of the error out per cycle, far from the 1 that would overshoot.
const SERVO_GAIN: f64 = 0.1;
/// At most this relative change of the scale per cycle under the servo (an overshoot at
/// jamming is taken back at about 2 E* times this per cycle).
const SERVO_CAP: f64 = 2e-5;
/// Verlet skin of the genesis pair list, over r_min.
const SKIN: f64 = 0.2;
/// Floaters are eliminated by enlargement (P&C 2004; removing them instead unloads their
/// neighbours and can cascade): each time the assembly is in equilibrium at sigma_0, every
/// disk with fewer than `MIN_CONTACTS` neighbours within the bonding gap (the bonds it will
/// get; walls touched counted) grows by this factor on its own, and the cycling goes on to
/// the next equilibrium.
const FLOATER_STEP: f64 = 0.01;
/// A floater grows to at most this factor of its drawn radius; one that has no 3 neighbours
/// even so sits in a void and is removed at the end (it carries almost no force).
const FLOATER_MAX_GROWTH: f64 = 1.2;
/// A floater has fewer neighbours than this (P&C 2004's n_f); a settled assembly has at
/// least this mean coordination.
const MIN_CONTACTS: u32 = 3;

/// What the genesis needs (SI units).
#[derive(Debug, Clone, Copy)]
pub struct GenesisSpec<'a> {
    pub width: f64,
    pub height: f64,
    pub r_min: f64,
    pub r_max: f64,
    /// Installed isotropic stress sigma_0 (Pa).
    pub installed_stress: f64,
    /// Relative tolerance on sigma_0.
    pub stress_tolerance: f64,
    /// Equilibrium: mean unbalanced-force ratio below this.
    pub unbalanced_ratio: f64,
    pub max_cycles: u64,
    /// Coulomb friction of the disk-disk contacts while cycling (0: frictionless, PFC's
    /// densifying choice) and the linear parts' k_n / k_s.
    pub friction: f64,
    pub stiffness_ratio: f64,
    /// Bonding gap (m): a floater is a disk with fewer than 3 neighbours within it.
    pub bond_gap: f64,
    /// Linear-part moduli E* of the mortar and of the aggregate (Pa).
    pub modulus_mortar: f64,
    pub modulus_aggregate: f64,
    pub aggregates: &'a [Aggregate],
}

/// How the genesis ended (`specimen.json`, `genesis`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GenesisReport {
    pub cycles: u64,
    /// Installed and reached mean wall stress (Pa).
    pub installed_stress_pa: f64,
    pub isotropic_stress_pa: f64,
    /// Wall stresses along x and y (Pa).
    pub stress_xx_pa: f64,
    pub stress_yy_pa: f64,
    pub unbalanced_ratio: f64,
    /// Final radii over the drawn ones (one factor for all).
    pub radius_scale: f64,
    pub particles_placed: usize,
    /// Disks enlarged to at least 3 contacts, and the largest enlargement (final radius
    /// over the drawn one times `radius_scale`).
    pub floaters_enlarged: usize,
    pub max_enlargement: f64,
    /// Floaters still without 3 contacts at `FLOATER_MAX_GROWTH`, removed at the end.
    pub floaters_removed: usize,
    /// Mean contacts per particle at the end, walls counted.
    pub coordination: f64,
}

/// Random sequential placement of `n` disks at `s` times their drawn radii, without
/// overlap (PFC's `ball generate`): the cycling starts at rest, with no force, so nothing is
/// thrown about. Returns the drawn radii and the centres.
#[allow(clippy::type_complexity)]
fn place(
    spec: &GenesisSpec,
    n: usize,
    s: f64,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let (w, h) = (spec.width, spec.height);
    let mut grid = Grid::new(0.0, 0.0, w, h, 2.0 * s * spec.r_max)?;
    let (mut r0, mut x, mut y) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for k in 0..n {
        let r = if spec.r_max > spec.r_min {
            rng.random_range(spec.r_min..=spec.r_max)
        } else {
            spec.r_min
        };
        let m = s * r;
        let mut placed = false;
        for _ in 0..PLACE_TRIES {
            let (cx, cy) = (rng.random_range(m..=w - m), rng.random_range(m..=h - m));
            let mut free = true;
            grid.for_near(cx, cy, |j| {
                let j = j as usize;
                let reach = m + s * r0[j];
                if (x[j] - cx) * (x[j] - cx) + (y[j] - cy) * (y[j] - cy) < reach * reach {
                    free = false;
                }
            });
            if free {
                grid.insert(k as u32, cx, cy);
                x.push(cx);
                y.push(cy);
                r0.push(r);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(Error::Specimen(format!(
                "relaxed genesis: no room for disk {k} of {n} after {PLACE_TRIES} tries"
            )));
        }
    }
    Ok((r0, x, y))
}

/// The relaxing assembly: unscaled radii `r0`, radius scale `s`.
struct Relax {
    x: Vec<f64>,
    y: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    r0: Vec<f64>,
    inv_m: Vec<f64>,
    s: f64,
    /// Spin, torque and inverse moment of inertia (disks: I = m r^2 / 2); used with
    /// friction only.
    omega: Vec<f64>,
    torque: Vec<f64>,
    inv_i: Vec<f64>,
    /// Time step of the last cycle (the shear increment is the relative motion over it).
    dt_last: f64,
    /// Pair list (i < j) with each pair's E*, its shear force, and where it was built.
    pairs: Vec<(u32, u32, f64)>,
    shear: Vec<f64>,
    x_build: Vec<f64>,
    y_build: Vec<f64>,
    /// Per particle: E* of its wall contacts; aggregate id (-1 mortar).
    e_wall: Vec<f64>,
    agg: Vec<i32>,
    contacts: Vec<u32>,
    /// Per disk: neighbours within the bonding gap (walls touched counted).
    partners: Vec<u32>,
    /// Per disk: the drawn radius (`r0` grows for floaters), and the radius at the last
    /// rebuild.
    r_drawn: Vec<f64>,
    r_build: Vec<f64>,
}

/// One cycle's measurements.
#[derive(Debug, Clone, Copy, Default)]
struct Measure {
    /// Wall stresses (Pa).
    sxx: f64,
    syy: f64,
    ratio: f64,
    coordination: f64,
}

impl Measure {
    fn iso(&self) -> f64 {
        0.5 * (self.sxx + self.syy)
    }
}

impl Relax {
    fn new(spec: &GenesisSpec, rng: &mut ChaCha8Rng) -> Result<Relax> {
        let (w, h) = (spec.width, spec.height);
        let mean_r2 =
            (spec.r_min * spec.r_min + spec.r_min * spec.r_max + spec.r_max * spec.r_max) / 3.0;
        let n = (PHI_NOMINAL * w * h / (std::f64::consts::PI * mean_r2)).round() as usize;
        if !(3..=100_000_000).contains(&n) {
            return Err(Error::Specimen(format!(
                "relaxed genesis: {n} particles for a {w} x {h} m box"
            )));
        }
        let s = (PHI_START / PHI_NOMINAL).sqrt();
        let (r0, x, y) = place(spec, n, s, rng)?;
        let r_drawn = r0.clone();
        // Unit density (reset per phase at each rebuild).
        let inv_m = r0
            .iter()
            .map(|r| 1.0 / (std::f64::consts::PI * r * r))
            .collect();
        Ok(Relax {
            vx: vec![0.0; n],
            vy: vec![0.0; n],
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            x_build: x.clone(),
            y_build: y.clone(),
            x,
            y,
            r0,
            inv_m,
            s,
            omega: vec![0.0; n],
            torque: vec![0.0; n],
            inv_i: vec![0.0; n],
            dt_last: 0.0,
            pairs: Vec::new(),
            shear: Vec::new(),
            e_wall: vec![spec.modulus_mortar; n],
            agg: vec![-1; n],
            contacts: vec![0; n],
            partners: vec![0; n],
            r_drawn,
            r_build: vec![0.0; n],
        })
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    /// Rebuilds the pair list (and the phases that set each pair's E*).
    fn rebuild(&mut self, spec: &GenesisSpec) -> Result<()> {
        // Pairs within the bonding gap are listed too (they count as a floater's partners).
        let skin = SKIN * spec.r_min + spec.bond_gap;
        let (_, agg) = assign_phases(&self.x, &self.y, spec.aggregates, spec.width, spec.height)?;
        // Enlarged floaters may exceed r_max.
        let r_big = self.r0.iter().fold(spec.r_max, |a, &r| a.max(r));
        let reach = 2.0 * self.s * r_big + skin;
        let mut grid = Grid::new(
            -reach,
            -reach,
            spec.width + 2.0 * reach,
            spec.height + 2.0 * reach,
            reach,
        )?;
        for i in 0..self.len() {
            grid.insert(i as u32, self.x[i], self.y[i]);
        }
        let old_pairs = std::mem::take(&mut self.pairs);
        let old_shear = std::mem::take(&mut self.shear);
        for i in 0..self.len() {
            let (xi, yi, ri) = (self.x[i], self.y[i], self.s * self.r0[i]);
            grid.for_near(xi, yi, |j| {
                let ju = j as usize;
                if ju <= i {
                    return;
                }
                let d = (self.x[ju] - xi).hypot(self.y[ju] - yi);
                if d < ri + self.s * self.r0[ju] + skin {
                    let e = if agg[i] >= 0 && agg[i] == agg[ju] {
                        spec.modulus_aggregate
                    } else {
                        spec.modulus_mortar
                    };
                    self.pairs.push((i as u32, j, e));
                }
            });
        }
        // Deterministic order whatever the grid's cell order.
        self.pairs.sort_unstable_by_key(|p| (p.0, p.1));
        // A pair that stays in the list keeps its shear force (both lists are sorted).
        self.shear = vec![0.0; self.pairs.len()];
        let mut k = 0;
        for (c, p) in self.pairs.iter().enumerate() {
            while k < old_pairs.len() && (old_pairs[k].0, old_pairs[k].1) < (p.0, p.1) {
                k += 1;
            }
            if k < old_pairs.len() && (old_pairs[k].0, old_pairs[k].1) == (p.0, p.1) {
                self.shear[c] = old_shear[k];
            }
        }
        for (e, &a) in self.e_wall.iter_mut().zip(&agg) {
            *e = if a >= 0 {
                spec.modulus_aggregate
            } else {
                spec.modulus_mortar
            };
        }
        // Masses in proportion to the particle's E* (unit density for the mortar): every
        // disk then has about the same natural frequency, which conditions the relaxation
        // (statics do not depend on masses).
        for i in 0..self.len() {
            let m = std::f64::consts::PI * self.r0[i] * self.r0[i];
            self.inv_m[i] = spec.modulus_mortar / (m * self.e_wall[i]);
            self.inv_i[i] = 2.0 * self.inv_m[i] / (self.s * self.r0[i]).powi(2);
        }
        self.agg = agg;
        self.x_build.clone_from(&self.x);
        self.y_build.clone_from(&self.y);
        for (rb, &r) in self.r_build.iter_mut().zip(&self.r0) {
            *rb = self.s * r;
        }
        Ok(())
    }

    /// Whether motion or growth since the last rebuild may have brought a new pair in reach.
    fn needs_rebuild(&self, spec: &GenesisSpec) -> bool {
        let (mut d2, mut grow) = (0.0f64, 0.0f64);
        for i in 0..self.len() {
            let (dx, dy) = (self.x[i] - self.x_build[i], self.y[i] - self.y_build[i]);
            d2 = d2.max(dx * dx + dy * dy);
            grow = grow.max(self.s * self.r0[i] - self.r_build[i]);
        }
        2.0 * (d2.sqrt() + grow) > SKIN * spec.r_min
    }

    /// Contact and wall forces of the current state into `fx, fy` and `contacts`; returns
    /// the measurements (unbalanced ratio from the net forces).
    fn forces(&mut self, spec: &GenesisSpec) -> Measure {
        self.fx.iter_mut().for_each(|f| *f = 0.0);
        self.fy.iter_mut().for_each(|f| *f = 0.0);
        self.contacts.iter_mut().for_each(|c| *c = 0);
        self.partners.iter_mut().for_each(|c| *c = 0);
        self.torque.iter_mut().for_each(|t| *t = 0.0);
        let (mut fsum, mut nc) = (0.0, 0usize);
        for (c, &(i, j, e)) in self.pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let (dx, dy) = (self.x[j] - self.x[i], self.y[j] - self.y[i]);
            let d = (dx * dx + dy * dy).sqrt();
            let (ri, rj) = (self.s * self.r0[i], self.s * self.r0[j]);
            let ov = ri + rj - d;
            if ov > -spec.bond_gap {
                self.partners[i] += 1;
                self.partners[j] += 1;
            }
            if ov <= 0.0 || d == 0.0 {
                self.shear[c] = 0.0;
                continue;
            }
            // The engine's linear part (physics reference 1.2), the shear increment being
            // the contact points' relative motion along t = (-n_y, n_x), j against i, over
            // the last cycle (none without friction).
            let kn = linear::normal_stiffness(e, 1.0, ri, rj);
            let (ux, uy) = (dx / d, dy / d);
            let ds = if spec.friction > 0.0 {
                ((self.vx[j] - self.vx[i]) * -uy + (self.vy[j] - self.vy[i]) * ux
                    - self.omega[j] * rj
                    - self.omega[i] * ri)
                    * self.dt_last
            } else {
                0.0
            };
            let ks = linear::shear_stiffness(kn, spec.stiffness_ratio);
            let f = linear::update(kn, ks, spec.friction, -ov, ds, &mut self.shear[c]);
            let fs = self.shear[c];
            self.torque[i] -= ri * fs;
            self.torque[j] -= rj * fs;
            let (gx, gy) = (f * ux - fs * uy, f * uy + fs * ux);
            self.fx[j] += gx;
            self.fy[j] += gy;
            self.fx[i] -= gx;
            self.fy[i] -= gy;
            self.contacts[i] += 1;
            self.contacts[j] += 1;
            fsum += f;
            nc += 1;
        }
        let (w, h) = (spec.width, spec.height);
        let (mut wx, mut wy) = (0.0, 0.0);
        for i in 0..self.len() {
            let r = self.s * self.r0[i];
            let k = 2.0 * self.e_wall[i];
            for (ov, dir, along_x) in [
                (r - self.x[i], 1.0, true),
                (self.x[i] + r - w, -1.0, true),
                (r - self.y[i], 1.0, false),
                (self.y[i] + r - h, -1.0, false),
            ] {
                if ov > 0.0 {
                    let f = k * ov;
                    if along_x {
                        self.fx[i] += dir * f;
                        wx += f;
                    } else {
                        self.fy[i] += dir * f;
                        wy += f;
                    }
                    self.contacts[i] += 1;
                    self.partners[i] += 1;
                    fsum += f;
                    nc += 1;
                }
            }
        }
        let unbalanced: f64 = (0..self.len())
            .map(|i| (self.fx[i] * self.fx[i] + self.fy[i] * self.fy[i]).sqrt())
            .sum::<f64>()
            / self.len() as f64;
        Measure {
            // Two walls per direction, thickness 1.
            sxx: 0.5 * wx / h,
            syy: 0.5 * wy / w,
            ratio: if nc > 0 && fsum > 0.0 {
                unbalanced / (fsum / nc as f64)
            } else {
                f64::INFINITY
            },
            coordination: self.contacts.iter().map(|&c| c as f64).sum::<f64>() / self.len() as f64,
        }
    }

    /// Disk `i` is a floater (fewer than `MIN_CONTACTS` neighbours within the bonding gap);
    /// `growable`: one that has not reached `FLOATER_MAX_GROWTH` yet.
    fn floater(&self, i: usize, growable: bool) -> bool {
        self.partners[i] < MIN_CONTACTS
            && (!growable || self.r0[i] < FLOATER_MAX_GROWTH * self.r_drawn[i])
    }

    /// Grows every growable floater by `FLOATER_STEP`.
    fn enlarge_floaters(&mut self) {
        for i in 0..self.len() {
            if self.floater(i, true) {
                self.r0[i] =
                    (self.r0[i] * (1.0 + FLOATER_STEP)).min(FLOATER_MAX_GROWTH * self.r_drawn[i]);
            }
        }
    }

    /// Drops the floaters that reached `FLOATER_MAX_GROWTH`; returns how many.
    fn remove_stuck_floaters(&mut self) -> usize {
        let keep: Vec<bool> = (0..self.len())
            .map(|i| !self.floater(i, false) || self.floater(i, true))
            .collect();
        let removed = keep.iter().filter(|&&k| !k).count();
        for v in [&mut self.x, &mut self.y, &mut self.r0, &mut self.r_drawn] {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        removed
    }

    /// Semi-implicit Euler step of time step `dt`, velocity components capped at `v_max`.
    fn integrate(&mut self, dt: f64, v_max: f64) {
        self.dt_last = dt;
        for i in 0..self.len() {
            // Spin capped as the velocity is, at the rim.
            let w_max = v_max / (self.s * self.r0[i]);
            self.omega[i] =
                (self.omega[i] + dt * self.torque[i] * self.inv_i[i]).clamp(-w_max, w_max);
        }
        for i in 0..self.len() {
            for (f, v, x) in [
                (self.fx[i], &mut self.vx[i], &mut self.x[i]),
                (self.fy[i], &mut self.vy[i], &mut self.y[i]),
            ] {
                *v = (*v + dt * f * self.inv_m[i]).clamp(-v_max, v_max);
                *x += dt * *v;
            }
        }
    }
}

/// FIRE (Bitzek et al. 2006, PRL 97:170201): a damped dynamics that reaches static
/// equilibrium near jamming orders of magnitude faster than local damping (a frictionless
/// assembly at 1e-4 strain past jamming creeps for 1e5 cycles under local damping). The
/// statics it ends in are the same.
struct Fire {
    dt0: f64,
    dt: f64,
    alpha: f64,
    n_pos: u32,
    v_max: f64,
}

impl Fire {
    fn new(dt0: f64, spec: &GenesisSpec) -> Fire {
        Fire {
            dt0,
            dt: dt0,
            alpha: FIRE_ALPHA,
            n_pos: 0,
            v_max: MAX_STEP * spec.r_min / dt0,
        }
    }

    /// One cycle on the forces `st.fx, st.fy` already computed.
    fn step(&mut self, st: &mut Relax) {
        let n = st.len();
        let (mut p, mut vv, mut ff) = (0.0, 0.0, 0.0);
        for i in 0..n {
            p += st.fx[i] * st.vx[i] + st.fy[i] * st.vy[i];
            vv += st.vx[i] * st.vx[i] + st.vy[i] * st.vy[i];
            ff += st.fx[i] * st.fx[i] + st.fy[i] * st.fy[i];
        }
        // Spin counts as the rim's speed, torque as the rim's force (zero without friction).
        for i in 0..n {
            let r = st.s * st.r0[i];
            p += st.torque[i] * st.omega[i];
            vv += (st.omega[i] * r).powi(2);
            ff += (st.torque[i] / r).powi(2);
        }
        if p > 0.0 {
            let mix = if ff > 0.0 {
                self.alpha * (vv / ff).sqrt()
            } else {
                0.0
            };
            for i in 0..n {
                st.vx[i] = (1.0 - self.alpha) * st.vx[i] + mix * st.fx[i];
                st.vy[i] = (1.0 - self.alpha) * st.vy[i] + mix * st.fy[i];
                let r = st.s * st.r0[i];
                st.omega[i] = (1.0 - self.alpha) * st.omega[i] + mix * st.torque[i] / (r * r);
            }
            self.n_pos += 1;
            if self.n_pos > FIRE_N_MIN {
                self.dt = (self.dt * 1.1).min(FIRE_DT_MAX * self.dt0);
                self.alpha *= 0.99;
            }
        } else {
            st.vx.iter_mut().for_each(|v| *v = 0.0);
            st.vy.iter_mut().for_each(|v| *v = 0.0);
            st.omega.iter_mut().for_each(|w| *w = 0.0);
            self.dt *= 0.5;
            self.alpha = FIRE_ALPHA;
            self.n_pos = 0;
        }
        st.integrate(self.dt, self.v_max);
    }
}

/// The radius servo (PFC's isotropic-stress installation by uniform radius scaling): the
/// relative change of the scale this cycle. Below a tenth of sigma_0 the assembly is a gas
/// and grows at `GROWTH_RATE`; above, the change is proportional to the stress error over
/// the modulus, so an overshoot at jamming is taken back and the slow stress loss of a
/// rearranging packing is made up as it happens, without waiting for each stage to settle.
fn servo(iso: f64, sigma0: f64, modulus: f64) -> f64 {
    if iso < 0.1 * sigma0 {
        GROWTH_RATE
    } else {
        (SERVO_GAIN * (sigma0 - iso) / modulus).clamp(-SERVO_CAP, SERVO_CAP)
    }
}

/// Runs the genesis: the relaxed disks (final radii) and how it ended. Errors when the box is
/// too small or `max_cycles` pass before equilibrium at the installed stress.
pub fn relax(spec: &GenesisSpec, rng: &mut ChaCha8Rng) -> Result<(Disks, GenesisReport)> {
    let (w, h) = (spec.width, spec.height);
    if !(spec.r_min > 0.0
        && spec.r_max >= spec.r_min
        && w > 8.0 * spec.r_max
        && h > 8.0 * spec.r_max)
    {
        return Err(Error::Specimen(format!(
            "box {w} x {h} m is too small for disks of radius {}..{} m",
            spec.r_min, spec.r_max
        )));
    }
    let mut st = Relax::new(spec, rng)?;
    let placed = st.len();
    let m_min = std::f64::consts::PI * spec.r_min * spec.r_min;
    let mut fire = Fire::new(DT_FACTOR * (m_min / spec.modulus_mortar).sqrt(), spec);
    let (sigma0, tol) = (
        spec.installed_stress,
        spec.stress_tolerance * spec.installed_stress,
    );
    st.rebuild(spec)?;
    for cycle in 0..spec.max_cycles {
        if st.needs_rebuild(spec) {
            st.rebuild(spec)?;
        }
        let m = st.forces(spec);
        let floaters = (0..st.len()).filter(|&i| st.floater(i, true)).count();
        // The ratio divides the mean net force over all disks by the mean over loaded
        // contacts only, so a few disks pressed on a wall would pass it: a settled assembly
        // is also a contact network (mean coordination at least 3).
        let settled = m.ratio <= spec.unbalanced_ratio && m.coordination >= f64::from(MIN_CONTACTS);
        if settled && floaters > 0 && (m.iso() - sigma0).abs() <= tol {
            st.enlarge_floaters();
        } else if settled && (m.iso() - sigma0).abs() <= tol {
            let removed = st.remove_stuck_floaters();
            let enlarged = st.r0.iter().zip(&st.r_drawn).filter(|(r, d)| r > d).count();
            let max_enlargement = st
                .r0
                .iter()
                .zip(&st.r_drawn)
                .fold(1.0f64, |a, (r, d)| a.max(r / d));
            let report = GenesisReport {
                cycles: cycle,
                installed_stress_pa: sigma0,
                isotropic_stress_pa: m.iso(),
                stress_xx_pa: m.sxx,
                stress_yy_pa: m.syy,
                unbalanced_ratio: m.ratio,
                radius_scale: st.s,
                particles_placed: placed,
                floaters_enlarged: enlarged,
                max_enlargement,
                floaters_removed: removed,
                coordination: m.coordination,
            };
            return Ok((disks(&st), report));
        }
        if cycle + 1 == spec.max_cycles {
            return Err(Error::Specimen(format!(
                "relaxed genesis: packing.max_cycles = {} passed before equilibrium (stress \
                 {:.4} of {:.4} MPa, unbalanced ratio {:.2e} against {:.2e})",
                spec.max_cycles,
                m.iso() * 1e-6,
                sigma0 * 1e-6,
                m.ratio,
                spec.unbalanced_ratio
            )));
        }
        fire.step(&mut st);
        st.s *= 1.0 + servo(m.iso(), sigma0, spec.modulus_mortar);
    }
    Err(Error::Specimen(
        "relaxed genesis: packing.max_cycles must be at least 1".into(),
    ))
}

fn disks(st: &Relax) -> Disks {
    Disks {
        x: st.x.clone(),
        y: st.y.clone(),
        r: st.r0.iter().map(|r| st.s * r).collect(),
    }
}
