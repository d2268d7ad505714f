// Vectors of W doubles in one register of an instruction set (GCC vector extensions): W = 8
// (zmm, AVX-512), 4 (ymm, AVX2), 2 (xmm, SSE2), and Octet<W>, eight lanes as 8 / W of them.
// Kernels written on these are compiled once per level (isa.h, GRANQ_ISA_WIDTH_VARIANTS) with
// the register width of that level: GCC lowers a generic vector wider than the hardware's
// through the stack, which made the 8-wide kernels several times slower on AVX2 than on
// AVX-512. Every operation is lane-wise IEEE arithmetic, so the width changes the speed, not
// the bits. For always-inlined kernel code only (the ABI of wider vectors never applies).
#pragma once

#include <cstddef>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"

namespace granq::simd {

template <int W>
struct VecOf;  // (an alias template would drop the vector_size attribute)
template <>
struct VecOf<8> {
  typedef double type __attribute__((vector_size(8 * sizeof(double))));
};
template <>
struct VecOf<4> {
  typedef double type __attribute__((vector_size(4 * sizeof(double))));
};
template <>
struct VecOf<2> {
  typedef double type __attribute__((vector_size(2 * sizeof(double))));
};
template <int W>
using Vec = typename VecOf<W>::type;

// Unaligned load and store (memcpy: no alignment or aliasing assumption).
template <int W>
[[gnu::always_inline]] inline Vec<W> Load(const double* p) {
  Vec<W> v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
template <int W>
[[gnu::always_inline]] inline void Store(double* p, Vec<W> v) {
  __builtin_memcpy(p, &v, sizeof v);
}

// Eight lanes as 8 / W registers; lane l is part[l / W][l % W].
template <int W>
struct Octet {
  static constexpr int kParts = 8 / W;
  Vec<W> part[kParts];

  [[gnu::always_inline]] static Octet Load(const double* p) {
    Octet o;
    for (int k = 0; k < kParts; ++k) o.part[k] = simd::Load<W>(p + k * W);
    return o;
  }
  [[gnu::always_inline]] void Store(double* p) const {
    for (int k = 0; k < kParts; ++k) simd::Store<W>(p + k * W, part[k]);
  }
  [[gnu::always_inline]] double operator[](int l) const { return part[l / W][l % W]; }
  [[gnu::always_inline]] Octet& operator+=(const Octet& b) {
    for (int k = 0; k < kParts; ++k) part[k] += b.part[k];
    return *this;
  }
  [[gnu::always_inline]] friend Octet operator+(Octet a, const Octet& b) { return a += b; }
  [[gnu::always_inline]] friend Octet operator*(Octet a, const Octet& b) {
    for (int k = 0; k < kParts; ++k) a.part[k] *= b.part[k];
    return a;
  }
  [[gnu::always_inline]] friend Octet operator*(Octet a, double s) {
    for (int k = 0; k < kParts; ++k) a.part[k] *= s;
    return a;
  }
  [[gnu::always_inline]] friend Octet operator*(double s, Octet a) {
    for (int k = 0; k < kParts; ++k) a.part[k] = s * a.part[k];
    return a;
  }
  // ((v0 + v1) + (v2 + v3)) + ((v4 + v5) + (v6 + v7)).
  [[gnu::always_inline]] double PairwiseSum() const {
    const Octet& v = *this;
    return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
  }
};

}  // namespace granq::simd

#pragma GCC diagnostic pop
