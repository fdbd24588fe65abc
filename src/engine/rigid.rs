//! Rigid aggregates (PFC clumps): each aggregate's particles move as one rigid body; and
//! affine aggregates, rigid bodies that also carry one uniform strain.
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
//!
//! Affine aggregates (`loading.affine_aggregates`, a pseudo-rigid body in the sense of Cohen
//! and Muncaster) keep every contact and bond inside the aggregate, computed by the contact
//! phase like any other, but constrain the members to `x = c + R(theta) (I + eps) X`: a rigid
//! motion plus three strain modes in the body frame, `X` the member's offset at rest in the
//! body's principal axes. The two stretches move a point by `(X, 0)` and `(0, Y)`; the shear
//! mode by `((1 + c) Y, (1 - c) X)` with `c = (Ixx - Iyy) / (Ixx + Iyy)` (I.. = sum m X X):
//! the plain symmetric shear `(Y, X)` of an elongated body carries angular momentum, and this
//! one does not, so translation, rotation and the three strain modes are orthogonal in the
//! mass metric and each has its own generalised mass (`sum m |mode|^2`). The strain is driven
//! by the virtual work of the members' forces, internal ones included (that is the
//! aggregate's stiffness), and damped locally like any degree of freedom. The particle-scale
//! vibrations of the stiff aggregate lattice, which set the faithful time step, are gone; its
//! stiffness is kept, in the affine (upper-bound) form. Strains are small, so the inertial
//! coupling between rotation and strain that is of first order in the strain is left out.
//! The amplitudes are kept in the order (exx, eyy, shear) everywhere.

use super::{Engine, PARTICLE_CHUNK, integrate::damp};
use crate::specimen::{Phase, Specimen};
use rayon::prelude::*;

/// `body_of` value of a particle that is not part of a rigid body.
pub(super) const NO_BODY: u32 = u32::MAX;

/// The aggregate bodies (rigid or affine) and their members.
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
    /// Affine bodies: internal contacts are computed and every body carries a strain.
    pub affine: bool,
    /// Per body: theta at rest (its principal-axis angle for affine bodies, 0 for rigid ones);
    /// members' own rotation is theta - theta0.
    theta0: Vec<f64>,
    /// Per body (affine): amplitudes, rates and generalised masses of the three strain modes.
    pub strain: Vec<Strain>,
}

/// The strain degrees of freedom of one affine body, in its body frame.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Strain {
    pub e: [f64; 3],
    pub rate: [f64; 3],
    /// Generalised masses of the three modes over the members.
    pub mass: [f64; 3],
    /// The shear mode's coefficient `c` (module docs).
    pub c: f64,
}

impl Strain {
    /// The displacement per unit of strain mode a (exx, eyy, shear) of a point at body-frame
    /// offset (x, y).
    #[inline]
    pub(super) fn mode(&self, a: usize, x: f64, y: f64) -> (f64, f64) {
        match a {
            0 => (x, 0.0),
            1 => (0.0, y),
            _ => ((1.0 + self.c) * y, (1.0 - self.c) * x),
        }
    }

    /// The displacement of the point at body-frame offset (x, y) for the strain `e`.
    #[inline]
    fn displacement(&self, e: &[f64; 3], x: f64, y: f64) -> (f64, f64) {
        (
            e[0] * x + (1.0 + self.c) * e[2] * y,
            (1.0 - self.c) * e[2] * x + e[1] * y,
        )
    }
}

impl Bodies {
    /// One body per aggregate id among the aggregate particles, from the particles' masses;
    /// rigid, or affine when `affine`, with the particles that `core` marks as members (all
    /// aggregate particles, or each aggregate's core: [`core_members`]).
    pub(super) fn new(specimen: &Specimen, mass: &[f64], affine: bool, core: &[bool]) -> Bodies {
        let p = &specimen.particles;
        let n = p.len();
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
            affine,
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
            // An affine body's frame lies along its principal axes, so the generalised masses
            // of its strain modes are diagonal; a rigid body's frame is the global one.
            let phi = if affine {
                let (mut ixx, mut iyy, mut ixy) = (0.0, 0.0, 0.0);
                for &k in ms {
                    let k = k as usize;
                    let (ox, oy) = (p.x[k] - cx, p.y[k] - cy);
                    ixx += mass[k] * ox * ox;
                    iyy += mass[k] * oy * oy;
                    ixy += mass[k] * ox * oy;
                }
                0.5 * (2.0 * ixy).atan2(ixx - iyy)
            } else {
                0.0
            };
            let (sp, cp) = phi.sin_cos();
            let mut inertia = 0.0;
            let mut strain = Strain::default();
            if affine {
                let (mut ixx, mut iyy) = (0.0, 0.0);
                for &k in ms {
                    let k = k as usize;
                    let (gx, gy) = (p.x[k] - cx, p.y[k] - cy);
                    let (ox, oy) = (cp * gx + sp * gy, -sp * gx + cp * gy);
                    ixx += mass[k] * ox * ox;
                    iyy += mass[k] * oy * oy;
                }
                strain.c = if ixx + iyy > 0.0 {
                    (ixx - iyy) / (ixx + iyy)
                } else {
                    0.0
                };
            }
            for &k in ms {
                let k = k as usize;
                let (gx, gy) = (p.x[k] - cx, p.y[k] - cy);
                let (ox, oy) = if affine {
                    (cp * gx + sp * gy, -sp * gx + cp * gy)
                } else {
                    (gx, gy)
                };
                bodies.off_x[k] = ox;
                bodies.off_y[k] = oy;
                let r = p.radius[k];
                inertia += mass[k] * (0.5 * r * r + ox * ox + oy * oy);
                for a in 0..3 {
                    let (ux, uy) = strain.mode(a, ox, oy);
                    strain.mass[a] += mass[k] * (ux * ux + uy * uy);
                }
            }
            bodies.x.push(cx);
            bodies.y.push(cy);
            bodies.mass.push(m);
            bodies.inertia.push(inertia);
            bodies.theta.push(phi);
            bodies.theta0.push(phi);
            bodies.sin.push(sp);
            bodies.cos.push(cp);
            bodies.strain.push(strain);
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

    /// An affine body's strain state: the amplitudes of its two stretches and its shear
    /// mode, then their rates, one entry per body (all empty for rigid bodies).
    pub(super) fn strain_state(&self) -> [Vec<f64>; 6] {
        if !self.affine {
            return Default::default();
        }
        std::array::from_fn(|a| {
            self.strain
                .iter()
                .map(|s| if a < 3 { s.e[a] } else { s.rate[a - 3] })
                .collect()
        })
    }

    /// Sets the strain state [`Bodies::strain_state`] gave. Err(message) when it does not fit.
    pub(super) fn set_strain_state(&mut self, s: [&[f64]; 6]) -> Result<(), String> {
        let names = ["exx", "eyy", "exy", "rate_exx", "rate_eyy", "rate_exy"];
        let want = if self.affine { self.len() } else { 0 };
        if let Some(a) = (0..6).find(|&a| s[a].len() != want) {
            return Err(if self.affine {
                format!(
                    "`body_{}` has {} entries, the specimen {want} affine aggregates",
                    names[a],
                    s[a].len()
                )
            } else {
                "the state has affine aggregates, the pipeline has loading.affine_aggregates off"
                    .to_string()
            });
        }
        for (b, st) in self.strain.iter_mut().enumerate().take(want) {
            for a in 0..3 {
                st.e[a] = s[a][b];
                st.rate[a] = s[a + 3][b];
            }
        }
        Ok(())
    }

    /// Members of body `b`.
    pub(super) fn members(&self, b: usize) -> &[u32] {
        &self.members[self.start[b] as usize..self.start[b + 1] as usize]
    }

    /// Body-frame offset of particle k, strained (affine bodies), rotated to the current
    /// orientation of its body.
    pub(super) fn arm(&self, k: usize) -> (f64, f64) {
        let b = self.body_of[k] as usize;
        let (c, s) = (self.cos[b], self.sin[b]);
        let (ox, oy) = self.strained_offset(k);
        (c * ox - s * oy, s * ox + c * oy)
    }

    /// Body-frame offset of member k at rest, `X`.
    pub(super) fn offset(&self, k: usize) -> (f64, f64) {
        (self.off_x[k], self.off_y[k])
    }

    /// Body-frame offset of member k with its body's strain, `(I + eps) X`.
    #[inline]
    fn strained_offset(&self, k: usize) -> (f64, f64) {
        let (ox, oy) = (self.off_x[k], self.off_y[k]);
        if !self.affine {
            return (ox, oy);
        }
        let st = &self.strain[self.body_of[k] as usize];
        let (ux, uy) = st.displacement(&st.e, ox, oy);
        (ox + ux, oy + uy)
    }

    /// True when i and j belong to the same body (their contact is internal).
    #[inline]
    pub(super) fn same(&self, i: usize, j: usize) -> bool {
        let b = self.body_of[i];
        b != NO_BODY && b == self.body_of[j]
    }

    /// True when the contact of i and j is never built: both in one rigid body (an affine
    /// body keeps its internal contacts, they are its stiffness).
    #[inline]
    pub(super) fn skips(&self, i: usize, j: usize) -> bool {
        !self.affine && self.same(i, j)
    }
}

/// Per particle: whether it belongs to its aggregate's body. Every aggregate particle for
/// `shell` 0; else those more than `shell` bond hops from the aggregate's boundary, where an
/// aggregate particle bonded to a particle outside its aggregate is hop 1 and each bond inside
/// the aggregate adds one (an aggregate particle the boundary cannot reach is in the core).
pub(super) fn core_members(specimen: &Specimen, shell: u32) -> Vec<bool> {
    let p = &specimen.particles;
    let n = p.len();
    let inside = |k: usize| p.phase[k] == Phase::Aggregate && p.aggregate_id[k] >= 0;
    if shell == 0 {
        return (0..n).map(inside).collect();
    }
    let b = &specimen.bonds;
    let (start, adj) = crate::specimen::phases::bond_adjacency(n, &b.i, &b.j);
    let same = |k: usize, o: usize| inside(o) && p.aggregate_id[o] == p.aggregate_id[k];
    let mut hops = vec![u32::MAX; n];
    let mut front: Vec<usize> = (0..n)
        .filter(|&k| {
            inside(k)
                && adj[start[k]..start[k + 1]]
                    .iter()
                    .any(|&o| !same(k, o as usize))
        })
        .collect();
    for &k in &front {
        hops[k] = 1;
    }
    let mut depth = 1;
    while depth < shell && !front.is_empty() {
        let mut next = Vec::new();
        for &k in &front {
            for &o in &adj[start[k]..start[k + 1]] {
                let o = o as usize;
                if same(k, o) && hops[o] == u32::MAX {
                    hops[o] = depth + 1;
                    next.push(o);
                }
            }
        }
        front = next;
        depth += 1;
    }
    (0..n).map(|k| inside(k) && hops[k] > shell).collect()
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
        let affine = bd.affine;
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
            bd.strain.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(
                |(b, ((x, y, th, vx, vy, w), (cos, sin, bfx, bfy, m, inertia), strain))| {
                    let (c, s) = (*cos, *sin);
                    let (mut f0, mut f1, mut t) = (0.0, 0.0, 0.0);
                    // Virtual work of the members' forces on the strain modes (body frame).
                    let mut q = [0.0f64; 3];
                    let st = *strain;
                    for &k in &members[start[b] as usize..start[b + 1] as usize] {
                        let k = k as usize;
                        let (mut ox, mut oy) = (off_x[k], off_y[k]);
                        if affine {
                            let (bx, by) = (c * fx[k] + s * fy[k], -s * fx[k] + c * fy[k]);
                            for (a, qa) in q.iter_mut().enumerate() {
                                let (ux, uy) = st.mode(a, ox, oy);
                                *qa += bx * ux + by * uy;
                            }
                            let (ux, uy) = st.displacement(&st.e, ox, oy);
                            (ox, oy) = (ox + ux, oy + uy);
                        }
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
                    if affine {
                        let Strain { e, rate, mass, .. } = strain;
                        for (a, &qa) in q.iter().enumerate() {
                            rate[a] += dt * damp(qa, rate[a], alpha) / mass[a];
                            e[a] += dt * rate[a];
                        }
                    }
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
                    th[i] = bd.theta[b] - bd.theta0[b];
                    vx[i] = bd.vx[b] - bd.omega[b] * ay;
                    vy[i] = bd.vy[b] + bd.omega[b] * ax;
                    if bd.affine {
                        // The strain rate's velocity, R(theta) (d eps/dt) X.
                        let st = &bd.strain[b];
                        let (ux, uy) = st.displacement(&st.rate, bd.off_x[k], bd.off_y[k]);
                        let (c, s) = (bd.cos[b], bd.sin[b]);
                        vx[i] += c * ux - s * uy;
                        vy[i] += s * ux + c * uy;
                    }
                    w[i] = bd.omega[b];
                    let (dx, dy) = (x[i] - x_ref[k], y[i] - y_ref[k]);
                    max2 = max2.max(dx * dx + dy * dy);
                }
                max2
            })
            .reduce(|| 0.0, f64::max)
    }
}
