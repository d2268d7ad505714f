// ColumnFft against the O(n^2) DFT (long double) for every radix and mixed lengths, both signs;
// RowFft against FFTW; both compiled for each instruction set the CPU runs (vectors of 8, 4 or 2
// doubles) giving the same bits.
#include "granq/coulomb/column_fft.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdint>
#include <numbers>
#include <vector>

#include "granq/random.h"
#include "test_systems.h"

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

TEST(RowFft, MatchesFftwRealTransforms) {
  Random rng(12, RandomPurpose::kPlacement);
  for (int m : {2,  4,  6,  8,  10, 12, 14, 16, 20, 24, 28, 30,  32,
                40, 42, 48, 50, 54, 56, 60, 64, 90, 96, 98, 128, 200}) {
    constexpr int kRows = fft::ColumnFft::kColumns;
    const int mz = m / 2 + 1, complex_row = (mz + 7) / 8 * 8, real_row = m + 8;
    std::vector<double> real(kRows * real_row), back(kRows * real_row, 0.0);
    for (double& v : real) v = rng.Uniform() - 0.5;
    std::vector<std::array<double, 2>> spectrum(kRows * complex_row), expected(mz);
    fft::RowFft plan(m);
    std::vector<double> work(plan.work_doubles());
    plan.Forward(real.data(), real_row, reinterpret_cast<fftw_complex*>(spectrum.data()),
                 complex_row, work.data());
    std::vector<double> row(m);
    double worst = 0.0;
    for (int l = 0; l < kRows; ++l) {
      std::copy(real.begin() + l * real_row, real.begin() + l * real_row + m, row.begin());
      fftw_plan f = fftw_plan_dft_r2c_1d(
          m, row.data(), reinterpret_cast<fftw_complex*>(expected.data()), FFTW_ESTIMATE);
      fftw_execute(f);
      fftw_destroy_plan(f);
      for (int k = 0; k < mz; ++k) {
        for (int c = 0; c < 2; ++c) {
          worst = std::max(worst, std::abs(spectrum[l * complex_row + k][c] - expected[k][c]));
        }
      }
    }
    EXPECT_LT(worst, 1e-13 * m) << "forward, m " << m;
    // Backward against FFTW's c2r of the same spectrum (which it destroys: a copy).
    plan.Backward(reinterpret_cast<const fftw_complex*>(spectrum.data()), complex_row, back.data(),
                  real_row, work.data());
    worst = 0.0;
    for (int l = 0; l < kRows; ++l) {
      std::vector<std::array<double, 2>> input(spectrum.begin() + l * complex_row,
                                               spectrum.begin() + l * complex_row + mz);
      fftw_plan b = fftw_plan_dft_c2r_1d(m, reinterpret_cast<fftw_complex*>(input.data()),
                                         row.data(), FFTW_ESTIMATE);
      fftw_execute(b);
      fftw_destroy_plan(b);
      for (int z = 0; z < m; ++z)
        worst = std::max(worst, std::abs(back[l * real_row + z] - row[z]));
    }
    EXPECT_LT(worst, 1e-13 * m * m) << "backward, m " << m;
  }
}

// The levels this CPU can run, best first.
std::vector<IsaLevel> RunnableLevels() {
  std::vector<IsaLevel> levels;
  for (IsaLevel level : {IsaLevel::kV4, IsaLevel::kV3, IsaLevel::kBaseline}) {
    if (level <= CpuIsaLevel()) levels.push_back(level);
  }
  return levels;
}

// Every transform (plain, with the -i k input scalings, with the influence function and its
// energy) and the real rows, at every level: the same bits as at the baseline.
TEST(ColumnFft, SameBitsAtEveryInstructionSet) {
  constexpr int kColumns = fft::ColumnFft::kColumns;
  Random rng(13, RandomPurpose::kPlacement);
  for (int n : {1, 2, 3, 6, 7, 20, 35, 49, 98, 120}) {
    const std::ptrdiff_t stride = kColumns + 1;
    std::vector<std::array<double, 2>> input(n * stride);
    for (auto& c : input) c = {rng.Uniform() - 0.5, rng.Uniform() - 0.5};
    std::vector<double> k_element(n), k_column(kColumns), g(n * kColumns), weight(kColumns);
    for (double& v : k_element) v = rng.Uniform() - 0.5;
    for (double& v : k_column) v = rng.Uniform() - 0.5;
    for (double& v : g) v = rng.Uniform();
    for (double& v : weight) v = 1.0 + rng.Uniform();
    // Per level: the four outputs, and the energy.
    std::vector<std::vector<std::array<double, 2>>> results;
    std::vector<double> energies;
    for (const IsaLevel level : RunnableLevels()) {
      const fft::ColumnFft plan(n, -1, level);
      std::vector<double> work(plan.work_doubles());
      std::vector<std::array<double, 2>> out = input, plain = input;
      auto* plain_data = reinterpret_cast<fftw_complex*>(plain.data());
      plan.Execute(plain_data, stride, work.data());
      out.insert(out.end(), plain.begin(), plain.end());
      std::vector<std::array<double, 2>> derivative(n * stride);
      plan.ExecuteDerivative(reinterpret_cast<const fftw_complex*>(input.data()),
                             reinterpret_cast<fftw_complex*>(derivative.data()), stride,
                             k_element.data(), nullptr, work.data());
      out.insert(out.end(), derivative.begin(), derivative.end());
      plan.ExecuteDerivative(reinterpret_cast<const fftw_complex*>(input.data()),
                             reinterpret_cast<fftw_complex*>(derivative.data()), stride, nullptr,
                             k_column.data(), work.data());
      out.insert(out.end(), derivative.begin(), derivative.end());
      std::vector<std::array<double, 2>> influence = input;
      energies.push_back(plan.ExecuteInfluence(reinterpret_cast<fftw_complex*>(influence.data()),
                                               stride, g.data(), kColumns, weight.data(),
                                               work.data()));
      out.insert(out.end(), influence.begin(), influence.end());
      results.push_back(out);
    }
    for (std::size_t l = 1; l < results.size(); ++l) {
      EXPECT_TRUE(testing::SameBits(results[l], results[0])) << "n " << n << ", level " << l;
      EXPECT_EQ(energies[l], energies[0]) << "n " << n << ", level " << l;
    }
  }
  for (int m : {2, 6, 14, 40, 98, 120}) {
    constexpr int kRows = fft::ColumnFft::kColumns;
    const int mz = m / 2 + 1, complex_row = (mz + 7) / 8 * 8, real_row = m + 8;
    std::vector<double> real(kRows * real_row);
    for (double& v : real) v = rng.Uniform() - 0.5;
    std::vector<std::vector<double>> backs;
    std::vector<std::vector<std::array<double, 2>>> spectra;
    for (const IsaLevel level : RunnableLevels()) {
      const fft::RowFft plan(m, level);
      std::vector<double> work(plan.work_doubles()), back(kRows * real_row, 0.0);
      std::vector<std::array<double, 2>> spectrum(kRows * complex_row);
      plan.Forward(real.data(), real_row, reinterpret_cast<fftw_complex*>(spectrum.data()),
                   complex_row, work.data());
      plan.Backward(reinterpret_cast<const fftw_complex*>(spectrum.data()), complex_row,
                    back.data(), real_row, work.data());
      // Only the m reals and m / 2 + 1 modes of each row are results.
      std::vector<double> b;
      std::vector<std::array<double, 2>> sp;
      for (int l = 0; l < kRows; ++l) {
        b.insert(b.end(), back.begin() + l * real_row, back.begin() + l * real_row + m);
        sp.insert(sp.end(), spectrum.begin() + l * complex_row,
                  spectrum.begin() + l * complex_row + mz);
      }
      backs.push_back(b);
      spectra.push_back(sp);
    }
    for (std::size_t l = 1; l < backs.size(); ++l) {
      EXPECT_TRUE(testing::SameBits(spectra[l], spectra[0]))
          << "forward, m " << m << ", level " << l;
      EXPECT_TRUE(testing::SameBits(backs[l], backs[0])) << "backward, m " << m << ", level " << l;
    }
  }
}

}  // namespace
}  // namespace granq
