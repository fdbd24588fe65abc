//! The lanes loop in AVX-512 (F and VL): eight contacts per vector of eight f64, masks in mask
//! registers, the histories transposed with two-vector permutes.
use std::arch::x86_64::*;

use super::avx2::transpose;
use super::{MAX_LANES, Simd};
use crate::engine::forces::{Inputs, Outputs};
use crate::engine::{History, J_BONDED, J_CLASS_SHIFT, J_INDEX};

/// A token that the CPU has AVX-512 F and VL (and so AVX2).
#[derive(Clone, Copy)]
pub(in crate::engine::forces) struct Avx512(());

impl Avx512 {
    pub(in crate::engine::forces) fn new() -> Option<Avx512> {
        (is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512vl")
            && is_x86_feature_detected!("avx2"))
        .then_some(Avx512(()))
    }
}

/// Chunk `q` in the `lanes-avx512` build.
pub(in crate::engine::forces) fn chunk(inp: &Inputs, q: usize, o: Outputs) {
    let s = Avx512::new().expect("lanes-avx512 runs only where the CPU has it (Kernel::isa)");
    // SAFETY: `s` exists, so the CPU has AVX-512 F and VL and AVX2.
    unsafe {
        if inp.strength.is_empty() {
            chunk_in::<false>(s, inp, q, o)
        } else {
            chunk_in::<true>(s, inp, q, o)
        }
    }
}

#[target_feature(enable = "avx2,avx512f,avx512vl")]
fn chunk_in<const SCATTER: bool>(s: Avx512, inp: &Inputs, q: usize, o: Outputs) {
    super::chunk_with::<Avx512, SCATTER>(s, inp, q, o);
}

/// AVX-512 intrinsics that touch no memory.
macro_rules! v {
    ($e:expr) => {
        // SAFETY: an `Avx512` exists only where the CPU has AVX-512 F and VL (`Avx512::new`).
        unsafe { $e }
    };
}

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

/// The lanes of history vector `r` (histories 2r and 2r + 1) among the first `n` histories.
#[inline(always)]
fn reg_mask(n: usize, r: usize) -> __mmask8 {
    if n >= 2 * r + 2 {
        0xff
    } else if n <= 2 * r {
        0
    } else {
        0x0f
    }
}

impl Simd for Avx512 {
    const N: usize = 8;
    type F = __m512d;
    type M = __mmask8;
    type U = __m256i;
    /// 64-bit lanes, for the two-table permutes.
    type C = __m512i;
    type R = __m512i;

    #[inline(always)]
    fn splat(self, a: f64) -> __m512d {
        v!(_mm512_set1_pd(a))
    }
    #[inline(always)]
    fn add(self, a: __m512d, b: __m512d) -> __m512d {
        v!(_mm512_add_pd(a, b))
    }
    #[inline(always)]
    fn sub(self, a: __m512d, b: __m512d) -> __m512d {
        v!(_mm512_sub_pd(a, b))
    }
    #[inline(always)]
    fn mul(self, a: __m512d, b: __m512d) -> __m512d {
        v!(_mm512_mul_pd(a, b))
    }
    #[inline(always)]
    fn div(self, a: __m512d, b: __m512d) -> __m512d {
        v!(_mm512_div_pd(a, b))
    }
    #[inline(always)]
    fn sqrt(self, a: __m512d) -> __m512d {
        v!(_mm512_sqrt_pd(a))
    }
    #[inline(always)]
    fn abs(self, a: __m512d) -> __m512d {
        v!(_mm512_abs_pd(a))
    }
    #[inline(always)]
    fn neg(self, a: __m512d) -> __m512d {
        v!(_mm512_castsi512_pd(_mm512_xor_si512(
            _mm512_castpd_si512(a),
            _mm512_set1_epi64(i64::MIN),
        )))
    }
    /// 0xCA is `(m & sign) | (!m & mag)` bit for bit, m the sign bit.
    #[inline(always)]
    fn copysign(self, mag: __m512d, sign: __m512d) -> __m512d {
        v!(_mm512_castsi512_pd(_mm512_ternarylogic_epi64::<0xCA>(
            _mm512_set1_epi64(i64::MIN),
            _mm512_castpd_si512(sign),
            _mm512_castpd_si512(mag),
        )))
    }
    #[inline(always)]
    fn ge(self, a: __m512d, b: __m512d) -> __mmask8 {
        v!(_mm512_cmp_pd_mask::<_CMP_GE_OQ>(a, b))
    }
    #[inline(always)]
    fn gt(self, a: __m512d, b: __m512d) -> __mmask8 {
        v!(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(a, b))
    }
    #[inline(always)]
    fn lt(self, a: __m512d, b: __m512d) -> __mmask8 {
        v!(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, b))
    }
    #[inline(always)]
    fn select(self, m: __mmask8, a: __m512d, b: __m512d) -> __m512d {
        v!(_mm512_mask_blend_pd(m, a, b))
    }
    #[inline(always)]
    fn zero_unless(self, m: __mmask8, a: __m512d) -> __m512d {
        v!(_mm512_maskz_mov_pd(m, a))
    }
    #[inline(always)]
    fn add_where(self, m: __mmask8, a: __m512d, b: __m512d) -> __m512d {
        v!(_mm512_mask_add_pd(a, m, a, b))
    }

    #[inline(always)]
    fn prefix(self, n: usize) -> __mmask8 {
        ((1u32 << n) - 1) as __mmask8
    }
    #[inline(always)]
    fn and(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a & b
    }
    #[inline(always)]
    fn or(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a | b
    }
    #[inline(always)]
    fn and_not(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a & !b
    }
    #[inline(always)]
    fn not(self, a: __mmask8) -> __mmask8 {
        !a
    }
    #[inline(always)]
    fn bits(self, m: __mmask8) -> u32 {
        m as u32
    }

    #[inline(always)]
    unsafe fn load_words(self, p: *const u32, n: usize) -> __m256i {
        // SAFETY: p[0..n] is readable (the caller's contract); the masked load reads no more.
        unsafe { _mm256_maskz_loadu_epi32(self.prefix(n), p as *const i32) }
    }
    #[inline(always)]
    unsafe fn load_first(self, p: *const [u32; 2], n: usize) -> __m256i {
        // SAFETY: as `load_words`; each pair is one i64, i its low half.
        unsafe { _mm512_cvtepi64_epi32(_mm512_maskz_loadu_epi64(self.prefix(n), p as *const i64)) }
    }
    #[inline(always)]
    fn j_index(self, words: __m256i) -> __m256i {
        v!(_mm256_and_si256(words, _mm256_set1_epi32(J_INDEX as i32)))
    }
    #[inline(always)]
    fn class(self, words: __m256i) -> __m512i {
        v!(_mm512_cvtepu32_epi64(_mm256_and_si256(
            _mm256_srli_epi32::<{ J_CLASS_SHIFT as i32 }>(words),
            _mm256_set1_epi32(7),
        )))
    }
    #[inline(always)]
    fn bonded(self, valid: __mmask8, words: __m256i) -> __mmask8 {
        v!(_mm256_mask_test_epi32_mask(
            valid,
            words,
            _mm256_set1_epi32(J_BONDED as i32)
        ))
    }
    #[inline(always)]
    fn any_at_least(self, n: usize, a: __m256i, b: __m256i, bound: u32) -> bool {
        let valid = self.prefix(n);
        v!({
            let bound = _mm256_set1_epi32(bound as i32);
            _mm256_mask_cmpge_epu32_mask(valid, a, bound)
                | _mm256_mask_cmpge_epu32_mask(valid, b, bound)
        }) != 0
    }
    #[inline(always)]
    fn table(self, t: &[f64; 8], cls: __m512i) -> __m512d {
        // SAFETY: the load lies in `t`; the permute reads the low 3 bits of each index.
        unsafe { _mm512_permutexvar_pd(cls, _mm512_loadu_pd(t.as_ptr())) }
    }
    #[inline(always)]
    unsafe fn gather(self, a: *const f64, idx: __m256i, n: usize) -> __m512d {
        // SAFETY: a[idx[l]] is readable for l < n (the caller's contract); the other lanes
        // are masked off and read nothing.
        unsafe { _mm512_mask_i32gather_pd::<8>(_mm512_setzero_pd(), self.prefix(n), idx, a) }
    }
    #[inline(always)]
    fn rel(self, idx: __m256i, first: u32) -> __m512i {
        v!(_mm512_cvtepu32_epi64(_mm256_sub_epi32(
            idx,
            _mm256_set1_epi32(first as i32)
        )))
    }
    #[inline(always)]
    unsafe fn window(self, a: *const f64, rel: __m512i) -> __m512d {
        // SAFETY: a[0..8] is readable (the caller's contract); the permute reads lanes of the
        // loaded vector only (the low 3 bits of each index).
        unsafe { _mm512_permutexvar_pd(rel, _mm512_loadu_pd(a)) }
    }
    #[inline(always)]
    unsafe fn load_or(self, p: *const f64, n: usize, or: __m512d) -> __m512d {
        // SAFETY: p[0..n] is readable (the caller's contract); the masked load reads no more.
        unsafe { _mm512_mask_loadu_pd(or, self.prefix(n), p) }
    }
    /// The eight histories are 4 vectors in memory: loaded whole and transposed to one vector
    /// per field in registers (permutes are far cheaper than gathers).
    #[inline(always)]
    unsafe fn load_hist(self, p: *const History, n: usize) -> [__m512d; 4] {
        let h = p as *const f64;
        // SAFETY: the masked loads read histories 0..n only, which are readable (the caller's
        // contract); the permutes and blends touch registers only.
        unsafe {
            let (r0, r1, r2, r3) = (
                _mm512_maskz_loadu_pd(reg_mask(n, 0), h),
                _mm512_maskz_loadu_pd(reg_mask(n, 1), h.wrapping_add(8)),
                _mm512_maskz_loadu_pd(reg_mask(n, 2), h.wrapping_add(16)),
                _mm512_maskz_loadu_pd(reg_mask(n, 3), h.wrapping_add(24)),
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
            [field!(0), field!(1), field!(2), field!(3)]
        }
    }
    #[inline(always)]
    unsafe fn store_hist(self, p: *mut History, n: usize, [f0, f1, f2, f3]: [__m512d; 4]) {
        let h = p as *mut f64;
        for (r, idx) in TO_HISTORY.iter().enumerate() {
            // SAFETY: the masked store writes histories 0..n only, which are writable (the
            // caller's contract); the permutes and the blend touch registers only.
            unsafe {
                let idx = _mm512_loadu_epi64(idx.as_ptr());
                _mm512_mask_storeu_pd(
                    h.wrapping_add(8 * r),
                    reg_mask(n, r),
                    _mm512_mask_blend_pd(
                        HIGH_FIELDS,
                        _mm512_permutex2var_pd(f0, idx, f1),
                        _mm512_permutex2var_pd(f2, idx, f3),
                    ),
                )
            }
        }
    }
    #[inline(always)]
    fn store(self, a: __m512d, out: &mut [f64; MAX_LANES]) {
        // SAFETY: `out` holds eight f64.
        unsafe { _mm512_storeu_pd(out.as_mut_ptr(), a) }
    }
    #[inline(always)]
    fn store_u(self, a: __m256i, out: &mut [u32; MAX_LANES]) {
        // SAFETY: `out` holds eight u32.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, a) }
    }

    type Q = __m256d;
    #[inline(always)]
    fn rows(self, [a, b, c, d]: [__m512d; 4]) -> [__m256d; MAX_LANES] {
        v!({
            let [r0, r1, r2, r3] = transpose([
                _mm512_castpd512_pd256(a),
                _mm512_castpd512_pd256(b),
                _mm512_castpd512_pd256(c),
                _mm512_castpd512_pd256(d),
            ]);
            let [r4, r5, r6, r7] = transpose([
                _mm512_extractf64x4_pd::<1>(a),
                _mm512_extractf64x4_pd::<1>(b),
                _mm512_extractf64x4_pd::<1>(c),
                _mm512_extractf64x4_pd::<1>(d),
            ]);
            [r0, r1, r2, r3, r4, r5, r6, r7]
        })
    }
    #[inline(always)]
    fn swap_last(self, q: __m256d) -> __m256d {
        v!(_mm256_permute_pd::<0b0110>(q))
    }
    #[inline(always)]
    fn add_row(self, acc: &mut [f64; 4], q: __m256d) {
        // SAFETY: `acc` holds four f64.
        unsafe {
            _mm256_storeu_pd(
                acc.as_mut_ptr(),
                _mm256_add_pd(_mm256_loadu_pd(acc.as_ptr()), q),
            )
        }
    }
    #[inline(always)]
    fn sub_row(self, acc: &mut [f64; 4], q: __m256d) {
        // SAFETY: `acc` holds four f64.
        unsafe {
            _mm256_storeu_pd(
                acc.as_mut_ptr(),
                _mm256_sub_pd(_mm256_loadu_pd(acc.as_ptr()), q),
            )
        }
    }
    #[inline(always)]
    fn row(self, q: __m256d) -> [f64; 4] {
        let mut r = [0.0; 4];
        // SAFETY: `r` holds four f64.
        unsafe { _mm256_storeu_pd(r.as_mut_ptr(), q) };
        r
    }
}
