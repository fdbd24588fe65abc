//! Contact phase: every contact's force and torques, in parallel over fixed-size chunks of
//! particles. Contacts are sorted by their first particle i, so a chunk owns the contiguous
//! run of contacts whose i lies in it. Because j > i, the chunk sums both reactions of a
//! contact whose j lies in the same chunk straight into its own particles' force arrays (in
//! contact order; most contacts, as particles are Hilbert-ordered); only a contact whose j lies
//! in a later chunk writes its j-side force and torque into a "cross" slot, which the gather
//! adds later in a fixed order. No atomics, no shared accumulators, and the split never
//! depends on the thread count. Bonds that fail are recorded per chunk; all of them are
//! evaluated from the same particle state. In a `lanes` build the pass over every contact runs
//! the same law several contacts per vector ([`lanes`]), with the same bits; the `scalar`
//! builds run the scalar loop here.
use super::integrate::{Finisher, Partial, StateMut, StatePtrs, StateView};
use super::{BreakEvent, Engine, History, J_BONDED, J_INDEX, NO_BOND, PARTICLE_CHUNK, RawBreak};
use super::{FLAG_BONDED, Isa, J_CLASS_SHIFT, THICKNESS};
use crate::contact::{self, BondGeometry, Increments};
use crate::material::{ContactProps, N_CLASSES};
use std::sync::atomic::Ordering;

mod lanes;

/// Read-only inputs of the contact phase.
struct Inputs<'a> {
    /// x, y, vx, vy and omega, which a fused pass advances meanwhile (see [`StatePtrs`]).
    state: StateView<'a>,
    /// The radii, as long as the state.
    r: &'a [f64],
    contact_start: &'a [u32],
    /// The first contact the per-contact arrays here hold (`Engine::cbase`).
    cbase: usize,
    /// Per contact (i, j), in contact order.
    pairs: &'a [[u32; 2]],
    /// First cross slot of each chunk.
    cross_start: &'a [u32],
    /// Class properties, 1/kappa and the time step per class, padded to 8 so the low 3 bits of
    /// the class field index them without a bounds check.
    classes: &'a [ClassConsts; 8],
    /// The same per class as the lanes read them.
    tables: &'a lanes::Tables,
    /// Per contact strength factor, empty without strength scatter.
    strength: &'a [f64],
    /// Per contact reference gap of the linear part (`Engine::g0`).
    g0: &'a [f64],
    /// Which build of [`chunk_body`] or [`lanes`] runs (the CPU has been checked).
    isa: Isa,
    /// The pass over every contact runs in [`lanes`].
    lanes: bool,
    /// Prefetch the j-side state of the contact [`PREFETCH_CONTACTS`] ahead.
    prefetch: bool,
}

impl Inputs<'_> {
    /// The particle count, the length of every particle array.
    #[inline(always)]
    fn n(&self) -> usize {
        self.state.len()
    }

    /// Where particle p's contacts start in the per-contact arrays.
    #[inline(always)]
    fn first(&self, p: usize) -> usize {
        self.contact_start[p] as usize - self.cbase
    }
}

/// One contact class as the contact loop reads it.
#[derive(Clone, Copy)]
struct ClassConsts {
    props: ContactProps,
    /// 1/kappa* and 1/kappa_bar (0 where a ratio is 0).
    inv_kappa: [f64; 2],
    /// The time over which the contact's increments accumulate: the step.
    dt: f64,
}

/// Whether this CPU runs the AVX-512 builds ([`chunk_avx512`]: F and VL) and the AVX2 ones.
pub(super) fn isa_available() -> (bool, bool) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        (has!("avx512f") && has!("avx512vl"), has!("avx2"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        (false, false)
    }
}

/// The mutable state of a run of particle chunks `[q0, q1)`: their particles' force arrays,
/// their contacts' packed j words and history, and (for one chunk) its cross slots.
struct Outputs<'a> {
    fx: &'a mut [f64],
    fy: &'a mut [f64],
    tq: &'a mut [f64],
    hist: &'a mut [History],
    cj: &'a mut [u32],
    /// The chunk's cross slots (empty for a run of several: see [`CrossSlots`]).
    out: &'a mut [[f64; 3]],
    breaks: &'a mut [Vec<RawBreak>],
    /// Per chunk: what its integration found (a fused pass only, else empty).
    partials: &'a mut [Partial],
}

/// All cross slots of the pass. Each chunk borrows its own range only while its contacts
/// run, so that no borrow covers the slots of the chunks that the fused pass's finisher reads
/// (part 4 of the invariant at [`StatePtrs`]).
#[derive(Clone, Copy)]
struct CrossSlots {
    ptr: *mut [f64; 3],
    n_cross: usize,
}

// SAFETY: the threads of a pass access the slots only as part 4 of the invariant at
// `StatePtrs` allows.
unsafe impl Send for CrossSlots {}
// SAFETY: as `Send`.
unsafe impl Sync for CrossSlots {}

impl CrossSlots {
    /// Chunk `q`'s slots.
    ///
    /// # Safety
    /// Called once per chunk and pass, by the thread that runs its contacts, and the borrow
    /// ends before the chunk's contacts are marked done (part 4 of the invariant at
    /// [`StatePtrs`]).
    unsafe fn of_chunk<'a>(self, inp: &Inputs, q: usize) -> &'a mut [[f64; 3]] {
        let (a, b) = (inp.cross_start[q] as usize, inp.cross_start[q + 1] as usize);
        assert!(a <= b && b <= self.n_cross);
        // SAFETY: a..b lies in the cross slots (checked); exclusive, the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(a), b - a) }
    }
}

const _: () = assert!(PARTICLE_CHUNK.is_power_of_two());
const _: () = assert!(
    N_CLASSES < 8,
    "the low 3 bits of the class field index the classes"
);

/// How many contacts ahead the contact loop asks for the j-side state: about 16 particles'
/// worth, enough to hide an L2 access, near enough that the lines are still in L1 when used
/// (12, 16 and 24 particles ahead gave the same time; 2 ahead, or only the j more than 64
/// particles further on, gained less).
const PREFETCH_CONTACTS: usize = 40;

/// Asks the cache for the six j-side values of particle `j`. Most j lie a few hundred
/// particles after i along the Hilbert curve, just beyond what L1 holds of the six arrays,
/// and each contact waits on those loads first.
#[inline(always)]
fn prefetch_j_side(inp: &Inputs, j: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let [x, y, vx, vy, w] = inp.state.bases();
        for arr in [x, y, vx, vy, w, inp.r.as_ptr()] {
            // SAFETY: a prefetch is a hint: it never faults and reads nothing into the
            // program, whatever the address. It is `unsafe` only as a `target_feature`
            // function (SSE, part of baseline x86-64).
            unsafe { _mm_prefetch::<_MM_HINT_T0>(arr.wrapping_add(j) as *const i8) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (inp, j);
}

impl<'a> Outputs<'a> {
    /// A reborrow of these outputs for the contact loop of one chunk, with its cross slots
    /// (and no partials, which it does not write).
    fn for_chunk<'b>(&'b mut self, out: &'b mut [[f64; 3]]) -> Outputs<'b> {
        Outputs {
            fx: self.fx,
            fy: self.fy,
            tq: self.tq,
            hist: self.hist,
            cj: self.cj,
            out,
            breaks: self.breaks,
            partials: &mut [],
        }
    }

    /// The outputs of chunks `q0..mid` and `mid..` of a run that starts at chunk `q0`.
    fn split(self, inp: &Inputs, q0: usize, mid: usize) -> (Outputs<'a>, Outputs<'a>) {
        let p0 = q0 * PARTICLE_CHUNK;
        let pm = (mid * PARTICLE_CHUNK).min(inp.n());
        let c0 = inp.first(p0);
        let cm = inp.first(pm) - c0;
        let (fx_a, fx_b) = self.fx.split_at_mut(pm - p0);
        let (fy_a, fy_b) = self.fy.split_at_mut(pm - p0);
        let (tq_a, tq_b) = self.tq.split_at_mut(pm - p0);
        let (h_a, h_b) = self.hist.split_at_mut(cm);
        let (j_a, j_b) = self.cj.split_at_mut(cm);
        let (b_a, b_b) = self.breaks.split_at_mut(mid - q0);
        let (r_a, r_b) = self
            .partials
            .split_at_mut((mid - q0).min(self.partials.len()));
        (
            Outputs {
                fx: fx_a,
                fy: fy_a,
                tq: tq_a,
                hist: h_a,
                cj: j_a,
                out: &mut [],
                breaks: b_a,
                partials: r_a,
            },
            Outputs {
                fx: fx_b,
                fy: fy_b,
                tq: tq_b,
                hist: h_b,
                cj: j_b,
                out: &mut [],
                breaks: b_b,
                partials: r_b,
            },
        )
    }
}

/// Splits the run at chunk `mid` and processes both halves with `rayon::join`.
fn run(
    inp: &Inputs,
    fin: Option<&Finisher>,
    slots: CrossSlots,
    q0: usize,
    q1: usize,
    mut o: Outputs,
) {
    if q1 - q0 == 1 {
        // SAFETY: the one borrow of chunk q0's slots in this pass.
        chunk(inp, q0, o.for_chunk(unsafe { slots.of_chunk(inp, q0) }));
        if let Some(fin) = fin {
            finish(inp, fin, q0, o);
        }
        return;
    }
    let mid = (q0 + q1) / 2;
    let (a, b) = o.split(inp, q0, mid);
    rayon::join(
        || run(inp, fin, slots, q0, mid, a),
        || run(inp, fin, slots, mid, q1, b),
    );
}

/// In a fused pass, chunk `q`'s particles advanced right after its contacts, while their
/// state is still in cache (the deferred ones where they are ready, see [`Finisher`]).
fn finish(inp: &Inputs, fin: &Finisher, q: usize, o: Outputs) {
    let p0 = q * PARTICLE_CHUNK;
    let p1 = (p0 + PARTICLE_CHUNK).min(inp.n());
    o.partials[0] = fin.chunk(q, p0, p1, [o.fx, o.fy, o.tq]);
}

/// One particle chunk: all contacts whose i lies in it.
fn chunk(inp: &Inputs, q: usize, o: Outputs) {
    if inp.lanes {
        return lanes::chunk(inp, q, o);
    }
    #[cfg(target_arch = "x86_64")]
    match inp.isa {
        // SAFETY: `chunk_avx512` needs AVX-512 F and VL, and `Isa::Avx512` is chosen only
        // after `is_x86_feature_detected!` returned true for both on this CPU (`Kernel::isa`).
        Isa::Avx512 => return unsafe { chunk_avx512(inp, q, o) },
        // SAFETY: `chunk_avx2` needs only AVX2, and `Isa::Avx2` is chosen only after
        // `is_x86_feature_detected!("avx2")` returned true on this CPU.
        Isa::Avx2 => return unsafe { chunk_avx2(inp, q, o) },
        Isa::Portable => {}
    }
    chunk_body(inp, q, o);
}

/// [`chunk_body`] compiled for AVX2. Rust never fuses a multiply and an add on its own (FMA,
/// where a build has it, is used only when asked for), so all builds agree bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2(inp: &Inputs, q: usize, o: Outputs) {
    chunk_body(inp, q, o);
}

/// [`chunk_body`] compiled for AVX-512 (F and VL): the same scalar code with 32 vector
/// registers instead of 16.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl")]
fn chunk_avx512(inp: &Inputs, q: usize, o: Outputs) {
    chunk_body(inp, q, o);
}

/// [`chunk_body_with`] for the run's strength model, with per-bond strength factors
/// (`SCATTER`) or without (a factor of 1, which changes no bit), and with or without the
/// j-side prefetch: one build each, so the loop tests neither per contact.
#[inline(always)]
fn chunk_body(inp: &Inputs, q: usize, o: Outputs) {
    match (inp.strength.is_empty(), inp.prefetch) {
        (true, true) => chunk_body_with::<false, true>(inp, q, o),
        (false, true) => chunk_body_with::<true, true>(inp, q, o),
        (true, false) => chunk_body_with::<false, false>(inp, q, o),
        (false, false) => chunk_body_with::<true, false>(inp, q, o),
    }
}

/// Every contact of chunk `q`.
#[inline(always)]
fn chunk_body_with<const SCATTER: bool, const PREFETCH: bool>(inp: &Inputs, q: usize, o: Outputs) {
    let breaks = &mut o.breaks[0];
    breaks.clear();
    let p0 = q * PARTICLE_CHUNK;
    let p1 = (p0 + PARTICLE_CHUNK).min(inp.n());
    let c0 = inp.first(p0);
    // The radii cut to the state's length n: the six j-side loads then share one bounds
    // check (`j < n`) instead of one each.
    let side = JSide::of(inp);
    let (st, r) = (side.state, side.r);
    // j-side sums of in-chunk contacts arrive before their particle's own i-side contacts.
    // One interleaved local array (a power-of-two length, so the masked index needs no bounds
    // check) keeps each particle's three sums in one cache line.
    let mut acc = [[0.0f64; 3]; PARTICLE_CHUNK];
    const MASK: usize = PARTICLE_CHUNK - 1;
    let mut slots = o.out.iter_mut();
    // The j words read-only in the loop, so it can read ahead of itself for the prefetch.
    let cj: &[u32] = o.cj;
    let last = cj.len().saturating_sub(1);
    // i also reads the state view and `contact_start[i + 1]`, so a range it stays.
    #[allow(clippy::needless_range_loop)]
    for i in p0..p1 {
        let li = i - p0;
        let [fx0, fy0, tq0] = acc[li & MASK];
        let mut fi = [fx0, fy0];
        let mut ti = tq0;
        let me = [st.x(i), st.y(i), st.vx(i), st.vy(i), st.w(i), r[i]];
        let a = inp.first(i) - c0;
        let b = inp.first(i + 1) - c0;
        for (k, (word, h)) in cj[a..b].iter().zip(&mut o.hist[a..b]).enumerate() {
            if PREFETCH {
                let ahead = cj[(a + k + PREFETCH_CONTACTS).min(last)];
                prefetch_j_side(inp, (ahead & J_INDEX) as usize);
            }
            let j = (*word & J_INDEX) as usize;
            let (fxj, fyj, tj) = contact_pair::<SCATTER>(
                inp,
                &side,
                &me,
                *word,
                h,
                c0 + a + k,
                (&mut fi, &mut ti),
                breaks,
            );
            if j < p1 {
                let sum = &mut acc[(j - p0) & MASK];
                sum[0] += fxj;
                sum[1] += fyj;
                sum[2] += tj;
            } else if let Some(slot) = slots.next() {
                *slot = [fxj, fyj, tj];
            }
        }
        o.fx[li] = fi[0];
        o.fy[li] = fi[1];
        o.tq[li] = ti;
    }
    locate_breaks(inp, breaks);
    for b in breaks.iter() {
        o.cj[b.contact as usize - c0] &= !J_BONDED;
    }
}

/// Where each of a chunk's breaks lies: the contact point and the normal's angle, from the
/// state the contact loop read (the fused pass moves the chunk's particles before the breaks
/// are resolved).
fn locate_breaks(inp: &Inputs, breaks: &mut [RawBreak]) {
    for b in breaks {
        let [i, j] = inp.pairs[b.contact as usize];
        let (iu, ju) = (i as usize, j as usize);
        let (st, r) = (&inp.state, inp.r);
        let dx = st.x(ju) - st.x(iu);
        let dy = st.y(ju) - st.y(iu);
        let d = dx.hypot(dy);
        let gap = d - r[iu] - r[ju];
        let s = (r[iu] + 0.5 * gap) / d;
        b.at = [st.x(iu) + s * dx, st.y(iu) + s * dy, dy.atan2(dx)];
    }
}

/// The j-side particle arrays of the contact loop, the radii cut to the state's length n: the
/// six j-side loads then share one bounds check (`j < n`) instead of one each.
#[derive(Clone, Copy)]
struct JSide<'a> {
    state: StateView<'a>,
    r: &'a [f64],
}

impl<'a> JSide<'a> {
    fn of(inp: &Inputs<'a>) -> JSide<'a> {
        JSide {
            state: inp.state,
            r: &inp.r[..inp.n()],
        }
    }
}

/// One contact (`word`, history `h`, index `c`) of particle i (`me`: x, y, vx, vy, omega, R):
/// updates its history, adds the reaction on i to `fi` and `ti`, records a break, and returns
/// the force and torque on j.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn contact_pair<const SCATTER: bool>(
    inp: &Inputs,
    side: &JSide,
    me: &[f64; 6],
    word: u32,
    h: &mut History,
    c: usize,
    (fi, ti): (&mut [f64; 2], &mut f64),
    breaks: &mut Vec<RawBreak>,
) -> (f64, f64, f64) {
    let [xi, yi, vxi, vyi, wi, ri] = *me;
    let JSide { state: st, r } = *side;
    let j = (word & J_INDEX) as usize;
    let rj = r[j];
    let (xj, yj) = (st.x(j), st.y(j));
    let dx = xj - xi;
    let dy = yj - yi;
    let d = (dx * dx + dy * dy).sqrt();
    let gap = d - ri - rj;
    // The linear part's own gap, from its reference (0 unless installed overlapped).
    let lgap = gap - inp.g0[c];
    let bonded = word & J_BONDED != 0;
    if !bonded && lgap >= 0.0 {
        // Open unbonded contact: no force, no shear history.
        h.fs = 0.0;
        return (0.0, 0.0, 0.0);
    }
    let inv = 1.0 / d;
    let nx = dx * inv;
    let ny = dy * inv;
    let ai = ri + 0.5 * gap;
    let aj = rj + 0.5 * gap;
    let (wj, dvx, dvy) = (st.w(j), st.vx(j) - vxi, st.vy(j) - vyi);
    let cls = &inp.classes[((word >> J_CLASS_SHIFT) & 7) as usize];
    let dt = cls.dt;
    let inc = Increments {
        dn: (dvx * nx + dvy * ny) * dt,
        ds: (-dvx * ny + dvy * nx - wj * aj - wi * ai) * dt,
        dtheta: (wj - wi) * dt,
    };
    let p = &cls.props;
    // A compare and select: radii are never NaN, so this is `ri.min(rj)` without the NaN
    // fix-up that `f64::min` costs.
    let r_min = if ri < rj { ri } else { rj };
    let inv_sum = 1.0 / (ri + rj);
    let kn = contact::linear::normal_stiffness_with_reciprocal(
        p.linear_modulus,
        THICKNESS,
        r_min,
        inv_sum,
    );
    let ks = kn * cls.inv_kappa[0];
    let mut fn_ = contact::linear::update(kn, ks, p.friction, lgap, inc.ds, &mut h.fs);
    let mut fs = h.fs;
    let mut m = 0.0;
    if bonded {
        let g = BondGeometry::with_reciprocals(p, THICKNESS, r_min, inv_sum, cls.inv_kappa[1]);
        let s = if SCATTER { inp.strength[c] } else { 1.0 };
        if let Some(failure) = contact::parallel_bond::update(p, &g, &inc, s, &mut h.bond) {
            // The bond flag is cleared after the loop (nothing reads it before).
            breaks.push(RawBreak {
                contact: c as u32,
                failure,
                at: [0.0; 3],
            });
        }
        fn_ += h.bond.fn_;
        fs += h.bond.fs;
        m = h.bond.m;
    }
    // Force on j: fn n + fs t with t = (-ny, nx); i gets the reaction. Torques per physics
    // reference 1.2.
    let fxj = fn_ * nx - fs * ny;
    let fyj = fn_ * ny + fs * nx;
    fi[0] -= fxj;
    fi[1] -= fyj;
    *ti += -ai * fs - m;
    (fxj, fyj, -aj * fs + m)
}

impl Engine {
    /// Computes all particle-particle contact forces for the current state: sums within a
    /// chunk into `fx, fy, torque`, j-side force and torque of cross-chunk contacts into their
    /// slots.
    pub(super) fn contact_forces(&mut self) {
        self.contact_pass_with(false);
    }

    /// The pass over every contact with each chunk's particles advanced right after its
    /// contacts (but the deferred ones, see [`Finisher`]); the platen slots must be written.
    pub(super) fn contact_pass_fused(&mut self) {
        self.contact_pass_with(true);
    }

    fn contact_pass_with(&mut self, fuse: bool) {
        // This rank's chunks (all of them on one).
        let [qa, qb] = self.own_chunks();
        let step = self.step_consts(self.dt);
        // The state, borrowed mutably for the pass: read through views, and in a fused pass
        // written by the chunks' integration (the invariant at `StatePtrs`).
        let state = StatePtrs::new(StateMut {
            x: &mut self.x,
            y: &mut self.y,
            th: &mut self.theta,
            vx: &mut self.vx,
            vy: &mut self.vy,
            w: &mut self.omega,
        });
        // Slot 7 (no class) repeats class 0; the packed class is always below N_CLASSES.
        let classes = std::array::from_fn(|c| {
            let c = if c < N_CLASSES { c } else { 0 };
            ClassConsts {
                props: self.props[c],
                inv_kappa: self.inv_kappa[c],
                dt: self.dt,
            }
        });
        let tables = lanes::Tables::of(&classes);
        let inp = Inputs {
            state: state.view(),
            r: &self.radius,
            contact_start: &self.contact_start,
            cbase: self.cbase,
            pairs: &self.pairs,
            cross_start: &self.cross_start,
            classes: &classes,
            tables: &tables,
            strength: &self.contact_strength,
            g0: &self.g0,
            isa: self.kernel.isa(),
            lanes: self.kernel.lanes(),
            prefetch: self.prefetch,
        };
        if qa == qb {
            return;
        }
        let (pa, ca) = (qa * PARTICLE_CHUNK, inp.first(qa * PARTICLE_CHUNK));
        if fuse {
            for d in self.chunk_done.iter().chain(&self.deferred_done) {
                d.store(false, Ordering::Relaxed);
            }
        }
        // The slots, borrowed mutably here for the pass: the chunks write their cross slots
        // through `CrossSlots`, and the finisher reads them (part 4 of the invariant at
        // `StatePtrs`).
        let n_out = self.out.len();
        let out_ptr = self.out.as_mut_ptr();
        let slots = CrossSlots {
            ptr: out_ptr,
            n_cross: self.n_cross,
        };
        let fin = fuse.then_some(Finisher {
            state,
            inv_m: &self.inv_mass,
            inv_i: &self.inv_inertia,
            r: &self.radius,
            x_ref: &self.x_ref,
            y_ref: &self.y_ref,
            adj_start: &self.adj_start,
            adj: &self.adj,
            slotted: &self.slotted,
            deferred: &self.deferred,
            deferred_done: &self.deferred_done,
            chunk_done: &self.chunk_done,
            out: out_ptr,
            n_out,
            step,
            isa: inp.isa,
        });
        run(
            &inp,
            fin.as_ref(),
            slots,
            qa,
            qb,
            Outputs {
                fx: &mut self.fx[pa..],
                fy: &mut self.fy[pa..],
                tq: &mut self.torque[pa..],
                hist: &mut self.hist[ca..],
                cj: &mut self.cj[ca..],
                out: &mut [],
                breaks: &mut self.break_bufs[qa..],
                partials: &mut self.partials[qa..],
            },
        );
    }

    /// Particle-platen contacts (serial: a few per cent of the particles at most).
    pub(super) fn wall_forces(&mut self) {
        let nc = self.n_cross;
        let mut fb = 0.0;
        let mut ft = 0.0;
        let (mut fl, mut fr) = (0.0, 0.0);
        let dt = self.dt;
        for (k, wc) in self.walls.iter_mut().enumerate() {
            let p = wc.particle as usize;
            let props = &self.props[self.particle_class[p] as usize];
            let kn = contact::wall::normal_stiffness(props.linear_modulus, THICKNESS);
            let ks = contact::linear::shear_stiffness(kn, props.linear_stiffness_ratio);
            if let (Some(sw), true) = (&self.sides, wc.side >= 2) {
                // A lateral wall: n = (nx, 0) into the particle, t = (0, nx).
                let (nx, dist) = if wc.side == 2 {
                    (1.0, self.x[p] - sw.left)
                } else {
                    (-1.0, sw.right - self.x[p])
                };
                let gap = dist - self.radius[p];
                let ds = (self.vy[p] * nx - self.omega[p] * dist) * dt;
                let fn_ = contact::wall::update(kn, ks, self.platen_friction, gap, ds, &mut wc.fs);
                wc.fn_ = fn_;
                self.out[nc + k] = [fn_ * nx, wc.fs * nx, -dist * wc.fs];
                if wc.side == 2 {
                    fl += fn_;
                } else {
                    fr += fn_;
                }
                continue;
            }
            // n points from the wall into the particle: +y at the bottom, -y at the top.
            let (ny, dist) = if wc.side == 0 {
                (1.0, self.y[p] - self.platens.bottom)
            } else {
                (-1.0, self.platens.top - self.y[p])
            };
            // A capped particle's contact closes at its initial gap (the cap fills it).
            let gap = dist - self.radius[p] - wc.cap;
            // t = (-ny, 0); the particle's contact point lies at -dist n from its centre. The
            // walls move along n only, so only the particle adds to the slip.
            let vt = -self.vx[p] * ny;
            let ds = (vt - self.omega[p] * dist) * dt;
            let fn_ = contact::wall::update(kn, ks, self.platen_friction, gap, ds, &mut wc.fs);
            wc.fn_ = fn_;
            let fs = wc.fs;
            self.out[nc + k] = [-fs * ny, fn_ * ny, -dist * fs];
            if wc.side == 0 {
                fb += fn_;
            } else {
                ft += fn_;
            }
        }
        self.platens.force = (fb, ft);
        if let Some(sw) = &mut self.sides {
            sw.force = (fl, fr);
        }
    }

    /// Turns this step's raw breaks into events (contact order) and updates the bond states.
    pub(super) fn resolve_breaks(&mut self) {
        for b in 0..self.break_bufs.len() {
            for k in 0..self.break_bufs[b].len() {
                let raw = self.break_bufs[b][k];
                self.resolve_break(raw);
            }
        }
    }

    pub(super) fn resolve_break(&mut self, raw: RawBreak) {
        let bond = self.unbond(raw.contact as usize);
        self.record_break(bond, raw.failure, raw.at);
    }

    /// Contact `c` no longer bonded; returns its bond, whose break it was.
    pub(super) fn unbond(&mut self, c: usize) -> u32 {
        let bond = self.bond_of[c];
        debug_assert_ne!(bond, NO_BOND);
        self.flags[c] &= !FLAG_BONDED;
        bond
    }

    /// Bond `bond`'s state after its break, and the break's event, from the bond's class
    /// and particles (those of its contact), which every rank holds.
    pub(super) fn record_break(&mut self, bond: u32, failure: contact::Failure, at: [f64; 3]) {
        let b = bond as usize;
        self.bond_state[b] = failure.mode.state_code();
        let class = self.bond_class[b];
        let [i, j] = self.bond_pairs[b];
        let p = &self.props[class as usize];
        let rbar = p.radius_multiplier * self.radius[i as usize].min(self.radius[j as usize]);
        self.pending.push(BreakEvent {
            step: self.step,
            time: self.time,
            bond,
            i,
            j,
            class,
            mode: failure.mode,
            x: at[0],
            y: at[1],
            normal_angle: at[2],
            width: 2.0 * rbar,
            sigma: failure.sigma,
            tau: failure.tau,
        });
    }
}
