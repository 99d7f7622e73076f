//! Explicit vectors of f64 for the hand-vectorised lockstep kernels, one type per
//! instruction-set level: [`F64x8`] (AVX-512), [`F64x4`] (AVX2), [`F64x2`] (SSE2, the x86-64
//! baseline) and [`F64x1`] (any other architecture). [`super::simd::dispatch`] hands a kernel
//! the level's type as [`super::simd::Isa::F64`].
//!
//! Every operation is the IEEE operation of the scalar reference, lane by lane, so a kernel
//! written with them is bit for bit the reference: `min`/`max` are `a < b ? a : b` and
//! `a > b ? a : b` (the crate's [`crate::model::fmin`]/[`crate::model::fmax`], which is what
//! `minpd`/`maxpd` compute), `abs` clears the sign bit. No operation is fused.
//!
//! The methods are `#[inline(always)]` and carry no `#[target_feature]`: they are only called
//! from inside the per-level entries of the dispatch, which enable the level's features, so
//! that each intrinsic compiles to its one instruction there.

/// `$body` for each `$j` in `0..$n` (`$n` at most 8, known at compile time), spelled out, so
/// that each vector's state is its own registers (LLVM does not unroll these loops itself).
macro_rules! unroll {
    ($j:ident < $n:expr => $body:block) => {{
        unroll!(@ $j, $n, $body, 0, 1, 2, 3, 4, 5, 6, 7)
    }};
    (@ $j:ident, $n:expr, $body:block, $($k:literal),*) => {{
        $(
            if $k < $n {
                let $j: usize = $k;
                $body
            }
        )*
    }};
}
pub(crate) use unroll;

/// A vector of `W` f64 lanes and its comparison mask.
pub trait Vf64: Copy {
    /// Lanes.
    const W: usize;
    /// A lane mask, as comparisons give it.
    type M: Copy;
    fn splat(x: f64) -> Self;
    /// The first `W` values of `s` (panics if it is shorter).
    fn load(s: &[f64]) -> Self;
    /// Into the first `W` values of `s` (panics if it is shorter).
    fn store(self, s: &mut [f64]);
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    /// `self < o ? self : o`.
    fn min(self, o: Self) -> Self;
    /// `self > o ? self : o`.
    fn max(self, o: Self) -> Self;
    fn abs(self) -> Self;
    /// `-self` (flips the sign bit, as scalar negation).
    fn neg(self) -> Self;
    fn lt(self, o: Self) -> Self::M;
    fn le(self, o: Self) -> Self::M;
    fn gt(self, o: Self) -> Self::M;
    fn ge(self, o: Self) -> Self::M;
    fn eq(self, o: Self) -> Self::M;
    fn and(a: Self::M, b: Self::M) -> Self::M;
    fn or(a: Self::M, b: Self::M) -> Self::M;
    /// `a & !b`.
    fn and_not(a: Self::M, b: Self::M) -> Self::M;
    /// `m ? a : b`, lane by lane.
    fn select(m: Self::M, a: Self, b: Self) -> Self;
    /// Lane `l` set in bit `l`.
    fn bits(m: Self::M) -> u32;
    /// Whether any lane is set.
    #[inline(always)]
    fn any(m: Self::M) -> bool {
        Self::bits(m) != 0
    }
    /// Whether every lane is set.
    #[inline(always)]
    fn all(m: Self::M) -> bool {
        Self::bits(m) == (1u32 << Self::W) - 1
    }
}

/// One lane: the portable fallback (any architecture without a vector type here).
#[derive(Clone, Copy)]
pub struct F64x1(f64);

impl Vf64 for F64x1 {
    const W: usize = 1;
    type M = bool;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F64x1(x)
    }
    #[inline(always)]
    fn load(s: &[f64]) -> Self {
        F64x1(s[0])
    }
    #[inline(always)]
    fn store(self, s: &mut [f64]) {
        s[0] = self.0;
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        F64x1(self.0 + o.0)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        F64x1(self.0 - o.0)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        F64x1(self.0 * o.0)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        F64x1(self.0 / o.0)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        F64x1(crate::model::fmin(self.0, o.0))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        F64x1(crate::model::fmax(self.0, o.0))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F64x1(self.0.abs())
    }
    #[inline(always)]
    fn neg(self) -> Self {
        F64x1(-self.0)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self.0 < o.0
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self.0 <= o.0
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self.0 > o.0
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self.0 >= o.0
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self.0 == o.0
    }
    #[inline(always)]
    fn and(a: bool, b: bool) -> bool {
        a & b
    }
    #[inline(always)]
    fn or(a: bool, b: bool) -> bool {
        a | b
    }
    #[inline(always)]
    fn and_not(a: bool, b: bool) -> bool {
        a & !b
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m { a } else { b }
    }
    #[inline(always)]
    fn bits(m: bool) -> u32 {
        m as u32
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{F64x2, F64x4, F64x8};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Vf64;
    use std::arch::x86_64::*;

    /// Two lanes (SSE2). The mask is a vector of all-ones or all-zeros lanes.
    #[derive(Clone, Copy)]
    pub struct F64x2(__m128d);

    // SAFETY (all three types): every intrinsic below needs at most the level's features, and
    // the methods run only inside the dispatch's entry for that level, which enables them
    // (SSE2 is part of x86-64 itself). Loads and stores check the slice's length first.
    impl Vf64 for F64x2 {
        const W: usize = 2;
        type M = __m128d;
        #[inline(always)]
        fn splat(x: f64) -> Self {
            F64x2(unsafe { _mm_set1_pd(x) })
        }
        #[inline(always)]
        fn load(s: &[f64]) -> Self {
            assert!(s.len() >= 2);
            F64x2(unsafe { _mm_loadu_pd(s.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, s: &mut [f64]) {
            assert!(s.len() >= 2);
            unsafe { _mm_storeu_pd(s.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            F64x2(unsafe { _mm_add_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            F64x2(unsafe { _mm_sub_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            F64x2(unsafe { _mm_mul_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            F64x2(unsafe { _mm_div_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            F64x2(unsafe { _mm_min_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            F64x2(unsafe { _mm_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            F64x2(unsafe { _mm_andnot_pd(_mm_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn neg(self) -> Self {
            F64x2(unsafe { _mm_xor_pd(_mm_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> __m128d {
            unsafe { _mm_cmplt_pd(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> __m128d {
            unsafe { _mm_cmple_pd(self.0, o.0) }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> __m128d {
            unsafe { _mm_cmpgt_pd(self.0, o.0) }
        }
        #[inline(always)]
        fn ge(self, o: Self) -> __m128d {
            unsafe { _mm_cmpge_pd(self.0, o.0) }
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __m128d {
            unsafe { _mm_cmpeq_pd(self.0, o.0) }
        }
        #[inline(always)]
        fn and(a: __m128d, b: __m128d) -> __m128d {
            unsafe { _mm_and_pd(a, b) }
        }
        #[inline(always)]
        fn or(a: __m128d, b: __m128d) -> __m128d {
            unsafe { _mm_or_pd(a, b) }
        }
        #[inline(always)]
        fn and_not(a: __m128d, b: __m128d) -> __m128d {
            unsafe { _mm_andnot_pd(b, a) }
        }
        #[inline(always)]
        fn select(m: __m128d, a: Self, b: Self) -> Self {
            F64x2(unsafe { _mm_or_pd(_mm_and_pd(m, a.0), _mm_andnot_pd(m, b.0)) })
        }
        #[inline(always)]
        fn bits(m: __m128d) -> u32 {
            unsafe { _mm_movemask_pd(m) as u32 }
        }
    }

    /// Four lanes (AVX2). The mask is a vector of all-ones or all-zeros lanes.
    #[derive(Clone, Copy)]
    pub struct F64x4(__m256d);

    impl Vf64 for F64x4 {
        const W: usize = 4;
        type M = __m256d;
        #[inline(always)]
        fn splat(x: f64) -> Self {
            F64x4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn load(s: &[f64]) -> Self {
            assert!(s.len() >= 4);
            F64x4(unsafe { _mm256_loadu_pd(s.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, s: &mut [f64]) {
            assert!(s.len() >= 4);
            unsafe { _mm256_storeu_pd(s.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            F64x4(unsafe { _mm256_add_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            F64x4(unsafe { _mm256_sub_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            F64x4(unsafe { _mm256_mul_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            F64x4(unsafe { _mm256_div_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            F64x4(unsafe { _mm256_min_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            F64x4(unsafe { _mm256_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            F64x4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn neg(self) -> Self {
            F64x4(unsafe { _mm256_xor_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> __m256d {
            unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> __m256d {
            unsafe { _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> __m256d {
            unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn ge(self, o: Self) -> __m256d {
            unsafe { _mm256_cmp_pd::<_CMP_GE_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __m256d {
            unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn and(a: __m256d, b: __m256d) -> __m256d {
            unsafe { _mm256_and_pd(a, b) }
        }
        #[inline(always)]
        fn or(a: __m256d, b: __m256d) -> __m256d {
            unsafe { _mm256_or_pd(a, b) }
        }
        #[inline(always)]
        fn and_not(a: __m256d, b: __m256d) -> __m256d {
            unsafe { _mm256_andnot_pd(b, a) }
        }
        #[inline(always)]
        fn select(m: __m256d, a: Self, b: Self) -> Self {
            F64x4(unsafe { _mm256_blendv_pd(b.0, a.0, m) })
        }
        #[inline(always)]
        fn bits(m: __m256d) -> u32 {
            unsafe { _mm256_movemask_pd(m) as u32 }
        }
    }

    /// Eight lanes (AVX-512). The mask is a mask register.
    #[derive(Clone, Copy)]
    pub struct F64x8(__m512d);

    impl Vf64 for F64x8 {
        const W: usize = 8;
        type M = __mmask8;
        #[inline(always)]
        fn splat(x: f64) -> Self {
            F64x8(unsafe { _mm512_set1_pd(x) })
        }
        #[inline(always)]
        fn load(s: &[f64]) -> Self {
            assert!(s.len() >= 8);
            F64x8(unsafe { _mm512_loadu_pd(s.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, s: &mut [f64]) {
            assert!(s.len() >= 8);
            unsafe { _mm512_storeu_pd(s.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            F64x8(unsafe { _mm512_add_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            F64x8(unsafe { _mm512_sub_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            F64x8(unsafe { _mm512_mul_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            F64x8(unsafe { _mm512_div_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            F64x8(unsafe { _mm512_min_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            F64x8(unsafe { _mm512_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            F64x8(unsafe { _mm512_abs_pd(self.0) })
        }
        #[inline(always)]
        fn neg(self) -> Self {
            F64x8(unsafe {
                _mm512_castsi512_pd(_mm512_xor_si512(_mm512_set1_epi64(i64::MIN), _mm512_castpd_si512(self.0)))
            })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_LE_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn ge(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_GE_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn and(a: __mmask8, b: __mmask8) -> __mmask8 {
            a & b
        }
        #[inline(always)]
        fn or(a: __mmask8, b: __mmask8) -> __mmask8 {
            a | b
        }
        #[inline(always)]
        fn and_not(a: __mmask8, b: __mmask8) -> __mmask8 {
            a & !b
        }
        #[inline(always)]
        fn select(m: __mmask8, a: Self, b: Self) -> Self {
            F64x8(unsafe { _mm512_mask_blend_pd(m, b.0, a.0) })
        }
        #[inline(always)]
        fn bits(m: __mmask8) -> u32 {
            m as u32
        }
    }
}
