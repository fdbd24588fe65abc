//! Contact phase: every contact's force and torques into its own output slot, in parallel over
//! fixed-size chunks of the contact list (no atomics, no shared accumulators). Bonds that fail
//! are recorded per chunk; all of them are evaluated from the same particle state.
use super::{BreakEvent, CONTACT_CHUNK, Engine, FLAG_BONDED, NO_BOND, RawBreak, THICKNESS};
use crate::contact::{self, BondGeometry, Increments};
use crate::material::ContactClass;
use rayon::prelude::*;

impl Engine {
    /// Computes all particle-particle contact forces for the current state.
    pub(super) fn contact_forces(&mut self) {
        let nc = self.pairs.len();
        let dt = self.dt;
        let (x, y, vx, vy, w, r) = (
            &self.x[..],
            &self.y[..],
            &self.vx[..],
            &self.vy[..],
            &self.omega[..],
            &self.radius[..],
        );
        let pairs = &self.pairs[..];
        let classes = &self.class[..];
        let props = &self.props;
        let inv_kappa = &self.inv_kappa;
        (
            self.out[..nc].par_chunks_mut(CONTACT_CHUNK),
            self.hist.par_chunks_mut(CONTACT_CHUNK),
            self.flags.par_chunks_mut(CONTACT_CHUNK),
            self.break_bufs.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(chunk, (out, hist, flags, breaks))| {
                breaks.clear();
                let base = chunk * CONTACT_CHUNK;
                for k in 0..out.len() {
                    let c = base + k;
                    let [i, j] = pairs[c];
                    let (i, j) = (i as usize, j as usize);
                    let (ri, rj) = (r[i], r[j]);
                    let dx = x[j] - x[i];
                    let dy = y[j] - y[i];
                    let d = (dx * dx + dy * dy).sqrt();
                    let gap = d - ri - rj;
                    let bonded = flags[k] & FLAG_BONDED != 0;
                    let h = &mut hist[k];
                    if !bonded && gap >= 0.0 {
                        // Open unbonded contact: no force, no shear history.
                        h.fs = 0.0;
                        out[k] = [0.0; 4];
                        continue;
                    }
                    let inv = 1.0 / d;
                    let nx = dx * inv;
                    let ny = dy * inv;
                    let ai = ri + 0.5 * gap;
                    let aj = rj + 0.5 * gap;
                    let dvx = vx[j] - vx[i];
                    let dvy = vy[j] - vy[i];
                    let inc = Increments {
                        dn: (dvx * nx + dvy * ny) * dt,
                        ds: (-dvx * ny + dvy * nx - w[j] * aj - w[i] * ai) * dt,
                        dtheta: (w[j] - w[i]) * dt,
                    };
                    let cls = classes[c] as usize;
                    let p = &props[cls];
                    let r_min = ri.min(rj);
                    let inv_sum = 1.0 / (ri + rj);
                    let kn = contact::linear::normal_stiffness_with_reciprocal(
                        p.linear_modulus,
                        THICKNESS,
                        r_min,
                        inv_sum,
                    );
                    let ks = kn * inv_kappa[cls][0];
                    let mut fn_ =
                        contact::linear::update(kn, ks, p.friction, gap, inc.ds, &mut h.fs);
                    let mut fs = h.fs;
                    let mut m = 0.0;
                    if bonded {
                        let g = BondGeometry::with_reciprocals(
                            p,
                            THICKNESS,
                            r_min,
                            inv_sum,
                            inv_kappa[cls][1],
                        );
                        if let Some(failure) =
                            contact::parallel_bond::update(p, &g, &inc, &mut h.bond)
                        {
                            flags[k] &= !FLAG_BONDED;
                            breaks.push(RawBreak {
                                contact: c as u32,
                                failure,
                            });
                        }
                        fn_ += h.bond.fn_;
                        fs += h.bond.fs;
                        m = h.bond.m;
                    }
                    // Force on j: fn n + fs t with t = (-ny, nx); torques per physics 1.2.
                    out[k] = [
                        fn_ * nx - fs * ny,
                        fn_ * ny + fs * nx,
                        -ai * fs - m,
                        -aj * fs + m,
                    ];
                }
            });
    }

    /// Particle-platen contacts (serial: a few per cent of the particles at most).
    pub(super) fn wall_forces(&mut self) {
        let nc = self.pairs.len();
        let mut fb = 0.0;
        let mut ft = 0.0;
        let dt = self.dt;
        for (k, wc) in self.walls.iter_mut().enumerate() {
            let p = wc.particle as usize;
            let props = &self.props[self.particle_class[p] as usize];
            let kn = contact::wall::normal_stiffness(props.linear_modulus, THICKNESS);
            let ks = contact::linear::shear_stiffness(kn, props.linear_stiffness_ratio);
            // n points from the wall into the particle: +y at the bottom, -y at the top.
            let (ny, dist) = if wc.side == 0 {
                (1.0, self.y[p] - self.platens.bottom)
            } else {
                (-1.0, self.platens.top - self.y[p])
            };
            let gap = dist - self.radius[p];
            // t = (-ny, 0); the particle's contact point lies at -dist n from its centre. The
            // walls move along n only, so only the particle adds to the slip.
            let vt = -self.vx[p] * ny;
            let ds = (vt - self.omega[p] * dist) * dt;
            let fn_ = contact::wall::update(kn, ks, self.platen_friction, gap, ds, &mut wc.fs);
            wc.fn_ = fn_;
            let fs = wc.fs;
            self.out[nc + k] = [-fs * ny, fn_ * ny, 0.0, -dist * fs];
            if wc.side == 0 {
                fb += fn_;
            } else {
                ft += fn_;
            }
        }
        self.platens.force = (fb, ft);
    }

    /// Turns this step's raw breaks into events (contact order) and updates the bond states.
    pub(super) fn resolve_breaks(&mut self) {
        for b in 0..self.break_bufs.len() {
            for k in 0..self.break_bufs[b].len() {
                let raw = self.break_bufs[b][k];
                let c = raw.contact as usize;
                let bond = self.bond_of[c];
                debug_assert_ne!(bond, NO_BOND);
                self.bond_state[bond as usize] = raw.failure.mode.state_code();
                let [i, j] = self.pairs[c];
                let (iu, ju) = (i as usize, j as usize);
                let dx = self.x[ju] - self.x[iu];
                let dy = self.y[ju] - self.y[iu];
                let d = dx.hypot(dy);
                let gap = d - self.radius[iu] - self.radius[ju];
                let s = (self.radius[iu] + 0.5 * gap) / d;
                let p = &self.props[self.class[c] as usize];
                let rbar = p.radius_multiplier * self.radius[iu].min(self.radius[ju]);
                let spec = self.bond_pairs[bond as usize];
                self.pending.push(BreakEvent {
                    step: self.step,
                    time: self.time,
                    bond,
                    i: spec[0],
                    j: spec[1],
                    class: ContactClass::from_index(self.class[c] as u32)
                        .unwrap_or(ContactClass::Mortar),
                    mode: raw.failure.mode,
                    x: self.x[iu] + s * dx,
                    y: self.y[iu] + s * dy,
                    normal_angle: dy.atan2(dx),
                    width: 2.0 * rbar,
                    sigma: raw.failure.sigma,
                    tau: raw.failure.tau,
                });
            }
        }
    }
}
