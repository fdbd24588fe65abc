//! PFC-style specimen genesis (physics reference 2.2, P&C 2004 steps 1-3), the
//! `packing.method = "relaxed"` alternative to the constructive packing.
//!
//! A random assembly (radii drawn uniform in [r_min, r_max], centres uniform in the box,
//! overlaps allowed, as PFC's `ball distribute`) is cycled in a box of four rigid
//! frictionless walls with frictionless linear contacts (`k_n = 2 E* t r_min / (R1 + R2)`,
//! walls `2 E* t`, the same law as the engine's linear part, so the contact forces it leaves
//! are the ones the engine computes from the same overlaps). Every radius is scaled by one
//! factor (PFC's radius expansion), in stages: at each scale the assembly is cycled to
//! equilibrium (FIRE, see `settle`), its mean wall stress measured, and the scale grown or
//! bracketed until that stress is the installed isotropic stress within the tolerance with
//! the mean unbalanced-force ratio below the set one; floaters (fewer than 3 contacts,
//! walls counted) are then removed and the stages repeat until there are none.
//! The solid fraction is what results. A contact's E* is the aggregate's when both particles
//! lie in one aggregate polygon (phases as `phases::assign_phases` gives them, refreshed at
//! every neighbour rebuild), else the mortar's; the ITZ layers' 0.80-0.98 scaling of E* is
//! left to the settling before the test. Sequential and seeded: bit-identical for a seed.

use super::Aggregate;
use super::packing::{Disks, Grid};
use super::phases::assign_phases;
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
/// Radius growth per stage until a stage ends above sigma_0.
const GROWTH: f64 = 0.01;
/// Cycles per stage at most (a stage runs to equilibrium at fixed radii).
const STAGE_CYCLES: u64 = 4000;
/// Verlet skin of the genesis pair list, over r_min.
const SKIN: f64 = 0.2;
/// Floater rounds (removal, then cycling back to equilibrium at sigma_0); the floaters the
/// last equilibrium still has are reported (`floaters_left`), not removed: each removal
/// unloads some neighbours, so removing to none can cascade.
const FLOATER_ROUNDS: usize = 3;
/// More floaters than this fraction at sigma_0 means the assembly is not jammed: an error.
const MAX_FLOATER_FRACTION: f64 = 0.25;
/// A floater has fewer contacts than this (P&C 2004's n_f).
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
    pub floaters_removed: usize,
    /// Floaters at the end (after `FLOATER_ROUNDS` removals).
    pub floaters_left: usize,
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
    /// Pair list (i < j) with each pair's E*, and where it was built.
    pairs: Vec<(u32, u32, f64)>,
    x_build: Vec<f64>,
    y_build: Vec<f64>,
    s_build: f64,
    /// Per particle: E* of its wall contacts; aggregate id (-1 mortar).
    e_wall: Vec<f64>,
    agg: Vec<i32>,
    contacts: Vec<u32>,
}

/// One cycle's measurements.
#[derive(Debug, Clone, Copy, Default)]
struct Measure {
    /// Wall stresses (Pa).
    sxx: f64,
    syy: f64,
    ratio: f64,
    coordination: f64,
    /// Loaded contacts (walls included).
    loaded: usize,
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
            pairs: Vec::new(),
            s_build: 0.0,
            e_wall: vec![spec.modulus_mortar; n],
            agg: vec![-1; n],
            contacts: vec![0; n],
        })
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    /// Rebuilds the pair list (and the phases that set each pair's E*).
    fn rebuild(&mut self, spec: &GenesisSpec) -> Result<()> {
        let skin = SKIN * spec.r_min;
        let (_, agg) = assign_phases(&self.x, &self.y, spec.aggregates, spec.width, spec.height)?;
        let reach = 2.0 * self.s * spec.r_max + skin;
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
        self.pairs.clear();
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
        }
        self.agg = agg;
        self.x_build.clone_from(&self.x);
        self.y_build.clone_from(&self.y);
        self.s_build = self.s;
        Ok(())
    }

    /// Whether motion or growth since the last rebuild may have brought a new pair in reach.
    fn needs_rebuild(&self, spec: &GenesisSpec) -> bool {
        let mut d2 = 0.0f64;
        for i in 0..self.len() {
            let (dx, dy) = (self.x[i] - self.x_build[i], self.y[i] - self.y_build[i]);
            d2 = d2.max(dx * dx + dy * dy);
        }
        let grow = 2.0 * spec.r_max * (self.s - self.s_build).max(0.0);
        2.0 * d2.sqrt() + grow > SKIN * spec.r_min
    }

    /// Contact and wall forces of the current state into `fx, fy` and `contacts`; returns
    /// the measurements (unbalanced ratio from the net forces).
    fn forces(&mut self, spec: &GenesisSpec) -> Measure {
        self.fx.iter_mut().for_each(|f| *f = 0.0);
        self.fy.iter_mut().for_each(|f| *f = 0.0);
        self.contacts.iter_mut().for_each(|c| *c = 0);
        let (mut fsum, mut nc) = (0.0, 0usize);
        for &(i, j, e) in &self.pairs {
            let (i, j) = (i as usize, j as usize);
            let (dx, dy) = (self.x[j] - self.x[i], self.y[j] - self.y[i]);
            let d = (dx * dx + dy * dy).sqrt();
            let (ri, rj) = (self.s * self.r0[i], self.s * self.r0[j]);
            let ov = ri + rj - d;
            if ov <= 0.0 || d == 0.0 {
                continue;
            }
            let f = crate::contact::linear::normal_stiffness(e, 1.0, ri, rj) * ov;
            let (ux, uy) = (dx / d, dy / d);
            self.fx[j] += f * ux;
            self.fy[j] += f * uy;
            self.fx[i] -= f * ux;
            self.fy[i] -= f * uy;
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
                    fsum += f;
                    nc += 1;
                }
            }
        }
        let unbalanced: f64 = (0..self.len())
            .map(|i| self.fx[i].hypot(self.fy[i]))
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
            loaded: nc,
        }
    }

    /// Semi-implicit Euler step of time step `dt`, velocity components capped at `v_max`.
    fn integrate(&mut self, dt: f64, v_max: f64) {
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

    /// Drops the particles with fewer than `MIN_CONTACTS` contacts; returns how many.
    fn remove_floaters(&mut self) -> usize {
        let keep: Vec<bool> = self.contacts.iter().map(|&c| c >= MIN_CONTACTS).collect();
        let removed = keep.iter().filter(|&&k| !k).count();
        if removed == 0 {
            return 0;
        }
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.vx,
            &mut self.vy,
            &mut self.r0,
            &mut self.inv_m,
        ] {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        let n = self.len();
        for v in [&mut self.fx, &mut self.fy, &mut self.e_wall] {
            v.truncate(n);
        }
        self.contacts.truncate(n);
        removed
    }
}

/// Cycles `st` at fixed radii until it is in equilibrium (unbalanced ratio at most the set
/// one, or no contact loaded) or `budget` cycles pass; returns the last measurements and
/// the cycles run. The cycling is FIRE (Bitzek et al. 2006, PRL 97:170201), a damped
/// dynamics that reaches static equilibrium near jamming orders of magnitude faster than
/// local damping: a frictionless assembly at 1e-4 strain past jamming is fragile and creeps
/// for 1e5 cycles under local damping. The statics it ends in are the same.
fn settle(st: &mut Relax, spec: &GenesisSpec, dt0: f64, budget: u64) -> Result<(Measure, u64)> {
    let v_max = MAX_STEP * spec.r_min / dt0;
    let (mut dt, mut alpha, mut n_pos) = (dt0, FIRE_ALPHA, 0u32);
    st.vx.iter_mut().for_each(|v| *v = 0.0);
    st.vy.iter_mut().for_each(|v| *v = 0.0);
    let mut k = 0u64;
    loop {
        if st.needs_rebuild(spec) {
            st.rebuild(spec)?;
        }
        let m = st.forces(spec);
        if m.loaded == 0 || m.ratio <= spec.unbalanced_ratio || k >= budget {
            return Ok((m, k));
        }
        let n = st.len();
        let (mut p, mut vv, mut ff) = (0.0, 0.0, 0.0);
        for i in 0..n {
            p += st.fx[i] * st.vx[i] + st.fy[i] * st.vy[i];
            vv += st.vx[i] * st.vx[i] + st.vy[i] * st.vy[i];
            ff += st.fx[i] * st.fx[i] + st.fy[i] * st.fy[i];
        }
        if p > 0.0 {
            let mix = if ff > 0.0 {
                alpha * (vv / ff).sqrt()
            } else {
                0.0
            };
            for i in 0..n {
                st.vx[i] = (1.0 - alpha) * st.vx[i] + mix * st.fx[i];
                st.vy[i] = (1.0 - alpha) * st.vy[i] + mix * st.fy[i];
            }
            n_pos += 1;
            if n_pos > FIRE_N_MIN {
                dt = (dt * 1.1).min(FIRE_DT_MAX * dt0);
                alpha *= 0.99;
            }
        } else {
            st.vx.iter_mut().for_each(|v| *v = 0.0);
            st.vy.iter_mut().for_each(|v| *v = 0.0);
            dt *= 0.5;
            alpha = FIRE_ALPHA;
            n_pos = 0;
        }
        st.integrate(dt, v_max);
        k += 1;
    }
}

/// The next radius scale: grow (by `GROWTH` while nothing is loaded) until a stage ends
/// above sigma_0, then regula falsi on the bracket [lo, hi] of (scale, stress), kept off
/// its ends.
fn next_scale(lo: (f64, f64), hi: Option<(f64, f64)>, sigma0: f64, modulus: f64) -> f64 {
    match hi {
        // Carrying load (a contact network) but below sigma_0: the strain the missing stress needs at half the modulus
        // (an assembly near jamming is softer, so this undershoots rather than jumps).
        None if lo.1 > 0.1 * sigma0 => {
            lo.0 * (1.0 + (2.0 * (sigma0 - lo.1) / modulus).clamp(1e-7, GROWTH))
        }
        None => lo.0 * (1.0 + GROWTH),
        Some(hi) => {
            let t = ((sigma0 - lo.1) / (hi.1 - lo.1)).clamp(0.2, 0.8);
            lo.0 + t * (hi.0 - lo.0)
        }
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
    let dt = DT_FACTOR * (m_min / spec.modulus_mortar).sqrt();
    let (sigma0, tol) = (
        spec.installed_stress,
        spec.stress_tolerance * spec.installed_stress,
    );
    let (mut removed, mut rounds, mut cycle) = (0usize, 0usize, 0u64);
    let (mut lo, mut hi) = ((st.s, 0.0), None::<(f64, f64)>);
    st.rebuild(spec)?;
    loop {
        let budget = STAGE_CYCLES.min(spec.max_cycles.saturating_sub(cycle));
        let (m, k) = settle(&mut st, spec, dt, budget)?;
        cycle += k;
        // The ratio divides the mean net force over all disks by the mean over loaded
        // contacts only, so a few disks pressed on a wall would pass it: a settled assembly
        // is also a contact network (mean coordination at least 3).
        let settled = m.ratio <= spec.unbalanced_ratio && m.coordination >= f64::from(MIN_CONTACTS);
        if settled && (m.iso() - sigma0).abs() <= tol {
            let floaters = st.contacts.iter().filter(|&&c| c < MIN_CONTACTS).count();
            if floaters == 0 || rounds >= FLOATER_ROUNDS {
                let report = GenesisReport {
                    cycles: cycle,
                    installed_stress_pa: sigma0,
                    isotropic_stress_pa: m.iso(),
                    stress_xx_pa: m.sxx,
                    stress_yy_pa: m.syy,
                    unbalanced_ratio: m.ratio,
                    radius_scale: st.s,
                    particles_placed: placed,
                    floaters_removed: removed,
                    floaters_left: floaters,
                    coordination: m.coordination,
                };
                return Ok((disks(&st), report));
            }
            if floaters as f64 > MAX_FLOATER_FRACTION * st.len() as f64 {
                return Err(Error::Specimen(format!(
                    "relaxed genesis: {floaters} of {} disks have fewer than {MIN_CONTACTS} \
                     contacts at the installed stress: not a jammed assembly (raise \
                     packing.installed_stress_mpa or lower packing.unbalanced_ratio)",
                    st.len()
                )));
            }
            removed += st.remove_floaters();
            rounds += 1;
            // Removing disks moves the stress: bracket afresh around the current scale.
            st.rebuild(spec)?;
            hi = None;
            lo = (st.s, 0.0);
            continue;
        }
        if cycle >= spec.max_cycles {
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
        // Below sigma_0 it has to grow, settled or not (an unsettled assembly below jamming
        // only creeps apart); above it, only a settled stress bounds the scale (an unsettled
        // one may still relax below), so an unsettled one cycles on.
        if m.iso() < sigma0 - tol {
            lo = (st.s, m.iso());
            st.s = next_scale(lo, hi, sigma0, spec.modulus_mortar);
        } else if settled && m.iso() > sigma0 + tol {
            hi = Some((st.s, m.iso()));
            st.s = next_scale(lo, hi, sigma0, spec.modulus_mortar);
        }
    }
}

fn disks(st: &Relax) -> Disks {
    Disks {
        x: st.x.clone(),
        y: st.y.clone(),
        r: st.r0.iter().map(|r| st.s * r).collect(),
    }
}
