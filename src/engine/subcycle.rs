//! Subcycled aggregates (`loading.subcycle_aggregates`): multi-rate central differences with a
//! partition by particle (Belytschko, Yen and Mullen 1979; Smolinski, Sleith and Belytschko
//! 1996). The step `dt` is the mortar's stable one; the aggregate particles, whose 10x stiffer
//! bonds would set a step about 3x smaller, take `m` substeps of `dt / m` within it.
//!
//! One step from t to t + dt:
//! 1. every contact is computed at t (a subcycled contact, one with an aggregate particle in
//!    it, with the increments of the last substep; any other with those of the whole step);
//! 2. every particle is damped and advanced: the mortar over `dt`, the aggregate over `dt / m`;
//! 3. for each further substep k = 1..m-1: only the subcycled contacts are computed, with each
//!    mortar particle where it is at t + k dt / m on its straight path of the step (its
//!    velocity is held over the step: the linear interpolation of the mortar's displacement in
//!    the schemes above), that is `(m - k) dt / m` back along its velocity from where step 2
//!    put it; then the aggregate particles are advanced `dt / m`.
//!
//! Every contact and bond keeps the faithful law; a mortar particle sees the aggregate only
//! at the start of the step. Each half is stable under its own time-step estimate. Platen
//! contacts are computed once per step, like the mortar's (the aggregate keeps 1 mm from the
//! platens; a particle of it that touched one would feel that force over the substeps).
//!
//! Any particle order works; with `particles.order = "aggregates-first"` every subcycled
//! contact has its aggregate particle as its first, so a substep's chunks are one block
//! (`SubLists::chunks`), those of aggregate particles only take the plain contact loop
//! (`SubLists::dense`), and the substep integration runs over whole chunks.
use super::integrate::{Chunk, ChunkMut, Partial, Slots, advance, chunk_pass};
use super::{Engine, J_INDEX, PARTICLE_CHUNK};
use crate::error::Result;
use crate::material::ContactClass;
use std::time::Instant;

/// Particle kinds when subcycled: mortar (stepped over `dt`) and aggregate (over `dt / m`).
pub(super) const KIND_MORTAR: u8 = 0;
pub(super) const KIND_AGGREGATE: u8 = 1;
/// `SubLists::slot` of a contact whose j lies in i's own chunk.
const NO_SLOT: u32 = u32::MAX;

/// What a substep visits, built with the contact list.
#[derive(Debug, Default)]
pub(super) struct SubLists {
    /// Chunk q's entries: `chunk[q]..chunk[q + 1]`.
    pub chunk: Vec<u32>,
    /// Per entry: a particle of the chunk that is an aggregate particle or the first particle
    /// of a subcycled contact, increasing.
    pub entry: Vec<u32>,
    /// Entry e's subcycled contacts (it is their first particle): `start[e]..start[e + 1]`.
    pub start: Vec<u32>,
    /// Contact indices, increasing.
    pub contact: Vec<u32>,
    /// Per listed contact: its cross slot, or `NO_SLOT`.
    pub slot: Vec<u32>,
    /// Chunk q's runs of consecutive aggregate particles, advanced in a substep:
    /// `run_start[q]..run_start[q + 1]` into `runs` (`[first, end)` particle ranges).
    pub run_start: Vec<u32>,
    pub runs: Vec<[u32; 2]>,
    /// The chunks with entries, `[first, end)`: a substep visits only these (one block when
    /// the aggregate particles are numbered first, `particles.order`).
    pub chunks: [usize; 2],
    /// Per chunk: all its particles are aggregate particles (then every contact of it is
    /// listed).
    pub dense: Vec<bool>,
}

impl Engine {
    /// Particle kinds, the subcycle flag of each contact's packed word and the substep lists,
    /// from the contact list (part of `index_contacts`; clears them when not subcycled).
    pub(super) fn index_subcycle(&mut self) {
        let n = self.x.len();
        let s = &mut self.sub;
        for v in [
            &mut s.chunk,
            &mut s.entry,
            &mut s.start,
            &mut s.contact,
            &mut s.slot,
            &mut s.run_start,
        ] {
            v.clear();
        }
        s.runs.clear();
        s.chunks = [0, 0];
        s.dense.clear();
        self.kind.clear();
        if self.substeps <= 1 {
            self.refresh_step_sizes();
            return;
        }
        // An aggregate particle in a body (the core, `loading.aggregate_shell_layers`) is
        // moved by its body over the whole step, like the mortar.
        let aggregate = ContactClass::Aggregate as u8;
        let bodies = self.bodies.as_ref();
        self.kind
            .extend(self.particle_class.iter().enumerate().map(|(k, &c)| {
                if c == aggregate && bodies.is_none_or(|b| b.body_of[k] == super::rigid::NO_BODY) {
                    KIND_AGGREGATE
                } else {
                    KIND_MORTAR
                }
            }));
        let kind = &self.kind;
        let chunks = n.div_ceil(PARTICLE_CHUNK);
        for q in 0..chunks {
            s.chunk.push(s.entry.len() as u32);
            s.run_start.push(s.runs.len() as u32);
            let p0 = q * PARTICLE_CHUNK;
            let p1 = (p0 + PARTICLE_CHUNK).min(n);
            s.dense
                .push(kind[p0..p1].iter().all(|&k| k == KIND_AGGREGATE));
            let mut slot = self.cross_start[q];
            for i in p0..p1 {
                let first = s.contact.len();
                for c in self.contact_start[i] as usize..self.contact_start[i + 1] as usize {
                    let j = self.pairs[c][1] as usize;
                    let cross = j >= p1;
                    if kind[i] == KIND_AGGREGATE || kind[j] == KIND_AGGREGATE {
                        s.contact.push(c as u32);
                        s.slot.push(if cross { slot } else { NO_SLOT });
                        self.cj[c] |= super::J_SUBCYCLED << super::J_CLASS_SHIFT;
                    }
                    if cross {
                        slot += 1;
                    }
                }
                if kind[i] == KIND_AGGREGATE || s.contact.len() > first {
                    s.entry.push(i as u32);
                    s.start.push(first as u32);
                }
                if kind[i] == KIND_AGGREGATE {
                    match s.runs.last_mut() {
                        Some(run) if run[1] == i as u32 && i != p0 => run[1] += 1,
                        _ => s.runs.push([i as u32, i as u32 + 1]),
                    }
                }
            }
        }
        s.chunk.push(s.entry.len() as u32);
        s.start.push(s.contact.len() as u32);
        s.run_start.push(s.runs.len() as u32);
        let busy = |q: &usize| s.chunk[q + 1] > s.chunk[*q];
        let first = (0..chunks).find(busy).unwrap_or(0);
        let end = (0..chunks).rev().find(busy).map_or(first, |q| q + 1);
        s.chunks = [first, end];
        debug_assert!(
            s.contact
                .iter()
                .all(|&c| (self.cj[c as usize] & J_INDEX) < n as u32)
        );
        self.refresh_step_sizes();
    }

    /// The per-particle time step of a step's first pass (empty when not subcycled): the
    /// substep for the aggregate, the step for the mortar.
    pub(super) fn refresh_step_sizes(&mut self) {
        let (dt, sub) = (self.dt, self.sub_dt);
        self.step_dt.clear();
        self.step_dt.extend(
            self.kind
                .iter()
                .map(|&k| if k == KIND_AGGREGATE { sub } else { dt }),
        );
    }

    /// Substep `k` (1..substeps) of the step: the subcycled contacts, their breaks, and the
    /// aggregate particles advanced by a substep.
    pub(super) fn substep(&mut self, k: u32) -> Result<()> {
        self.sub_time = k as f64 * self.sub_dt;
        let t0 = Instant::now();
        self.contact_pass(Some(k));
        let t1 = Instant::now();
        self.resolve_breaks();
        let t2 = Instant::now();
        self.integrate_substep()?;
        let t3 = Instant::now();
        for (k, (a, b)) in [(t0, t1), (t1, t2), (t2, t3)].into_iter().enumerate() {
            let s = (b - a).as_secs_f64();
            self.stage_seconds[k + 1] += s;
            self.substep_seconds[k + 1] += s;
        }
        Ok(())
    }

    /// Gathers, damps and advances the aggregate particles over a substep; the same checks as
    /// the full integration.
    fn integrate_substep(&mut self) -> Result<()> {
        let sub = &self.sub;
        let slots = Slots {
            adj_start: &self.adj_start,
            adj: &self.adj,
            slotted: &self.slotted,
            out: &self.out,
        };
        let inv_m = &self.inv_mass[..];
        let inv_i = &self.inv_inertia[..];
        let r = &self.radius[..];
        let x_ref = &self.x_ref[..];
        let y_ref = &self.y_ref[..];
        let consts = self.step_consts(self.sub_dt);
        let isa = self.kernel.isa();
        const C: usize = PARTICLE_CHUNK;
        let [qa, qb] = sub.chunks;
        let (pa, pb) = (qa * C, (qb * C).min(self.x.len()));
        let (max_disp2, bad) = chunk_pass(
            ChunkMut {
                x: &mut self.x[pa..pb],
                y: &mut self.y[pa..pb],
                th: &mut self.theta[pa..pb],
                vx: &mut self.vx[pa..pb],
                vy: &mut self.vy[pa..pb],
                w: &mut self.omega[pa..pb],
                fx: &mut self.fx[pa..pb],
                fy: &mut self.fy[pa..pb],
                tq: &mut self.torque[pa..pb],
            },
            &mut self.partials[qa..qb],
            |q, c| {
                let q = q + qa;
                let ChunkMut {
                    x,
                    y,
                    th,
                    vx,
                    vy,
                    w,
                    fx,
                    fy,
                    tq,
                } = c;
                let p0 = q * C;
                let runs = &sub.runs[sub.run_start[q] as usize..sub.run_start[q + 1] as usize];
                let mut acc = Partial::default();
                for &[a, b] in runs {
                    let (a, b) = (a as usize, b as usize);
                    let (ka, kb) = (a - p0, b - p0);
                    // The substep's in-chunk sums are in place.
                    slots.add_to(a, b, p0, fx, fy, tq);
                    let run = Chunk {
                        x: &mut x[ka..kb],
                        y: &mut y[ka..kb],
                        th: &mut th[ka..kb],
                        vx: &mut vx[ka..kb],
                        vy: &mut vy[ka..kb],
                        w: &mut w[ka..kb],
                        f: [&fx[ka..kb], &fy[ka..kb], &tq[ka..kb]],
                        inv_m: &inv_m[a..b],
                        inv_i: &inv_i[a..b],
                        r: &r[a..b],
                        x_ref: &x_ref[a..b],
                        y_ref: &y_ref[a..b],
                        step_dt: &[],
                    };
                    let got = advance(run, &consts, isa);
                    acc.max_disp2 = acc.max_disp2.max(got.max_disp2);
                    acc.too_fast |= got.too_fast;
                    acc.bad |= got.bad;
                }
                acc
            },
        );
        // The step's first pass saw every particle; the aggregate's only went further.
        self.max_disp = self.max_disp.max(max_disp2.sqrt());
        if bad {
            return Err(self.diagnose());
        }
        Ok(())
    }
}
