// One vocabulary over the three x86-64 instruction-set levels of the hand-vectorised anchors:
// build with -DISA=512 (AVX-512F), -DISA=256 (AVX2 + FMA) or -DISA=128 (SSE2, the x86-64
// baseline). V is a vector of W doubles, M a comparison mask; SEL(m, a, b) is `m ? a : b`.
// With -DF32 the same vocabulary is over floats (REAL float, W doubled): the f32 anchors.
#include <immintrin.h>
#ifndef ISA
#define ISA 512
#endif
#ifndef F32
typedef double REAL;
#define PREC "f64"
#if ISA == 512
typedef __m512d V; typedef __mmask8 M;
#define W 8
#define ISA_NAME "AVX-512"
#define SET1 _mm512_set1_pd
#define ZERO _mm512_setzero_pd
#define LOAD _mm512_loadu_pd
#define STORE _mm512_storeu_pd
#define ADD _mm512_add_pd
#define SUB _mm512_sub_pd
#define MUL _mm512_mul_pd
#define DIV _mm512_div_pd
#define MIN _mm512_min_pd
#define MAX _mm512_max_pd
#define ABS _mm512_abs_pd
#define LT(a, b) _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ)
#define LE(a, b) _mm512_cmp_pd_mask(a, b, _CMP_LE_OQ)
#define GT(a, b) _mm512_cmp_pd_mask(a, b, _CMP_GT_OQ)
#define GE(a, b) _mm512_cmp_pd_mask(a, b, _CMP_GE_OQ)
#define MAND(a, b) ((M)((a) & (b)))
#define MOR(a, b) ((M)((a) | (b)))
#define SEL(m, a, b) _mm512_mask_blend_pd(m, b, a)
#define ANDZ(m, a) _mm512_maskz_mov_pd(m, a)
#define MCOUNT(m) __builtin_popcount((unsigned)(m))
#elif ISA == 256
typedef __m256d V; typedef __m256d M;
#define W 4
#define ISA_NAME "AVX2"
#define SET1 _mm256_set1_pd
#define ZERO _mm256_setzero_pd
#define LOAD _mm256_loadu_pd
#define STORE _mm256_storeu_pd
#define ADD _mm256_add_pd
#define SUB _mm256_sub_pd
#define MUL _mm256_mul_pd
#define DIV _mm256_div_pd
#define MIN _mm256_min_pd
#define MAX _mm256_max_pd
#define ABS(a) _mm256_andnot_pd(_mm256_set1_pd(-0.0), a)
#define LT(a, b) _mm256_cmp_pd(a, b, _CMP_LT_OQ)
#define LE(a, b) _mm256_cmp_pd(a, b, _CMP_LE_OQ)
#define GT(a, b) _mm256_cmp_pd(a, b, _CMP_GT_OQ)
#define GE(a, b) _mm256_cmp_pd(a, b, _CMP_GE_OQ)
#define MAND _mm256_and_pd
#define MOR _mm256_or_pd
#define SEL(m, a, b) _mm256_blendv_pd(b, a, m)
#define ANDZ(m, a) _mm256_and_pd(m, a)
#define MCOUNT(m) __builtin_popcount((unsigned)_mm256_movemask_pd(m))
#elif ISA == 128
typedef __m128d V; typedef __m128d M;
#define W 2
#define ISA_NAME "SSE2"
#define SET1 _mm_set1_pd
#define ZERO _mm_setzero_pd
#define LOAD _mm_loadu_pd
#define STORE _mm_storeu_pd
#define ADD _mm_add_pd
#define SUB _mm_sub_pd
#define MUL _mm_mul_pd
#define DIV _mm_div_pd
#define MIN _mm_min_pd
#define MAX _mm_max_pd
#define ABS(a) _mm_andnot_pd(_mm_set1_pd(-0.0), a)
#define LT _mm_cmplt_pd
#define LE _mm_cmple_pd
#define GT _mm_cmpgt_pd
#define GE _mm_cmpge_pd
#define MAND _mm_and_pd
#define MOR _mm_or_pd
#define SEL(m, a, b) _mm_or_pd(_mm_and_pd(m, a), _mm_andnot_pd(m, b))
#define ANDZ(m, a) _mm_and_pd(m, a)
#define MCOUNT(m) __builtin_popcount((unsigned)_mm_movemask_pd(m))
#else
#error "ISA must be 512, 256 or 128"
#endif
#else /* F32 */
typedef float REAL;
#define PREC "f32"
#if ISA == 512
typedef __m512 V; typedef __mmask16 M;
#define W 16
#define ISA_NAME "AVX-512"
#define SET1 _mm512_set1_ps
#define ZERO _mm512_setzero_ps
#define LOAD _mm512_loadu_ps
#define STORE _mm512_storeu_ps
#define ADD _mm512_add_ps
#define SUB _mm512_sub_ps
#define MUL _mm512_mul_ps
#define DIV _mm512_div_ps
#define MIN _mm512_min_ps
#define MAX _mm512_max_ps
#define ABS _mm512_abs_ps
#define LT(a, b) _mm512_cmp_ps_mask(a, b, _CMP_LT_OQ)
#define LE(a, b) _mm512_cmp_ps_mask(a, b, _CMP_LE_OQ)
#define GT(a, b) _mm512_cmp_ps_mask(a, b, _CMP_GT_OQ)
#define GE(a, b) _mm512_cmp_ps_mask(a, b, _CMP_GE_OQ)
#define MAND(a, b) ((M)((a) & (b)))
#define MOR(a, b) ((M)((a) | (b)))
#define SEL(m, a, b) _mm512_mask_blend_ps(m, b, a)
#define ANDZ(m, a) _mm512_maskz_mov_ps(m, a)
#define MCOUNT(m) __builtin_popcount((unsigned)(m))
#elif ISA == 256
typedef __m256 V; typedef __m256 M;
#define W 8
#define ISA_NAME "AVX2"
#define SET1 _mm256_set1_ps
#define ZERO _mm256_setzero_ps
#define LOAD _mm256_loadu_ps
#define STORE _mm256_storeu_ps
#define ADD _mm256_add_ps
#define SUB _mm256_sub_ps
#define MUL _mm256_mul_ps
#define DIV _mm256_div_ps
#define MIN _mm256_min_ps
#define MAX _mm256_max_ps
#define ABS(a) _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a)
#define LT(a, b) _mm256_cmp_ps(a, b, _CMP_LT_OQ)
#define LE(a, b) _mm256_cmp_ps(a, b, _CMP_LE_OQ)
#define GT(a, b) _mm256_cmp_ps(a, b, _CMP_GT_OQ)
#define GE(a, b) _mm256_cmp_ps(a, b, _CMP_GE_OQ)
#define MAND _mm256_and_ps
#define MOR _mm256_or_ps
#define SEL(m, a, b) _mm256_blendv_ps(b, a, m)
#define ANDZ(m, a) _mm256_and_ps(m, a)
#define MCOUNT(m) __builtin_popcount((unsigned)_mm256_movemask_ps(m))
#elif ISA == 128
typedef __m128 V; typedef __m128 M;
#define W 4
#define ISA_NAME "SSE2"
#define SET1 _mm_set1_ps
#define ZERO _mm_setzero_ps
#define LOAD _mm_loadu_ps
#define STORE _mm_storeu_ps
#define ADD _mm_add_ps
#define SUB _mm_sub_ps
#define MUL _mm_mul_ps
#define DIV _mm_div_ps
#define MIN _mm_min_ps
#define MAX _mm_max_ps
#define ABS(a) _mm_andnot_ps(_mm_set1_ps(-0.0f), a)
#define LT _mm_cmplt_ps
#define LE _mm_cmple_ps
#define GT _mm_cmpgt_ps
#define GE _mm_cmpge_ps
#define MAND _mm_and_ps
#define MOR _mm_or_ps
#define SEL(m, a, b) _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b))
#define ANDZ(m, a) _mm_and_ps(m, a)
#define MCOUNT(m) __builtin_popcount((unsigned)_mm_movemask_ps(m))
#else
#error "ISA must be 512, 256 or 128"
#endif
#endif /* F32 */
/* sum += x compensated (Kahan), as drivespace's f32 kernels and the WGSL kernels: y = x - c,
   t = sum + y, c = (t - sum) - y. Build with -ffp-contract=off or the compensation's
   rounding is not what it is meant to be; gcc does not reassociate without -ffast-math. */
#define KAHAN_ADD(sum, comp, x) do { V y_ = SUB((x), (comp)); V t_ = ADD((sum), y_); \
  (comp) = SUB(SUB(t_, (sum)), y_); (sum) = t_; } while (0)
/* The same where the mask m is set (sum and comp unchanged elsewhere). */
#define KAHAN_ADD_IF(m, sum, comp, x) do { V y_ = SUB((x), (comp)); V t_ = ADD((sum), y_); \
  (comp) = SEL((m), SUB(SUB(t_, (sum)), y_), (comp)); (sum) = SEL((m), t_, (sum)); } while (0)
