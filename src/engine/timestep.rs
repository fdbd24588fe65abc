//! Critical time step (physics reference 3.3): per particle `min(sqrt(m/K_t), sqrt(I/K_r))`
//! with `K_t = sum (k_n + kb_n A) + (k_s + kb_s A)` and `K_r = sum (k_s + kb_s A) d_c^2 +
//! kb_n I` over its bonded and touching contacts; particles near the top or bottom also count
//! one platen contact (`2 E* t`, its shear stiffness, lever arm R) so seating cannot go unstable.
//! A rigid aggregate counts as one body against its members' outer springs.
//! The minimum is taken over the mortar and over the deformable aggregate particles apart, so
//! that selective mass scaling (`solver.selective_mass_scaling`) can lift the aggregate's to
//! the mortar's.
use super::rigid::NO_BODY;
use super::{Engine, FLAG_BONDED, THICKNESS};
use crate::contact::{self, BondGeometry};

impl Engine {
    /// The smallest per-particle critical time step (s), before the safety factor, over the
    /// mortar particles (and aggregate bodies) and over the deformable aggregate particles
    /// (infinite where there are none); the step of the whole is the smaller one.
    pub(super) fn critical_timesteps(&self) -> [f64; 2] {
        let ([dt, dt_aggregate], bodies) = self.critical_timesteps_by_part();
        [bodies.into_iter().fold(dt, f64::min), dt_aggregate]
    }

    /// The same, apart: the mortar particles' and the deformable aggregate particles' smallest
    /// estimates (both over particles only, infinite where there are none), and each
    /// aggregate body's own.
    pub(super) fn critical_timesteps_by_part(&self) -> ([f64; 2], Vec<f64>) {
        let n = self.x.len();
        let Springs { kt, kr } = self.particle_springs();
        let mut dt = f64::INFINITY;
        let mut dt_aggregate = f64::INFINITY;
        let aggregate = crate::material::ContactClass::Aggregate as u8;
        // On several ranks each its own particles' (their springs are complete there), then
        // the smallest over the ranks.
        let [pa, pb] = self.own_particles();
        for k in pa..pb {
            if self
                .bodies
                .as_ref()
                .is_some_and(|b| b.body_of[k] != NO_BODY)
            {
                continue; // counted with its body below
            }
            let own = if self.particle_class[k] == aggregate {
                &mut dt_aggregate
            } else {
                &mut dt
            };
            *own = own.min(self.own_timestep(k, kt[k], kr[k]));
        }
        let [dt, dt_aggregate] = self.min_over_ranks([dt, dt_aggregate]);
        let mut body_dt = Vec::new();
        if let Some(bd) = &self.bodies {
            // A rigid body: its mass against all its members' springs, its moment of inertia
            // against those springs' stiffness times the squared arm from the centroid.
            for b in 0..bd.len() {
                let mut dt = f64::INFINITY;
                let (mut kt_b, mut kr_b) = (0.0, 0.0);
                for &k in bd.members(b) {
                    let k = k as usize;
                    let (ax, ay) = bd.arm(k);
                    kt_b += kt[k];
                    kr_b += kr[k] + kt[k] * (ax * ax + ay * ay);
                }
                if kt_b > 0.0 {
                    dt = dt.min((bd.mass[b] / kt_b).sqrt());
                }
                if kr_b > 0.0 {
                    dt = dt.min((bd.inertia[b] / kr_b).sqrt());
                }
                body_dt.push(dt);
            }
        }
        let any_body = body_dt.iter().any(|d| d.is_finite());
        if dt.is_finite() || dt_aggregate.is_finite() || any_body {
            ([dt, dt_aggregate], body_dt)
        } else {
            // No contact anywhere: a lone particle against a platen is the stiffest case.
            let lone = (0..n)
                .map(|k| {
                    let p = &self.props[self.particle_class[k] as usize];
                    let kn = contact::wall::normal_stiffness(p.linear_modulus, THICKNESS);
                    (self.mass[k] / kn).sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            ([lone, f64::INFINITY], body_dt)
        }
    }

    /// The springs each particle is held by: on several ranks, each own particle's, from
    /// every rank's contacts.
    fn particle_springs(&self) -> Springs {
        let n = self.x.len();
        let mut kt = vec![0.0f64; n];
        let mut kr = vec![0.0f64; n];
        let mut add = |k: usize, [t, r]: [f64; 2]| {
            kt[k] += t;
            kr[k] += r;
        };
        if !self.add_contact_terms(|c| self.spring_terms(c), &mut add) {
            for c in 0..self.pairs.len() {
                for (k, v) in self.spring_terms(c).into_iter().flatten() {
                    add(k, v);
                }
            }
        }
        let (_, _, ymin, ymax) = super::bbox(&self.x, &self.y, &self.radius);
        let [pa, pb] = self.own_particles();
        for k in pa..pb {
            let r = self.radius[k];
            if self.y[k] - r < ymin + self.skin || self.y[k] + r > ymax - self.skin {
                let p = &self.props[self.particle_class[k] as usize];
                let kn = contact::wall::normal_stiffness(p.linear_modulus, THICKNESS);
                let ks = contact::linear::shear_stiffness(kn, p.linear_stiffness_ratio);
                kt[k] += kn + ks;
                kr[k] += ks * r * r;
            }
        }
        Springs { kt, kr }
    }

    /// What the contact at `c` adds to its two particles' springs (translational, rotational);
    /// nothing for an open unbonded contact.
    fn spring_terms(&self, c: usize) -> [Option<(usize, [f64; 2])>; 2] {
        let [i, j] = self.pairs[c];
        let (i, j) = (i as usize, j as usize);
        let gap = self.gap(i, j);
        let bonded = self.flags[c] & FLAG_BONDED != 0;
        if !bonded && self.linear_gap(c) >= 0.0 {
            return [None, None];
        }
        let (ri, rj) = (self.radius[i], self.radius[j]);
        let p = &self.props[self.class[c] as usize];
        // Bonded contacts may close later, so their linear springs always count.
        let mut kn = contact::linear::normal_stiffness(p.linear_modulus, THICKNESS, ri, rj);
        let mut ks = contact::linear::shear_stiffness(kn, p.linear_stiffness_ratio);
        let mut krot = 0.0;
        if bonded {
            let g = BondGeometry::new(p, THICKNESS, ri, rj);
            kn += g.kn_a;
            ks += g.ks_a;
            krot = g.kn_i;
        }
        [(i, ri + 0.5 * gap), (j, rj + 0.5 * gap)]
            .map(|(k, r)| Some((k, [kn + ks, ks * r * r + krot])))
    }

    /// Particle `k`'s own stable step `min(sqrt(m/K_t), sqrt(I/K_r))` (s; infinite without
    /// springs).
    fn own_timestep(&self, k: usize, kt: f64, kr: f64) -> f64 {
        let mut dt = f64::INFINITY;
        if kt > 0.0 {
            dt = dt.min((self.mass[k] / kt).sqrt());
        }
        if kr > 0.0 {
            let r = self.radius[k];
            dt = dt.min((0.5 * self.mass[k] * r * r / kr).sqrt());
        }
        dt
    }

    /// Selective mass scaling (`solver.selective_mass_scaling`): every free aggregate
    /// particle whose own stable step is below `target` (s) is made heavier by the factor
    /// that lifts it just above `target`; mass and moment of inertia scale alike (the moment
    /// of inertia follows the mass). Returns the number of particles scaled and the mass
    /// added as a fraction of the free aggregate particles' mass.
    pub(super) fn scale_aggregate_masses(&mut self, target: f64) -> (usize, f64) {
        let Springs { kt, kr } = self.particle_springs();
        let aggregate = crate::material::ContactClass::Aggregate as u8;
        let n = self.x.len();
        let free = |e: &Engine, k: usize| {
            e.bodies.as_ref().is_none_or(|b| b.body_of[k] == NO_BODY)
                && e.particle_class[k] == aggregate
        };
        // Each particle's factor (0 where it is not scaled), from its owner's springs.
        let mut factor = vec![0.0f64; n];
        let [pa, pb] = self.own_particles();
        for k in (pa..pb).filter(|&k| free(self, k)) {
            let own = self.own_timestep(k, kt[k], kr[k]);
            if own < target {
                // The step grows with sqrt(m); the margin keeps rounding from landing the
                // particle a hair below the target (one substep more).
                factor[k] = (target / own).powi(2) * (1.0 + 1e-9);
            }
        }
        drop((kt, kr));
        self.share_particle_values(&mut factor);
        let (mut scaled, mut before, mut added) = (0, 0.0, 0.0);
        for (k, &s) in factor.iter().enumerate() {
            if !free(self, k) {
                continue;
            }
            before += self.mass[k];
            if s > 0.0 {
                added += (s - 1.0) * self.mass[k];
                self.mass[k] *= s;
                (self.inv_mass[k], self.inv_inertia[k]) = self.free_inverse(k);
                scaled += 1;
            }
        }
        (scaled, if before > 0.0 { added / before } else { 0.0 })
    }
}

/// Per particle, the translational and rotational stiffness of its springs (`K_t`, `K_r`).
struct Springs {
    kt: Vec<f64>,
    kr: Vec<f64>,
}
