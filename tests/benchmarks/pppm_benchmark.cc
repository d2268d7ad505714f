// PPPM force evaluation on the equal-charge gas (hard spheres d = 1, q = 1), 1 or 2 threads:
//  - BM_PppmForces: packing fraction 0.1, relative accuracy 1e-4 of the measured RMS force,
//    N = 1000 .. 216000 (the original series);
//  - BM_PppmDensity: number density 0.1 (packing fraction 0.1 pi / 6), the setting of the LAMMPS
//    comparison, with LAMMPS's convention for the accuracy: an absolute RMS force error in units
//    of the force between two unit charges at distance 1 (10^-4 and 10^-5; granq's relative
//    coulomb.accuracy refers to sqrt(4 pi n q^2 T0) = 1.12 here, nearly the same scale);
//  - BM_PppmStep: a whole hybrid step (Verlet + collisions) of a Simulation at number density
//    0.1, T0 = 1, with coulomb.accuracy 10^-4 / 10^-5 relative.
// The tuned parameters are reported as counters (M mesh, p order, rc cutoff, alpha, est
// estimated relative error).
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <utility>

#include "granq/coulomb/pppm_coulomb.h"
#include "granq/initial_state.h"
#include "granq/simulation.h"

namespace granq {
namespace {

struct Gas {
  PeriodicBox box;
  Eigen::ArrayX3d position;
  Eigen::ArrayXd charge;
  double force_rms = 0.0;
};

constexpr double kDensityPackingFraction = 0.1 * std::numbers::pi / 6.0;  // n = 0.1, d = 1

// One configuration per (N, packing fraction), shared by the thread variants. The RMS force the
// relative accuracy refers to is measured with a coarse PPPM (1e-2 of the scale q^2 / a^2, a the
// mean spacing), which is far more accurate than needed for a scale.
const Gas& GasOf(int n, double packing_fraction, bool measure_rms) {
  static std::map<std::pair<int, double>, std::unique_ptr<Gas>> cache;
  auto& slot = cache[{n, packing_fraction}];
  if (!slot) {
    SimulationConfig c;
    c.particles = n;
    c.packing_fraction = packing_fraction;
    c.diameter = 1.0;
    c.seed = 1;
    slot = std::make_unique<Gas>();
    slot->box = PeriodicBox{BoxLength(c)};
    slot->position = PlaceSpheres(c, slot->box);
    slot->charge = Eigen::ArrayXd::Ones(n);
  }
  if (measure_rms && slot->force_rms == 0.0) {
    const double spacing = std::cbrt(slot->box.Volume() / n);
    const double scale = 1.0 / (spacing * spacing);
    PppmCoulomb coarse(slot->box, slot->charge, 1e-2 * scale, scale, 2);
    Eigen::ArrayX3d force;
    coarse.ComputeForces(slot->position, force);
    slot->force_rms = std::sqrt(force.square().sum() / n);
  }
  return *slot;
}

void ReportParameters(benchmark::State& state, const CoulombParameters& p) {
  state.counters["M"] = p.mesh;
  state.counters["p"] = p.assignment_order;
  state.counters["rc"] = p.real_cutoff;
  state.counters["alpha"] = p.splitting;
  state.counters["est"] = p.estimated_error;
}

void BM_PppmForces(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const Gas& gas = GasOf(n, 0.1, true);
  PppmCoulomb pppm(gas.box, gas.charge, 1e-4 * gas.force_rms, gas.force_rms, threads);
  Eigen::ArrayX3d force(n, 3);
  for (auto _ : state) benchmark::DoNotOptimize(pppm.ComputeForces(gas.position, force));
  ReportParameters(state, pppm.Parameters());
}
BENCHMARK(BM_PppmForces)
    ->ArgsProduct({{1000, 8000, 64000, 216000}, {1, 2}})
    ->ArgNames({"N", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Third argument: -log10 of the absolute RMS force error.
void BM_PppmDensity(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const double error = std::pow(10.0, -static_cast<double>(state.range(2)));
  const Gas& gas = GasOf(n, kDensityPackingFraction, false);
  const double scale = std::sqrt(4.0 * std::numbers::pi * n / gas.box.Volume());  // OCP, T0 = 1
  PppmCoulomb pppm(gas.box, gas.charge, error, scale, threads);
  Eigen::ArrayX3d force(n, 3);
  for (auto _ : state) benchmark::DoNotOptimize(pppm.ComputeForces(gas.position, force));
  ReportParameters(state, pppm.Parameters());
}
BENCHMARK(BM_PppmDensity)
    ->ArgsProduct({{8000, 64000, 216000, 1000000}, {1, 2}, {4, 5}})
    ->ArgNames({"N", "threads", "acc"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Whole hybrid step with PPPM at number density 0.1; third argument -log10 coulomb.accuracy.
void BM_PppmStep(benchmark::State& state) {
  SimulationConfig c;
  c.particles = static_cast<int>(state.range(0));
  c.threads = static_cast<int>(state.range(1));
  c.coulomb_accuracy = std::pow(10.0, -static_cast<double>(state.range(2)));
  c.packing_fraction = kDensityPackingFraction;
  c.diameter = 1.0;
  c.charge = 1.0;
  c.temperature = 1.0;
  c.restitution = 0.9;
  c.coulomb_method = CoulombMethod::kPppm;
  c.seed = 1;
  Simulation sim(c);
  for (auto _ : state) sim.Step();
  ReportParameters(state, sim.coulomb_parameters());
}
BENCHMARK(BM_PppmStep)
    ->ArgsProduct({{8000, 64000, 216000, 1000000}, {2}, {4, 5}})
    ->ArgNames({"N", "threads", "acc"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace granq
