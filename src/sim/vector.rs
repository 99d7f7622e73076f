//! Explicit vectors for the hand-vectorised lockstep kernels, one type per instruction-set
//! level and element: f64 [`F64x8`] (AVX-512), [`F64x4`] (AVX2), [`F64x2`] (SSE2, the x86-64
//! baseline), [`F64x1`] (any other architecture), and their f32 twins [`F32x16`], [`F32x8`],
//! [`F32x4`], [`F32x1`] for the f32 kernels. [`super::simd::dispatch`] hands a kernel the
//! level's types as [`super::simd::Isa::F64`] and [`super::simd::Isa::F32`].
//!
//! Every operation is the IEEE operation of the scalar code, lane by lane, so a kernel
//! written with them is bit for bit the same kernel written with scalars: `min`/`max` are
//! `a < b ? a : b` and `a > b ? a : b` (the crate's [`crate::model::fmin`]/
//! [`crate::model::fmax`], which is what `minpd`/`maxpd` compute), `abs` clears the sign bit.
//! No operation is fused.
//!
//! The methods are `#[inline(always)]` and carry no `#[target_feature]`: they are only called
//! from inside the per-level entries of the dispatch, which enable the level's features, so
//! that each intrinsic compiles to its one instruction there.

/// `$body` for each `$j` in `0..$n` (`$n` at most 16, known at compile time), spelled out, so
/// that each vector's state is its own registers (LLVM does not unroll these loops itself).
macro_rules! unroll {
    ($j:ident < $n:expr => $body:block) => {{
        unroll!(@ $j, $n, $body, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
    }};
    (@ $j:ident, $n:expr, $body:block, $($k:literal),*) => {{
        $(
            if $k < $n {
                let $j: usize = $k;
                $body
            }
        )*
        assert!($n <= 16, "unroll! spells out at most 16");
    }};
}
pub(crate) use unroll;

/// A vector's element: f64 or f32.
pub trait Elem: Copy + PartialEq + Into<f64> + 'static {
    /// `x` rounded to the element type (to nearest).
    fn of_f64(x: f64) -> Self;
}

impl Elem for f64 {
    #[inline(always)]
    fn of_f64(x: f64) -> f64 {
        x
    }
}

impl Elem for f32 {
    #[inline(always)]
    fn of_f64(x: f64) -> f32 {
        x as f32
    }
}

/// A vector of `W` lanes of `E` and its comparison mask.
pub trait Simd: Copy {
    /// The element.
    type E: Elem;
    /// Lanes.
    const W: usize;
    /// A lane mask, as comparisons give it.
    type M: Copy;
    fn splat(x: Self::E) -> Self;
    /// `x` rounded to the element type, in every lane.
    #[inline(always)]
    fn splat_f64(x: f64) -> Self {
        Self::splat(Self::E::of_f64(x))
    }
    /// The first `W` values of `s` (panics if it is shorter).
    fn load(s: &[Self::E]) -> Self;
    /// Into the first `W` values of `s` (panics if it is shorter).
    fn store(self, s: &mut [Self::E]);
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

/// A vector of f64.
pub trait Vf64: Simd<E = f64> {}
impl<T: Simd<E = f64>> Vf64 for T {}

/// A vector of f32.
pub trait Vf32: Simd<E = f32> {}
impl<T: Simd<E = f32>> Vf32 for T {}

/// One lane of `$e`: the portable fallback (any architecture without a vector type here).
macro_rules! scalar_vector {
    ($(#[$doc:meta])* $t:ident, $e:ty) => {
        $(#[$doc])*
        #[derive(Clone, Copy)]
        pub struct $t($e);

        impl Simd for $t {
            type E = $e;
            const W: usize = 1;
            type M = bool;
            #[inline(always)]
            fn splat(x: $e) -> Self {
                $t(x)
            }
            #[inline(always)]
            fn load(s: &[$e]) -> Self {
                $t(s[0])
            }
            #[inline(always)]
            fn store(self, s: &mut [$e]) {
                s[0] = self.0;
            }
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                $t(self.0 + o.0)
            }
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                $t(self.0 - o.0)
            }
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                $t(self.0 * o.0)
            }
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                $t(self.0 / o.0)
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                $t(if self.0 < o.0 { self.0 } else { o.0 })
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                $t(if self.0 > o.0 { self.0 } else { o.0 })
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $t(self.0.abs())
            }
            #[inline(always)]
            fn neg(self) -> Self {
                $t(-self.0)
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
    };
}

scalar_vector!(
    /// One f64 lane.
    F64x1,
    f64
);
scalar_vector!(
    /// One f32 lane.
    F32x1,
    f32
);

#[cfg(target_arch = "x86_64")]
pub use x86::{F32x4, F32x8, F32x16, F64x2, F64x4, F64x8};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Simd;
    use std::arch::x86_64::*;

    /// The operations every x86 vector spells the same way, one intrinsic each: `$t` wraps
    /// the register, `$e` is its element.
    macro_rules! arith {
        ($t:ident, $e:ty, $w:literal, $set1:ident, $loadu:ident, $storeu:ident, $add:ident, $sub:ident, $mul:ident, $div:ident, $min:ident, $max:ident) => {
            type E = $e;
            const W: usize = $w;
            #[inline(always)]
            fn splat(x: $e) -> Self {
                $t(unsafe { $set1(x) })
            }
            #[inline(always)]
            fn load(s: &[$e]) -> Self {
                assert!(s.len() >= $w);
                $t(unsafe { $loadu(s.as_ptr()) })
            }
            #[inline(always)]
            fn store(self, s: &mut [$e]) {
                assert!(s.len() >= $w);
                unsafe { $storeu(s.as_mut_ptr(), self.0) }
            }
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                $t(unsafe { $add(self.0, o.0) })
            }
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                $t(unsafe { $sub(self.0, o.0) })
            }
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                $t(unsafe { $mul(self.0, o.0) })
            }
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                $t(unsafe { $div(self.0, o.0) })
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                $t(unsafe { $min(self.0, o.0) })
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                $t(unsafe { $max(self.0, o.0) })
            }
        };
    }

    /// A vector whose mask is itself a vector of all-ones or all-zeros lanes (SSE2, AVX2):
    /// the mask logic, the sign-bit operations, the select (`$m ? $a : $b` written with the
    /// registers `$m`, `$a`, `$b`) and the movemask.
    macro_rules! vector_mask {
        ($t:ident, $r:ty, $set1:ident, $and:ident, $or:ident, $andnot:ident, $xor:ident, $movemask:ident,
         |$m:ident, $a:ident, $b:ident| $select:expr) => {
            type M = $r;
            #[inline(always)]
            fn abs(self) -> Self {
                $t(unsafe { $andnot($set1(-0.0), self.0) })
            }
            #[inline(always)]
            fn neg(self) -> Self {
                $t(unsafe { $xor($set1(-0.0), self.0) })
            }
            #[inline(always)]
            fn and(a: $r, b: $r) -> $r {
                unsafe { $and(a, b) }
            }
            #[inline(always)]
            fn or(a: $r, b: $r) -> $r {
                unsafe { $or(a, b) }
            }
            #[inline(always)]
            fn and_not(a: $r, b: $r) -> $r {
                unsafe { $andnot(b, a) }
            }
            #[inline(always)]
            fn select(m: $r, a: Self, b: Self) -> Self {
                let ($m, $a, $b) = (m, a.0, b.0);
                $t(unsafe { $select })
            }
            #[inline(always)]
            fn bits(m: $r) -> u32 {
                unsafe { $movemask(m) as u32 }
            }
        };
    }

    /// The five comparisons as one intrinsic each (SSE2).
    macro_rules! cmp_each {
        ($m:ty, $lt:ident, $le:ident, $gt:ident, $ge:ident, $eq:ident) => {
            #[inline(always)]
            fn lt(self, o: Self) -> $m {
                unsafe { $lt(self.0, o.0) }
            }
            #[inline(always)]
            fn le(self, o: Self) -> $m {
                unsafe { $le(self.0, o.0) }
            }
            #[inline(always)]
            fn gt(self, o: Self) -> $m {
                unsafe { $gt(self.0, o.0) }
            }
            #[inline(always)]
            fn ge(self, o: Self) -> $m {
                unsafe { $ge(self.0, o.0) }
            }
            #[inline(always)]
            fn eq(self, o: Self) -> $m {
                unsafe { $eq(self.0, o.0) }
            }
        };
    }

    /// The five comparisons as one intrinsic with the predicate as its constant (AVX2,
    /// AVX-512), ordered and quiet as the scalar comparisons.
    macro_rules! cmp_imm {
        ($m:ty, $cmp:ident) => {
            #[inline(always)]
            fn lt(self, o: Self) -> $m {
                unsafe { $cmp::<_CMP_LT_OQ>(self.0, o.0) }
            }
            #[inline(always)]
            fn le(self, o: Self) -> $m {
                unsafe { $cmp::<_CMP_LE_OQ>(self.0, o.0) }
            }
            #[inline(always)]
            fn gt(self, o: Self) -> $m {
                unsafe { $cmp::<_CMP_GT_OQ>(self.0, o.0) }
            }
            #[inline(always)]
            fn ge(self, o: Self) -> $m {
                unsafe { $cmp::<_CMP_GE_OQ>(self.0, o.0) }
            }
            #[inline(always)]
            fn eq(self, o: Self) -> $m {
                unsafe { $cmp::<_CMP_EQ_OQ>(self.0, o.0) }
            }
        };
    }

    /// The mask of AVX-512: a mask register, its logic on the integer, with the select, the
    /// absolute value and the negation (a sign-bit `xor` through the integer view).
    macro_rules! kmask {
        ($t:ident, $k:ty, $blend:ident, $abs:ident, $cast_i:ident, $cast_f:ident, $sign:expr) => {
            type M = $k;
            #[inline(always)]
            fn abs(self) -> Self {
                $t(unsafe { $abs(self.0) })
            }
            #[inline(always)]
            fn neg(self) -> Self {
                $t(unsafe { $cast_f(_mm512_xor_si512($sign, $cast_i(self.0))) })
            }
            #[inline(always)]
            fn and(a: $k, b: $k) -> $k {
                a & b
            }
            #[inline(always)]
            fn or(a: $k, b: $k) -> $k {
                a | b
            }
            #[inline(always)]
            fn and_not(a: $k, b: $k) -> $k {
                a & !b
            }
            #[inline(always)]
            fn select(m: $k, a: Self, b: Self) -> Self {
                $t(unsafe { $blend(m, b.0, a.0) })
            }
            #[inline(always)]
            fn bits(m: $k) -> u32 {
                m as u32
            }
        };
    }

    // SAFETY (every type below): each intrinsic needs at most the level's features, and the
    // methods run only inside the dispatch's entry for that level, which enables them (SSE2
    // is part of x86-64 itself). Loads and stores check the slice's length first.

    /// Two f64 lanes (SSE2).
    #[derive(Clone, Copy)]
    pub struct F64x2(__m128d);
    impl Simd for F64x2 {
        arith!(
            F64x2,
            f64,
            2,
            _mm_set1_pd,
            _mm_loadu_pd,
            _mm_storeu_pd,
            _mm_add_pd,
            _mm_sub_pd,
            _mm_mul_pd,
            _mm_div_pd,
            _mm_min_pd,
            _mm_max_pd
        );
        vector_mask!(
            F64x2,
            __m128d,
            _mm_set1_pd,
            _mm_and_pd,
            _mm_or_pd,
            _mm_andnot_pd,
            _mm_xor_pd,
            _mm_movemask_pd,
            |m, a, b| _mm_or_pd(_mm_and_pd(m, a), _mm_andnot_pd(m, b))
        );
        cmp_each!(__m128d, _mm_cmplt_pd, _mm_cmple_pd, _mm_cmpgt_pd, _mm_cmpge_pd, _mm_cmpeq_pd);
    }

    /// Four f32 lanes (SSE2).
    #[derive(Clone, Copy)]
    pub struct F32x4(__m128);
    impl Simd for F32x4 {
        arith!(
            F32x4,
            f32,
            4,
            _mm_set1_ps,
            _mm_loadu_ps,
            _mm_storeu_ps,
            _mm_add_ps,
            _mm_sub_ps,
            _mm_mul_ps,
            _mm_div_ps,
            _mm_min_ps,
            _mm_max_ps
        );
        vector_mask!(
            F32x4,
            __m128,
            _mm_set1_ps,
            _mm_and_ps,
            _mm_or_ps,
            _mm_andnot_ps,
            _mm_xor_ps,
            _mm_movemask_ps,
            |m, a, b| _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b))
        );
        cmp_each!(__m128, _mm_cmplt_ps, _mm_cmple_ps, _mm_cmpgt_ps, _mm_cmpge_ps, _mm_cmpeq_ps);
    }

    /// Four f64 lanes (AVX2).
    #[derive(Clone, Copy)]
    pub struct F64x4(__m256d);
    impl Simd for F64x4 {
        arith!(
            F64x4,
            f64,
            4,
            _mm256_set1_pd,
            _mm256_loadu_pd,
            _mm256_storeu_pd,
            _mm256_add_pd,
            _mm256_sub_pd,
            _mm256_mul_pd,
            _mm256_div_pd,
            _mm256_min_pd,
            _mm256_max_pd
        );
        vector_mask!(
            F64x4,
            __m256d,
            _mm256_set1_pd,
            _mm256_and_pd,
            _mm256_or_pd,
            _mm256_andnot_pd,
            _mm256_xor_pd,
            _mm256_movemask_pd,
            |m, a, b| _mm256_blendv_pd(b, a, m)
        );
        cmp_imm!(__m256d, _mm256_cmp_pd);
    }

    /// Eight f32 lanes (AVX2).
    #[derive(Clone, Copy)]
    pub struct F32x8(__m256);
    impl Simd for F32x8 {
        arith!(
            F32x8,
            f32,
            8,
            _mm256_set1_ps,
            _mm256_loadu_ps,
            _mm256_storeu_ps,
            _mm256_add_ps,
            _mm256_sub_ps,
            _mm256_mul_ps,
            _mm256_div_ps,
            _mm256_min_ps,
            _mm256_max_ps
        );
        vector_mask!(
            F32x8,
            __m256,
            _mm256_set1_ps,
            _mm256_and_ps,
            _mm256_or_ps,
            _mm256_andnot_ps,
            _mm256_xor_ps,
            _mm256_movemask_ps,
            |m, a, b| _mm256_blendv_ps(b, a, m)
        );
        cmp_imm!(__m256, _mm256_cmp_ps);
    }

    /// Eight f64 lanes (AVX-512).
    #[derive(Clone, Copy)]
    pub struct F64x8(__m512d);
    impl Simd for F64x8 {
        arith!(
            F64x8,
            f64,
            8,
            _mm512_set1_pd,
            _mm512_loadu_pd,
            _mm512_storeu_pd,
            _mm512_add_pd,
            _mm512_sub_pd,
            _mm512_mul_pd,
            _mm512_div_pd,
            _mm512_min_pd,
            _mm512_max_pd
        );
        kmask!(
            F64x8,
            __mmask8,
            _mm512_mask_blend_pd,
            _mm512_abs_pd,
            _mm512_castpd_si512,
            _mm512_castsi512_pd,
            _mm512_set1_epi64(i64::MIN)
        );
        cmp_imm!(__mmask8, _mm512_cmp_pd_mask);
    }

    /// Sixteen f32 lanes (AVX-512).
    #[derive(Clone, Copy)]
    pub struct F32x16(__m512);
    impl Simd for F32x16 {
        arith!(
            F32x16,
            f32,
            16,
            _mm512_set1_ps,
            _mm512_loadu_ps,
            _mm512_storeu_ps,
            _mm512_add_ps,
            _mm512_sub_ps,
            _mm512_mul_ps,
            _mm512_div_ps,
            _mm512_min_ps,
            _mm512_max_ps
        );
        kmask!(
            F32x16,
            __mmask16,
            _mm512_mask_blend_ps,
            _mm512_abs_ps,
            _mm512_castps_si512,
            _mm512_castsi512_ps,
            _mm512_set1_epi32(i32::MIN)
        );
        cmp_imm!(__mmask16, _mm512_cmp_ps_mask);
    }
}
