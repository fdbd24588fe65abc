//! The contact loop several contacts at a time, in vector lanes: the law of
//! [`super::contact_pair`] on a batch of `N` consecutive contacts of a chunk (whatever their
//! particle i), then the sums in contact order in scalar code, exactly as the scalar loop adds
//! them. One source, generic over the vector width ([`Simd`]), instantiated by thin shells per
//! instruction set: [`avx512`] (8 contacts per vector), [`avx2`] (4) and [`portable`] (plain
//! arrays, any target). Every lane computes the same IEEE operations in the same order as the
//! scalar code, with no multiply-add fused, and the sums are the scalar loop's, so the state is
//! the same bit for bit (`tests.rs` here, contact by contact; `tests/verification/determinism.rs`,
//! whole steps). Lanes of open contacts are worked out and then masked away, as are the rare
//! breaks, which are recorded from the lanes' values by the scalar code.
//!
//! The pass over every contact runs here.
use std::mem::{offset_of, size_of};

use super::{ClassConsts, Inputs, Outputs};
use crate::contact::{self, BondForces, BondGeometry, Failure, FailureMode};
use crate::engine::{
    History, Isa, J_BONDED, J_CLASS_SHIFT, J_INDEX, PARTICLE_CHUNK, RawBreak, THICKNESS,
};

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod portable;
#[cfg(test)]
mod tests;

/// The widest batch (AVX-512).
const MAX_LANES: usize = 8;

/// How many contacts ahead the loop asks for the histories.
const HIST_AHEAD: usize = 64;

// The histories are read and written as whole vectors of f64, four per history.
const _: () = assert!(
    size_of::<History>() == 32
        && offset_of!(History, fs) == 0
        && offset_of!(History, bond) + offset_of!(BondForces, fn_) == 8
        && offset_of!(History, bond) + offset_of!(BondForces, fs) == 16
        && offset_of!(History, bond) + offset_of!(BondForces, m) == 24,
    "the lanes read the history as fs, bond fn, fs, m"
);

/// The vector operations of the lanes loop on `N` lanes of f64. A value of an implementing
/// type is a token: it exists only where the CPU runs its instructions (its constructor
/// checks), so the operations are safe to call; those that touch memory are `unsafe` and
/// state what they read or write. Each arithmetic operation is the one IEEE operation of its
/// name on every lane (no fused multiply-add), so a lane gives the scalar code's bits.
///
/// A mask's lanes past the batch's valid ones may be set or not; the loop only reads the
/// valid lanes.
pub(super) trait Simd: Copy {
    /// Lanes per vector (at most [`MAX_LANES`]).
    const N: usize;
    /// `N` f64.
    type F: Copy;
    /// A mask of `N` lanes.
    type M: Copy;
    /// `N` u32 (particle indices, j words).
    type U: Copy;
    /// The class field of each lane, as [`Simd::table`] reads it.
    type C: Copy;
    /// Lane indices into a window of `N` consecutive f64 ([`Simd::window`]).
    type R: Copy;

    fn splat(self, v: f64) -> Self::F;
    fn add(self, a: Self::F, b: Self::F) -> Self::F;
    fn sub(self, a: Self::F, b: Self::F) -> Self::F;
    fn mul(self, a: Self::F, b: Self::F) -> Self::F;
    fn div(self, a: Self::F, b: Self::F) -> Self::F;
    fn sqrt(self, a: Self::F) -> Self::F;
    /// `|a|` (the sign bit cleared).
    fn abs(self, a: Self::F) -> Self::F;
    /// `-a` (the sign bit flipped).
    fn neg(self, a: Self::F) -> Self::F;
    /// `mag.copysign(sign)`.
    fn copysign(self, mag: Self::F, sign: Self::F) -> Self::F;
    /// `a >= b` (false where either is NaN).
    fn ge(self, a: Self::F, b: Self::F) -> Self::M;
    /// `a > b` (false where either is NaN).
    fn gt(self, a: Self::F, b: Self::F) -> Self::M;
    /// `a < b` (false where either is NaN).
    fn lt(self, a: Self::F, b: Self::F) -> Self::M;
    /// `b` where `m`, else `a`.
    fn select(self, m: Self::M, a: Self::F, b: Self::F) -> Self::F;
    /// `a` where `m`, else `+0.0`.
    fn zero_unless(self, m: Self::M, a: Self::F) -> Self::F;
    /// `a + b` where `m`, else `a`.
    fn add_where(self, m: Self::M, a: Self::F, b: Self::F) -> Self::F;

    /// Lanes `0..n`.
    fn prefix(self, n: usize) -> Self::M;
    fn and(self, a: Self::M, b: Self::M) -> Self::M;
    fn or(self, a: Self::M, b: Self::M) -> Self::M;
    /// `a & !b`.
    fn and_not(self, a: Self::M, b: Self::M) -> Self::M;
    fn not(self, a: Self::M) -> Self::M;
    /// Bit l set where lane l is.
    fn bits(self, m: Self::M) -> u32;

    /// `p[0..n]` (the rest 0).
    ///
    /// # Safety
    /// `p[0..n]` is readable, `n <= N`.
    unsafe fn load_words(self, p: *const u32, n: usize) -> Self::U;
    /// The first index of each of the pairs `p[0..n]` (the rest 0).
    ///
    /// # Safety
    /// `p[0..n]` is readable, `n <= N`.
    unsafe fn load_first(self, p: *const [u32; 2], n: usize) -> Self::U;
    /// Each lane's `word & J_INDEX`.
    fn j_index(self, words: Self::U) -> Self::U;
    /// Each lane's 4-bit class field.
    fn class(self, words: Self::U) -> Self::C;
    /// The lanes of `valid` whose word has the bond flag.
    fn bonded(self, valid: Self::M, words: Self::U) -> Self::M;
    /// Whether any of lanes `0..n` of `a` or `b` is `>= bound` (unsigned).
    fn any_at_least(self, n: usize, a: Self::U, b: Self::U, bound: u32) -> bool;
    /// `t[c]` for each lane's class `c`.
    fn table(self, t: &[f64; 8], cls: Self::C) -> Self::F;
    /// `a[idx]` in lanes `0..n` (the rest 0).
    ///
    /// # Safety
    /// `a[idx[l]]` is readable for each `l < n`, `n <= N`.
    unsafe fn gather(self, a: *const f64, idx: Self::U, n: usize) -> Self::F;
    /// The window indices `idx - first` (wrapping).
    fn rel(self, idx: Self::U, first: u32) -> Self::R;
    /// `a[rel % N]` of each lane from the window `a[0..N]`.
    ///
    /// # Safety
    /// `a[0..N]` is readable.
    unsafe fn window(self, a: *const f64, rel: Self::R) -> Self::F;
    /// `p[0..n]` in lanes `0..n`, `or` in the others.
    ///
    /// # Safety
    /// `p[0..n]` is readable, `n <= N`.
    unsafe fn load_or(self, p: *const f64, n: usize, or: Self::F) -> Self::F;
    /// Histories `p[0..n]` as four field vectors (fs, bond fn, fs, m; the other lanes 0).
    ///
    /// # Safety
    /// `p[0..n]` is readable, `n <= N`.
    unsafe fn load_hist(self, p: *const History, n: usize) -> [Self::F; 4];
    /// Lanes `0..n` of the four field vectors to histories `p[0..n]`.
    ///
    /// # Safety
    /// `p[0..n]` is writable, `n <= N`.
    unsafe fn store_hist(self, p: *mut History, n: usize, f: [Self::F; 4]);
    /// The lanes to `out[0..N]`.
    fn store(self, v: Self::F, out: &mut [f64; MAX_LANES]);
    /// The lanes to `out[0..N]`.
    fn store_u(self, v: Self::U, out: &mut [u32; MAX_LANES]);

    /// Four f64 of one lane, in a vector where the build has one.
    type Q: Copy;
    /// Lane l of `a, b, c, d` as row l, `(a[l], b[l], c[l], d[l])`, for `l < N` (the other
    /// rows are not read).
    fn rows(self, v: [Self::F; 4]) -> [Self::Q; MAX_LANES];
    /// `(q[0], q[1], q[3], q[2])`.
    fn swap_last(self, q: Self::Q) -> Self::Q;
    /// `acc[k] += q[k]` for each k, one IEEE addition each.
    fn add_row(self, acc: &mut [f64; 4], q: Self::Q);
    /// `acc[k] -= q[k]` for each k, one IEEE subtraction each.
    fn sub_row(self, acc: &mut [f64; 4], q: Self::Q);
    /// The row's four f64.
    fn row(self, q: Self::Q) -> [f64; 4];
}

/// The lanes loop of chunk `q`, in the build of `inp.isa` (the CPU has been checked, and each
/// shell checks again).
pub(super) fn chunk(inp: &Inputs, q: usize, o: Outputs) {
    match inp.isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => avx512::chunk(inp, q, o),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => avx2::chunk(inp, q, o),
        _ => portable::chunk(inp, q, o),
    }
}

/// The class constants the lanes read, one 8-entry table per constant (indexed by the low 3
/// bits of the class field of the j word, as [`Inputs::classes`]). The products the scalar code forms
/// first are formed here once per class, the same operations in the same order: `2 E* t` and
/// `3 beta`.
pub(super) struct Tables {
    /// `2 E* t` of the linear normal stiffness.
    k2: [f64; 8],
    inv_kappa_lin: [f64; 8],
    friction: [f64; 8],
    dt: [f64; 8],
    inv_kappa_bond: [f64; 8],
    radius_multiplier: [f64; 8],
    bond_modulus: [f64; 8],
    tensile: [f64; 8],
    cohesion: [f64; 8],
    tan_phi: [f64; 8],
    /// `3 beta` of the tension test.
    beta3: [f64; 8],
}

impl Tables {
    pub(super) fn of(classes: &[ClassConsts; 8]) -> Tables {
        let f = |g: &dyn Fn(&ClassConsts) -> f64| std::array::from_fn(|c| g(&classes[c]));
        Tables {
            k2: f(&|c| 2.0 * c.props.linear_modulus * THICKNESS),
            inv_kappa_lin: f(&|c| c.inv_kappa[0]),
            friction: f(&|c| c.props.friction),
            dt: f(&|c| c.dt),
            inv_kappa_bond: f(&|c| c.inv_kappa[1]),
            radius_multiplier: f(&|c| c.props.radius_multiplier),
            bond_modulus: f(&|c| c.props.bond_modulus),
            tensile: f(&|c| c.props.tensile_strength),
            cohesion: f(&|c| c.props.cohesion),
            tan_phi: f(&|c| c.props.tan_friction_angle),
            beta3: f(&|c| 3.0 * c.props.moment_factor),
        }
    }
}

/// The chunk's sums. Each particle's force and torque are summed in its slot in contact order,
/// which is the scalar loop's order: the j-side sums of the contacts of earlier particles
/// first, then its own contacts' reactions (nothing is added to a particle after its own
/// contacts, whose j all lie beyond it).
struct Sums<'a> {
    p1: usize,
    acc: Acc,
    slots: std::slice::IterMut<'a, [f64; 3]>,
}

/// Per particle of the chunk fx, fy, torque and a fourth f64 that is never read: a particle's
/// three sums are one aligned vector, added to by one vector operation.
#[repr(C, align(32))]
struct Acc([[f64; 4]; PARTICLE_CHUNK]);

/// Asks the cache for the line at `p` (a hint: it never faults, whatever the address).
#[inline(always)]
fn prefetch(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: a prefetch reads nothing into the program and never faults; SSE is part of
        // baseline x86-64.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p as *const i8) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Every contact of chunk `q` (the pass over every contact), `S::N` at a time. Inlined into
/// each shell's `target_feature` function, whose instructions its operations then take.
#[inline(always)]
pub(super) fn chunk_with<S: Simd, const SCATTER: bool>(s: S, inp: &Inputs, q: usize, o: Outputs) {
    let breaks = &mut o.breaks[0];
    breaks.clear();
    let p0 = q * PARTICLE_CHUNK;
    let p1 = (p0 + PARTICLE_CHUNK).min(inp.n());
    let c0 = inp.first(p0);
    let nc = inp.first(p1) - c0;
    let n = inp.n();
    // What the batches' loads and gathers rely on: every contact of the chunk lies in its
    // slices, every particle array is n long (the state's are).
    assert!(
        nc <= o.cj.len()
            && nc <= o.hist.len()
            && c0 + nc <= inp.pairs.len()
            && c0 + nc <= inp.g0.len()
            && (!SCATTER || c0 + nc <= inp.strength.len())
            && inp.r.len() == n
    );
    let mut sums = Sums {
        p1,
        acc: Acc([[0.0; 4]; PARTICLE_CHUNK]),
        slots: o.out.iter_mut(),
    };
    let (cj, hist) = (&o.cj[..nc], &mut o.hist[..nc]);
    let pairs = &inp.pairs[c0..c0 + nc];
    let mut k0 = 0;
    while k0 + S::N <= nc {
        if inp.prefetch {
            // The last contacts of a chunk have no contacts ahead to ask for.
            let a = k0 + super::PREFETCH_CONTACTS;
            if let Some(ws) = cj.get(a..a + S::N) {
                let mut js = [0; MAX_LANES];
                // SAFETY: `ws` holds N words.
                s.store_u(
                    s.j_index(unsafe { s.load_words(ws.as_ptr(), S::N) }),
                    &mut js,
                );
                for &j in &js[..S::N] {
                    super::prefetch_j_side(inp, j as usize);
                }
            }
            // The histories HIST_AHEAD contacts on, 32 bytes each.
            let h = hist.as_ptr().wrapping_add(k0 + HIST_AHEAD) as *const u8;
            for line in 0..(32 * S::N).div_ceil(64) {
                prefetch(h.wrapping_add(64 * line));
            }
        }
        let g = geometry(s, inp, cj, pairs, c0, k0, S::N, p1);
        law::<S, SCATTER>(s, inp, g, cj, pairs, hist, c0, &mut sums, breaks);
        k0 += S::N;
    }
    if k0 < nc {
        let g = geometry(s, inp, cj, pairs, c0, k0, nc - k0, p1);
        law::<S, SCATTER>(s, inp, g, cj, pairs, hist, c0, &mut sums, breaks);
    }
    for (li, [fx, fy, tq, _]) in sums.acc.0[..p1 - p0].iter().enumerate() {
        o.fx[li] = *fx;
        o.fy[li] = *fy;
        o.tq[li] = *tq;
    }
    super::locate_breaks(inp, breaks);
    for b in breaks.iter() {
        o.cj[b.contact as usize - c0] &= !J_BONDED;
    }
}

/// A batch's particles and geometry, up to the square root and the divisions, as [`law`]
/// reads them.
struct Geometry<S: Simd> {
    k0: usize,
    n: usize,
    valid: S::M,
    bonded: S::M,
    words: S::U,
    lgap: S::F,
    nx: S::F,
    ny: S::F,
    ai: S::F,
    aj: S::F,
    dvx: S::F,
    dvy: S::F,
    wi: S::F,
    wj: S::F,
    r_min: S::F,
    inv_sum: S::F,
}

/// The geometry of contacts `k0..k0 + n` of the chunk (`1 <= n <= N`; the other lanes are
/// not read), their particles i and j from `pairs` and `cj` (`p1`: the chunk's end).
///
/// Inlined into [`chunk_with`], as [`law`] and [`class_consts`] are (a call per batch cost
/// more than a quarter of the loop's time in AVX-512).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn geometry<S: Simd>(
    s: S,
    inp: &Inputs,
    cj: &[u32],
    pairs: &[[u32; 2]],
    c0: usize,
    k0: usize,
    n: usize,
    p1: usize,
) -> Geometry<S> {
    assert!(n >= 1 && n <= S::N && k0 + n <= cj.len() && k0 + n <= pairs.len());
    let valid = s.prefix(n);
    // SAFETY: contacts k0..k0 + n lie in `cj` and `pairs` (checked above).
    let (words, iv) = unsafe {
        (
            s.load_words(cj.as_ptr().add(k0), n),
            s.load_first(pairs.as_ptr().add(k0), n),
        )
    };
    let jv = s.j_index(words);
    // Both particle indices are checked before any gather reads with them.
    assert!(
        !s.any_at_least(n, jv, iv, inp.n() as u32),
        "contact particle beyond the particles"
    );
    let bonded = s.bonded(valid, words);
    let [x, y, vx, vy, w] = inp.state.bases();
    let r = inp.r.as_ptr();
    // SAFETY (the gathers): lanes 0..n index below n (checked), every particle array is n
    // long (`chunk_with`'s check), and they read particles i and j of the chunk's contacts
    // (part 1 of the invariant at `StatePtrs`).
    macro_rules! gather {
        ($a:expr, $idx:expr) => {
            unsafe { s.gather($a, $idx, n) }
        };
    }
    // The batch's particles i are a few consecutive ones: one load of the N from the first
    // and a permute per array, instead of a gather, where they fit in N.
    let first = pairs[k0][0] as usize;
    let span = pairs[k0 + n - 1][0] as usize - first;
    // The window stays in the chunk: in a fused pass another thread may be advancing the
    // next chunk's particles meanwhile.
    let (xi, yi, vxi, vyi, wi, ri) = if span < S::N && first + S::N <= p1 {
        let rel = s.rel(iv, first as u32);
        // SAFETY: first + N <= p1 <= n and the arrays are n long; the window holds particles
        // of this chunk (part 1 of the invariant at `StatePtrs`). The contacts are sorted by
        // i, so each valid lane's i - first lies in 0..=span < N (the others read any of the
        // window).
        macro_rules! window {
            ($a:expr) => {
                unsafe { s.window($a.add(first), rel) }
            };
        }
        (
            window!(x),
            window!(y),
            window!(vx),
            window!(vy),
            window!(w),
            window!(r),
        )
    } else {
        (
            gather!(x, iv),
            gather!(y, iv),
            gather!(vx, iv),
            gather!(vy, iv),
            gather!(w, iv),
            gather!(r, iv),
        )
    };
    let (xj, yj) = (gather!(x, jv), gather!(y, jv));
    let one = s.splat(1.0);
    // The distance first: its square root and division are the longest chain of the law.
    let dx = s.sub(xj, xi);
    let dy = s.sub(yj, yi);
    let d = s.sqrt(s.add(s.mul(dx, dx), s.mul(dy, dy)));
    let inv = s.div(one, d);
    let (vxj, vyj, wj, rj) = (
        gather!(vx, jv),
        gather!(vy, jv),
        gather!(w, jv),
        gather!(r, jv),
    );
    let zero = s.splat(0.0);
    // SAFETY: contacts c0 + k0.. c0 + k0 + n lie in `g0` (`chunk_with`'s check).
    let g0 = unsafe { s.load_or(inp.g0.as_ptr().add(c0 + k0), n, zero) };
    let half = s.splat(0.5);
    macro_rules! add {
        ($a:expr, $b:expr $(,)?) => {
            s.add($a, $b)
        };
    }
    macro_rules! sub {
        ($a:expr, $b:expr $(,)?) => {
            s.sub($a, $b)
        };
    }
    macro_rules! mul {
        ($a:expr, $b:expr $(,)?) => {
            s.mul($a, $b)
        };
    }

    let gap = sub!(sub!(d, ri), rj);
    let lgap = sub!(gap, g0);
    let nx = mul!(dx, inv);
    let ny = mul!(dy, inv);
    let ai = add!(ri, mul!(half, gap));
    let aj = add!(rj, mul!(half, gap));
    let dvx = sub!(vxj, vxi);
    let dvy = sub!(vyj, vyi);
    let r_min = s.select(s.lt(ri, rj), rj, ri);
    let inv_sum = s.div(one, add!(ri, rj));
    Geometry {
        k0,
        n,
        valid,
        bonded,
        words,
        lgap,
        nx,
        ny,
        ai,
        aj,
        dvx,
        dvy,
        wi,
        wj,
        r_min,
        inv_sum,
    }
}

/// The law of a batch (`g`: its geometry; its contacts' histories in `hist`), then the sums
/// in contact order.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn law<S: Simd, const SCATTER: bool>(
    s: S,
    inp: &Inputs,
    g: Geometry<S>,
    cj: &[u32],
    pairs: &[[u32; 2]],
    hist: &mut [History],
    c0: usize,
    sums: &mut Sums,
    breaks: &mut Vec<RawBreak>,
) {
    let Geometry {
        k0,
        n,
        valid,
        bonded,
        words,
        lgap,
        nx,
        ny,
        ai,
        aj,
        dvx,
        dvy,
        wi,
        wj,
        r_min,
        inv_sum,
    } = g;
    assert!(k0 + n <= cj.len() && k0 + n <= pairs.len() && k0 + n <= hist.len());
    let hbase = hist.as_mut_ptr().wrapping_add(k0);
    // SAFETY: histories k0..k0 + n lie in `hist` (checked above).
    let [fs0, bfn0, bfs0, bm0] = unsafe { s.load_hist(hbase, n) };
    let zero = s.splat(0.0);
    let one = s.splat(1.0);
    let thick = s.splat(THICKNESS);
    let [
        c_dt,
        c_k2,
        c_inv_kappa_lin,
        c_friction,
        c_radius_multiplier,
        c_bond_modulus,
        c_inv_kappa_bond,
        c_tensile,
        c_beta3,
        c_cohesion,
        c_tan_phi,
    ] = class_consts(s, inp.tables, &cj[k0..k0 + n], words);
    // Macros rather than closures, so that every operation is expanded inside the shell's
    // `target_feature` function, whatever the inliner does with closures.
    macro_rules! add {
        ($a:expr, $b:expr $(,)?) => {
            s.add($a, $b)
        };
    }
    macro_rules! sub {
        ($a:expr, $b:expr $(,)?) => {
            s.sub($a, $b)
        };
    }
    macro_rules! mul {
        ($a:expr, $b:expr $(,)?) => {
            s.mul($a, $b)
        };
    }

    // The linear part is closed where `!(lgap >= 0)`; a contact is open (no force, no
    // history) where it is unbonded and not closed.
    let apart = s.ge(lgap, zero);
    let closed = s.and_not(valid, apart);
    let open = s.and(s.and_not(apart, bonded), valid);
    let dt = c_dt;
    let dn = mul!(add!(mul!(dvx, nx), mul!(dvy, ny)), dt);
    let ds = mul!(
        sub!(
            sub!(add!(mul!(s.neg(dvx), ny), mul!(dvy, nx)), mul!(wj, aj)),
            mul!(wi, ai),
        ),
        dt,
    );
    let dth = mul!(sub!(wj, wi), dt);
    let kn = mul!(mul!(c_k2, r_min), inv_sum);
    let ks = mul!(kn, c_inv_kappa_lin);
    // contact::linear::update
    let fn_lin = s.zero_unless(closed, mul!(s.neg(kn), lgap));
    let trial = sub!(fs0, mul!(ks, ds));
    let limit = mul!(c_friction, fn_lin);
    let slip = s.gt(s.abs(trial), limit);
    let fs_lin = s.zero_unless(closed, s.select(slip, trial, s.copysign(limit, trial)));
    // contact::parallel_bond (BondGeometry::with_reciprocals, update)
    let radius = mul!(c_radius_multiplier, r_min);
    let area = mul!(mul!(s.splat(2.0), radius), thick);
    let inertia = mul!(
        mul!(mul!(mul!(s.splat(2.0 / 3.0), radius), radius), radius),
        thick,
    );
    let knb = mul!(c_bond_modulus, inv_sum);
    let ksb = mul!(knb, c_inv_kappa_bond);
    let bfn = sub!(bfn0, mul!(mul!(knb, area), dn));
    let bfs = sub!(bfs0, mul!(mul!(ksb, area), ds));
    let bm = sub!(bm0, mul!(mul!(knb, inertia), dth));
    let strength = if SCATTER {
        // SAFETY: with SCATTER, contacts c0 + k0.. c0 + k0 + n lie in `strength`
        // (`chunk_with`'s check).
        unsafe { s.load_or(inp.strength.as_ptr().add(c0 + k0), n, one) }
    } else {
        one
    };
    let sigma_c = mul!(c_tensile, strength);
    let tension = s.and(
        bonded,
        s.ge(
            add!(mul!(s.neg(bfn), radius), mul!(c_beta3, s.abs(bm))),
            mul!(mul!(sigma_c, area), radius),
        ),
    );
    let compression = s.neg(bfn);
    let cap = mul!(sigma_c, area);
    let capped = s.select(s.lt(compression, cap), cap, compression);
    let shear = s.and(
        bonded,
        s.ge(
            s.abs(bfs),
            sub!(
                mul!(mul!(c_cohesion, strength), area),
                mul!(capped, c_tan_phi),
            ),
        ),
    );
    let broken = s.or(tension, shear);
    let broken_bits = s.bits(broken) & ((1 << n) - 1);
    let (mut bfn, mut bfs, mut bm) = (bfn, bfs, bm);
    if broken_bits != 0 {
        let mut lanes = [[0.0; MAX_LANES]; 6];
        for (dst, v) in lanes.iter_mut().zip([bfn, bfs, bm, radius, area, inertia]) {
            s.store(v, dst);
        }
        record_breaks(
            c0 + k0,
            broken_bits,
            s.bits(tension),
            &lanes,
            &cj[k0..k0 + n],
            inp,
            breaks,
        );
        // A broken bond's forces are zero from this step on and add +0.
        bfn = s.select(broken, bfn, zero);
        bfs = s.select(broken, bfs, zero);
        bm = s.select(broken, bm, zero);
    }
    let fn_t = s.add_where(bonded, fn_lin, bfn);
    let fs_t = s.add_where(bonded, fs_lin, bfs);
    let m = s.zero_unless(bonded, bm);
    // Force on j: fn n + fs t; i gets the reaction. An open contact gives +0 to j and
    // nothing to i (-0 added to its torque, +0 taken from its force).
    let keep = s.not(open);
    let fxj = s.zero_unless(keep, sub!(mul!(fn_t, nx), mul!(fs_t, ny)));
    let fyj = s.zero_unless(keep, add!(mul!(fn_t, ny), mul!(fs_t, nx)));
    let tj = s.zero_unless(keep, add!(mul!(s.neg(aj), fs_t), m));
    let ti = s.select(keep, s.splat(-0.0), sub!(mul!(s.neg(ai), fs_t), m));
    // i's torque is added as `-(-ti)`, which is `+ ti` bit for bit (an IEEE subtraction is
    // the addition of the negated operand).
    let rows = s.rows([fxj, fyj, s.neg(ti), tj]);
    // The fields back (a bond field keeps its old value in an unbonded lane).
    let w1 = s.select(bonded, bfn0, bfn);
    let w2 = s.select(bonded, bfs0, bfs);
    let w3 = s.select(bonded, bm0, bm);
    // SAFETY: as the load of the histories.
    unsafe { s.store_hist(hbase, n, [fs_lin, w1, w2, w3]) };
    add_to_sums(s, sums, &rows, &pairs[k0..k0 + n], &cj[k0..k0 + n]);
}

/// The class constants of a batch (`words`: its j words, also in vector `v`), in the order
/// of [`law`]'s use: dt, k2, 1/kappa (linear), friction, radius multiplier, bond modulus,
/// 1/kappa (bond), tensile strength, 3 beta, cohesion, tan phi. Where every lane has the same
/// class, as most batches do, each is one broadcast rather than a table lookup.
#[inline(always)]
fn class_consts<S: Simd>(s: S, t: &Tables, words: &[u32], v: S::U) -> [S::F; 11] {
    let class_bits = 7 << J_CLASS_SHIFT;
    let w0 = words[0] & class_bits;
    let c = (w0 >> J_CLASS_SHIFT) as usize;
    macro_rules! consts {
        ($($tab:ident),*) => {
            if words.iter().fold(0, |a, w| a | (w ^ w0)) & class_bits == 0 {
                [$(s.splat(t.$tab[c])),*]
            } else {
                let cls = s.class(v);
                [$(s.table(&t.$tab, cls)),*]
            }
        };
    }
    consts!(
        dt,
        k2,
        inv_kappa_lin,
        friction,
        radius_multiplier,
        bond_modulus,
        inv_kappa_bond,
        tensile,
        beta3,
        cohesion,
        tan_phi
    )
}

/// The sums of a batch's lanes (`rows`: fx, fy, -(torque on i), torque on j of each lane;
/// `pairs`, `cj`: its contacts), in contact order, as the scalar loop adds them. The particles
/// are read again from memory, which is cheaper than keeping their vectors.
#[inline(always)]
fn add_to_sums<S: Simd>(
    s: S,
    sums: &mut Sums,
    rows: &[S::Q; MAX_LANES],
    pairs: &[[u32; 2]],
    cj: &[u32],
) {
    // A chunk starts at a multiple of its power-of-two length, so a particle's slot is its
    // index's low bits.
    const MASK: usize = PARTICLE_CHUNK - 1;
    for ((&q, [i, _]), word) in rows.iter().zip(pairs).zip(cj) {
        // fx - fxj, fy - fyj, torque + ti (the fourth is never read).
        s.sub_row(&mut sums.acc.0[*i as usize & MASK], q);
        let j = (word & J_INDEX) as usize;
        let q = s.swap_last(q);
        if j < sums.p1 {
            s.add_row(&mut sums.acc.0[j & MASK], q);
        } else if let Some(slot) = sums.slots.next() {
            let [fx, fy, tq, _] = s.row(q);
            *slot = [fx, fy, tq];
        }
    }
}

/// Records the breaks of the lanes in `broken` (contact `c` is lane 0, `words` the batch's
/// j words), in lane order, with the stresses [`contact::parallel_bond::update`] reports, from
/// the lanes' bond forces and geometry `v` (fn, fs, m, radius, area, inertia).
#[cold]
#[inline(never)]
fn record_breaks(
    c: usize,
    broken: u32,
    tension: u32,
    v: &[[f64; MAX_LANES]; 6],
    words: &[u32],
    inp: &Inputs,
    breaks: &mut Vec<RawBreak>,
) {
    for (l, word) in words.iter().enumerate() {
        if broken & (1 << l) == 0 {
            continue;
        }
        let [fn_, fs, m, radius, area, inertia] = v.map(|a| a[l]);
        let g = BondGeometry {
            radius,
            area,
            inertia,
            kn_a: 0.0,
            ks_a: 0.0,
            kn_i: 0.0,
        };
        let class = ((word >> J_CLASS_SHIFT) & 7) as usize;
        let beta = inp.classes[class].props.moment_factor;
        let (sigma, tau) = contact::parallel_bond::stresses(&g, beta, &BondForces { fn_, fs, m });
        let mode = if tension & (1 << l) != 0 {
            FailureMode::Tensile
        } else {
            FailureMode::Shear
        };
        breaks.push(RawBreak {
            contact: (c + l) as u32,
            failure: Failure { mode, sigma, tau },
            at: [0.0; 3],
        });
    }
}
