//! The lanes loop on plain arrays of `N` f64, for any target: the same operations lane by
//! lane, which the compiler may put in whatever vectors the target has (never fusing a
//! multiply and an add).
use super::{MAX_LANES, Simd};
use crate::engine::forces::{Inputs, Outputs};
use crate::engine::{History, J_BONDED, J_CLASS_SHIFT, J_INDEX};

/// The width of the `lanes-portable` build.
pub(in crate::engine::forces) const WIDTH: usize = 4;

/// `N` lanes in arrays (a mask is a bit per lane).
#[derive(Clone, Copy)]
pub(in crate::engine::forces) struct Portable<const N: usize>;

/// Chunk `q` in the `lanes-portable` build.
pub(super) fn chunk(inp: &Inputs, q: usize, o: Outputs) {
    chunk_n::<WIDTH>(inp, q, o);
}

/// Chunk `q` on `N` lanes.
pub(in crate::engine::forces) fn chunk_n<const N: usize>(inp: &Inputs, q: usize, o: Outputs) {
    if inp.strength.is_empty() {
        super::chunk_with::<Portable<N>, false>(Portable, inp, q, o)
    } else {
        super::chunk_with::<Portable<N>, true>(Portable, inp, q, o)
    }
}

#[inline(always)]
fn map<const N: usize>(a: [f64; N], f: impl Fn(f64) -> f64) -> [f64; N] {
    std::array::from_fn(|l| f(a[l]))
}

#[inline(always)]
fn zip<const N: usize>(a: [f64; N], b: [f64; N], f: impl Fn(f64, f64) -> f64) -> [f64; N] {
    std::array::from_fn(|l| f(a[l], b[l]))
}

#[inline(always)]
fn mask<const N: usize>(f: impl Fn(usize) -> bool) -> u32 {
    (0..N).fold(0, |m, l| m | ((f(l) as u32) << l))
}

#[inline(always)]
fn on(m: u32, l: usize) -> bool {
    m & (1 << l) != 0
}

impl<const N: usize> Simd for Portable<N> {
    const N: usize = {
        assert!(N >= 1 && N <= MAX_LANES);
        N
    };
    type F = [f64; N];
    type M = u32;
    type U = [u32; N];
    type C = [u32; N];
    type R = [u32; N];

    #[inline(always)]
    fn splat(self, v: f64) -> [f64; N] {
        [v; N]
    }
    #[inline(always)]
    fn add(self, a: [f64; N], b: [f64; N]) -> [f64; N] {
        zip(a, b, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, a: [f64; N], b: [f64; N]) -> [f64; N] {
        zip(a, b, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, a: [f64; N], b: [f64; N]) -> [f64; N] {
        zip(a, b, |a, b| a * b)
    }
    #[inline(always)]
    fn div(self, a: [f64; N], b: [f64; N]) -> [f64; N] {
        zip(a, b, |a, b| a / b)
    }
    #[inline(always)]
    fn sqrt(self, a: [f64; N]) -> [f64; N] {
        map(a, f64::sqrt)
    }
    #[inline(always)]
    fn abs(self, a: [f64; N]) -> [f64; N] {
        map(a, f64::abs)
    }
    #[inline(always)]
    fn neg(self, a: [f64; N]) -> [f64; N] {
        map(a, |a| -a)
    }
    #[inline(always)]
    fn copysign(self, mag: [f64; N], sign: [f64; N]) -> [f64; N] {
        zip(mag, sign, f64::copysign)
    }
    #[inline(always)]
    fn ge(self, a: [f64; N], b: [f64; N]) -> u32 {
        mask::<N>(|l| a[l] >= b[l])
    }
    #[inline(always)]
    fn gt(self, a: [f64; N], b: [f64; N]) -> u32 {
        mask::<N>(|l| a[l] > b[l])
    }
    #[inline(always)]
    fn lt(self, a: [f64; N], b: [f64; N]) -> u32 {
        mask::<N>(|l| a[l] < b[l])
    }
    #[inline(always)]
    fn select(self, m: u32, a: [f64; N], b: [f64; N]) -> [f64; N] {
        std::array::from_fn(|l| if on(m, l) { b[l] } else { a[l] })
    }
    #[inline(always)]
    fn zero_unless(self, m: u32, a: [f64; N]) -> [f64; N] {
        std::array::from_fn(|l| if on(m, l) { a[l] } else { 0.0 })
    }
    #[inline(always)]
    fn add_where(self, m: u32, a: [f64; N], b: [f64; N]) -> [f64; N] {
        std::array::from_fn(|l| if on(m, l) { a[l] + b[l] } else { a[l] })
    }

    #[inline(always)]
    fn prefix(self, n: usize) -> u32 {
        (1 << n) - 1
    }
    #[inline(always)]
    fn and(self, a: u32, b: u32) -> u32 {
        a & b
    }
    #[inline(always)]
    fn or(self, a: u32, b: u32) -> u32 {
        a | b
    }
    #[inline(always)]
    fn and_not(self, a: u32, b: u32) -> u32 {
        a & !b
    }
    #[inline(always)]
    fn not(self, a: u32) -> u32 {
        !a
    }
    #[inline(always)]
    fn bits(self, m: u32) -> u32 {
        m
    }

    #[inline(always)]
    unsafe fn load_words(self, p: *const u32, n: usize) -> [u32; N] {
        // SAFETY: p[0..n] is readable (the caller's contract).
        std::array::from_fn(|l| if l < n { unsafe { *p.add(l) } } else { 0 })
    }
    #[inline(always)]
    unsafe fn load_first(self, p: *const [u32; 2], n: usize) -> [u32; N] {
        // SAFETY: as `load_words`.
        std::array::from_fn(|l| if l < n { unsafe { (*p.add(l))[0] } } else { 0 })
    }
    #[inline(always)]
    fn j_index(self, words: [u32; N]) -> [u32; N] {
        words.map(|w| w & J_INDEX)
    }
    #[inline(always)]
    fn class(self, words: [u32; N]) -> [u32; N] {
        words.map(|w| (w >> J_CLASS_SHIFT) & 7)
    }
    #[inline(always)]
    fn bonded(self, valid: u32, words: [u32; N]) -> u32 {
        valid & mask::<N>(|l| words[l] & J_BONDED != 0)
    }
    #[inline(always)]
    fn any_at_least(self, n: usize, a: [u32; N], b: [u32; N], bound: u32) -> bool {
        (0..n).any(|l| a[l] >= bound || b[l] >= bound)
    }
    #[inline(always)]
    fn table(self, t: &[f64; 8], cls: [u32; N]) -> [f64; N] {
        cls.map(|c| t[c as usize & 7])
    }
    #[inline(always)]
    unsafe fn gather(self, a: *const f64, idx: [u32; N], n: usize) -> [f64; N] {
        // SAFETY: a[idx[l]] is readable for l < n (the caller's contract).
        std::array::from_fn(|l| {
            if l < n {
                unsafe { *a.add(idx[l] as usize) }
            } else {
                0.0
            }
        })
    }
    #[inline(always)]
    fn rel(self, idx: [u32; N], first: u32) -> [u32; N] {
        idx.map(|i| i.wrapping_sub(first))
    }
    #[inline(always)]
    unsafe fn window(self, a: *const f64, rel: [u32; N]) -> [f64; N] {
        // SAFETY: a[0..N] is readable (the caller's contract).
        let w: [f64; N] = unsafe { *(a as *const [f64; N]) };
        rel.map(|r| w[r as usize % N])
    }
    #[inline(always)]
    unsafe fn load_or(self, p: *const f64, n: usize, or: [f64; N]) -> [f64; N] {
        // SAFETY: p[0..n] is readable (the caller's contract).
        std::array::from_fn(|l| if l < n { unsafe { *p.add(l) } } else { or[l] })
    }
    #[inline(always)]
    unsafe fn load_hist(self, p: *const History, n: usize) -> [[f64; N]; 4] {
        let mut f = [[0.0; N]; 4];
        for l in 0..n {
            // SAFETY: p[0..n] is readable (the caller's contract).
            let h = unsafe { *p.add(l) };
            for (field, v) in f.iter_mut().zip([h.fs, h.bond.fn_, h.bond.fs, h.bond.m]) {
                field[l] = v;
            }
        }
        f
    }
    #[inline(always)]
    unsafe fn store_hist(self, p: *mut History, n: usize, f: [[f64; N]; 4]) {
        for l in 0..n {
            // SAFETY: p[0..n] is writable (the caller's contract).
            let h = unsafe { &mut *p.add(l) };
            [h.fs, h.bond.fn_, h.bond.fs, h.bond.m] = f.map(|field| field[l]);
        }
    }
    #[inline(always)]
    fn store(self, v: [f64; N], out: &mut [f64; MAX_LANES]) {
        out[..N].copy_from_slice(&v);
    }
    #[inline(always)]
    fn store_u(self, v: [u32; N], out: &mut [u32; MAX_LANES]) {
        out[..N].copy_from_slice(&v);
    }

    type Q = [f64; 4];
    #[inline(always)]
    fn rows(self, [a, b, c, d]: [[f64; N]; 4]) -> [[f64; 4]; MAX_LANES] {
        std::array::from_fn(|l| {
            if l < N {
                [a[l], b[l], c[l], d[l]]
            } else {
                [0.0; 4]
            }
        })
    }
    #[inline(always)]
    fn swap_last(self, [a, b, c, d]: [f64; 4]) -> [f64; 4] {
        [a, b, d, c]
    }
    #[inline(always)]
    fn add_row(self, acc: &mut [f64; 4], q: [f64; 4]) {
        for (a, q) in acc.iter_mut().zip(q) {
            *a += q;
        }
    }
    #[inline(always)]
    fn sub_row(self, acc: &mut [f64; 4], q: [f64; 4]) {
        for (a, q) in acc.iter_mut().zip(q) {
            *a -= q;
        }
    }
    #[inline(always)]
    fn row(self, q: [f64; 4]) -> [f64; 4] {
        q
    }
}
