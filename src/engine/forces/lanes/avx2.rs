//! The lanes loop in AVX2: four contacts per vector of four f64. FMA is not enabled (nor
//! would Rust contract a multiply and an add), so every lane rounds as the scalar code.
use std::arch::x86_64::*;

use super::{MAX_LANES, Simd};
use crate::engine::forces::{Inputs, Outputs};
use crate::engine::{History, J_BONDED, J_CLASS_SHIFT, J_INDEX};

/// A token that the CPU has AVX2.
#[derive(Clone, Copy)]
pub(in crate::engine::forces) struct Avx2(());

impl Avx2 {
    pub(in crate::engine::forces) fn new() -> Option<Avx2> {
        is_x86_feature_detected!("avx2").then_some(Avx2(()))
    }
}

/// Chunk `q` in the `lanes-avx2` build.
pub(in crate::engine::forces) fn chunk(inp: &Inputs, q: usize, o: Outputs) {
    let s = Avx2::new().expect("lanes-avx2 runs only where the CPU has AVX2 (Kernel::isa)");
    // SAFETY: `s` exists, so the CPU has AVX2.
    unsafe {
        if inp.strength.is_empty() {
            chunk_in::<false>(s, inp, q, o)
        } else {
            chunk_in::<true>(s, inp, q, o)
        }
    }
}

#[target_feature(enable = "avx2")]
fn chunk_in<const SCATTER: bool>(s: Avx2, inp: &Inputs, q: usize, o: Outputs) {
    super::chunk_with::<Avx2, SCATTER>(s, inp, q, o);
}

/// AVX2 intrinsics that touch no memory.
macro_rules! v {
    ($e:expr) => {
        // SAFETY: an `Avx2` exists only where the CPU has AVX2 (`Avx2::new`).
        unsafe { $e }
    };
}

const _: () = assert!(J_BONDED == 1 << 31, "the bond flag is the word's sign bit");

/// Each lane's class as the table lookup uses it: the permute index of its f64 in a half table
/// of four, and whether it is in the upper half: a table lookup is two permutes and a blend
/// rather than a gather, which is microcoded on AMD's Zen cores.
#[derive(Clone, Copy)]
pub(in crate::engine::forces) struct Classes(__m256i, __m256d);

#[inline(always)]
fn sign() -> __m256d {
    v!(_mm256_set1_pd(-0.0))
}

/// Lanes `0..n` of four 32-bit lanes.
#[inline(always)]
fn prefix32(n: usize) -> __m128i {
    v!(_mm_cmpgt_epi32(
        _mm_set1_epi32(n as i32),
        _mm_setr_epi32(0, 1, 2, 3)
    ))
}

/// The 4 x 4 transpose: lane l of vector f is lane f of vector l (the AVX-512 lanes use it
/// too, on the halves of their vectors).
#[inline(always)]
pub(super) fn transpose([a, b, c, d]: [__m256d; 4]) -> [__m256d; 4] {
    v!({
        let t0 = _mm256_unpacklo_pd(a, b);
        let t1 = _mm256_unpackhi_pd(a, b);
        let t2 = _mm256_unpacklo_pd(c, d);
        let t3 = _mm256_unpackhi_pd(c, d);
        [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    })
}

impl Simd for Avx2 {
    const N: usize = 4;
    type F = __m256d;
    /// All ones in a set lane.
    type M = __m256d;
    type U = __m128i;
    type C = Classes;
    type R = __m256i;

    #[inline(always)]
    fn splat(self, a: f64) -> __m256d {
        v!(_mm256_set1_pd(a))
    }
    #[inline(always)]
    fn add(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_add_pd(a, b))
    }
    #[inline(always)]
    fn sub(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_sub_pd(a, b))
    }
    #[inline(always)]
    fn mul(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_mul_pd(a, b))
    }
    #[inline(always)]
    fn div(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_div_pd(a, b))
    }
    #[inline(always)]
    fn sqrt(self, a: __m256d) -> __m256d {
        v!(_mm256_sqrt_pd(a))
    }
    #[inline(always)]
    fn abs(self, a: __m256d) -> __m256d {
        v!(_mm256_andnot_pd(sign(), a))
    }
    #[inline(always)]
    fn neg(self, a: __m256d) -> __m256d {
        v!(_mm256_xor_pd(a, sign()))
    }
    #[inline(always)]
    fn copysign(self, mag: __m256d, s: __m256d) -> __m256d {
        v!(_mm256_or_pd(
            _mm256_and_pd(sign(), s),
            _mm256_andnot_pd(sign(), mag)
        ))
    }
    #[inline(always)]
    fn ge(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_cmp_pd::<_CMP_GE_OQ>(a, b))
    }
    #[inline(always)]
    fn gt(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_cmp_pd::<_CMP_GT_OQ>(a, b))
    }
    #[inline(always)]
    fn lt(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_cmp_pd::<_CMP_LT_OQ>(a, b))
    }
    #[inline(always)]
    fn select(self, m: __m256d, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_blendv_pd(a, b, m))
    }
    #[inline(always)]
    fn zero_unless(self, m: __m256d, a: __m256d) -> __m256d {
        v!(_mm256_and_pd(m, a))
    }
    #[inline(always)]
    fn add_where(self, m: __m256d, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_blendv_pd(a, _mm256_add_pd(a, b), m))
    }

    #[inline(always)]
    fn prefix(self, n: usize) -> __m256d {
        v!(_mm256_castsi256_pd(_mm256_cmpgt_epi64(
            _mm256_set1_epi64x(n as i64),
            _mm256_setr_epi64x(0, 1, 2, 3)
        )))
    }
    #[inline(always)]
    fn and(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_and_pd(a, b))
    }
    #[inline(always)]
    fn or(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_or_pd(a, b))
    }
    #[inline(always)]
    fn and_not(self, a: __m256d, b: __m256d) -> __m256d {
        v!(_mm256_andnot_pd(b, a))
    }
    #[inline(always)]
    fn not(self, a: __m256d) -> __m256d {
        v!(_mm256_xor_pd(
            a,
            _mm256_castsi256_pd(_mm256_set1_epi64x(-1))
        ))
    }
    #[inline(always)]
    fn bits(self, m: __m256d) -> u32 {
        v!(_mm256_movemask_pd(m)) as u32
    }

    #[inline(always)]
    unsafe fn load_words(self, p: *const u32, n: usize) -> __m128i {
        // SAFETY: p[0..n] is readable (the caller's contract); the masked load reads no more.
        unsafe {
            if n == 4 {
                _mm_loadu_si128(p as *const __m128i)
            } else {
                _mm_maskload_epi32(p as *const i32, prefix32(n))
            }
        }
    }
    #[inline(always)]
    unsafe fn load_first(self, p: *const [u32; 2], n: usize) -> __m128i {
        // SAFETY: as `load_words`; each pair is one i64, i its low half.
        unsafe {
            let pairs = if n == 4 {
                _mm256_loadu_si256(p as *const __m256i)
            } else {
                _mm256_maskload_epi64(p as *const i64, _mm256_castpd_si256(self.prefix(n)))
            };
            _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(
                pairs,
                _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6),
            ))
        }
    }
    #[inline(always)]
    fn j_index(self, words: __m128i) -> __m128i {
        v!(_mm_and_si128(words, _mm_set1_epi32(J_INDEX as i32)))
    }
    #[inline(always)]
    fn class(self, words: __m128i) -> Classes {
        v!({
            let c = _mm256_cvtepu32_epi64(_mm_and_si128(
                _mm_srli_epi32::<{ J_CLASS_SHIFT as i32 }>(words),
                _mm_set1_epi32(7),
            ));
            // Lane l's f64 is 32-bit lanes 2 (c & 3) and 2 (c & 3) + 1 of a half table.
            let lo = _mm256_slli_epi64::<1>(_mm256_and_si256(c, _mm256_set1_epi64x(3)));
            let idx = _mm256_or_si256(
                _mm256_or_si256(lo, _mm256_slli_epi64::<32>(lo)),
                _mm256_set1_epi64x(1 << 32),
            );
            let four = _mm256_set1_epi64x(4);
            let hi = _mm256_cmpeq_epi64(_mm256_and_si256(c, four), four);
            Classes(idx, _mm256_castsi256_pd(hi))
        })
    }
    #[inline(always)]
    fn bonded(self, valid: __m256d, words: __m128i) -> __m256d {
        v!(_mm256_and_pd(
            valid,
            _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_srai_epi32::<31>(words)))
        ))
    }
    #[inline(always)]
    fn any_at_least(self, n: usize, a: __m128i, b: __m128i, bound: u32) -> bool {
        v!({
            let bound = _mm_set1_epi32(bound as i32);
            let a = _mm_cmpeq_epi32(_mm_max_epu32(a, bound), a);
            let b = _mm_cmpeq_epi32(_mm_max_epu32(b, bound), b);
            let m = _mm_and_si128(_mm_or_si128(a, b), prefix32(n));
            _mm_movemask_ps(_mm_castsi128_ps(m)) != 0
        })
    }
    #[inline(always)]
    fn table(self, t: &[f64; 8], Classes(idx, hi): Classes) -> __m256d {
        // SAFETY: both loads lie in `t`.
        let (a, b) = unsafe {
            (
                _mm256_loadu_pd(t.as_ptr()),
                _mm256_loadu_pd(t.as_ptr().add(4)),
            )
        };
        v!({
            let a = _mm256_permutevar8x32_epi32(_mm256_castpd_si256(a), idx);
            let b = _mm256_permutevar8x32_epi32(_mm256_castpd_si256(b), idx);
            _mm256_blendv_pd(_mm256_castsi256_pd(a), _mm256_castsi256_pd(b), hi)
        })
    }
    #[inline(always)]
    unsafe fn gather(self, a: *const f64, idx: __m128i, n: usize) -> __m256d {
        // SAFETY: a[idx[l]] is readable for l < n (the caller's contract); a partial batch's
        // other lanes are masked off and read nothing.
        unsafe {
            if n == 4 {
                // Four loads and three shuffles: a gather is microcoded on AMD's Zen cores,
                // and these take a fraction of its time there.
                let at = |l: usize| a.add(l);
                let lo = _mm_loadh_pd(
                    _mm_load_sd(at(_mm_cvtsi128_si32(idx) as u32 as usize)),
                    at(_mm_extract_epi32::<1>(idx) as u32 as usize),
                );
                let hi = _mm_loadh_pd(
                    _mm_load_sd(at(_mm_extract_epi32::<2>(idx) as u32 as usize)),
                    at(_mm_extract_epi32::<3>(idx) as u32 as usize),
                );
                _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi)
            } else {
                _mm256_mask_i32gather_pd::<8>(_mm256_setzero_pd(), a, idx, self.prefix(n))
            }
        }
    }
    #[inline(always)]
    fn rel(self, idx: __m128i, first: u32) -> __m256i {
        // Lane l's f64 is 32-bit lanes 2l and 2l + 1 of the window.
        v!({
            let k = _mm256_cvtepu32_epi64(_mm_sub_epi32(idx, _mm_set1_epi32(first as i32)));
            let lo = _mm256_slli_epi64::<1>(k);
            _mm256_or_si256(
                _mm256_or_si256(lo, _mm256_slli_epi64::<32>(lo)),
                _mm256_set1_epi64x(1 << 32),
            )
        })
    }
    #[inline(always)]
    unsafe fn window(self, a: *const f64, rel: __m256i) -> __m256d {
        // SAFETY: a[0..4] is readable (the caller's contract); the permute reads lanes of the
        // loaded vector only.
        unsafe {
            _mm256_castsi256_pd(_mm256_permutevar8x32_epi32(
                _mm256_castpd_si256(_mm256_loadu_pd(a)),
                rel,
            ))
        }
    }
    #[inline(always)]
    unsafe fn load_or(self, p: *const f64, n: usize, or: __m256d) -> __m256d {
        // SAFETY: p[0..n] is readable (the caller's contract); the masked load reads no more.
        unsafe {
            if n == 4 {
                _mm256_loadu_pd(p)
            } else {
                let m = self.prefix(n);
                _mm256_blendv_pd(or, _mm256_maskload_pd(p, _mm256_castpd_si256(m)), m)
            }
        }
    }
    #[inline(always)]
    unsafe fn load_hist(self, p: *const History, n: usize) -> [__m256d; 4] {
        let mut rows = [self.splat(0.0); 4];
        for (l, row) in rows.iter_mut().enumerate().take(n) {
            // SAFETY: p[0..n] is readable (the caller's contract), each history four f64.
            *row = unsafe { _mm256_loadu_pd(p.add(l) as *const f64) };
        }
        transpose(rows)
    }
    #[inline(always)]
    unsafe fn store_hist(self, p: *mut History, n: usize, f: [__m256d; 4]) {
        for (l, row) in transpose(f).into_iter().enumerate().take(n) {
            // SAFETY: p[0..n] is writable (the caller's contract), each history four f64.
            unsafe { _mm256_storeu_pd(p.add(l) as *mut f64, row) };
        }
    }
    #[inline(always)]
    fn store(self, a: __m256d, out: &mut [f64; MAX_LANES]) {
        // SAFETY: `out` holds at least four f64.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), a) }
    }
    #[inline(always)]
    fn store_u(self, a: __m128i, out: &mut [u32; MAX_LANES]) {
        // SAFETY: `out` holds at least four u32.
        unsafe { _mm_storeu_si128(out.as_mut_ptr() as *mut __m128i, a) }
    }

    type Q = __m256d;
    #[inline(always)]
    fn rows(self, v: [__m256d; 4]) -> [__m256d; MAX_LANES] {
        let [r0, r1, r2, r3] = transpose(v);
        let z = self.splat(0.0);
        [r0, r1, r2, r3, z, z, z, z]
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
