//! Gather, damping, integration and the divergence guard, in parallel over fixed-size particle
//! chunks. Each particle adds the slots it receives as j (and its platen slots) to its i-side
//! sum in slot order, so the sums are the same whatever the number of threads.
use super::{Engine, Isa, MAX_STEP_FRACTION, PARTICLE_CHUNK};
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicBool, Ordering};

/// Per-chunk reductions (max only, so the result is order-independent).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Partial {
    /// Largest squared displacement since the last rebuild.
    pub max_disp2: f64,
    /// Some particle moved more than `MAX_STEP_FRACTION` of its radius in one step.
    pub too_fast: bool,
    /// A non-finite value or a particle outside the domain was seen.
    pub bad: bool,
}

impl Partial {
    /// Both reductions together (order-independent).
    pub fn merge(self, o: Partial) -> Partial {
        Partial {
            max_disp2: self.max_disp2.max(o.max_disp2),
            too_fast: self.too_fast | o.too_fast,
            bad: self.bad | o.bad,
        }
    }
}

/// Local non-viscous damping of one component: `F - alpha |F| sign(v)`.
#[inline]
pub(super) fn damp(f: f64, v: f64, alpha: f64) -> f64 {
    // sign(v) |F| as one sign copy: the same value as `f.abs() * v.signum()` for v != 0
    // (and v NaN, caught by the guard), without signum's branches.
    let d = alpha * f.abs();
    if v == 0.0 { f } else { f - d.copysign(v) }
}

/// The constants of one integration step.
pub(super) struct StepConsts {
    pub dt: f64,
    pub alpha: f64,
    pub dom: [f64; 4],
    pub lim2: f64,
}

/// One chunk's particle arrays, all of the same length, with their summed forces.
pub(super) struct Chunk<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub th: &'a mut [f64],
    pub vx: &'a mut [f64],
    pub vy: &'a mut [f64],
    pub w: &'a mut [f64],
    pub f: [&'a [f64]; 3],
    pub inv_m: &'a [f64],
    pub inv_i: &'a [f64],
    pub r: &'a [f64],
    pub x_ref: &'a [f64],
    pub y_ref: &'a [f64],
}

/// Damps, advances velocities and positions of one chunk and checks it, in the AVX2 build
/// where the CPU has it (`isa`, checked at run time by the caller). The AVX-512 choice runs
/// the AVX2 build here: an AVX-512 build of this loop measured no faster (full scale, two
/// pairs of `bench --steps 600 [--avx2]`: 1.95 / 2.31 against 2.06 / 2.00 ms).
pub(super) fn advance(c: Chunk, s: &StepConsts, isa: Isa) -> Partial {
    #[cfg(target_arch = "x86_64")]
    if isa != Isa::Portable {
        // SAFETY: `advance_avx2` needs only AVX2, and both wider choices are made only where
        // `is_x86_feature_detected!("avx2")` returned true (`Kernel::isa`).
        return unsafe { advance_avx2(c, s) };
    }
    let _ = isa;
    advance_body(c, s)
}

/// [`advance_body`] compiled for AVX2, four particles per vector; no FMA, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn advance_avx2(c: Chunk, s: &StepConsts) -> Partial {
    advance_body(c, s)
}

/// One element-wise pass, no branches, so the compiler runs it in vector lanes.
#[inline(always)]
fn advance_body(c: Chunk, s: &StepConsts) -> Partial {
    let n = c.x.len();
    let (y, th, vx, vy, w) = (
        &mut c.y[..n],
        &mut c.th[..n],
        &mut c.vx[..n],
        &mut c.vy[..n],
        &mut c.w[..n],
    );
    let (fx, fy, tq) = (&c.f[0][..n], &c.f[1][..n], &c.f[2][..n]);
    let (inv_m, inv_i, r) = (&c.inv_m[..n], &c.inv_i[..n], &c.r[..n]);
    let (x_ref, y_ref) = (&c.x_ref[..n], &c.y_ref[..n]);
    let (alpha, dom, lim2) = (s.alpha, s.dom, s.lim2);
    // The largest squared displacement as the maximum of its bits: for values >= 0 the order
    // of the bits is the order of the numbers, and an integer maximum vectorises.
    let mut max_bits = 0u64;
    let mut too_fast = false;
    let mut bad = false;
    for (k, x) in c.x.iter_mut().enumerate() {
        let (im, ii) = (inv_m[k], inv_i[k]);
        let dt = s.dt;
        vx[k] += dt * damp(fx[k], vx[k], alpha) * im;
        vy[k] += dt * damp(fy[k], vy[k], alpha) * im;
        w[k] += dt * damp(tq[k], w[k], alpha) * ii;
        *x += dt * vx[k];
        y[k] += dt * vy[k];
        th[k] += dt * w[k];
        let ddx = *x - x_ref[k];
        let ddy = y[k] - y_ref[k];
        max_bits = max_bits.max((ddx * ddx + ddy * ddy).to_bits());
        let v2 = (vx[k] * vx[k] + vy[k] * vy[k]) * (dt * dt);
        // Multiplied out (no division per particle): step^2 > limit^2 r^2.
        too_fast |= v2 > lim2 * (r[k] * r[k]);
        // Written so that NaN fails every comparison and counts as bad.
        let inside =
            *x > dom[0] && *x < dom[1] && y[k] > dom[2] && y[k] < dom[3] && w[k].is_finite();
        bad |= !inside || v2.is_nan();
    }
    Partial {
        max_disp2: f64::from_bits(max_bits),
        too_fast,
        bad,
    }
}

/// The cross-chunk and platen force slots and which particle each belongs to.
pub(super) struct Slots<'a> {
    pub adj_start: &'a [u32],
    pub adj: &'a [u32],
    /// The particles that have slots, increasing.
    pub slotted: &'a [u32],
    pub out: &'a [[f64; 3]],
}

impl Slots<'_> {
    /// Adds the slots of particles `a..b` to their in-chunk sums `fx, fy, tq` (of the chunk
    /// that starts at particle `p0`), in adjacency order. Only the particles that have slots
    /// are visited (a few per cent of them).
    pub fn add_to(
        &self,
        a: usize,
        b: usize,
        p0: usize,
        fx: &mut [f64],
        fy: &mut [f64],
        tq: &mut [f64],
    ) {
        let index = [self.adj_start, self.adj, self.slotted];
        add_slots(index, [a, b, p0], |_| false, |e| self.out[e], [fx, fy, tq]);
    }
}

/// [`Slots::add_to`] with the slots read through `slot`, and the particles for which `skip`
/// says so left out (called in increasing order). `index`: `adj_start`, `adj`, `slotted`;
/// `range`: `a`, `b`, `p0`.
#[inline(always)]
fn add_slots(
    [adj_start, adj, slotted]: [&[u32]; 3],
    [a, b, p0]: [usize; 3],
    mut skip: impl FnMut(u32) -> bool,
    slot: impl Fn(usize) -> [f64; 3],
    [fx, fy, tq]: [&mut [f64]; 3],
) {
    let lo = slotted.partition_point(|&p| (p as usize) < a);
    let hi = lo + slotted[lo..].partition_point(|&p| (p as usize) < b);
    for &p in &slotted[lo..hi] {
        if skip(p) {
            continue;
        }
        let p = p as usize;
        let k = p - p0;
        for &e in &adj[adj_start[p] as usize..adj_start[p + 1] as usize] {
            let o = slot(e as usize);
            fx[k] += o[0];
            fy[k] += o[1];
            tq[k] += o[2];
        }
    }
}

/// The particle state of one contact pass (x, y, theta, vx, vy, omega, each `n` long), borrowed
/// mutably for the pass and shared by its threads as raw pointers: the contact loops read it
/// through [`StateView`]s while, in a fused pass, the chunks' integration writes it through
/// [`StatePtrs::range_mut`]. No `&[f64]` of these arrays is alive during the pass.
///
/// # The invariant of the fused pass
///
/// Chunk q's particles are `q * PARTICLE_CHUNK..`; the contacts of chunk q are those whose i
/// lies in it, and every contact has j > i.
///
/// 1. *Reads.* Particle p of chunk q is read (x, y, vx, vy and omega, through a view) only by
///    the contacts of chunks q' <= q and their `locate_breaks`: as i or j by chunk q, as j by
///    an earlier chunk. A
///    particle read by an earlier chunk is *deferred* (`Engine::deferred`, with the earliest
///    chunk that reads it: the j of its cross slots).
/// 2. *Writes.* Only [`Finisher::chunk`] writes, through `range_mut`, and only the particles of
///    the chunk it finishes, after that chunk's contacts on the same thread (program order). It
///    first stores `chunk_done[q]` with Release; it writes a deferred particle only if it loads
///    `chunk_done` true with Acquire for every chunk from the particle's earliest reader to q - 1,
///    so every read of the particle (1.) happens before the write. A deferred particle for which
///    that fails is written only by `Engine::finish_deferred`, after the pass has joined.
/// 3. *One writer.* Each particle is written at most once per pass, by the ranges of its own
///    chunk's `Finisher::chunk`, which are disjoint.
/// 4. *Slots.* The same schedule orders the slots: chunk q's cross slots are written only by its
///    contacts, through the one `&mut` of them (`CrossSlots::of_chunk`), which ends before
///    `chunk_done[q]` is stored; `Finisher` reads a cross slot only of a ready deferred particle,
///    whose writers have all published `chunk_done` (2.), and the platen slots, written before
///    the pass.
///
/// So no access races with a write, a `&mut` range overlaps no other access while it lives, and
/// no value is read after it has been written in the pass (which keeps every bit independent of
/// the schedule).
#[derive(Clone, Copy)]
pub(super) struct StatePtrs<'a> {
    x: *mut f64,
    y: *mut f64,
    th: *mut f64,
    vx: *mut f64,
    vy: *mut f64,
    w: *mut f64,
    n: usize,
    _state: PhantomData<&'a mut [f64]>,
}

// SAFETY: the threads of a pass access the state only as the invariant above allows.
unsafe impl Send for StatePtrs<'_> {}
// SAFETY: as `Send`.
unsafe impl Sync for StatePtrs<'_> {}

/// The six state arrays of a range of particles, mutably.
pub(super) struct StateMut<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub th: &'a mut [f64],
    pub vx: &'a mut [f64],
    pub vy: &'a mut [f64],
    pub w: &'a mut [f64],
}

impl<'a> StatePtrs<'a> {
    /// The state of a pass, from its six arrays (all of the same length).
    pub fn new(s: StateMut<'a>) -> StatePtrs<'a> {
        let n = s.x.len();
        assert!(
            [&s.y, &s.th, &s.vx, &s.vy, &s.w]
                .iter()
                .all(|a| a.len() == n)
        );
        StatePtrs {
            x: s.x.as_mut_ptr(),
            y: s.y.as_mut_ptr(),
            th: s.th.as_mut_ptr(),
            vx: s.vx.as_mut_ptr(),
            vy: s.vy.as_mut_ptr(),
            w: s.w.as_mut_ptr(),
            n,
            _state: PhantomData,
        }
    }

    /// The contact loop's read-only view of the state.
    pub fn view(&self) -> StateView<'a> {
        StateView {
            x: self.x,
            y: self.y,
            vx: self.vx,
            vy: self.vy,
            w: self.w,
            n: self.n,
            _state: PhantomData,
        }
    }

    /// Particles `a..b`, mutably.
    ///
    /// # Safety
    /// No other access to particles `a..b` happens while the slices live (parts 2 and 3 of the
    /// invariant above).
    unsafe fn range_mut(&self, a: usize, b: usize) -> StateMut<'_> {
        assert!(a <= b && b <= self.n);
        // SAFETY: a..b lies in the n-long arrays (checked); exclusive, the caller's contract.
        unsafe {
            use std::slice::from_raw_parts_mut as part;
            StateMut {
                x: part(self.x.add(a), b - a),
                y: part(self.y.add(a), b - a),
                th: part(self.th.add(a), b - a),
                vx: part(self.vx.add(a), b - a),
                vy: part(self.vy.add(a), b - a),
                w: part(self.w.add(a), b - a),
            }
        }
    }
}

/// The particle state (x, y, vx, vy, omega, each `n` long) as the contact loop reads it: raw
/// pointers, so that no shared slice covers the particles that other threads of a fused pass
/// advance meanwhile (the invariant at [`StatePtrs`] says which particle may be read when).
/// The scalar loop reads it with bounds-checked accessors, the lanes gather from its base
/// pointers.
#[derive(Clone, Copy)]
pub(super) struct StateView<'a> {
    x: *const f64,
    y: *const f64,
    vx: *const f64,
    vy: *const f64,
    w: *const f64,
    n: usize,
    _state: PhantomData<&'a [f64]>,
}

// SAFETY: a view only reads; the writes that may run meanwhile keep the invariant at
// `StatePtrs`.
unsafe impl Send for StateView<'_> {}
// SAFETY: as `Send`.
unsafe impl Sync for StateView<'_> {}

/// Out of the particles (cold, so that the accessors' bounds checks stay one compare).
#[cold]
#[inline(never)]
#[track_caller]
fn out_of_range(i: usize, n: usize) -> ! {
    panic!("particle {i} beyond the {n} particles")
}

impl<'a> StateView<'a> {
    /// A view of arrays that nothing writes while it lives (all of the same length).
    #[cfg(test)]
    pub fn of_slices(
        x: &'a [f64],
        y: &'a [f64],
        vx: &'a [f64],
        vy: &'a [f64],
        w: &'a [f64],
    ) -> Self {
        let n = x.len();
        assert!([y, vx, vy, w].iter().all(|a| a.len() == n));
        StateView {
            x: x.as_ptr(),
            y: y.as_ptr(),
            vx: vx.as_ptr(),
            vy: vy.as_ptr(),
            w: w.as_ptr(),
            n,
            _state: PhantomData,
        }
    }

    /// The particle count, the length of every array.
    #[inline(always)]
    pub fn len(&self) -> usize {
        self.n
    }

    #[inline(always)]
    fn at(&self, a: *const f64, i: usize) -> f64 {
        if i >= self.n {
            out_of_range(i, self.n);
        }
        // SAFETY: i < n (checked), and the arrays are n long; no write to particle i races
        // with this read (part 1 of the invariant at `StatePtrs`).
        unsafe { a.add(i).read() }
    }

    #[inline(always)]
    pub fn x(&self, i: usize) -> f64 {
        self.at(self.x, i)
    }
    #[inline(always)]
    pub fn y(&self, i: usize) -> f64 {
        self.at(self.y, i)
    }
    #[inline(always)]
    pub fn vx(&self, i: usize) -> f64 {
        self.at(self.vx, i)
    }
    #[inline(always)]
    pub fn vy(&self, i: usize) -> f64 {
        self.at(self.vy, i)
    }
    #[inline(always)]
    pub fn w(&self, i: usize) -> f64 {
        self.at(self.w, i)
    }

    /// The base pointers of x, y, vx, vy and omega, for the lanes' gathers and for prefetches:
    /// each is readable at `0..len()`, at the particles that part 1 of the invariant at
    /// [`StatePtrs`] lets the reader read.
    #[inline(always)]
    pub fn bases(&self) -> [*const f64; 5] {
        [self.x, self.y, self.vx, self.vy, self.w]
    }
}

/// What the fused pass needs to finish a chunk right after its contacts: add the slots its
/// particles receive and advance them.
///
/// A particle that a contact of an earlier chunk reads (it has a cross slot) is *deferred*: its
/// chunk advances it only if every chunk from the earliest one that reads it on has done its
/// contacts (`chunk_done`). On one thread, which runs its chunks in order, that always holds.
/// Otherwise it is left untouched until the whole pass is done ([`Engine::finish_deferred`]).
/// Every particle is advanced once, from the same sums in the same order as in the separate
/// integration pass, so neither the thread count nor the schedule changes a bit. Why that is
/// sound: the invariant at [`StatePtrs`].
pub(super) struct Finisher<'a> {
    pub state: StatePtrs<'a>,
    pub inv_m: &'a [f64],
    pub inv_i: &'a [f64],
    pub r: &'a [f64],
    pub x_ref: &'a [f64],
    pub y_ref: &'a [f64],
    pub adj_start: &'a [u32],
    pub adj: &'a [u32],
    pub slotted: &'a [u32],
    /// The deferred particles, increasing, each with the earliest chunk that reads it.
    pub deferred: &'a [[u32; 2]],
    /// Per deferred particle: advanced by its chunk.
    pub deferred_done: &'a [AtomicBool],
    /// Per chunk: its contacts are done.
    pub chunk_done: &'a [AtomicBool],
    /// All `n_out` slots (cross, then platen); the platen slots are written before the pass.
    pub out: *const [f64; 3],
    pub n_out: usize,
    pub step: StepConsts,
    pub isa: Isa,
}

// SAFETY: `out` is read only as part 4 of the invariant at `StatePtrs` allows; the rest is
// `Sync`.
unsafe impl Sync for Finisher<'_> {}

impl Finisher<'_> {
    /// Finishes chunk `q` of particles `p0..p1`, whose contacts are done and whose in-chunk
    /// sums are `fx, fy, tq`.
    pub fn chunk(&self, q: usize, p0: usize, p1: usize, [fx, fy, tq]: [&mut [f64]; 3]) -> Partial {
        self.chunk_done[q].store(true, Ordering::Release);
        let da = self.deferred.partition_point(|d| (d[0] as usize) < p0);
        let db = da + self.deferred[da..].partition_point(|d| (d[0] as usize) < p1);
        // Which of the chunk's deferred particles are ready: no contact still to come reads
        // them.
        for (d, done) in self.deferred[da..db]
            .iter()
            .zip(&self.deferred_done[da..db])
        {
            let ready = self.chunk_done[d[1] as usize..q]
                .iter()
                .all(|c| c.load(Ordering::Acquire));
            done.store(ready, Ordering::Relaxed);
        }
        let waiting = |e: usize| !self.deferred_done[e].load(Ordering::Relaxed);
        // The slots of the chunk's particles but the waiting ones.
        let mut e = da;
        let skip = |p: u32| {
            while e < db && self.deferred[e][0] < p {
                e += 1;
            }
            e < db && self.deferred[e][0] == p && waiting(e)
        };
        let slot = |s: usize| {
            assert!(s < self.n_out);
            // SAFETY: in the slots (checked); a slot that is no longer written (part 4 of the
            // invariant at `StatePtrs`: the particle is not waiting).
            unsafe { *self.out.add(s) }
        };
        let index = [self.adj_start, self.adj, self.slotted];
        add_slots(
            index,
            [p0, p1, p0],
            skip,
            slot,
            [&mut *fx, &mut *fy, &mut *tq],
        );
        let mut part = Partial::default();
        let mut a = p0;
        let gaps = (da..db)
            .filter(|&e| waiting(e))
            .map(|e| self.deferred[e][0] as usize);
        for b in gaps.chain([p1]) {
            if a < b {
                let (ka, kb) = (a - p0, b - p0);
                // SAFETY: particles a..b of chunk q, finished on the thread that ran its
                // contacts, after them, and not waiting (parts 2 and 3 of the invariant).
                let StateMut {
                    x,
                    y,
                    th,
                    vx,
                    vy,
                    w,
                } = unsafe { self.state.range_mut(a, b) };
                let c = Chunk {
                    x,
                    y,
                    th,
                    vx,
                    vy,
                    w,
                    f: [&fx[ka..kb], &fy[ka..kb], &tq[ka..kb]],
                    inv_m: &self.inv_m[a..b],
                    inv_i: &self.inv_i[a..b],
                    r: &self.r[a..b],
                    x_ref: &self.x_ref[a..b],
                    y_ref: &self.y_ref[a..b],
                };
                part = part.merge(advance(c, &self.step, self.isa));
            }
            a = b + 1;
        }
        part
    }
}

/// One particle chunk's state and force sums, for the per-chunk passes.
pub(super) struct ChunkMut<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub th: &'a mut [f64],
    pub vx: &'a mut [f64],
    pub vy: &'a mut [f64],
    pub w: &'a mut [f64],
    pub fx: &'a mut [f64],
    pub fy: &'a mut [f64],
    pub tq: &'a mut [f64],
}

/// Runs `pass(q, chunk q)` over the fixed particle chunks from chunk `first` on (`s` and
/// `partials` start there) in parallel and reduces their partials: the largest squared
/// displacement since the rebuild, and whether any particle was bad or too fast (maxima and
/// ors only, so the result never depends on the thread count).
fn chunk_pass(
    s: ChunkMut,
    partials: &mut [Partial],
    first: usize,
    pass: impl Fn(usize, ChunkMut) -> Partial + Sync + Send,
) -> (f64, bool) {
    const C: usize = PARTICLE_CHUNK;
    (
        (
            s.x.par_chunks_mut(C),
            s.y.par_chunks_mut(C),
            s.th.par_chunks_mut(C),
            s.vx.par_chunks_mut(C),
            s.vy.par_chunks_mut(C),
            s.w.par_chunks_mut(C),
        ),
        (
            s.fx.par_chunks_mut(C),
            s.fy.par_chunks_mut(C),
            s.tq.par_chunks_mut(C),
            partials.par_iter_mut(),
        ),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(q, ((x, y, th, vx, vy, w), (fx, fy, tq, part)))| {
            let c = ChunkMut {
                x,
                y,
                th,
                vx,
                vy,
                w,
                fx,
                fy,
                tq,
            };
            *part = pass(first + q, c);
        });
    let mut max_disp2 = 0.0f64;
    let mut bad = false;
    for p in partials.iter() {
        max_disp2 = max_disp2.max(p.max_disp2);
        bad |= p.bad || p.too_fast;
    }
    (max_disp2, bad)
}

impl Engine {
    /// The constants of an integration step of `dt`.
    pub(super) fn step_consts(&self, dt: f64) -> StepConsts {
        StepConsts {
            dt,
            alpha: self.damping,
            dom: self.domain,
            lim2: MAX_STEP_FRACTION * MAX_STEP_FRACTION,
        }
    }

    /// Sums contact forces per particle, damps, and advances velocities and positions.
    pub(super) fn gather_integrate(&mut self) -> Result<()> {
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
        const C: usize = PARTICLE_CHUNK;
        let step = self.step_consts(self.dt);
        let isa = self.kernel.isa();
        // This rank's chunks (all of them on one).
        let [qa, qb] = self.own_chunks();
        let n = self.x.len();
        let (pa, pb) = ((qa * C).min(n), (qb * C).min(n));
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
            qa,
            |chunk, c| {
                let ChunkMut {
                    x,
                    y,
                    th,
                    vx,
                    vy,
                    w,
                    fx: fxs,
                    fy: fys,
                    tq: tqs,
                } = c;
                let p0 = chunk * C;
                let p1 = p0 + x.len();
                // The in-chunk sums came from the contact phase.
                slots.add_to(p0, p1, p0, fxs, fys, tqs);
                let arrays = Chunk {
                    x,
                    y,
                    th,
                    vx,
                    vy,
                    w,
                    f: [&*fxs, &*fys, &*tqs],
                    inv_m: &inv_m[p0..p1],
                    inv_i: &inv_i[p0..p1],
                    r: &r[p0..p1],
                    x_ref: &x_ref[p0..p1],
                    y_ref: &y_ref[p0..p1],
                };
                advance(arrays, &step, isa)
            },
        );
        // On several ranks: the halo, the breaks and this reduction in one exchange.
        let (max_disp2, bad) = self.exchange_after(max_disp2, bad);
        self.max_disp = max_disp2.sqrt();
        if bad {
            // Every rank saw the flag: together they gather the state the diagnosis reads.
            self.synchronize();
            return Err(self.diagnose());
        }
        Ok(())
    }

    /// The end of a fused pass: adds the slots of the deferred particles (all written now)
    /// and advances them, then reduces every chunk's partials; the same checks as
    /// [`Engine::gather_integrate`].
    pub(super) fn finish_deferred(&mut self) -> Result<()> {
        let slots = Slots {
            adj_start: &self.adj_start,
            adj: &self.adj,
            slotted: &self.slotted,
            out: &self.out,
        };
        let step = self.step_consts(self.dt);
        let isa = self.kernel.isa();
        let mut part = Partial::default();
        let d = &self.deferred;
        let waiting = |e: usize| !self.deferred_done[e].load(Ordering::Relaxed);
        let mut k = 0;
        while k < d.len() {
            if !waiting(k) {
                k += 1;
                continue;
            }
            // A run of consecutive waiting particles a..b.
            let a = d[k][0] as usize;
            let mut b = a + 1;
            k += 1;
            while k < d.len() && d[k][0] as usize == b && waiting(k) {
                b += 1;
                k += 1;
            }
            let (fx, fy, tq) = (
                &mut self.fx[a..b],
                &mut self.fy[a..b],
                &mut self.torque[a..b],
            );
            slots.add_to(a, b, a, fx, fy, tq);
            let c = Chunk {
                x: &mut self.x[a..b],
                y: &mut self.y[a..b],
                th: &mut self.theta[a..b],
                vx: &mut self.vx[a..b],
                vy: &mut self.vy[a..b],
                w: &mut self.omega[a..b],
                f: [&*fx, &*fy, &*tq],
                inv_m: &self.inv_mass[a..b],
                inv_i: &self.inv_inertia[a..b],
                r: &self.radius[a..b],
                x_ref: &self.x_ref[a..b],
                y_ref: &self.y_ref[a..b],
            };
            part = part.merge(advance(c, &step, isa));
        }
        let part = self.partials.iter().fold(part, |a, &b| a.merge(b));
        self.max_disp = part.max_disp2.sqrt();
        if part.bad || part.too_fast {
            return Err(self.diagnose());
        }
        Ok(())
    }

    /// Names the first offending particle and the likely cause (off the hot path).
    pub(super) fn diagnose(&self) -> Error {
        let dom = self.domain;
        let advice = format!(
            "the time step ({:.3e} s, critical estimate {:.3e} s) is too large or the contact \
             stiffness too high for the particle masses; lower solver.timestep_safety, raise \
             solver.density_scaling, or check the moduli",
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
