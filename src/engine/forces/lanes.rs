//! The contact loop eight contacts at a time, in AVX-512 lanes: the law of
//! [`super::contact_pair`] on a batch of eight consecutive contacts of a chunk (whatever their
//! particle i), then the sums in contact order in scalar code, exactly as the scalar loop adds
//! them. Every lane computes the same IEEE operations in the same order as the scalar code,
//! with no multiply-add fused, and the sums are the scalar loop's, so the state is the same bit
//! for bit (`tests/verification/determinism.rs`). Lanes of open contacts are worked out and
//! then masked away, as are the rare breaks, which are recorded from the lanes' values by the
//! scalar code.
//!
//! Only the pass over every contact runs here (not a subcycle substep's).
use std::arch::x86_64::*;
use std::mem::{offset_of, size_of};

use super::{ClassConsts, Inputs, Outputs};
use crate::contact::{self, BondForces, BondGeometry, Failure, FailureMode};
use crate::engine::{
    History, J_BONDED, J_CLASS_SHIFT, J_INDEX, PARTICLE_CHUNK, RawBreak, THICKNESS,
};

const LANES: usize = 8;

/// How many contacts ahead the loop asks for the histories.
const HIST_AHEAD: usize = 64;

// The histories are read and written as whole vectors of f64: eight of them are four.
const _: () = assert!(
    size_of::<History>() == 32
        && offset_of!(History, fs) == 0
        && offset_of!(History, bond) + offset_of!(BondForces, fn_) == 8
        && offset_of!(History, bond) + offset_of!(BondForces, fs) == 16
        && offset_of!(History, bond) + offset_of!(BondForces, m) == 24,
    "the lanes read the history as fs, bond fn, fs, m"
);

/// History vectors to field vectors: field f of history k is element 4k + f of the four
/// vectors (two histories each). A two-vector permute of vectors 0-1 with these indices
/// gives histories 0-3 in lanes 0-3, one of vectors 2-3 histories 4-7 in lanes 4-7.
const TO_FIELD: [[i64; 8]; 4] = {
    let mut t = [[0; 8]; 4];
    let mut f = 0;
    while f < 4 {
        let mut l = 0;
        while l < 8 {
            t[f][l] = (4 * (l % 4) + f) as i64;
            l += 1;
        }
        f += 1;
    }
    t
};

/// Field vectors back to history vectors: lane e of history vector r is field e % 4 of
/// history 2r + e / 4. A two-vector permute of fields 0-1 with these indices gives the lanes
/// of fields 0 and 1, one of fields 2-3 those of fields 2 and 3 (lanes [`HIGH_FIELDS`]).
const TO_HISTORY: [[i64; 8]; 4] = {
    let mut t = [[0; 8]; 4];
    let mut r = 0;
    while r < 4 {
        let mut e = 0;
        while e < 8 {
            t[r][e] = (8 * (e % 2) + 2 * r + e / 4) as i64;
            e += 1;
        }
        r += 1;
    }
    t
};

/// The lanes of a history vector that hold fields 2 and 3.
const HIGH_FIELDS: __mmask8 = 0b1100_1100;

/// The class constants the lanes read, one 16-entry table per constant (indexed by the 4-bit
/// class field of the j word, as [`Inputs::classes`]), each a pair of vectors for a two-table
/// permute. The products the scalar code forms first are formed here once per class, the same
/// operations in the same order: `2 E* t` and `3 beta`.
pub(super) struct Tables {
    /// `2 E* t` of the linear normal stiffness.
    k2: [f64; 16],
    inv_kappa_lin: [f64; 16],
    friction: [f64; 16],
    dt: [f64; 16],
    inv_kappa_bond: [f64; 16],
    radius_multiplier: [f64; 16],
    bond_modulus: [f64; 16],
    tensile: [f64; 16],
    cohesion: [f64; 16],
    tan_phi: [f64; 16],
    /// `3 beta` of the tension test.
    beta3: [f64; 16],
}

impl Tables {
    pub(super) fn of(classes: &[ClassConsts; 16]) -> Tables {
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
    p0: usize,
    p1: usize,
    acc: [[f64; 3]; PARTICLE_CHUNK],
    slots: std::slice::IterMut<'a, [f64; 3]>,
}

/// Per-lane results of a batch that the sums read.
struct BatchOut {
    fxj: [f64; LANES],
    fyj: [f64; LANES],
    tj: [f64; LANES],
    /// The torque added to i (`-0.0` for an open contact, which adds nothing).
    ti: [f64; LANES],
    j: [u32; LANES],
    i: [u32; LANES],
}

/// Every contact of chunk `q` (the pass over every contact), eight at a time.
///
/// # Safety
/// The CPU must have AVX-512 F and VL (checked by the caller, `Kernel::isa`).
#[target_feature(enable = "avx2,avx512f,avx512vl")]
pub(super) unsafe fn chunk<const SCATTER: bool>(inp: &Inputs, q: usize, o: Outputs) {
    let breaks = &mut o.breaks[0];
    breaks.clear();
    let p0 = q * PARTICLE_CHUNK;
    let p1 = (p0 + PARTICLE_CHUNK).min(inp.n);
    let c0 = inp.contact_start[p0] as usize;
    let nc = inp.contact_start[p1] as usize - c0;
    assert!(
        nc <= o.cj.len()
            && nc <= o.hist.len()
            && c0 + nc <= inp.g0.len()
            && (!SCATTER || c0 + nc <= inp.strength.len())
    );
    let mut sums = Sums {
        p0,
        p1,
        acc: [[0.0; 3]; PARTICLE_CHUNK],
        slots: o.out.iter_mut(),
    };
    let (cj, hist) = (&o.cj[..nc], &mut o.hist[..nc]);
    let pairs = &inp.pairs[c0..c0 + nc];
    let mut k0 = 0;
    while k0 + LANES <= nc {
        if inp.prefetch {
            let ahead = (k0 + super::PREFETCH_CONTACTS).min(nc - LANES);
            for w in &cj[ahead..ahead + LANES] {
                super::prefetch_j_side(inp, (w & J_INDEX) as usize);
            }
            // The histories HIST_AHEAD contacts on: 4 lines for 8 of them. A prefetch never
            // faults, whatever the address.
            let h = hist.as_ptr().wrapping_add(k0 + HIST_AHEAD) as *const i8;
            for line in 0..4 {
                _mm_prefetch::<_MM_HINT_T0>(h.wrapping_add(64 * line));
            }
        }
        // SAFETY: AVX-512 F and VL per this function's contract; contacts k0..k0+8 lie in
        // the chunk's slices.
        unsafe { batch::<SCATTER>(inp, cj, hist, pairs, c0, k0, 0xff, &mut sums, breaks) };
        k0 += LANES;
    }
    if k0 < nc {
        // SAFETY: as above; the lanes past the chunk's last contact are masked off.
        unsafe {
            batch::<SCATTER>(
                inp,
                cj,
                hist,
                pairs,
                c0,
                k0,
                (1u8 << (nc - k0)) - 1,
                &mut sums,
                breaks,
            )
        };
    }
    for (li, [fx, fy, tq]) in sums.acc[..p1 - p0].iter().enumerate() {
        o.fx[li] = *fx;
        o.fy[li] = *fy;
        o.tq[li] = *tq;
    }
    super::locate_breaks(inp, breaks);
    for b in breaks.iter() {
        o.cj[b.contact as usize - c0] &= !J_BONDED;
    }
}

// Macros rather than helper functions or closures, so that every intrinsic is expanded inside
// the `target_feature` function that calls it.

/// `a` with its sign flipped (exact, as the scalar negation).
macro_rules! neg {
    ($a:expr) => {
        _mm512_castsi512_pd(_mm512_xor_si512(
            _mm512_castpd_si512($a),
            _mm512_set1_epi64(i64::MIN),
        ))
    };
}

/// The magnitude of `mag` with the sign of `sign`, as `f64::copysign`: 0xCA is
/// `(m & sign) | (!m & mag)` bit for bit, m the sign bit.
macro_rules! copysign {
    ($mag:expr, $sign:expr) => {
        _mm512_castsi512_pd(_mm512_ternarylogic_epi64::<0xCA>(
            _mm512_set1_epi64(i64::MIN),
            _mm512_castpd_si512($sign),
            _mm512_castpd_si512($mag),
        ))
    };
}
macro_rules! mul {
    ($a:expr, $b:expr) => {
        _mm512_mul_pd($a, $b)
    };
}
macro_rules! add {
    ($a:expr, $b:expr) => {
        _mm512_add_pd($a, $b)
    };
}
macro_rules! sub {
    ($a:expr, $b:expr) => {
        _mm512_sub_pd($a, $b)
    };
}

/// Contacts `k0..k0 + 8` of the chunk (lanes outside `valid` are not read nor written), their
/// particles i and j from `pairs` and `cj`: the law in lanes, then the sums in contact order.
///
/// Inlined into [`chunk`], whose target features its intrinsics then take (a call per batch
/// cost more than a quarter of the loop's time).
///
/// # Safety
/// AVX-512 F and VL; every valid lane's contact index lies in `cj`, `hist` and `pairs`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn batch<const SCATTER: bool>(
    inp: &Inputs,
    cj: &[u32],
    hist: &mut [History],
    pairs: &[[u32; 2]],
    c0: usize,
    k0: usize,
    valid: __mmask8,
    sums: &mut Sums,
    breaks: &mut Vec<RawBreak>,
) {
    // SAFETY (the whole body): the masked loads and stores touch only valid lanes, whose
    // contacts lie in `cj`, `hist`, `pairs`, `g0` and `strength` (caller and `chunk`'s
    // check); the gathers read valid lanes only, with indices checked against n below, and
    // the i-side window only where it ends in the chunk (so by n); the particle arrays of
    // `inp` are n long (`Inputs::n`).
    let t = inp.tables;
    unsafe {
        let words = _mm256_maskz_loadu_epi32(valid, cj.as_ptr().add(k0) as *const i32);
        let jv = _mm256_and_si256(words, _mm256_set1_epi32(J_INDEX as i32));

        // i of each contact: the low half of each (i, j) pair.
        let iv = _mm512_cvtepi64_epi32(_mm512_maskz_loadu_epi64(
            valid,
            pairs.as_ptr().add(k0) as *const i64,
        ));
        // Both particle indices are checked before any gather reads with them.
        let n = _mm256_set1_epi32(inp.n as i32);
        let over =
            _mm256_mask_cmpge_epu32_mask(valid, jv, n) | _mm256_mask_cmpge_epu32_mask(valid, iv, n);
        assert!(over == 0, "contact particle beyond the particles");
        let cls = _mm512_cvtepu32_epi64(_mm256_and_si256(
            _mm256_srli_epi32::<{ J_CLASS_SHIFT as i32 }>(words),
            _mm256_set1_epi32(15),
        ));
        let bonded = _mm256_mask_test_epi32_mask(valid, words, _mm256_set1_epi32(J_BONDED as i32));
        // Masked, so that a lane past the chunk's last contact reads nothing (another thread
        // may be advancing particle 0 in a fused pass).
        macro_rules! gather {
            ($a:expr, $idx:expr) => {
                _mm512_mask_i32gather_pd::<8>(_mm512_setzero_pd(), valid, $idx, $a.as_ptr())
            };
        }
        macro_rules! table {
            ($tab:expr) => {
                _mm512_permutex2var_pd(
                    _mm512_loadu_pd($tab.as_ptr()),
                    cls,
                    _mm512_loadu_pd($tab.as_ptr().add(8)),
                )
            };
        }
        // The batch's particles i are a few consecutive ones: one load of the eight from the
        // first and a permute per array, instead of a gather, where they fit in eight.
        let n_valid = valid.count_ones() as usize;
        let first = pairs[k0][0] as usize;
        let span = pairs[k0 + n_valid - 1][0] as usize - first;
        // The window stays in the chunk: in a fused pass another thread may be advancing the
        // next chunk's particles meanwhile.
        let (xi, yi, vxi, vyi, wi, ri) = if span < LANES && first + LANES <= sums.p1 {
            let rel = _mm512_cvtepu32_epi64(_mm256_sub_epi32(iv, _mm256_set1_epi32(first as i32)));
            macro_rules! window {
                ($a:expr) => {
                    _mm512_permutexvar_pd(rel, _mm512_loadu_pd($a.as_ptr().add(first)))
                };
            }
            (
                window!(inp.x),
                window!(inp.y),
                window!(inp.vx),
                window!(inp.vy),
                window!(inp.w),
                window!(inp.r),
            )
        } else {
            (
                gather!(inp.x, iv),
                gather!(inp.y, iv),
                gather!(inp.vx, iv),
                gather!(inp.vy, iv),
                gather!(inp.w, iv),
                gather!(inp.r, iv),
            )
        };
        let (xj, yj, vxj, vyj, wj, rj) = (
            gather!(inp.x, jv),
            gather!(inp.y, jv),
            gather!(inp.vx, jv),
            gather!(inp.vy, jv),
            gather!(inp.w, jv),
            gather!(inp.r, jv),
        );
        // The eight histories are 4 vectors in memory: loaded and stored whole, transposed to
        // and from one vector per field in registers (permutes are far cheaper than gathers
        // and scatters).
        let hbase = hist.as_mut_ptr().add(k0) as *mut f64;
        // History vector r holds histories 2r and 2r + 1.
        let reg_mask = |r: usize| -> __mmask8 {
            if n_valid >= 2 * r + 2 {
                0xff
            } else if n_valid <= 2 * r {
                0
            } else {
                0x0f
            }
        };
        let (r0, r1, r2, r3) = (
            _mm512_maskz_loadu_pd(reg_mask(0), hbase),
            _mm512_maskz_loadu_pd(reg_mask(1), hbase.add(8)),
            _mm512_maskz_loadu_pd(reg_mask(2), hbase.add(16)),
            _mm512_maskz_loadu_pd(reg_mask(3), hbase.add(24)),
        );
        macro_rules! field {
            ($f:expr) => {{
                let idx = _mm512_loadu_epi64(TO_FIELD[$f].as_ptr());
                _mm512_mask_blend_pd(
                    0xf0,
                    _mm512_permutex2var_pd(r0, idx, r1),
                    _mm512_permutex2var_pd(r2, idx, r3),
                )
            }};
        }
        let zero = _mm512_setzero_pd();
        // History field order (`#[repr(C)]`, asserted above): fs, bond fn, fs, m.
        let fs0 = field!(0);
        let bfn0 = field!(1);
        let bfs0 = field!(2);
        let bm0 = field!(3);
        let g0 = _mm512_maskz_loadu_pd(valid, inp.g0.as_ptr().add(c0 + k0));
        let half = _mm512_set1_pd(0.5);
        let one = _mm512_set1_pd(1.0);
        let thick = _mm512_set1_pd(THICKNESS);

        let dx = sub!(xj, xi);
        let dy = sub!(yj, yi);
        let d = _mm512_sqrt_pd(add!(mul!(dx, dx), mul!(dy, dy)));
        let gap = sub!(sub!(d, ri), rj);
        let lgap = sub!(gap, g0);
        // The linear part is closed where `!(lgap >= 0)`; a contact is open (no force, no
        // history) where it is unbonded and not closed.
        let apart = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(lgap, zero);
        let closed = !apart & valid;
        let open = apart & !bonded & valid;
        let inv = _mm512_div_pd(one, d);
        let nx = mul!(dx, inv);
        let ny = mul!(dy, inv);
        let ai = add!(ri, mul!(half, gap));
        let aj = add!(rj, mul!(half, gap));
        let dvx = sub!(vxj, vxi);
        let dvy = sub!(vyj, vyi);
        let dt = table!(&t.dt);
        let dn = mul!(add!(mul!(dvx, nx), mul!(dvy, ny)), dt);
        let ds = mul!(
            sub!(
                sub!(add!(mul!(neg!(dvx), ny), mul!(dvy, nx)), mul!(wj, aj)),
                mul!(wi, ai)
            ),
            dt
        );
        let dth = mul!(sub!(wj, wi), dt);
        let r_min = _mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(ri, rj), rj, ri);
        let inv_sum = _mm512_div_pd(one, add!(ri, rj));
        let kn = mul!(mul!(table!(&t.k2), r_min), inv_sum);
        let ks = mul!(kn, table!(&t.inv_kappa_lin));
        // contact::linear::update
        let fn_lin = _mm512_maskz_mov_pd(closed, mul!(neg!(kn), lgap));
        let trial = sub!(fs0, mul!(ks, ds));
        let limit = mul!(table!(&t.friction), fn_lin);
        let slip = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(_mm512_abs_pd(trial), limit);
        let fs_lin = _mm512_maskz_mov_pd(
            closed,
            _mm512_mask_blend_pd(slip, trial, copysign!(limit, trial)),
        );
        // contact::parallel_bond (BondGeometry::with_reciprocals, update)
        let radius = mul!(table!(&t.radius_multiplier), r_min);
        let area = mul!(mul!(_mm512_set1_pd(2.0), radius), thick);
        let inertia = mul!(
            mul!(
                mul!(mul!(_mm512_set1_pd(2.0 / 3.0), radius), radius),
                radius
            ),
            thick
        );
        let knb = mul!(table!(&t.bond_modulus), inv_sum);
        let ksb = mul!(knb, table!(&t.inv_kappa_bond));
        let bfn = sub!(bfn0, mul!(mul!(knb, area), dn));
        let bfs = sub!(bfs0, mul!(mul!(ksb, area), ds));
        let bm = sub!(bm0, mul!(mul!(knb, inertia), dth));
        let s = if SCATTER {
            _mm512_mask_loadu_pd(one, valid, inp.strength.as_ptr().add(c0 + k0))
        } else {
            one
        };
        let sigma_c = mul!(table!(&t.tensile), s);
        let tension = _mm512_mask_cmp_pd_mask::<_CMP_GE_OQ>(
            bonded,
            add!(
                mul!(neg!(bfn), radius),
                mul!(table!(&t.beta3), _mm512_abs_pd(bm))
            ),
            mul!(mul!(sigma_c, area), radius),
        );
        let compression = neg!(bfn);
        let cap = mul!(sigma_c, area);
        let capped = _mm512_mask_blend_pd(
            _mm512_cmp_pd_mask::<_CMP_LT_OQ>(compression, cap),
            cap,
            compression,
        );
        let shear = _mm512_mask_cmp_pd_mask::<_CMP_GE_OQ>(
            bonded,
            _mm512_abs_pd(bfs),
            sub!(
                mul!(mul!(table!(&t.cohesion), s), area),
                mul!(capped, table!(&t.tan_phi))
            ),
        );
        let broken = tension | shear;
        if broken != 0 {
            record_breaks(
                c0 + k0,
                broken,
                tension,
                [bfn, bfs, bm, radius, area, inertia],
                cls,
                inp,
                breaks,
            );
        }
        // A broken bond's forces are zero from this step on and add +0.
        let bfn = _mm512_mask_mov_pd(bfn, broken, zero);
        let bfs = _mm512_mask_mov_pd(bfs, broken, zero);
        let bm = _mm512_mask_mov_pd(bm, broken, zero);
        let fn_t = _mm512_mask_add_pd(fn_lin, bonded, fn_lin, bfn);
        let fs_t = _mm512_mask_add_pd(fs_lin, bonded, fs_lin, bfs);
        let m = _mm512_maskz_mov_pd(bonded, bm);
        // Force on j: fn n + fs t; i gets the reaction. An open contact gives +0 to j and
        // nothing to i (-0 added to its torque, +0 taken from its force).
        let keep = !open;
        let fxj = _mm512_maskz_mov_pd(keep, sub!(mul!(fn_t, nx), mul!(fs_t, ny)));
        let fyj = _mm512_maskz_mov_pd(keep, add!(mul!(fn_t, ny), mul!(fs_t, nx)));
        let tj = _mm512_maskz_mov_pd(keep, add!(mul!(neg!(aj), fs_t), m));
        let ti = _mm512_mask_mov_pd(_mm512_set1_pd(-0.0), keep, sub!(mul!(neg!(ai), fs_t), m));
        // The fields back (a bond field keeps its old value in an unbonded lane), transposed
        // to the 4 vectors of the eight histories.
        let w1 = _mm512_mask_mov_pd(bfn0, bonded, bfn);
        let w2 = _mm512_mask_mov_pd(bfs0, bonded, bfs);
        let w3 = _mm512_mask_mov_pd(bm0, bonded, bm);
        macro_rules! store {
            ($r:expr) => {{
                let idx = _mm512_loadu_epi64(TO_HISTORY[$r].as_ptr());
                _mm512_mask_storeu_pd(
                    hbase.add(8 * $r),
                    reg_mask($r),
                    _mm512_mask_blend_pd(
                        HIGH_FIELDS,
                        _mm512_permutex2var_pd(fs_lin, idx, w1),
                        _mm512_permutex2var_pd(w2, idx, w3),
                    ),
                )
            }};
        }
        store!(0);
        store!(1);
        store!(2);
        store!(3);
        let mut out = BatchOut {
            fxj: [0.0; LANES],
            fyj: [0.0; LANES],
            tj: [0.0; LANES],
            ti: [0.0; LANES],
            j: [0; LANES],
            i: [0; LANES],
        };
        _mm512_storeu_pd(out.fxj.as_mut_ptr(), fxj);
        _mm512_storeu_pd(out.fyj.as_mut_ptr(), fyj);
        _mm512_storeu_pd(out.tj.as_mut_ptr(), tj);
        _mm512_storeu_pd(out.ti.as_mut_ptr(), ti);
        _mm256_storeu_si256(out.j.as_mut_ptr() as *mut __m256i, jv);
        _mm256_storeu_si256(out.i.as_mut_ptr() as *mut __m256i, iv);
        add_to_sums(sums, &out, n_valid);
    }
}

/// The sums of lanes `0..n`, in contact order, as the scalar loop adds them.
#[inline(always)]
fn add_to_sums(s: &mut Sums, out: &BatchOut, n: usize) {
    const MASK: usize = PARTICLE_CHUNK - 1;
    for l in 0..n {
        let own = &mut s.acc[(out.i[l] as usize - s.p0) & MASK];
        own[0] -= out.fxj[l];
        own[1] -= out.fyj[l];
        own[2] += out.ti[l];
        let j = out.j[l] as usize;
        if j < s.p1 {
            let sum = &mut s.acc[(j - s.p0) & MASK];
            sum[0] += out.fxj[l];
            sum[1] += out.fyj[l];
            sum[2] += out.tj[l];
        } else if let Some(slot) = s.slots.next() {
            *slot = [out.fxj[l], out.fyj[l], out.tj[l]];
        }
    }
}

/// Records the breaks of the lanes in `broken` (contact `c` is lane 0), in lane order, with
/// the stresses [`contact::parallel_bond::update`] reports.
///
/// # Safety
/// AVX-512 F (the vectors are stored with it).
#[cold]
#[inline(never)]
#[target_feature(enable = "avx2,avx512f,avx512vl")]
#[allow(clippy::too_many_arguments)]
unsafe fn record_breaks(
    c: usize,
    broken: __mmask8,
    tension: __mmask8,
    v: [__m512d; 6],
    cls: __m512i,
    inp: &Inputs,
    breaks: &mut Vec<RawBreak>,
) {
    let mut lanes = [[0.0f64; LANES]; 6];
    for (dst, src) in lanes.iter_mut().zip(v) {
        // SAFETY: an unaligned store of one vector into an array of its size.
        unsafe { _mm512_storeu_pd(dst.as_mut_ptr(), src) };
    }
    let mut class = [0i64; LANES];
    // SAFETY: as above.
    unsafe { _mm512_storeu_si512(class.as_mut_ptr() as *mut __m512i, cls) };
    for l in 0..LANES {
        if broken & (1 << l) == 0 {
            continue;
        }
        let [fn_, fs, m, radius, area, inertia] = lanes.map(|a| a[l]);
        let g = BondGeometry {
            radius,
            area,
            inertia,
            kn_a: 0.0,
            ks_a: 0.0,
            kn_i: 0.0,
        };
        let beta = inp.classes[class[l] as usize].props.moment_factor;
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
