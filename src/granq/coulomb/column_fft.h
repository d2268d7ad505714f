// Complex DFTs along a strided axis of a 3D array, eight adjacent columns at a time: the columns
// are the SIMD lanes, so every butterfly is plain lane-wise vector arithmetic (GCC vector
// extensions of one register of the level, simd_vector.h: the 8 columns as one zmm, or as 2 or
// 4 groups of ymm or xmm width transformed in turn, the same operations in each), and no
// transform needs shuffles inside it. Mixed-radix Stockham autosort (radix 2, 3, 4, 5, 7) on a
// deinterleaved copy in `work`, twiddles from std::cos/sin at construction. PppmCoulomb uses it
// for the y and x passes of its 3D transforms, where FFTW_ESTIMATE's strided plans were 2-5x
// slower than FFTW_MEASURE's and MEASURE is not reproducible between processes.
//
// Determinism: a fixed sequence of IEEE operations per lane, no FMA contraction (engine
// flags), compiled for AVX-512, AVX2 and baseline x86-64 (isa.h) with identical results.
#pragma once

#include <fftw3.h>

#include <cstddef>
#include <vector>

#include "granq/coulomb/isa.h"

namespace granq::fft {

class ColumnFft {
 public:
  static constexpr int kColumns = 8;

  // Whether n (>= 1) is a product of 2, 3, 5 and 7.
  static bool Supported(int n);

  ColumnFft() = default;
  // Unnormalised DFTs of length n: out_k = sum_t in_t exp(sign 2 pi i t k / n), sign -1 (FFTW's
  // forward) or +1 (backward), compiled for `isa`. Throws Error if n is not Supported.
  ColumnFft(int n, int sign, IsaLevel isa = CpuIsaLevel());

  // In place on kColumns adjacent columns: element t of column c is data[t * stride + c].
  // `work` holds work_doubles() doubles.
  void Execute(fftw_complex* data, std::ptrdiff_t stride, double* work) const;
  // From `in` to `out` (same layout), the input first multiplied by -i k with k = k_element[t]
  // (if given) or k_column[c] (the ik derivative of PPPM's field).
  void ExecuteDerivative(const fftw_complex* in, fftw_complex* out, std::ptrdiff_t stride,
                         const double* k_element, const double* k_column, double* work) const;
  // In place, the output then multiplied by g[t * g_stride + c]; returns
  // sum_{t, c} weight[c] g |out|^2 (before the multiplication), summed per column over t, then
  // over the columns in order.
  double ExecuteInfluence(fftw_complex* data, std::ptrdiff_t stride, const double* g,
                          std::ptrdiff_t g_stride, const double* weight, double* work) const;

  int size() const { return n_; }
  std::size_t work_doubles() const { return 4 * static_cast<std::size_t>(n_) * kColumns; }

 private:
  friend class RowFft;
  int n_ = 0;
  int sign_ = -1;
  IsaLevel isa_ = IsaLevel::kBaseline;
  std::vector<int> radix_;       // stages, in order
  std::vector<double> twiddle_;  // per stage, p = 0..m-1, u = 1..r-1: cos, sin
};

// Real-to-complex DFTs of length m (even, m / 2 Supported) along contiguous rows, eight rows at
// a time (the lanes, by W x W transposes, W the level's register width in doubles): FFTW's
// r2c / c2r conventions, unnormalised.
class RowFft {
 public:
  RowFft() = default;
  explicit RowFft(int m, IsaLevel isa = CpuIsaLevel());

  // Rows l = 0..7 of m reals at real + l real_stride (8 doubles past m readable) to m/2 + 1
  // complex at out + l out_stride (room for whole blocks of four; the modes past m/2 in the
  // last block are written as zeros).
  void Forward(const double* real, std::ptrdiff_t real_stride, fftw_complex* out,
               std::ptrdiff_t out_stride, double* work) const;
  // The inverse (imaginary parts of the first and last mode ignored); up to 8 doubles past m
  // may be written (room needed, contents unspecified: the PPPM ghost points overwrite them).
  void Backward(const fftw_complex* in, std::ptrdiff_t in_stride, double* real,
                std::ptrdiff_t real_stride, double* work) const;

  std::size_t work_doubles() const {
    return (6 * static_cast<std::size_t>(m_ / 2) + 8) * ColumnFft::kColumns;
  }

 private:
  ColumnFft forward_, backward_;  // length m / 2
  int m_ = 0;
  IsaLevel isa_ = IsaLevel::kBaseline;
  std::vector<double> w_;  // exp(-2 pi i k / m), k = 0..m/2: cos, sin
};

}  // namespace granq::fft
