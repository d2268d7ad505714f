// Ewald sum with neutralising background (seed sec. 3.3, eqs. 3.5-3.7) against independent
// numbers: the Kolafa-Perram tuning against a converged sum, the vectorised sums against plain
// ones, thread independence, and minimum image where it should (and should not) agree. The NaCl
// Madelung constant, alpha independence of the non-neutral energy and F = -grad E:
// coulomb_invariants_test.cc, for every method.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "granq/coulomb/ewald_coulomb.h"
#include "granq/coulomb/ewald_real_space.h"
#include "granq/coulomb/minimum_image_coulomb.h"
#include "granq/random.h"
#include "granq/simulation.h"
#include "test_systems.h"

namespace granq {
namespace {

using testing::BenchmarkGas;
using testing::ChargedSystem;
using testing::Rms;

struct TuningCase {
  bool neutral;
  double accuracy;
};

class EwaldTuning : public ::testing::TestWithParam<TuningCase> {};

TEST_P(EwaldTuning, MeasuredForceErrorIsWithinTheRequestedAccuracy) {
  const auto [neutral, accuracy] = GetParam();
  const int n = 1000;
  const ChargedSystem s =
      neutral ? testing::NeutralMixture(n, 16.0, 0.8, 2) : testing::EqualChargeGas(n, 0.1, 2);
  const double length = s.box.length;
  const auto ref = testing::ConvergedEwald(s);
  const double e_ref = ref.energy, scale = ref.rms;
  EwaldCoulomb ewald(s.box, s.charge, accuracy * scale, scale, 2);
  Eigen::ArrayX3d f;
  const double e = ewald.ComputeForces(s.position, f);
  const double measured = Rms(f - ref.force) / scale;
  const auto p = ewald.Parameters();
  std::printf(
      "%s, requested %.0e: measured %.3e (estimate %.3e; alpha L %.2f, r_c/L %.3f, "
      "n_max %d); energy error %.2e\n",
      neutral ? "neutral mixture" : "equal charges", accuracy, measured, p.estimated_error,
      p.splitting * length, p.real_cutoff / length, p.k_cutoff,
      std::abs(e - e_ref) / std::abs(e_ref));
  EXPECT_LE(measured, accuracy);
  EXPECT_LE(p.estimated_error, accuracy);
  // Newton's third law holds to the accuracy of the sum.
  EXPECT_LT(f.colwise().sum().abs().maxCoeff() / n, accuracy * scale);
}

INSTANTIATE_TEST_SUITE_P(Accuracies, EwaldTuning,
                         ::testing::Values(TuningCase{false, 1e-3}, TuningCase{false, 1e-4},
                                           TuningCase{false, 1e-5}, TuningCase{true, 1e-3},
                                           TuningCase{true, 1e-4}, TuningCase{true, 1e-5}));

TEST(EwaldCoulomb, BitIdenticalForAnyThreadCount) {
  const ChargedSystem gas = testing::EqualChargeGas(500, 0.1, 3);
  const double length = gas.box.length;
  const Eigen::ArrayX3d& r = gas.position;
  const Eigen::ArrayXd& q = gas.charge;
  Eigen::ArrayX3d reference;
  const double e1 = EwaldCoulomb(PeriodicBox{length}, q, 1e-5, 1.0, 1).ComputeForces(r, reference);
  for (int threads : {2, 3}) {
    Eigen::ArrayX3d f;
    EXPECT_EQ(EwaldCoulomb(PeriodicBox{length}, q, 1e-5, 1.0, threads).ComputeForces(r, f), e1);
    EXPECT_TRUE((f == reference).all()) << threads;
  }
}

// The real-space pair sum by minimum image with libm's erfc (forces added to *force).
double DirectPairSum(const Eigen::ArrayX3d& r, const Eigen::ArrayXd& q, const PeriodicBox& box,
                     double alpha, double cutoff, Eigen::ArrayX3d* force) {
  double energy = 0.0;
  for (int i = 0; i < q.size(); ++i) {
    for (int j = i + 1; j < q.size(); ++j) {
      double d[3], r2 = 0.0;
      for (int k = 0; k < 3; ++k) {
        d[k] = box.MinimumImage(r(i, k) - r(j, k));
        r2 += d[k] * d[k];
      }
      if (r2 >= cutoff * cutoff) continue;
      const double rr = std::sqrt(r2), qq = q[i] * q[j];
      const double e = qq * std::erfc(alpha * rr) / rr;
      const double s =
          (e + qq * 2.0 * alpha / std::sqrt(std::numbers::pi) * std::exp(-alpha * alpha * r2)) / r2;
      energy += e;
      for (int k = 0; k < 3; ++k) {
        (*force)(i, k) += s * d[k];
        (*force)(j, k) -= s * d[k];
      }
    }
  }
  return energy;
}

// The whole Ewald sum written out plainly: pairs by minimum image with libm's erfc, every
// half-space k-vector with libm's cos and sin, self, background and tail terms.
double ScalarEwald(const Eigen::ArrayX3d& r, const Eigen::ArrayXd& q, double length,
                   const EwaldParameters& p, Eigen::ArrayX3d* force) {
  const int n = static_cast<int>(q.size());
  const PeriodicBox box{length};
  const double volume = box.Volume(), alpha = p.alpha, pi = std::numbers::pi;
  force->setZero(n, 3);
  double energy = DirectPairSum(r, q, box, alpha, p.cutoff, force);
  const int m = p.n_max;
  const double k1 = 2.0 * pi / length;
  for (int a = 0; a <= m; ++a) {
    for (int b = -m; b <= m; ++b) {
      for (int c = -m; c <= m; ++c) {
        if (a * a + b * b + c * c > m * m || (a == 0 && (b < 0 || (b == 0 && c <= 0)))) continue;
        const double kv[3] = {k1 * a, k1 * b, k1 * c};
        const double k2 = kv[0] * kv[0] + kv[1] * kv[1] + kv[2] * kv[2];
        const double f = 4.0 * pi / volume * std::exp(-k2 / (4.0 * alpha * alpha)) / k2;
        double re = 0.0, im = 0.0;
        for (int j = 0; j < n; ++j) {
          const double phase = kv[0] * r(j, 0) + kv[1] * r(j, 1) + kv[2] * r(j, 2);
          re += q[j] * std::cos(phase);
          im += q[j] * std::sin(phase);
        }
        energy += f * (re * re + im * im);
        for (int i = 0; i < n; ++i) {
          const double phase = kv[0] * r(i, 0) + kv[1] * r(i, 1) + kv[2] * r(i, 2);
          const double g = 2.0 * f * q[i] * (std::sin(phase) * re - std::cos(phase) * im);
          for (int k = 0; k < 3; ++k) (*force)(i, k) += g * kv[k];
        }
      }
    }
  }
  const double total = q.sum();
  return energy - alpha / std::sqrt(pi) * q.square().sum() -
         pi * total * total / (2.0 * volume * alpha * alpha) +
         RealSpaceTailEnergy(total, volume, alpha, p.cutoff);
}

// The vectorised reciprocal sum (xy factors per (n_x, n_y), +-n_z pairs, per-axis recurrences)
// and both real-space paths against the plain sum. Unequal charges (non-neutral), so that the
// structure factors are not symmetric. The recurrences and the polynomial erfc differ from libm
// by ~1e-15 and ~1e-13 relative per term: 1e-11 of the RMS force and 1e-12 of the energy.
TEST(EwaldCoulomb, MatchesPlainScalarSum) {
  const ChargedSystem gas = BenchmarkGas(400, 11);
  const double length = gas.box.length;
  const Eigen::ArrayX3d& r = gas.position;
  Eigen::ArrayXd q(400);
  for (int i = 0; i < 400; ++i) q[i] = i % 3 == 0 ? -1.0 : 0.6 + 0.001 * i;
  // r_c = L/2: all pairs; r_c = L/4: cells.
  for (const EwaldParameters p : {EwaldParameters{6.0 / length, 0.5 * length, 9},
                                  EwaldParameters{12.0 / length, 0.25 * length, 11}}) {
    Eigen::ArrayX3d expected, f;
    const double expected_energy = ScalarEwald(r, q, length, p, &expected);
    const double energy = EwaldCoulomb(PeriodicBox{length}, q, p, 2).ComputeForces(r, f);
    const double error = (f - expected).abs().maxCoeff() / Rms(expected);
    std::printf("r_c/L %.2f: max force error %.2g of the RMS force, energy %.2g\n",
                p.cutoff / length, error, std::abs(energy / expected_energy - 1.0));
    EXPECT_LT(error, 1e-11) << p.cutoff;
    EXPECT_NEAR(energy, expected_energy, 1e-12 * std::abs(expected_energy)) << p.cutoff;
  }
}

// The AVX-512 all-pairs kernel (each pair once, FMA, refined reciprocal square root) against the
// portable one (every pair from both ends) and itself on 1, 2, 3 and 8 threads, at the LAMMPS
// comparison's density with r_c = L/2.
TEST(EwaldRealSpace, AllPairsKernelsAgreeAndAreThreadCountIndependent) {
  if (!MinimumImageCoulomb::CpuHasAvx512()) GTEST_SKIP() << "no AVX-512 on this CPU";
  const ChargedSystem gas = BenchmarkGas(1000, 5);
  const double length = gas.box.length;
  const Eigen::ArrayX3d& r = gas.position;
  Eigen::ArrayXd q = Eigen::ArrayXd::Ones(1000);
  q.head(100) = -0.5;
  const PeriodicBox box{length};
  const double alpha = 6.5 / length, cutoff = 0.5 * length;
  using Kernel = EwaldRealSpace::AllPairsKernel;
  EwaldRealSpace portable(box, 1000, alpha, cutoff, 2, Kernel::kPortable);
  ASSERT_FALSE(portable.avx512_all_pairs());
  Eigen::ArrayX3d expected = Eigen::ArrayX3d::Zero(1000, 3);
  const double expected_energy = portable.AddForces(r, q, expected);
  Eigen::ArrayX3d first;
  double first_energy = 0.0;
  for (int threads : {1, 2, 3, 8}) {
    EwaldRealSpace fast(box, 1000, alpha, cutoff, threads, Kernel::kAvx512);
    ASSERT_TRUE(fast.avx512_all_pairs());
    Eigen::ArrayX3d f = Eigen::ArrayX3d::Zero(1000, 3);
    const double energy = fast.AddForces(r, q, f);
    if (threads == 1) {
      first = f;
      first_energy = energy;
      const double error = (f - expected).abs().maxCoeff() / Rms(expected);
      std::printf(
          "AVX-512 vs portable: max force difference %.2g of the RMS force, energy %.17g vs "
          "%.17g\n",
          error, energy, expected_energy);
      EXPECT_LT(error, 1e-12);
      EXPECT_NEAR(energy, expected_energy, 1e-12 * std::abs(expected_energy));
    }
    EXPECT_EQ(energy, first_energy) << threads;
    EXPECT_TRUE((f == first).all()) << threads;
  }
}

// The cell path's AVX-512 loops (compress and expand, four pair blocks at a time) and its AVX2
// loops (left packing by a permutation table, the pair function on 4-lane vectors) against its
// baseline x86-64 loops: the same pairs in the same order with the same arithmetic, so the same
// bits, for cells of r_c, r_c / 2 and r_c / 3 and for a cluster too dense for a cell's list (the
// direct path); and the all-pairs case (one cell) on the AVX2 and baseline loops.
TEST(EwaldRealSpace, CellKernelsGiveTheSameBitsOnEveryInstructionSet) {
  struct Case {
    int uniform, clustered;
    double length, cutoff;
    bool all_pairs;
  };
  for (const Case& c : {Case{8000, 0, 43.1, 4.9, false}, Case{6000, 0, 30.0, 6.0, false},
                        Case{5400, 0, 30.0, 9.0, false}, Case{1500, 5000, 40.0, 6.0, false},
                        Case{700, 0, 20.0, 10.0, true}}) {
    const int n = c.uniform + c.clustered;
    const Eigen::ArrayX3d r = testing::PositionsWithCluster(c.uniform, c.clustered, c.length, 11);
    Eigen::ArrayXd q(n);
    for (int i = 0; i < n; ++i) q[i] = i % 4 == 0 ? -1.0 : 0.7;
    const PeriodicBox box{c.length};
    using Kernel = EwaldRealSpace::AllPairsKernel;
    const double alpha = 3.0 / c.cutoff;
    EwaldRealSpace portable(box, n, alpha, c.cutoff, 2, Kernel::kPortable);
    Eigen::ArrayX3d f_portable = Eigen::ArrayX3d::Zero(n, 3);
    const double e_portable = portable.AddForces(r, q, f_portable);
    const bool all_pairs = portable.cells_per_side() == 1;
    ASSERT_EQ(all_pairs, c.all_pairs) << "L " << c.length << ", r_c " << c.cutoff;
    // The best loops (AVX-512 where the CPU has it; not for all pairs, which has its own
    // AVX-512 kernel), and the best below AVX-512 (AVX2).
    std::vector<Kernel> kernels{Kernel::kNoAvx512};
    if (!all_pairs) kernels.push_back(Kernel::kAuto);
    for (const Kernel kernel : kernels) {
      EwaldRealSpace real(box, n, alpha, c.cutoff, 2, kernel);
      Eigen::ArrayX3d f = Eigen::ArrayX3d::Zero(n, 3);
      const double e = real.AddForces(r, q, f);
      const char* name = kernel == Kernel::kAuto ? "best" : "no AVX-512";
      EXPECT_EQ(e, e_portable) << name << ", reach " << real.reach();
      EXPECT_TRUE(testing::SameBits(f, f_portable))
          << name << ", reach " << real.reach() << ": max difference "
          << (f - f_portable).abs().maxCoeff();
    }
  }
}

// N = 1000 at number density 0.1, absolute RMS force error 1e-5 (the LAMMPS setting): tuned
// parameters on 1, 2, 3 and 8 threads give the same bits.
TEST(EwaldCoulomb, BitIdenticalForAnyThreadCountAtTheBenchmarkDensity) {
  const ChargedSystem gas = BenchmarkGas(1000, 1);
  const double length = gas.box.length;
  const Eigen::ArrayX3d& r = gas.position;
  const Eigen::ArrayXd& q = gas.charge;
  Eigen::ArrayX3d reference;
  const double e1 = EwaldCoulomb(PeriodicBox{length}, q, 1e-5, 1.0, 1).ComputeForces(r, reference);
  for (int threads : {2, 3, 8}) {
    Eigen::ArrayX3d f;
    EXPECT_EQ(EwaldCoulomb(PeriodicBox{length}, q, 1e-5, 1.0, threads).ComputeForces(r, f), e1);
    EXPECT_TRUE((f == reference).all()) << threads;
  }
}

// The measured absolute RMS force error at the requested 1e-5 (LAMMPS's convention, units q^2 /
// length^2), N = 1000 at number density 0.1, against fixed converged parameters: alpha r_c = 6
// at r_c = L/2 (erfc(6) ~ 2e-17) and n_max with a reciprocal estimate below 1e-12.
TEST(EwaldCoulomb, MeasuredAbsoluteErrorAtTheBenchmarkDensity) {
  const ChargedSystem gas = BenchmarkGas(1000, 2);
  const double length = gas.box.length;
  const Eigen::ArrayX3d& r = gas.position;
  const Eigen::ArrayXd& q = gas.charge;
  EwaldParameters converged{12.0 / length, 0.5 * length, 1};
  while (EwaldReciprocalError(1000.0, 1000, length, converged.alpha, converged.n_max) > 1e-12) {
    ++converged.n_max;
  }
  Eigen::ArrayX3d f_ref, f;
  const double e_ref = EwaldCoulomb(PeriodicBox{length}, q, converged, 2).ComputeForces(r, f_ref);
  for (double requested : {1e-4, 1e-5}) {
    EwaldCoulomb ewald(PeriodicBox{length}, q, requested, 1.0, 2);
    const double e = ewald.ComputeForces(r, f);
    const double measured = Rms(f - f_ref);
    const auto p = ewald.Parameters();
    std::printf(
        "n = 0.1, N = 1000, requested %.0e: measured %.3e (estimate %.3e; alpha %.4f, r_c %.3f, "
        "n_max %d; reference n_max %d); energy error %.2e\n",
        requested, measured, p.estimated_error, p.splitting, p.real_cutoff, p.k_cutoff,
        converged.n_max, std::abs(e - e_ref) / std::abs(e_ref));
    EXPECT_LE(measured, 1.5 * requested);
    EXPECT_LE(p.estimated_error, requested * (1 + 1e-12));
  }
}

// Minimum image (seed eq. 3.8) against the Ewald sum of the One Component Plasma: the seed
// (sec. 3.2.2, after Brush, Sahlin & Teller) uses it only for Gamma < 10, where the two agree
// on the energy; in a Coulomb crystal (Gamma >> 10) the cube truncation gets the forces wrong.
// The polynomial erfc and exp of the real-space kernel against libm.
TEST(EwaldRealSpace, ErfcAndExpMatchLibm) {
  double worst_erfc = 0.0, worst_exp = 0.0;
  for (int i = 0; i <= 200000; ++i) {
    const double x = i * 1e-4;  // 0 .. 20
    worst_erfc = std::max(worst_erfc, std::abs(ewald_detail::Erfc(x) / std::erfc(x) - 1.0));
    const double y = -i * 708.0 / 200000;
    worst_exp = std::max(worst_exp, std::abs(ewald_detail::ExpNonPositive(y) / std::exp(y) - 1.0));
  }
  std::printf("max relative error: erfc %.2g, exp %.2g\n", worst_erfc, worst_exp);
  EXPECT_LT(worst_erfc, 2e-13);
  EXPECT_LT(worst_exp, 1e-15);
}

// The real-space sum on cells (per-cell lists, and the direct path for cells whose list would
// not fit: a dense cluster) and by all pairs, against the O(N^2) sum with libm's erfc.
TEST(EwaldRealSpace, MatchesDirectPairSum) {
  struct Case {
    const char* name;
    int uniform, clustered;
    double length, cutoff;
  };
  for (const Case& c :
       {Case{"cells", 3000, 0, 30.0, 4.0}, Case{"cells of r_c / 2", 6000, 0, 30.0, 6.0},
        Case{"cells of r_c / 3", 5400, 0, 30.0, 9.0}, Case{"cluster", 1500, 5000, 40.0, 6.0},
        Case{"all pairs", 400, 0, 12.0, 5.5}}) {
    const int n = c.uniform + c.clustered;
    const Eigen::ArrayX3d r = testing::PositionsWithCluster(c.uniform, c.clustered, c.length, 7);
    Eigen::ArrayXd q(n);
    for (int i = 0; i < n; ++i) q[i] = i % 3 == 0 ? -1.0 : 0.5;
    const PeriodicBox box{c.length};
    const double alpha = 3.0 / c.cutoff;
    Eigen::ArrayX3d expected = Eigen::ArrayX3d::Zero(n, 3);
    const double expected_energy = DirectPairSum(r, q, box, alpha, c.cutoff, &expected);
    EwaldRealSpace one(box, n, alpha, c.cutoff, 1), three(box, n, alpha, c.cutoff, 3);
    Eigen::ArrayX3d f1 = Eigen::ArrayX3d::Zero(n, 3), f3 = Eigen::ArrayX3d::Zero(n, 3);
    const double e1 = one.AddForces(r, q, f1), e3 = three.AddForces(r, q, f3);
    const double error = (f1 - expected).abs().maxCoeff() / Rms(expected);
    std::printf(
        "%s: %d cells per side, reach %d, max force error %.2g of the RMS force, energy %.2g\n",
        c.name, one.cells_per_side(), one.reach(), error, std::abs(e1 / expected_energy - 1.0));
    EXPECT_LT(error, 1e-11) << c.name;
    EXPECT_NEAR(e1, expected_energy, 1e-12 * std::abs(expected_energy)) << c.name;
    EXPECT_EQ(e1, e3) << c.name;
    EXPECT_TRUE((f1 == f3).all()) << c.name;
  }
}

TEST(EwaldVersusMinimumImage, AgreeOnTheEnergyOfAWeaklyCoupledGasNotOnACrystal) {
  // Weak coupling: an elastic charged gas relaxed at Gamma ~ 1 (20 plasma periods).
  SimulationConfig c;
  c.particles = 500;
  c.packing_fraction = 0.05;
  c.charge = 1.0;
  c.seed = 3;
  const double length = BoxLength(c), density = c.particles / std::pow(length, 3);
  const double a = std::cbrt(3 / (4 * std::numbers::pi * density));
  c.temperature = 1.0 / a;  // Gamma = q^2 / (a T) = 1
  Simulation sim(c);
  const double plasma_frequency = std::sqrt(4 * std::numbers::pi * density);
  while (sim.time() < 20 / plasma_frequency) sim.Step();
  const double gamma = 1.0 / (a * sim.temperature());
  const auto ewald = testing::ConvergedEwald(
      {PeriodicBox{length}, sim.state().position, Eigen::ArrayXd::Ones(c.particles)});
  const double e_ewald = ewald.energy;
  const Eigen::ArrayX3d& f_ewald = ewald.force;
  MinimumImageCoulomb mi(PeriodicBox{length}, 1.0, c.particles, 2);
  Eigen::ArrayX3d f_mi;
  const double e_mi = mi.ComputeForces(sim.state().position, f_mi);
  const double gas_energy_difference = std::abs(e_mi - e_ewald) / std::abs(e_ewald);
  const double gas_force_difference = Rms(f_mi - f_ewald) / Rms(f_ewald);

  // Strong coupling: BCC (the OCP ground state), 8^3 cells = 1024 ions, displaced by 2 % of
  // the lattice constant as at a Gamma of several hundred.
  const double a0 = 2.0;
  ChargedSystem crystal = testing::BccLattice(8, a0);
  Random rng(7, RandomPurpose::kPlacement);
  for (Eigen::Index k = 0; k < crystal.size(); ++k)
    for (int d = 0; d < 3; ++d)
      crystal.position(k, d) = crystal.box.Wrap(crystal.position(k, d) + 0.02 * a0 * rng.Normal());
  const auto fc_ewald = testing::ConvergedEwald(crystal).force;
  MinimumImageCoulomb mic(crystal.box, 1.0, crystal.size(), 2);
  Eigen::ArrayX3d fc_mi;
  mic.ComputeForces(crystal.position, fc_mi);
  const double crystal_force_difference = Rms(fc_mi - fc_ewald) / Rms(fc_ewald);

  std::printf(
      "minimum image vs Ewald: gas at Gamma = %.2f: energy %.4f, forces %.3f; "
      "BCC crystal: forces %.3f\n",
      gamma, gas_energy_difference, gas_force_difference, crystal_force_difference);
  RecordProperty("gas_energy_difference", std::to_string(gas_energy_difference));
  RecordProperty("gas_force_difference", std::to_string(gas_force_difference));
  RecordProperty("crystal_force_difference", std::to_string(crystal_force_difference));
  // docs/physics.md, Coulomb: the energies agree to about 0.5 % at Gamma <= 10. The forces of
  // single particles differ by the field of the far images (about 15 % RMS here), which averages
  // out in the dynamics the seed studies.
  EXPECT_LT(gas_energy_difference, 0.01);
  EXPECT_LT(gas_force_difference, 0.3);
  // In the crystal the restoring forces are small and the truncation error is of order one.
  EXPECT_GT(crystal_force_difference, 1.0);
}

class LongRangeSimulation : public ::testing::TestWithParam<CoulombMethod> {};

TEST_P(LongRangeSimulation, ElasticChargedRunConservesEnergy) {
  // Smooth forces (truncations below 1e-7 of F_rms), elastic collisions: the energy error of
  // velocity Verlet, O(dt^2).
  auto energy_error = [](double dt) {
    SimulationConfig c = testing::ElasticChargedGasConfig();
    c.time_step = dt;
    c.stop.time = 2.0;
    c.coulomb_method = GetParam();
    c.coulomb_accuracy = 1e-7;
    Simulation sim(c);
    const auto first = sim.Sample();
    double worst = 0;
    while (!sim.StopReached()) {
      sim.Step();
      worst = std::max(worst, std::abs(sim.Sample().total_energy - first.total_energy));
    }
    return worst / first.kinetic_energy;
  };
  const double coarse = energy_error(0.004), fine = energy_error(0.002);
  std::printf("%s NVE: max |E - E0| / KE = %.3e (dt 0.004), %.3e (dt 0.002), ratio %.2f\n",
              GetParam() == CoulombMethod::kEwald ? "Ewald" : "PPPM", coarse, fine, coarse / fine);
  EXPECT_LT(coarse, 1e-4);
  // Second order: 4 for smooth forces; the elastic reflections add O(dt^2) jumps too.
  EXPECT_GT(coarse / fine, 2.5);
}

TEST_P(LongRangeSimulation, BitIdenticalWhateverTheThreadCount) {
  SimulationConfig c;
  c.particles = 400;
  c.packing_fraction = 0.1;
  c.charge = 0.8;
  c.restitution = 0.9;
  c.seed = 5;
  c.stop.steps = 100;
  c.coulomb_method = GetParam();
  std::vector<Eigen::ArrayX3d> finals;
  for (int threads : {1, 2}) {
    c.threads = threads;
    Simulation sim(c);
    while (!sim.StopReached()) sim.Step();
    finals.push_back(sim.state().position);
  }
  EXPECT_TRUE((finals[0] == finals[1]).all());
}

INSTANTIATE_TEST_SUITE_P(Solvers, LongRangeSimulation,
                         ::testing::Values(CoulombMethod::kEwald, CoulombMethod::kPppm));

}  // namespace
}  // namespace granq
