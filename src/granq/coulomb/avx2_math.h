// AVX2 + FMA helpers of the minimum-image kernel (x86-64 only; callers compile them under the
// same target attribute and check the CPU first). Only operations IEEE 754 specifies bit for
// bit, so that every CPU with AVX2 and FMA gives the same results; tests/engine/coulomb_test.cc
// checks them against a scalar emulation with the same operations.
#pragma once

#if defined(__x86_64__)
#include <immintrin.h>

#define GRANQ_AVX2 __attribute__((target("avx2,fma")))

namespace granq::avx2 {

// Nearest image in box units: d - round(d) (round to nearest even, exact).
GRANQ_AVX2 inline __m256d NearestImage(__m256d d) {
  return _mm256_sub_pd(d, _mm256_round_pd(d, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC));
}

// 1/sqrt(r2) by IEEE sqrt and division, on the divider.
GRANQ_AVX2 inline __m256d InverseSqrtIeee(__m256d r2) {
  return _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(r2));
}

// 1/sqrt(r2) on the FMA pipes from specified IEEE operations only, so that every CPU with AVX2
// gives the same bits (vrsqrtps is not specified bit for bit: Intel's and AMD's estimates
// differ). The seed is the float bit trick y = bits^-1(0x5f375a86 - (bits(x) >> 1)) (Lomont,
// "Fast inverse square root", 2003; relative error <= 3.5e-2), refined by two float Newton steps
// y <- y (3/2 - (x/2) y^2) to |d| <= 5e-6 (each step squares the error: 1.8e-3, then 4.7e-6,
// plus the float rounding). Then one step in double: with e = 1 - r2 y0^2 (|e| ~ 2|d| <= 1e-5),
// 1/sqrt(r2) = y0 (1 - e)^(-1/2) = y0 + y0 e (1/2 + 3/8 e + 5/16 e^2) + O(e^4); the truncation,
// (35/128) e^4 < 3e-21, is far below the rounding of the result. r2 must be a normal float (box
// units: r2 in (1e-30, 3/4]).
GRANQ_AVX2 inline __m256d InverseSqrtRefined(__m256d r2) {
  const __m128 x = _mm256_cvtpd_ps(r2);
  const __m128 half_x = _mm_mul_ps(x, _mm_set1_ps(0.5f));
  __m128 y = _mm_castsi128_ps(
      _mm_sub_epi32(_mm_set1_epi32(0x5f375a86), _mm_srli_epi32(_mm_castps_si128(x), 1)));
  for (int step = 0; step < 2; ++step)
    y = _mm_mul_ps(y, _mm_fnmadd_ps(_mm_mul_ps(half_x, y), y, _mm_set1_ps(1.5f)));
  const __m256d y0 = _mm256_cvtps_pd(y);
  const __m256d e = _mm256_fnmadd_pd(r2, _mm256_mul_pd(y0, y0), _mm256_set1_pd(1.0));
  const __m256d q =
      _mm256_fmadd_pd(e, _mm256_fmadd_pd(_mm256_set1_pd(5.0 / 16.0), e, _mm256_set1_pd(3.0 / 8.0)),
                      _mm256_set1_pd(0.5));
  return _mm256_fmadd_pd(_mm256_mul_pd(y0, e), q, y0);
}

}  // namespace granq::avx2
#endif
