// ColumnFft against the O(n^2) DFT (long double) for every radix and mixed lengths, both signs.
#include "granq/coulomb/column_fft.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <complex>
#include <cstdint>
#include <numbers>
#include <vector>

#include "granq/random.h"

namespace granq {
namespace {

TEST(ColumnFft, SupportedLengths) {
  for (int n : {1, 2, 3, 4, 5, 7, 8, 30, 42, 48, 90, 210, 256})
    EXPECT_TRUE(fft::ColumnFft::Supported(n)) << n;
  for (int n : {0, 11, 13, 22, 33, 121}) EXPECT_FALSE(fft::ColumnFft::Supported(n)) << n;
}

TEST(ColumnFft, MatchesDirectDft) {
  constexpr int kColumns = fft::ColumnFft::kColumns;
  Random rng(11, RandomPurpose::kPlacement);
  for (int n : {1,  2,  3,  4,  5,  6,  7,  8,  9,  12, 14, 16, 20,  25,  28, 30,
                32, 35, 42, 45, 48, 49, 56, 60, 64, 90, 96, 98, 100, 128, 210}) {
    for (int sign : {-1, 1}) {
      const std::ptrdiff_t stride = kColumns + 3;  // elements of one column are stride apart
      std::vector<std::array<double, 2>> data(n * stride);
      for (auto& c : data) {
        c[0] = rng.Uniform() - 0.5;
        c[1] = rng.Uniform() - 0.5;
      }
      const std::vector<std::array<double, 2>> input = data;
      fft::ColumnFft plan(n, sign);
      std::vector<double, std::allocator<double>> work(plan.work_doubles() + 8);
      double* aligned = reinterpret_cast<double*>(
          (reinterpret_cast<std::uintptr_t>(work.data()) + 63) & ~std::uintptr_t{63});
      plan.Execute(reinterpret_cast<fftw_complex*>(data.data()), stride, aligned);
      double worst = 0.0;
      for (int c = 0; c < kColumns; ++c) {
        for (int k = 0; k < n; ++k) {
          std::complex<long double> sum = 0;
          for (int t = 0; t < n; ++t) {
            const long double angle = sign * 2.0L * std::numbers::pi_v<long double> *
                                      static_cast<long double>((static_cast<long>(t) * k) % n) / n;
            sum += std::complex<long double>(input[t * stride + c][0], input[t * stride + c][1]) *
                   std::complex<long double>(std::cos(angle), std::sin(angle));
          }
          const double er = std::abs(static_cast<double>(sum.real()) - data[k * stride + c][0]);
          const double ei = std::abs(static_cast<double>(sum.imag()) - data[k * stride + c][1]);
          worst = std::max({worst, er, ei});
        }
      }
      EXPECT_LT(worst, 1e-14 * std::sqrt(static_cast<double>(n))) << "n " << n << " sign " << sign;
      // The padding between columns is untouched.
      for (int t = 0; t < n; ++t) {
        for (int c = kColumns; c < stride; ++c) {
          EXPECT_EQ(data[t * stride + c][0], input[t * stride + c][0]);
        }
      }
    }
  }
}

}  // namespace
}  // namespace granq
