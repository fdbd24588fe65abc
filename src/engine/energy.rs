//! Energy accounting as PFC does it (`[recording] energy`): boundary work of the platens,
//! strain energy of the linear parts (platen contacts included) and of the bonds, kinetic
//! energy, and the cumulative losses to local damping, to friction slip and to bond breaks.
//! The balance `W = dE_strain + dE_kin + D_damp + D_fric + E_released` (changes since tracking
//! started) closes to the tolerance in docs/validation.md.
//!
//! Accounting only: nothing here writes the solver state. Each step saves the state the step
//! starts from (after the neighbour rebuild), and after the step recomputes every contact's
//! increments from it with the contact loop's formulas (`forces::contact_pair`,
//! `Engine::wall_forces`), so the contact loop itself is not touched. The increments are
//! those the loop used only with the integration unfused, which [`Engine::set_energy_tracking`]
//! switches to (the same bits, physics reference and `determinism.rs`).
use super::{Engine, FLAG_BONDED, THICKNESS};
use crate::contact::{self, BondForces, BondGeometry};

/// Cumulative terms (J for the thickness t), since tracking started.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnergyTotals {
    /// Work of the platens on the specimen.
    pub boundary_work: f64,
    /// Dissipated by local damping.
    pub damping: f64,
    /// Dissipated by Coulomb slip of the linear parts (ball-ball and platen contacts), with the
    /// shear energy a contact holds when it opens.
    pub friction: f64,
    /// Strain energy of the bonds at their break.
    pub released: f64,
}

/// The terms at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnergyReport {
    pub totals: EnergyTotals,
    pub strain_linear: f64,
    pub strain_bond: f64,
    pub kinetic_translational: f64,
    pub kinetic_rotational: f64,
    /// Strain plus kinetic energy when tracking started.
    pub initial: f64,
}

impl EnergyReport {
    /// `W - (dE_strain + dE_kin + D_damp + D_fric + E_released)`.
    pub fn residual(&self) -> f64 {
        let t = &self.totals;
        let stored = self.strain_linear
            + self.strain_bond
            + self.kinetic_translational
            + self.kinetic_rotational;
        t.boundary_work - (stored - self.initial + t.damping + t.friction + t.released)
    }
}

/// The saved start of a step and the totals.
#[derive(Debug, Clone, Default)]
pub(super) struct Tracker {
    totals: EnergyTotals,
    initial: f64,
    state: [Vec<f64>; 5],
    fs: Vec<f64>,
    bond: Vec<BondForces>,
    bonded: Vec<bool>,
    wall_fs: Vec<f64>,
}

/// Slip loss of a linear shear spring of stiffness `ks` whose force went from `old` to `new`
/// with the elastic trial `trial`: the mean force times the slip `(trial - new) / ks`.
fn slip(old: f64, new: f64, trial: f64, ks: f64) -> f64 {
    if ks > 0.0 && trial != new {
        0.5 * (old + new) * (trial - new) / ks
    } else {
        0.0
    }
}

impl Engine {
    /// Switches energy tracking on (from the current state) or off. On, the integration runs
    /// unfused, which gives the same bits. Refused on several ranks: it is kept on one.
    pub fn set_energy_tracking(&mut self, on: bool) -> crate::error::Result<()> {
        if !on {
            self.energy = None;
            return Ok(());
        }
        if self.ranks() > 1 {
            return Err(super::energy_refused(self.ranks()));
        }
        self.fuse = false;
        let (sl, sb) = self.strain_energy_parts();
        let (kt, kr) = self.kinetic_energy_parts();
        self.energy = Some(Box::new(Tracker {
            initial: sl + sb + kt + kr,
            ..Default::default()
        }));
        Ok(())
    }

    /// The energy terms now, if tracking is on.
    pub fn energy(&self) -> Option<EnergyReport> {
        let t = self.energy.as_ref()?;
        let (strain_linear, strain_bond) = self.strain_energy_parts();
        let (kinetic_translational, kinetic_rotational) = self.kinetic_energy_parts();
        Some(EnergyReport {
            totals: t.totals,
            strain_linear,
            strain_bond,
            kinetic_translational,
            kinetic_rotational,
            initial: t.initial,
        })
    }

    /// Kinetic energy (translational, rotational) from the half-step velocities.
    pub fn kinetic_energy_parts(&self) -> (f64, f64) {
        let (mut t, mut r) = (0.0, 0.0);
        for k in 0..self.x.len() {
            let rad = self.radius[k];
            t += 0.5 * self.mass[k] * (self.vx[k] * self.vx[k] + self.vy[k] * self.vy[k]);
            r += 0.25 * self.mass[k] * rad * rad * self.omega[k] * self.omega[k];
        }
        (t, r)
    }

    /// Strain energy of the linear parts (platen contacts included) and of the bonds
    /// (`F^2 / 2k` per component with the law's stiffnesses, the moment included).
    pub fn strain_energy_parts(&self) -> (f64, f64) {
        let (mut lin, mut bond) = (0.0, 0.0);
        for c in 0..self.pairs.len() {
            let [i, j] = self.pairs[c];
            let (ri, rj) = (self.radius[i as usize], self.radius[j as usize]);
            let p = &self.props[self.class[c] as usize];
            let kn = contact::linear::normal_stiffness(p.linear_modulus, THICKNESS, ri, rj);
            let ks = kn * self.inv_kappa[self.class[c] as usize][0];
            let gap = self.linear_gap(c);
            let fn_ = if gap < 0.0 { -kn * gap } else { 0.0 };
            lin += contact::linear::energy(kn, ks, fn_, self.hist[c].fs);
            if self.flags[c] & FLAG_BONDED != 0 {
                let g = BondGeometry::new(p, THICKNESS, ri, rj);
                bond += contact::parallel_bond::energy(&g, &self.hist[c].bond);
            }
        }
        for w in &self.walls {
            let props = &self.props[self.particle_class[w.particle as usize] as usize];
            let kn = contact::wall::normal_stiffness(props.linear_modulus, THICKNESS);
            let ks = contact::linear::shear_stiffness(kn, props.linear_stiffness_ratio);
            lin += contact::linear::energy(kn, ks, w.fn_, w.fs);
        }
        (lin, bond)
    }

    /// Saves the state the step starts from (after the rebuild, before the contact phase).
    pub(super) fn energy_before(&mut self) {
        let Some(mut t) = self.energy.take() else {
            return;
        };
        for (dst, src) in
            t.state
                .iter_mut()
                .zip([&self.x, &self.y, &self.vx, &self.vy, &self.omega])
        {
            dst.clone_from(src);
        }
        t.fs.clear();
        t.fs.extend(self.hist.iter().map(|h| h.fs));
        t.bond.clear();
        t.bond.extend(self.hist.iter().map(|h| h.bond));
        t.bonded.clear();
        t.bonded
            .extend(self.flags.iter().map(|f| f & FLAG_BONDED != 0));
        t.wall_fs.clear();
        t.wall_fs.extend(self.walls.iter().map(|w| w.fs));
        self.energy = Some(t);
    }

    /// Adds the step's boundary work, damping, slip and break losses (after the integration,
    /// before the platens move).
    pub(super) fn energy_after(&mut self) {
        let Some(mut t) = self.energy.take() else {
            return;
        };
        let (fb, ft) = self.platens.force;
        if self.platens.installed {
            t.totals.boundary_work += (fb + ft) * self.platens.velocity * self.dt;
        }
        t.totals.damping += self.damping_loss(&t);
        let (friction, released) = self.contact_losses(&t);
        t.totals.friction += friction + self.wall_slip(&t);
        t.totals.released += released;
        self.energy = Some(t);
    }

    /// `-F_d . v_mid dt` over particles and components: with half-step kinetic energy this is
    /// exactly the damping term of the step's kinetic-energy change.
    fn damping_loss(&self, t: &Tracker) -> f64 {
        let [_, _, vx0, vy0, w0] = &t.state;
        let mut d = 0.0;
        for k in 0..self.x.len() {
            for (f, v0, v1) in [
                (self.fx[k], vx0[k], self.vx[k]),
                (self.fy[k], vy0[k], self.vy[k]),
                (self.torque[k], w0[k], self.omega[k]),
            ] {
                let fd = super::integrate::damp(f, v0, self.damping) - f;
                d -= fd * 0.5 * (v0 + v1) * self.dt;
            }
        }
        d
    }

    /// Slip losses of the ball-ball linear parts and the strain energy of this step's broken
    /// bonds, from the saved start of the step and the contact loop's increments.
    fn contact_losses(&self, t: &Tracker) -> (f64, f64) {
        let [x, y, vx, vy, w] = &t.state;
        let (mut friction, mut released) = (0.0, 0.0);
        for c in 0..self.pairs.len() {
            let [i, j] = self.pairs[c].map(|v| v as usize);
            let (ri, rj) = (self.radius[i], self.radius[j]);
            let (dx, dy) = (x[j] - x[i], y[j] - y[i]);
            let d = (dx * dx + dy * dy).sqrt();
            let gap = d - ri - rj;
            let lgap = gap - self.g0[c];
            let cls = self.class[c] as usize;
            let p = &self.props[cls];
            let r_min = if ri < rj { ri } else { rj };
            let inv_sum = 1.0 / (ri + rj);
            let kn = contact::linear::normal_stiffness_with_reciprocal(
                p.linear_modulus,
                THICKNESS,
                r_min,
                inv_sum,
            );
            let ks = kn * self.inv_kappa[cls][0];
            if lgap >= 0.0 {
                // The loop zeroes an open contact's shear force: its energy is lost.
                if ks > 0.0 {
                    friction += 0.5 * t.fs[c] * t.fs[c] / ks;
                }
                if !t.bonded[c] {
                    continue;
                }
            }
            let inv = 1.0 / d;
            let (nx, ny) = (dx * inv, dy * inv);
            let (ai, aj) = (ri + 0.5 * gap, rj + 0.5 * gap);
            let (dvx, dvy) = (vx[j] - vx[i], vy[j] - vy[i]);
            let inc = contact::Increments {
                dn: (dvx * nx + dvy * ny) * self.dt,
                ds: (-dvx * ny + dvy * nx - w[j] * aj - w[i] * ai) * self.dt,
                dtheta: (w[j] - w[i]) * self.dt,
            };
            if lgap < 0.0 {
                friction += slip(t.fs[c], self.hist[c].fs, t.fs[c] - ks * inc.ds, ks);
            }
            if t.bonded[c] && self.flags[c] & FLAG_BONDED == 0 {
                let g = BondGeometry::with_reciprocals(
                    p,
                    THICKNESS,
                    r_min,
                    inv_sum,
                    self.inv_kappa[cls][1],
                );
                let b = t.bond[c];
                let at_break = BondForces {
                    fn_: b.fn_ - g.kn_a * inc.dn,
                    fs: b.fs - g.ks_a * inc.ds,
                    m: b.m - g.kn_i * inc.dtheta,
                };
                released += contact::parallel_bond::energy(&g, &at_break);
            }
        }
        (friction, released)
    }

    /// Slip losses of the platen contacts (none on frictionless platens).
    fn wall_slip(&self, t: &Tracker) -> f64 {
        let [_, y, vx, _, w] = &t.state;
        let mut friction = 0.0;
        for (k, wc) in self.walls.iter().enumerate() {
            let p = wc.particle as usize;
            let props = &self.props[self.particle_class[p] as usize];
            let kn = contact::wall::normal_stiffness(props.linear_modulus, THICKNESS);
            let ks = contact::linear::shear_stiffness(kn, props.linear_stiffness_ratio);
            let (ny, dist) = if wc.side == 0 {
                (1.0, y[p] - self.platens.bottom)
            } else {
                (-1.0, self.platens.top - y[p])
            };
            let gap = dist - self.radius[p] - wc.cap;
            let old = t.wall_fs.get(k).copied().unwrap_or(0.0);
            if gap >= 0.0 {
                if ks > 0.0 {
                    friction += 0.5 * old * old / ks;
                }
                continue;
            }
            let ds = (-vx[p] * ny - w[p] * dist) * self.dt;
            friction += slip(old, wc.fs, old - ks * ds, ks);
        }
        friction
    }
}
