// PPPM against independent numbers: an Ewald sum converged to ~1e-12, the NaCl Madelung constant
// on a mesh commensurate with the lattice, thread independence, the tuning and the convergence of
// every assignment order. The invariants (F = -grad E, momentum, alpha independence, the NaCl and
// bcc lattice energies at the accuracies asked): coulomb_invariants_test.cc, for every method.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "granq/coulomb/pppm_coulomb.h"
#include "granq/coulomb/pppm_kernels.h"
#include "granq/coulomb/pppm_tuning.h"
#include "granq/error.h"
#include "test_systems.h"

namespace granq {
namespace {

using testing::ChargedSystem;
using testing::ConvergedEwald;
using testing::EwaldReference;
using testing::RelativeRmsError;

TEST(PppmDetail, AliasSumMatchesDirectSum) {
  for (int p = 1; p <= kPppmMaxOrder; ++p) {
    for (double x : {0.0, 0.1, 0.7, 1.2, std::numbers::pi / 2}) {
      // Direct sum to |m| = 20000 plus the tail sin^2p(x) sum_{|m| > K} (pi m)^-2p (integral
      // estimate), which matters only for p = 1.
      const int terms = 20000;
      double direct = 0;
      for (int m = -terms; m <= terms; ++m) {
        const double y = x + std::numbers::pi * m;
        direct += y == 0 ? 1.0 : std::pow(std::sin(y) / y, 2 * p);
      }
      direct +=
          2 * std::pow(std::sin(x), 2 * p) /
          ((2 * p - 1) * std::pow(std::numbers::pi, 2 * p) * std::pow(terms + 0.5, 2 * p - 1));
      EXPECT_NEAR(pppm_detail::AliasSum(p, x), direct, 1e-12) << "p " << p << " x " << x;
    }
  }
}

TEST(PppmDetail, AssignmentWeightsArePartitionOfUnityWithExactMoments) {
  // Cardinal B-splines reproduce constants and, being symmetric, the first moment: sum_k w_k = 1
  // and sum_k w_k (first + k) = u.
  for (int p = 1; p <= kPppmMaxOrder; ++p) {
    for (double u : {0.0, 0.25, 0.5, 3.999, 7.3}) {
      double w[kPppmMaxOrder];
      const int first = pppm_detail::AssignmentWeights(p, u, w);
      double sum = 0, moment = 0;
      for (int k = 0; k < p; ++k) {
        EXPECT_GE(w[k], 0.0);
        sum += w[k];
        moment += w[k] * (first + k);
      }
      EXPECT_NEAR(sum, 1.0, 1e-14);
      if (p > 1) {
        EXPECT_NEAR(moment, u, 1e-13) << p << " " << u;
      }
    }
  }
}

TEST(PppmDetail, ErrorFunctionalIsIntensive) {
  // Q depends on h, alpha and p only (a Riemann sum of a Brillouin-zone integral), which is what
  // lets the tuner evaluate it on a 40^3 proxy mesh of the same spacing.
  for (int order : {3, 5, 7}) {
    for (int mesh : {64, 96, 126}) {
      const double length = 0.9 * mesh, alpha = 0.7;
      const double exact = pppm_detail::ErrorFunctionalOf(length, mesh, order, alpha);
      const double proxy = pppm_detail::ErrorFunctionalOf(length * 40 / mesh, 40, order, alpha);
      EXPECT_NEAR(proxy / exact, 1.0, 0.02) << order << " " << mesh;
    }
  }
}

TEST(Pppm, FftFriendlyMeshSizes) {
  EXPECT_EQ(FftFriendlyMesh(1), 2);
  EXPECT_EQ(FftFriendlyMesh(11), 12);
  EXPECT_EQ(FftFriendlyMesh(22), 24);
  EXPECT_EQ(FftFriendlyMesh(43), 48);
  EXPECT_EQ(FftFriendlyMesh(97), 98);
  EXPECT_EQ(FftFriendlyMesh(127), 128);
  EXPECT_EQ(FftFriendlyMesh(41), 48);    // not 42 = 2 * 3 * 7
  EXPECT_EQ(FftFriendlyMesh(201), 216);  // not 210 = 2 * 3 * 5 * 7
}

// Configurations and their Ewald references are built once for the whole file: 500 + 500 unit
// charges of both signs in a cube of side 12, no pair closer than 0.8; the one-component plasma of
// the engine, 1000 equal unit charges on hard spheres d = 1 at packing fraction 0.1 (non-neutral,
// the background term applies).
const ChargedSystem& Mixture() {
  static const ChargedSystem s = testing::NeutralMixture(1000, 12.0, 0.8, 2024);
  return s;
}
const ChargedSystem& Gas() {
  static const ChargedSystem s = testing::EqualChargeGas(1000, 0.1, 3);
  return s;
}
const EwaldReference& MixtureReference() {
  static const EwaldReference r = ConvergedEwald(Mixture());
  return r;
}
const EwaldReference& GasReference() {
  static const EwaldReference r = ConvergedEwald(Gas());
  return r;
}

// Fixed tight parameters (real space exp(-27), alpha h = 0.16 at order 7) on a mesh whose nodes
// are the lattice sites: every ion sits at a centre of symmetry of the lattice and of the mesh,
// so the forces vanish to round-off. (Tuned, off the mesh nodes, and for bcc:
// coulomb_invariants_test.cc.)
TEST(Pppm, NaClMadelungConstantOnACommensurateMesh) {
  const ChargedSystem s = testing::RockSalt(4);
  const double n = static_cast<double>(s.charge.size());
  const double madelung = testing::kMadelungNaCl;
  Eigen::ArrayX3d force;
  PppmCoulomb tight(s.box, s.charge,
                    PppmParameters{.alpha = 1.3, .cutoff = 4.0, .mesh = 64, .order = 7}, 2);
  const double m_tight = -2.0 * tight.ComputeForces(s.position, force) / n;
  std::printf("NaCl tight: M = %.10f (error %.2g), max |F| %.2g\n", m_tight, m_tight - madelung,
              force.abs().maxCoeff());
  EXPECT_NEAR(m_tight, madelung, 1e-8);
  EXPECT_LT(force.abs().maxCoeff(), 1e-8);  // every ion sits at a centre of symmetry
}

// The requested relative RMS force accuracy is met, and not by an absurd margin: the measured
// error is within [requested / 30, requested] (printed ratios are measured / requested).
void CheckAccuracy(const char* name, const ChargedSystem& system, const EwaldReference& ref) {
  for (double accuracy : {1e-3, 1e-4, 1e-5}) {
    PppmCoulomb pppm(system.box, system.charge, accuracy * ref.rms, ref.rms, 2);
    Eigen::ArrayX3d force;
    const double energy = pppm.ComputeForces(system.position, force);
    const double error = RelativeRmsError(force, ref.force);
    const auto p = pppm.Parameters();
    std::printf(
        "%s: requested %g measured %.3g (ratio %.2f), estimated %.3g; alpha %.4f rc %.3f M %d p "
        "%d; "
        "energy error %.2g relative\n",
        name, accuracy, error, error / accuracy, p.estimated_error, p.splitting, p.real_cutoff,
        p.mesh, p.assignment_order, std::abs(energy - ref.energy) / std::abs(ref.energy));
    EXPECT_LE(error, accuracy);
    EXPECT_GE(error, accuracy / 30);
    EXPECT_LE(p.estimated_error, accuracy);
    // Energy accuracy follows the force accuracy (per particle, in units of F_rms * spacing).
    EXPECT_LT(std::abs(energy - ref.energy), accuracy * ref.rms * std::sqrt(1.0 * force.rows()) *
                                                 std::cbrt(system.box.Volume() / force.rows()));
  }
}

TEST(Pppm, NeutralMixtureMatchesConvergedEwald) {
  CheckAccuracy("neutral mixture", Mixture(), MixtureReference());
}

TEST(Pppm, EqualChargeGasMatchesConvergedEwald) {
  CheckAccuracy("equal-charge gas", Gas(), GasReference());
}

// The regime the PPPM benchmarks and the LAMMPS comparison use: number density 0.1 (packing
// fraction 0.1 pi / 6), N = 8000, absolute force errors 1e-4 and 1e-5 (LAMMPS's convention, in
// units of the force between unit charges at distance 1).
TEST(Pppm, EqualChargeGasAtNumberDensity01MeetsAbsoluteAccuracy) {
  // N = 1000 too: there the AVX2 cost model tunes differently from the AVX-512 one (order and
  // cutoff), so each model's own choice is checked against the accuracy.
  for (const int particles : {1000, 8000}) {
    const ChargedSystem s = testing::BenchmarkGas(particles, 1);
    const EwaldReference ref = ConvergedEwald(s);
    const double n = static_cast<double>(s.size());
    // Tuned for this CPU's kernels, and for those of a CPU without AVX-512 (another cost model).
    for (const Kernels kernels : {Kernels::kAuto, Kernels::kPortable}) {
      for (double accuracy : {1e-4, 1e-5}) {
        PppmCoulomb pppm(s.box, s.charge, accuracy, 1.0, 2, kernels);
        Eigen::ArrayX3d force;
        pppm.ComputeForces(s.position, force);
        const double error = std::sqrt((force - ref.force).square().sum() / n);
        const auto p = pppm.Parameters();
        std::printf(
            "n = 0.1, N = %d, %s kernels: requested %g measured %.3g (ratio %.2f); M %d p %d rc "
            "%.3f\n",
            particles, kernels == Kernels::kAuto ? "auto" : "portable", accuracy, error,
            error / accuracy, p.mesh, p.assignment_order, p.real_cutoff);
        EXPECT_LE(error, accuracy);
        EXPECT_GE(error, accuracy / 30);
      }
    }
  }
}

// The tuner's cost model follows the instruction set of the kernels: without AVX-512 the real
// space costs relatively more than the mesh (pppm_tuning.cc), so at N = 64000 (number density
// 0.1, 1e-4) it takes a shorter cutoff and a finer mesh, never the reverse.
TEST(Pppm, TunerCostModelFollowsTheInstructionSet) {
  const double length = std::cbrt(64000 / 0.1);
  const PppmParameters avx512 = TunePppm(64000.0, 64000, length, 1e-4, IsaLevel::kV4);
  const PppmParameters avx2 = TunePppm(64000.0, 64000, length, 1e-4, IsaLevel::kV3);
  std::printf("N = 64000, 1e-4: AVX-512 model rc %.3f M %d p %d, AVX2 model rc %.3f M %d p %d\n",
              avx512.cutoff, avx512.mesh, avx512.order, avx2.cutoff, avx2.mesh, avx2.order);
  EXPECT_LT(avx2.cutoff, avx512.cutoff);
  EXPECT_GE(avx2.mesh, avx512.mesh);
}

TEST(Pppm, BitIdenticalForAnyThreadCount) {
  for (const ChargedSystem* s : {&Mixture(), &Gas()}) {
    PppmCoulomb one(s->box, s->charge, 1e-4 * 0.5, 0.5, 1);
    Eigen::ArrayX3d reference;
    const double e1 = one.ComputeForces(s->position, reference);
    for (int threads : {2, 3}) {
      PppmCoulomb many(s->box, s->charge, 1e-4 * 0.5, 0.5, threads);
      EXPECT_EQ(many.pppm_parameters().mesh, one.pppm_parameters().mesh);
      EXPECT_EQ(many.pppm_parameters().alpha, one.pppm_parameters().alpha);
      Eigen::ArrayX3d force;
      const double e = many.ComputeForces(s->position, force);
      EXPECT_EQ(e, e1) << threads;
      EXPECT_TRUE((force == reference).all()) << threads;
      // And again with the same instance: no state leaks between evaluations.
      const double again = many.ComputeForces(s->position, force);
      EXPECT_EQ(again, e1);
      EXPECT_TRUE((force == reference).all()) << threads;
    }
  }
  // An odd mesh: FFT batches of one row at alternating alignment (FFTW_UNALIGNED plans).
  const ChargedSystem& s = Gas();
  const PppmParameters odd{.alpha = 0.8, .cutoff = 4.0, .mesh = 45, .order = 6};
  Eigen::ArrayX3d reference, force;
  const double e1 = PppmCoulomb(s.box, s.charge, odd, 1).ComputeForces(s.position, reference);
  const double e3 = PppmCoulomb(s.box, s.charge, odd, 3).ComputeForces(s.position, force);
  EXPECT_EQ(e3, e1);
  EXPECT_TRUE((force == reference).all());
}

TEST(Pppm, EveryAssignmentOrderConverges) {
  // Fixed alpha and mesh, the real-space part converged (exp(-30)): the error is the mesh error
  // alone, which must fall with the order and match the Deserno-Holm estimate.
  const ChargedSystem& s = Gas();
  const EwaldReference& ref = GasReference();
  const double rc = 0.5 * s.box.length, alpha = std::sqrt(30.0) / rc;
  double previous = 1.0;
  for (int order = 1; order <= kPppmMaxOrder; ++order) {
    for (int mesh : {32, 33}) {  // an odd mesh has no Nyquist plane: exercises the other branch
      PppmCoulomb pppm(s.box, s.charge,
                       PppmParameters{.alpha = alpha, .cutoff = rc, .mesh = mesh, .order = order},
                       2);
      Eigen::ArrayX3d force;
      pppm.ComputeForces(s.position, force);
      const double error = RelativeRmsError(force, ref.force);
      const double estimate = pppm.estimated_absolute_error() / ref.rms;
      std::printf("order %d mesh %d: error %.3g, Deserno-Holm estimate %.3g (ratio %.2f)\n", order,
                  mesh, error, estimate, error / estimate);
      EXPECT_GT(error / estimate, 0.5) << order;
      EXPECT_LT(error / estimate, 1.5) << order;
      if (mesh == 32) {
        EXPECT_LT(error, 0.7 * previous) << order;
        previous = error;
      }
    }
  }
  EXPECT_LT(previous, 1e-4);
}

TEST(Pppm, ReportsItsParameters) {
  const ChargedSystem& s = Gas();
  PppmCoulomb pppm(s.box, s.charge, 1e-4, 1.0, 1);
  const CoulombParameters p = pppm.Parameters();
  EXPECT_EQ(p.method, "pppm");
  EXPECT_EQ(p.splitting, pppm.pppm_parameters().alpha);
  EXPECT_EQ(p.real_cutoff, pppm.pppm_parameters().cutoff);
  EXPECT_EQ(p.mesh, pppm.pppm_parameters().mesh);
  EXPECT_EQ(p.assignment_order, pppm.pppm_parameters().order);
  EXPECT_EQ(p.mesh, FftFriendlyMesh(p.mesh));
  EXPECT_GT(p.estimated_error, 0.0);
  EXPECT_LE(p.estimated_error, 1e-4);
  EXPECT_LE(p.real_cutoff, 0.5 * s.box.length);
  EXPECT_THROW(PppmCoulomb(s.box, s.charge,
                           PppmParameters{.alpha = 1, .cutoff = 1, .mesh = 4, .order = 5}, 1),
               ConfigError);
}

}  // namespace
}  // namespace granq
