// Minimum-image Coulomb (seed eq. 3.8) against an independent brute-force sum over the 27
// nearest images, its two kernels against each other, thread independence and the background
// constant; and SimulationConfig::kernels = kPortable against kAuto for every method. Newton's
// third law and F = -grad E: coulomb_invariants_test.cc, for every method.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <numbers>
#include <vector>

#include "granq/coulomb/coulomb_solver.h"
#include "granq/coulomb/ewald_coulomb.h"
#include "granq/coulomb/minimum_image_coulomb.h"
#include "granq/coulomb/pppm_coulomb.h"
#include "granq/error.h"
#include "granq/random.h"
#include "test_systems.h"

namespace granq {
namespace {

using testing::UniformPositions;

// Nearest image by explicit search over the 27 neighbouring cells (no branch-free tricks).
Eigen::Vector3d NearestImage(const Eigen::Vector3d& d, double length) {
  Eigen::Vector3d best = d;
  for (int a = -1; a <= 1; ++a)
    for (int b = -1; b <= 1; ++b)
      for (int c = -1; c <= 1; ++c) {
        const Eigen::Vector3d img = d + length * Eigen::Vector3d(a, b, c);
        if (img.squaredNorm() < best.squaredNorm()) best = img;
      }
  return best;
}

using Kernel = MinimumImageCoulomb::Kernel;

// The kernels this CPU can run: the portable one always, the AVX-512 one where supported.
std::vector<Kernel> AvailableKernels() {
  std::vector<Kernel> kernels{Kernel::kPortable};
  if (MinimumImageCoulomb::CpuHasAvx512()) kernels.push_back(Kernel::kAvx512);
  return kernels;
}

TEST(MinimumImageCoulomb, AutoPicksTheWidestKernelTheCpuHas) {
  MinimumImageCoulomb solver(PeriodicBox{5.0}, 1.0, 10, 1);
  EXPECT_EQ(solver.kernel(),
            MinimumImageCoulomb::CpuHasAvx512() ? Kernel::kAvx512 : Kernel::kPortable);
  if (!MinimumImageCoulomb::CpuHasAvx512()) {
    EXPECT_THROW(MinimumImageCoulomb(PeriodicBox{5.0}, 1.0, 10, 1, Kernel::kAvx512), Error);
  }
}

// Both kernels, with N = 203 (not a multiple of the row block or of the vector width, so that
// short blocks and masked column tails are exercised).
TEST(MinimumImageCoulomb, MatchesBruteForceImageSearch) {
  const int n = 203;
  const double length = 9.0, q = 0.8;
  const auto r = UniformPositions(n, length, 7);
  for (Kernel kernel : AvailableKernels()) {
    SCOPED_TRACE(static_cast<int>(kernel));
    MinimumImageCoulomb solver(PeriodicBox{length}, q, n, 2, kernel);
    Eigen::ArrayX3d force;
    const double energy = solver.ComputeForces(r, force);

    Eigen::ArrayX3d expect = Eigen::ArrayX3d::Zero(n, 3);
    long double pair_energy = 0;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        if (i == j) continue;
        const Eigen::Vector3d d = NearestImage((r.row(i) - r.row(j)).transpose().matrix(), length);
        expect.row(i) += (q * q * d / std::pow(d.norm(), 3)).transpose().array();
        if (i < j) pair_energy += q * q / d.norm();
      }
    const double background =
        -n * n * q * q * (3 * std::log(2 + std::sqrt(3.0)) - std::numbers::pi / 2) / (2 * length);
    EXPECT_NEAR(energy, static_cast<double>(pair_energy) + background, 1e-12 * std::abs(energy));
    EXPECT_LT((force - expect).matrix().norm(), 1e-12 * expect.matrix().norm());
    // Per particle too: a few ulp per pair (rsqrt refinement, FMA), summed over N pairs.
    const Eigen::ArrayXd error = (force - expect).rowwise().norm();
    const Eigen::ArrayXd size = expect.rowwise().norm();
    EXPECT_LT((error / size).maxCoeff(), 1e-11);
  }
}

// The two kernels add the same pair terms in different orders and roundings: they must agree to
// roundoff (~1e-16 per pair, times the spread of the terms), on a larger system with tiles.
TEST(MinimumImageCoulomb, KernelsAgreeToRoundoff) {
  if (!MinimumImageCoulomb::CpuHasAvx512()) GTEST_SKIP() << "no AVX-512 on this CPU";
  const int n = 1301;  // more than two column tiles
  const double length = 23.0;
  const auto r = UniformPositions(n, length, 13);
  MinimumImageCoulomb portable(PeriodicBox{length}, 1.0, n, 2, Kernel::kPortable);
  MinimumImageCoulomb avx512(PeriodicBox{length}, 1.0, n, 2, Kernel::kAvx512);
  Eigen::ArrayX3d fp, fa;
  const double ep = portable.ComputeForces(r, fp);
  const double ea = avx512.ComputeForces(r, fa);
  // The total nearly cancels against the background term: compare on the scale of the pair sum.
  EXPECT_NEAR(ea, ep, 1e-13 * std::abs(ep - portable.BackgroundEnergy()));
  EXPECT_LT((fa - fp).matrix().norm(), 1e-13 * fp.matrix().norm());
}

TEST(MinimumImageCoulomb, BitIdenticalForAnyThreadCount) {
  const int n = 777;
  const auto r = UniformPositions(n, 15.0, 5);
  for (Kernel kernel : AvailableKernels()) {
    Eigen::ArrayX3d reference;
    MinimumImageCoulomb one(PeriodicBox{15.0}, 1.0, n, 1, kernel);
    const double e1 = one.ComputeForces(r, reference);
    for (int threads : {2, 3, 8}) {
      MinimumImageCoulomb many(PeriodicBox{15.0}, 1.0, n, threads, kernel);
      Eigen::ArrayX3d force;
      const double e = many.ComputeForces(r, force);
      EXPECT_EQ(e, e1) << threads << " threads, kernel " << static_cast<int>(kernel);
      EXPECT_TRUE((force == reference).all()) << threads << " threads";
    }
  }
}

TEST(MinimumImageCoulomb, BackgroundConstantIsTheCubeIntegralOfInverseDistance) {
  // Monte Carlo over the unit cube centred on the charge; 1/r has finite variance there.
  Random rng(99, RandomPurpose::kPlacement);
  const int samples = 2'000'000;
  double sum = 0, sum2 = 0;
  for (int s = 0; s < samples; ++s) {
    const double x = rng.Uniform() - 0.5, y = rng.Uniform() - 0.5, z = rng.Uniform() - 0.5;
    const double f = 1.0 / std::sqrt(x * x + y * y + z * z);
    sum += f;
    sum2 += f * f;
  }
  const double mean = sum / samples;
  const double error = std::sqrt((sum2 / samples - mean * mean) / samples);
  EXPECT_NEAR(MinimumImageCoulomb::kBackgroundConstant, mean, 4 * error);
  EXPECT_NEAR(MinimumImageCoulomb::kBackgroundConstant,
              3 * std::log(2 + std::sqrt(3.0)) - std::numbers::pi / 2, 1e-15);
}

// SimulationConfig::kernels = kPortable (what a CPU without AVX-512 runs) against kAuto. Only the
// all-pairs sums have an AVX-512 kernel of their own (minimum image, and the Ewald / PPPM real
// space when it takes all pairs): FMA and a refined reciprocal square root put them ~1e-13 apart
// on an AVX-512 CPU, and they are the same code elsewhere. Everything else (the real-space cells,
// the Ewald reciprocal sums, the PPPM mesh kernels and own FFTs) runs the same IEEE operations at
// every instruction set: the same bits on any CPU, which kPortable checks here on AVX-512. (The
// tuned case holds because both kinds' cost models tune this gas alike; the fixed-parameter
// cases below do not depend on the tuners.)
void ExpectPortableMatchesAuto(const char* what,
                               const std::function<std::unique_ptr<CoulombSolver>(Kernels)>& make,
                               const Eigen::ArrayX3d& r, double energy_scale, bool same_bits) {
  Eigen::ArrayX3d f_auto, f_portable;
  const double e_auto = make(Kernels::kAuto)->ComputeForces(r, f_auto);
  const double e_portable = make(Kernels::kPortable)->ComputeForces(r, f_portable);
  const double rms = testing::RelativeRmsError(f_portable, f_auto);
  const double energy = std::abs(e_portable - e_auto) / energy_scale;
  std::printf("%-34s kPortable vs kAuto: relative RMS force difference %.2e, energy %.2e\n", what,
              rms, energy);
  EXPECT_LE(rms, 1e-12) << what;
  EXPECT_LE(energy, 1e-12) << what;
  if (same_bits) {
    EXPECT_EQ(e_portable, e_auto) << what;
    EXPECT_TRUE((f_portable == f_auto).all())
        << what << ": max difference " << (f_portable - f_auto).abs().maxCoeff();
  }
}

TEST(CoulombKernels, PortableMatchesAutoForEveryMethod) {
  const bool avx512 = MinimumImageCoulomb::CpuHasAvx512();
  // Through MakeCoulombSolver, as the engine builds them: 1000 unit charges at number density 0.1
  // (the LAMMPS comparison's gas), tuned to the default accuracy.
  const int n = 1000;
  const testing::ChargedSystem gas = testing::BenchmarkGas(n, 3);
  SimulationConfig config = testing::HardSphereConfig(n, 0.1 * std::numbers::pi / 6.0, 3);
  config.charge = 1.0;
  config.threads = 2;
  // Energies per particle on the scale q^2 / a (the minimum-image total nearly cancels against
  // its background term).
  const double energy_scale = n / testing::IonSphereRadius(n, gas.box);
  {
    config.kernels = Kernels::kPortable;
    const auto solver = MakeCoulombSolver(config, gas.box);
    const auto* minimum_image = dynamic_cast<const MinimumImageCoulomb*>(solver.get());
    ASSERT_NE(minimum_image, nullptr);
    EXPECT_EQ(minimum_image->kernel(), Kernel::kPortable);
  }
  for (const auto method : {CoulombMethod::kMinimumImage, CoulombMethod::kEwald}) {
    config.coulomb_method = method;
    ExpectPortableMatchesAuto(
        method == CoulombMethod::kEwald ? "Ewald (tuned)" : "minimum image",
        [&](Kernels k) {
          SimulationConfig c = config;
          c.kernels = k;
          return MakeCoulombSolver(c, gas.box);
        },
        gas.position, energy_scale, !avx512);
  }
  // Fixed parameters, so that the real space takes all pairs (r_c = L/2) or cells (r_c = L/4), on
  // a neutral mixture.
  const double length = 21.5;
  const testing::ChargedSystem mix = testing::NeutralMixture(n, length, 0.8, 4);
  const PeriodicBox box{length};
  const double mix_scale = n / testing::IonSphereRadius(n, box);
  for (const double fraction : {0.5, 0.25}) {
    const bool cells = fraction < 0.5;
    const double cutoff = fraction * length, alpha = 3.5 / cutoff;
    ExpectPortableMatchesAuto(
        cells ? "Ewald (cells)" : "Ewald (all pairs)",
        [&](Kernels k) {
          return std::make_unique<EwaldCoulomb>(
              box, mix.charge, EwaldParameters{.alpha = alpha, .cutoff = cutoff, .n_max = 8}, 2, k);
        },
        mix.position, mix_scale, cells || !avx512);
    ExpectPortableMatchesAuto(
        cells ? "PPPM (cells, own FFTs)" : "PPPM (all pairs, own FFTs)",
        [&](Kernels k) {
          return std::make_unique<PppmCoulomb>(
              box, mix.charge,
              PppmParameters{.alpha = alpha, .cutoff = cutoff, .mesh = 32, .order = 5}, 2, k);
        },
        mix.position, mix_scale, cells || !avx512);
  }
}

}  // namespace
}  // namespace granq
