// AVX-512 helpers shared by the pair kernels of MinimumImageCoulomb and EwaldRealSpace (x86-64
// only; callers compile them under the same target attribute and check the CPU first).
#pragma once

#if defined(__x86_64__)
#include <immintrin.h>

#define GRANQ_AVX512 __attribute__((target("avx512f,avx512dq,fma")))

namespace granq::avx512 {

// Nearest image in box units: d - round(d), in one instruction (vreducepd with M = 0 fraction
// bits kept and round-to-nearest: the same bits as d - vrndscalepd(d), one operation fewer).
GRANQ_AVX512 inline __m512d NearestImage(__m512d d) {
  return _mm512_reduce_pd(d, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
}

// 1/sqrt(r2): y0 = vrsqrt14pd (relative error |d| < 2^-14), then one fourth-order
// Householder step. With e = 1 - r2 y0^2, 1/sqrt(r2) = y0 (1 - e)^(-1/2)
// = y0 (1 + e/2 + 3e^2/8 + 5e^3/16 + O(e^4)), and |e| ~ 2|d| < 2^-13, so the truncation is
// ~(35/128) e^4 < 2^-53: the result is within a few ulp of 1/sqrt. 6 operations.
GRANQ_AVX512 inline __m512d InverseSqrt(__m512d r2) {
  const __m512d y0 = _mm512_rsqrt14_pd(r2);
  const __m512d e = _mm512_fnmadd_pd(r2, _mm512_mul_pd(y0, y0), _mm512_set1_pd(1.0));
  __m512d p = _mm512_fmadd_pd(_mm512_set1_pd(5.0 / 16.0), e, _mm512_set1_pd(3.0 / 8.0));
  p = _mm512_fmadd_pd(p, e, _mm512_set1_pd(0.5));
  p = _mm512_fmadd_pd(p, e, _mm512_set1_pd(1.0));
  return _mm512_mul_pd(y0, p);
}

}  // namespace granq::avx512
#endif
