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
fn damp(f: f64, v: f64, alpha: f64) -> f64 {
    if v == 0.0 {
        f
    } else {
        f - alpha * f.abs() * v.signum()
    }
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
                let base = chunk * C;
                let mut acc = Partial::default();
                for k in 0..x.len() {
                    let p = base + k;
                    // The i-side sums came from the contact phase; add the j-side and
                    // platen slots in adjacency order.
                    let mut f = [fxs[k], fys[k]];
                    let mut tq = tqs[k];
                    for &e in &adj[adj_start[p] as usize..adj_start[p + 1] as usize] {
                        let o = &out[e as usize];
                        f[0] += o[0];
                        f[1] += o[1];
                        tq += o[2];
                    }
                    fxs[k] = f[0];
                    fys[k] = f[1];
                    tqs[k] = tq;
                    vx[k] += dt * damp(f[0], vx[k], alpha) * inv_m[p];
                    vy[k] += dt * damp(f[1], vy[k], alpha) * inv_m[p];
                    w[k] += dt * damp(tq, w[k], alpha) * inv_i[p];
                    x[k] += dt * vx[k];
                    y[k] += dt * vy[k];
                    th[k] += dt * w[k];
                    let ddx = x[k] - x_ref[p];
                    let ddy = y[k] - y_ref[p];
                    acc.max_disp2 = acc.max_disp2.max(ddx * ddx + ddy * ddy);
                    let v2 = (vx[k] * vx[k] + vy[k] * vy[k]) * (dt * dt);
                    // Multiplied out (no division per particle): step^2 > limit^2 r^2.
                    acc.too_fast |= v2 > lim2 * (r[p] * r[p]);
                    // Written so that NaN fails every comparison and counts as bad.
                    let inside = x[k] > dom[0]
                        && x[k] < dom[1]
                        && y[k] > dom[2]
                        && y[k] < dom[3]
                        && w[k].is_finite();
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
