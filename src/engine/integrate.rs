//! Gather, damping, integration and the divergence guard, in parallel over fixed-size particle
//! chunks. Each particle adds the slots it receives as j (and its platen slots) to its i-side
//! sum in slot order, so the sums are the same whatever the number of threads.
use super::{Engine, MAX_STEP_FRACTION, PARTICLE_CHUNK};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Per-chunk reductions (max only, so the result is order-independent).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Partial {
    /// Largest squared displacement since the last rebuild.
    max_disp2: f64,
    /// Some particle moved more than `MAX_STEP_FRACTION` of its radius in one step.
    too_fast: bool,
    /// A non-finite value or a particle outside the domain was seen.
    bad: bool,
}

/// Local non-viscous damping of one component: `F - alpha |F| sign(v)`.
#[inline]
pub(super) fn damp(f: f64, v: f64, alpha: f64) -> f64 {
    // sign(v) |F| as one sign copy: the same value as `f.abs() * v.signum()` for v != 0
    // (and v NaN, caught by the guard), without signum's branches.
    let d = alpha * f.abs();
    if v == 0.0 { f } else { f - d.copysign(v) }
}

impl Engine {
    /// Sums contact forces per particle, damps, and advances velocities and positions.
    pub(super) fn gather_integrate(&mut self) -> Result<()> {
        let dt = self.dt;
        let alpha = self.damping;
        let dom = self.domain;
        let adj_start = &self.adj_start[..];
        let adj = &self.adj[..];
        let out = &self.out[..];
        let inv_m = &self.inv_mass[..];
        let inv_i = &self.inv_inertia[..];
        let r = &self.radius[..];
        let x_ref = &self.x_ref[..];
        let y_ref = &self.y_ref[..];
        const C: usize = PARTICLE_CHUNK;
        let lim2 = MAX_STEP_FRACTION * MAX_STEP_FRACTION;
        (
            (
                self.x.par_chunks_mut(C),
                self.y.par_chunks_mut(C),
                self.theta.par_chunks_mut(C),
                self.vx.par_chunks_mut(C),
                self.vy.par_chunks_mut(C),
                self.omega.par_chunks_mut(C),
            ),
            (
                self.fx.par_chunks_mut(C),
                self.fy.par_chunks_mut(C),
                self.torque.par_chunks_mut(C),
                self.partials.par_iter_mut(),
            ),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(chunk, ((x, y, th, vx, vy, w), (fxs, fys, tqs, part)))| {
                let p0 = chunk * C;
                let p1 = p0 + x.len();
                let mut acc = Partial::default();
                // Every array cut to the chunk first, so the loop carries no bounds checks.
                let particles = x
                    .iter_mut()
                    .zip(y.iter_mut())
                    .zip(th.iter_mut())
                    .zip(vx.iter_mut().zip(vy.iter_mut()).zip(w.iter_mut()))
                    .zip(fxs.iter_mut().zip(fys.iter_mut()).zip(tqs.iter_mut()))
                    .zip(inv_m[p0..p1].iter().zip(&inv_i[p0..p1]).zip(&r[p0..p1]))
                    .zip(x_ref[p0..p1].iter().zip(&y_ref[p0..p1]))
                    .zip(adj_start[p0..p1].iter().zip(&adj_start[p0 + 1..p1 + 1]));
                for (
                    ((((((x, y), th), ((vx, vy), w)), ((fx, fy), tq)), ((im, ii), r)), (xr, yr)),
                    (a, b),
                ) in particles
                {
                    // The in-chunk sums came from the contact phase; add the cross and platen
                    // slots in adjacency order.
                    let mut f = [*fx, *fy];
                    let mut t = *tq;
                    for &e in &adj[*a as usize..*b as usize] {
                        let o = &out[e as usize];
                        f[0] += o[0];
                        f[1] += o[1];
                        t += o[2];
                    }
                    *fx = f[0];
                    *fy = f[1];
                    *tq = t;
                    *vx += dt * damp(f[0], *vx, alpha) * im;
                    *vy += dt * damp(f[1], *vy, alpha) * im;
                    *w += dt * damp(t, *w, alpha) * ii;
                    *x += dt * *vx;
                    *y += dt * *vy;
                    *th += dt * *w;
                    let ddx = *x - xr;
                    let ddy = *y - yr;
                    acc.max_disp2 = acc.max_disp2.max(ddx * ddx + ddy * ddy);
                    let v2 = (*vx * *vx + *vy * *vy) * (dt * dt);
                    // Multiplied out (no division per particle): step^2 > limit^2 r^2.
                    acc.too_fast |= v2 > lim2 * (r * r);
                    // Written so that NaN fails every comparison and counts as bad.
                    let inside =
                        *x > dom[0] && *x < dom[1] && *y > dom[2] && *y < dom[3] && w.is_finite();
                    acc.bad |= !inside || v2.is_nan();
                }
                *part = acc;
            });
        let mut max_disp2 = 0.0f64;
        let mut bad = false;
        for p in &self.partials {
            max_disp2 = max_disp2.max(p.max_disp2);
            bad |= p.bad || p.too_fast;
        }
        self.max_disp = max_disp2.sqrt();
        if bad {
            return Err(self.diagnose());
        }
        Ok(())
    }

    /// Names the first offending particle and the likely cause (off the hot path).
    fn diagnose(&self) -> Error {
        let dom = self.domain;
        let advice = format!(
            "the time step ({:.3e} s, critical estimate {:.3e} s) is too large or the contact \
             stiffness too high for the particle masses; lower loading.timestep_safety, raise \
             loading.density_scaling, or check the moduli",
            self.dt, self.dt_critical
        );
        for k in 0..self.x.len() {
            let finite = [self.x[k], self.y[k], self.vx[k], self.vy[k], self.omega[k]]
                .iter()
                .all(|v| v.is_finite());
            if !finite {
                return Error::Diverged {
                    step: self.step,
                    message: format!(
                        "particle {k} has a non-finite position or velocity: {advice}"
                    ),
                };
            }
        }
        for k in 0..self.x.len() {
            if !(self.x[k] > dom[0]
                && self.x[k] < dom[1]
                && self.y[k] > dom[2]
                && self.y[k] < dom[3])
            {
                return Error::Diverged {
                    step: self.step,
                    message: format!(
                        "particle {k} at ({:.4e}, {:.4e}) m left the domain \
                         [{:.4e}, {:.4e}] x [{:.4e}, {:.4e}]: {advice}",
                        self.x[k], self.y[k], dom[0], dom[1], dom[2], dom[3]
                    ),
                };
            }
        }
        let mut worst = 0;
        let mut worst_v = 0.0;
        for k in 0..self.x.len() {
            let s = self.vx[k].hypot(self.vy[k]) * self.dt / self.radius[k];
            if s > worst_v {
                worst_v = s;
                worst = k;
            }
        }
        Error::Diverged {
            step: self.step,
            message: format!(
                "kinetic energy running away: particle {worst} at ({:.4e}, {:.4e}) m moves \
                 {worst_v:.3} radii per step (limit {MAX_STEP_FRACTION}): {advice}",
                self.x[worst], self.y[worst]
            ),
        }
    }
}
