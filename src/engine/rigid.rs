//! Rigid aggregates (PFC clumps): each aggregate's particles move as one rigid body.
//!
//! Contacts and bonds inside one aggregate are never built, so the stiff 100 GPa aggregate
//! springs leave the time step (physics reference 4.4a). The boundary particles keep their
//! contacts and ITZ-1 bonds with the mortar: the contact phase computes their forces as for
//! any particle, the gather sums them per particle, and then each body sums its members'
//! forces and moments (about its centroid, in member order), is damped and integrated like a
//! disk, and puts its members back at their body-frame offsets with the rigid velocity
//! `V + omega x r`. Member particles carry zero inverse mass, so the per-particle pass leaves
//! their velocities alone. Every sum has a fixed order, so the state stays bitwise identical
//! for any thread count.

use super::{Engine, PARTICLE_CHUNK, integrate::damp};
use crate::specimen::{Phase, Specimen};
use rayon::prelude::*;

/// `body_of` value of a particle that is not part of a rigid body.
pub(super) const NO_BODY: u32 = u32::MAX;

/// The rigid aggregate bodies and their members.
#[derive(Debug, Clone, Default)]
pub(super) struct Bodies {
    /// Per particle: its body, or `NO_BODY`.
    pub body_of: Vec<u32>,
    /// Per particle: offset from its body's centroid in the body frame (m); 0 if free.
    off_x: Vec<f64>,
    off_y: Vec<f64>,
    /// Members of body b: `members[start[b]..start[b + 1]]`, increasing particle index.
    start: Vec<u32>,
    members: Vec<u32>,
    // Per body.
    x: Vec<f64>,
    y: Vec<f64>,
    theta: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    omega: Vec<f64>,
    pub mass: Vec<f64>,
    pub inertia: Vec<f64>,
    /// Net force of the last step (for the unbalanced-force ratio).
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    /// cos and sin of theta, refreshed after each integration.
    cos: Vec<f64>,
    sin: Vec<f64>,
}

impl Bodies {
    /// One rigid body per aggregate id among the aggregate particles, from the particles'
    /// masses.
    pub(super) fn new(specimen: &Specimen, mass: &[f64]) -> Bodies {
        let p = &specimen.particles;
        let n = p.len();
        let core: Vec<bool> = (0..n)
            .map(|k| p.phase[k] == Phase::Aggregate && p.aggregate_id[k] >= 0)
            .collect();
        let mut ids: Vec<i32> = (0..n)
            .filter(|&k| core[k])
            .map(|k| p.aggregate_id[k])
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let nb = ids.len();
        let mut body_of = vec![NO_BODY; n];
        let mut count = vec![0u32; nb + 1];
        for (k, body) in body_of.iter_mut().enumerate() {
            if core[k]
                && let Ok(b) = ids.binary_search(&p.aggregate_id[k])
            {
                *body = b as u32;
                count[b + 1] += 1;
            }
        }
        for b in 0..nb {
            count[b + 1] += count[b];
        }
        let start = count.clone();
        let mut members = vec![0u32; start[nb] as usize];
        let mut fill = start[..nb].to_vec();
        for (k, &b) in body_of.iter().enumerate() {
            if b != NO_BODY {
                members[fill[b as usize] as usize] = k as u32;
                fill[b as usize] += 1;
            }
        }
        let mut bodies = Bodies {
            body_of,
            off_x: vec![0.0; n],
            off_y: vec![0.0; n],
            start,
            members,
            ..Bodies::default()
        };
        for b in 0..nb {
            let ms = &bodies.members[bodies.start[b] as usize..bodies.start[b + 1] as usize];
            let (mut m, mut mx, mut my) = (0.0, 0.0, 0.0);
            for &k in ms {
                let k = k as usize;
                m += mass[k];
                mx += mass[k] * p.x[k];
                my += mass[k] * p.y[k];
            }
            let (cx, cy) = (mx / m, my / m);
            let mut inertia = 0.0;
            for &k in ms {
                let k = k as usize;
                let (ox, oy) = (p.x[k] - cx, p.y[k] - cy);
                bodies.off_x[k] = ox;
                bodies.off_y[k] = oy;
                let r = p.radius[k];
                inertia += mass[k] * (0.5 * r * r + ox * ox + oy * oy);
            }
            bodies.x.push(cx);
            bodies.y.push(cy);
            bodies.mass.push(m);
            bodies.inertia.push(inertia);
            bodies.theta.push(0.0);
            bodies.sin.push(0.0);
            bodies.cos.push(1.0);
        }
        for v in [
            &mut bodies.vx,
            &mut bodies.vy,
            &mut bodies.omega,
            &mut bodies.fx,
            &mut bodies.fy,
        ] {
            v.resize(nb, 0.0);
        }
        bodies
    }

    pub(super) fn len(&self) -> usize {
        self.x.len()
    }

    /// The per-body state a step carries to the next: position, angle, velocities and the
    /// last net force, in that order (mass, inertia and offsets come from the specimen).
    pub(super) fn state(&self) -> [&Vec<f64>; 8] {
        [
            &self.x,
            &self.y,
            &self.theta,
            &self.vx,
            &self.vy,
            &self.omega,
            &self.fx,
            &self.fy,
        ]
    }

    /// Sets the state [`Bodies::state`] gave; the orientation's sin and cos are recomputed
    /// exactly as the integration computes them. Err(name) when a length does not fit.
    pub(super) fn set_state(&mut self, s: [&[f64]; 8]) -> Result<(), String> {
        let nb = self.len();
        let names = ["x", "y", "theta", "vx", "vy", "omega", "fx", "fy"];
        if let Some(k) = (0..8).find(|&k| s[k].len() != nb) {
            return Err(format!(
                "`body_{}` has {} entries, the specimen {nb} rigid aggregates",
                names[k],
                s[k].len()
            ));
        }
        for (dst, src) in [
            &mut self.x,
            &mut self.y,
            &mut self.theta,
            &mut self.vx,
            &mut self.vy,
            &mut self.omega,
            &mut self.fx,
            &mut self.fy,
        ]
        .into_iter()
        .zip(s)
        {
            dst.copy_from_slice(src);
        }
        for b in 0..nb {
            (self.sin[b], self.cos[b]) = self.theta[b].sin_cos();
        }
        Ok(())
    }

    /// Members of body `b`.
    pub(super) fn members(&self, b: usize) -> &[u32] {
        &self.members[self.start[b] as usize..self.start[b + 1] as usize]
    }

    /// Body-frame offset of particle k, rotated to the current orientation of its body.
    pub(super) fn arm(&self, k: usize) -> (f64, f64) {
        let b = self.body_of[k] as usize;
        let (c, s) = (self.cos[b], self.sin[b]);
        let (ox, oy) = (self.off_x[k], self.off_y[k]);
        (c * ox - s * oy, s * ox + c * oy)
    }

    /// True when i and j belong to the same body (their contact is internal).
    #[inline]
    pub(super) fn same(&self, i: usize, j: usize) -> bool {
        let b = self.body_of[i];
        b != NO_BODY && b == self.body_of[j]
    }

    /// True when the contact of i and j is never built: both in one rigid body.
    #[inline]
    pub(super) fn skips(&self, i: usize, j: usize) -> bool {
        self.same(i, j)
    }
}

impl Engine {
    /// Integrates the bodies from their members' gathered forces and moves the members. Runs
    /// after the per-particle gather (which leaves members' velocities untouched); returns
    /// the largest squared member displacement since the last rebuild.
    pub(super) fn integrate_bodies(&mut self) -> f64 {
        let Some(bd) = self.bodies.as_mut() else {
            return 0.0;
        };
        let (dt, alpha) = (self.dt, self.damping);
        let (fx, fy, tq) = (&self.fx[..], &self.fy[..], &self.torque[..]);
        let (start, members) = (&bd.start[..], &bd.members[..]);
        let (off_x, off_y) = (&bd.off_x[..], &bd.off_y[..]);
        (
            (
                bd.x.par_iter_mut(),
                bd.y.par_iter_mut(),
                bd.theta.par_iter_mut(),
                bd.vx.par_iter_mut(),
                bd.vy.par_iter_mut(),
                bd.omega.par_iter_mut(),
            ),
            (
                bd.cos.par_iter_mut(),
                bd.sin.par_iter_mut(),
                bd.fx.par_iter_mut(),
                bd.fy.par_iter_mut(),
                bd.mass.par_iter(),
                bd.inertia.par_iter(),
            ),
        )
            .into_par_iter()
            .enumerate()
            .for_each(
                |(b, ((x, y, th, vx, vy, w), (cos, sin, bfx, bfy, m, inertia)))| {
                    let (c, s) = (*cos, *sin);
                    let (mut f0, mut f1, mut t) = (0.0, 0.0, 0.0);
                    for &k in &members[start[b] as usize..start[b + 1] as usize] {
                        let k = k as usize;
                        let (ox, oy) = (off_x[k], off_y[k]);
                        let (ax, ay) = (c * ox - s * oy, s * ox + c * oy);
                        f0 += fx[k];
                        f1 += fy[k];
                        t += tq[k] + ax * fy[k] - ay * fx[k];
                    }
                    *bfx = f0;
                    *bfy = f1;
                    *vx += dt * damp(f0, *vx, alpha) / m;
                    *vy += dt * damp(f1, *vy, alpha) / m;
                    *w += dt * damp(t, *w, alpha) / inertia;
                    *x += dt * *vx;
                    *y += dt * *vy;
                    *th += dt * *w;
                    (*sin, *cos) = th.sin_cos();
                },
            );
        let bd = self.bodies.as_ref().expect("bodies checked above");
        let (x_ref, y_ref) = (&self.x_ref[..], &self.y_ref[..]);
        const C: usize = PARTICLE_CHUNK;
        (
            self.x.par_chunks_mut(C),
            self.y.par_chunks_mut(C),
            self.theta.par_chunks_mut(C),
            self.vx.par_chunks_mut(C),
            self.vy.par_chunks_mut(C),
            self.omega.par_chunks_mut(C),
        )
            .into_par_iter()
            .enumerate()
            .map(|(chunk, (x, y, th, vx, vy, w))| {
                let p0 = chunk * C;
                let mut max2 = 0.0f64;
                for i in 0..x.len() {
                    let k = p0 + i;
                    let b = bd.body_of[k];
                    if b == NO_BODY {
                        continue;
                    }
                    let b = b as usize;
                    let (ax, ay) = bd.arm(k);
                    x[i] = bd.x[b] + ax;
                    y[i] = bd.y[b] + ay;
                    th[i] = bd.theta[b];
                    vx[i] = bd.vx[b] - bd.omega[b] * ay;
                    vy[i] = bd.vy[b] + bd.omega[b] * ax;
                    w[i] = bd.omega[b];
                    let (dx, dy) = (x[i] - x_ref[k], y[i] - y_ref[k]);
                    max2 = max2.max(dx * dx + dy * dy);
                }
                max2
            })
            .reduce(|| 0.0, f64::max)
    }
}
