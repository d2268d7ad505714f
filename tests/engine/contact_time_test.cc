// collisionDetection: CONTACT_TIME (src/granq/collision/contact_time_drift.h; docs/physics.md,
// Collision detection): no pair ever overlaps, a neutral elastic gas conserves its energy
// exactly and collides at Enskog's rate, a charged dilute gas collides at the rate the seed's
// overlap rule gives and keeps its energy as well with at least 10x fewer steps, pair forces
// jumping at the minimum-image faces keep the energy, and checkpoints resume bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "granq/simulation.h"

namespace granq {
namespace {

SimulationConfig Gas(int n, double nu, double charge, double temperature, uint64_t seed,
                     CollisionDetection detection) {
  SimulationConfig c;
  c.particles = n;
  c.packing_fraction = nu;
  c.charge = charge;
  c.temperature = temperature;
  c.seed = seed;
  c.collision_detection = detection;
  return c;
}

double Density(const SimulationConfig& c) { return c.particles / std::pow(BoxLength(c), 3); }

void Advance(Simulation& sim, double duration) {
  const double end = sim.time() + duration;
  while (sim.time() < end) sim.Step();
}

double KineticEnergy(const Simulation& sim) {
  return 0.5 * sim.config().mass * sim.state().velocity.square().sum();
}

// Smallest centre distance over all pairs (minimum image), in units of d.
double ClosestPair(const Simulation& sim) {
  const auto& r = sim.state().position;
  double closest = 1e300;
  for (Eigen::Index i = 0; i < r.rows(); ++i)
    for (Eigen::Index j = i + 1; j < r.rows(); ++j) {
      double r2 = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double d = sim.box().MinimumImage(r(i, k) - r(j, k));
        r2 += d * d;
      }
      closest = std::min(closest, std::sqrt(r2));
    }
  return closest / sim.config().diameter;
}

TEST(ContactTime, NeutralElasticGasNeverOverlapsAndKeepsItsEnergy) {
  // nu = 0.2: several collisions per sphere and step at the contact-time step.
  Simulation sim(Gas(500, 0.2, 0.0, 1.0, 5, CollisionDetection::kContactTime));
  const double energy = KineticEnergy(sim);
  const Eigen::Array<double, 1, 3> momentum = sim.state().velocity.colwise().sum();
  double closest = 1e300;
  for (int step = 0; step < 400; ++step) {
    sim.Step();
    if (step % 20 == 0) closest = std::min(closest, ClosestPair(sim));
  }
  EXPECT_GT(sim.collisions(), 5000);
  // Contacts are collided at their times: overlaps are rounding, never the 1e-2 of OVERLAP.
  EXPECT_GT(closest, 1.0 - 1e-12);
  EXPECT_LT(sim.largest_overlap(), 1e-12);
  EXPECT_EQ(sim.late_contacts(), 0);
  // Free flight and elastic collisions: the energy changes by rounding only.
  EXPECT_NEAR(KineticEnergy(sim) / energy, 1.0, 1e-11);
  const Eigen::Array<double, 1, 3> drift = sim.state().velocity.colwise().sum() - momentum;
  EXPECT_LT(drift.abs().maxCoeff(), 1e-10);
}

class ContactTimeEnskog : public ::testing::TestWithParam<double> {};

TEST_P(ContactTimeEnskog, NeutralElasticGasCollidesAtTheEnskogFrequency) {
  const double nu = GetParam();
  Simulation sim(Gas(1000, nu, 0.0, 1.0, 21, CollisionDetection::kContactTime));
  const double omega_e = kinetics::EnskogFrequency(1.0, Density(sim.config()), nu, 1.0, 1.0);
  // Relax from the random start for 10 collisions per sphere, then count 60000 collisions:
  // Poisson error 0.4 %, well inside the 3 % the OVERLAP check allows (kinetics_test.cc).
  Advance(sim, 2.0 * 10 * 1000 / (1000 * omega_e));
  const int64_t c0 = sim.collisions();
  const double t0 = sim.time();
  Advance(sim, 2.0 * 60000 / (1000 * omega_e));
  const double omega = 2.0 * (sim.collisions() - c0) / (1000 * (sim.time() - t0));
  std::printf("nu = %.2f: omega / omega_Enskog = %.4f in %lld steps\n", nu, omega / omega_e,
              static_cast<long long>(sim.step()));
  EXPECT_NEAR(omega / omega_e, 1.0, 0.03);
  EXPECT_NEAR(sim.temperature(), 1.0, 1e-10);
}

INSTANTIATE_TEST_SUITE_P(PackingFractions, ContactTimeEnskog, ::testing::Values(0.01, 0.1));

// The dilute charged gas where the overlap rule, not the forces, sets the step: nu = 0.01,
// T0 = 1.3 and Gamma = 1 at T0 (q^2 = a T0, a the Wigner-Seitz radius), elastic, N = 250.
SimulationConfig DiluteChargedGas(uint64_t seed, CollisionDetection detection) {
  const double nu = 0.01, t0 = 1.3;
  auto c = Gas(250, nu, 0.0, t0, seed, detection);
  const double a = kinetics::WignerSeitzRadius(Density(c));
  c.charge = std::sqrt(a * t0);
  return c;
}

TEST(ContactTime, DiluteChargedGasCollidesAsWithOverlapsInTenfoldFewerSteps) {
  // Each run collides about 4000 times in t = 600: the difference of the two rates has a
  // Poisson error of sqrt(2 / 4000) = 2.2 %; two seeds per mode bring it to 1.6 %, and the
  // check allows 4 sigma = 6.4 %.
  constexpr double kDuration = 600.0;
  int64_t collisions[2] = {0, 0}, steps[2] = {0, 0};
  double energy_drift[2] = {0.0, 0.0};
  const CollisionDetection modes[2] = {CollisionDetection::kOverlap,
                                       CollisionDetection::kContactTime};
  for (int m = 0; m < 2; ++m) {
    for (uint64_t seed : {1u, 2u}) {
      auto c = DiluteChargedGas(seed, modes[m]);
      c.stop.time = kDuration;
      Simulation sim(c);
      const double e0 = KineticEnergy(sim) + sim.potential_energy();
      while (!sim.StopReached()) sim.Step();
      collisions[m] += sim.collisions();
      steps[m] += sim.step();
      const double e1 = KineticEnergy(sim) + sim.potential_energy();
      energy_drift[m] = std::max(energy_drift[m], std::abs(e1 - e0) / KineticEnergy(sim));
      if (modes[m] == CollisionDetection::kContactTime) {
        EXPECT_EQ(sim.late_contacts(), 0);
      }
    }
  }
  const double ratio = static_cast<double>(collisions[1]) / static_cast<double>(collisions[0]);
  std::printf(
      "collisions OVERLAP %lld, CONTACT_TIME %lld (ratio %.4f); steps %lld vs %lld (%.1fx); "
      "|dE| / E_kin %.2e vs %.2e\n",
      static_cast<long long>(collisions[0]), static_cast<long long>(collisions[1]), ratio,
      static_cast<long long>(steps[0]), static_cast<long long>(steps[1]),
      static_cast<double>(steps[0]) / static_cast<double>(steps[1]), energy_drift[0],
      energy_drift[1]);
  RecordProperty("collision_ratio", std::to_string(ratio));
  EXPECT_NEAR(ratio, 1.0, 0.064);
  EXPECT_GT(steps[0], 10 * steps[1]);
  // Elastic: the energy is kept at least as well as with OVERLAP, in 15x fewer steps (measured
  // |dE| / E_kin 1.5e-5 against 2.9e-5, docs/physics.md, Collision detection). Both errors are
  // random walks of about the same rate. The bound fails if a split regresses: without the
  // relative force interpolated to the contact, or without the split at the image faces, the
  // error after t = 300 was 5e-4 and 8e-4 (measured at kContactTimeReach = 0.25).
  EXPECT_LE(energy_drift[1], energy_drift[0]);
}

TEST(ContactTime, ChargedGasKeepsItsEnergyAcrossTheMinimumImageFaces) {
  // Gamma = 6.6, q^2 / d = 15 T: few contacts (about 60), and the pair forces jump at the faces
  // of the minimum image several times per step. Split at the jumps, |dE| / E_kin after t = 100
  // is 2.9e-4 (measured); plain velocity Verlet over the jumps gives 5.2e-3.
  auto c = Gas(64, 0.01, std::sqrt(20.0), 1.3, 11, CollisionDetection::kContactTime);
  c.stop.time = 100.0;
  Simulation sim(c);
  const double e0 = KineticEnergy(sim) + sim.potential_energy();
  while (!sim.StopReached()) sim.Step();
  const double drift =
      std::abs(KineticEnergy(sim) + sim.potential_energy() - e0) / KineticEnergy(sim);
  std::printf("|dE| / E_kin %.2e in %lld steps, %lld collisions\n", drift,
              static_cast<long long>(sim.step()), static_cast<long long>(sim.collisions()));
  EXPECT_LT(drift, 1e-3);
}

TEST(ContactTime, CheckpointResumesBitForBit) {
  auto c = DiluteChargedGas(7, CollisionDetection::kContactTime);
  c.packing_fraction = 0.1;  // many collisions per step
  Simulation original(c);
  for (int step = 0; step < 100; ++step) original.Step();
  Simulation resumed(c, original.SaveCheckpoint());
  for (int step = 0; step < 200; ++step) {
    original.Step();
    resumed.Step();
  }
  EXPECT_GT(original.collisions(), 100);
  EXPECT_EQ(original.collisions(), resumed.collisions());
  EXPECT_TRUE((original.state().position == resumed.state().position).all());
  EXPECT_TRUE((original.state().velocity == resumed.state().velocity).all());
}

TEST(ContactTime, StepIsBoundedByTheForcesNotByOverlaps) {
  // The same state, both rules: OVERLAP keeps 2 v_max dt + a_max dt^2 <= maxOverlap d, the
  // contact-time step the same with kContactTimeReach d, and both omega_p dt <= 0.05.
  const auto overlap = Simulation(DiluteChargedGas(3, CollisionDetection::kOverlap));
  const auto contact = Simulation(DiluteChargedGas(3, CollisionDetection::kContactTime));
  const double omega_p = std::sqrt(4.0 * std::numbers::pi * Density(overlap.config()) *
                                   std::pow(overlap.config().charge, 2) / overlap.config().mass);
  EXPECT_LT(overlap.NextTimeStep(), 0.002);
  EXPECT_GT(contact.NextTimeStep(), 10 * overlap.NextTimeStep());
  EXPECT_LE(contact.NextTimeStep() * omega_p, 0.05 * (1 + 1e-12));
}

}  // namespace
}  // namespace granq
