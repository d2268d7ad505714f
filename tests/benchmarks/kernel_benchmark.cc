// Micro-benchmarks of the kernels behind a PPPM force evaluation and a hybrid step, on the
// equal-charge gas at number density 0.1 (hard spheres d = 1, q = 1, packing fraction
// 0.1 pi / 6), PPPM tuned for an absolute RMS force error of 10^-acc (LAMMPS's convention):
//   BM_RealSpace      erfc pair sum on linked cells (EwaldRealSpace::AddForces)
//   BM_Assign         particle sort, B-spline weights and charge spreading
//   BM_ForwardFft     r2c transform of the charge mesh, G(k) multiply and mesh energy
//   BM_FieldFfts      the three -ik multiplies and c2r transforms of the field
//   BM_Interpolate    back-interpolation of the field to the particles
//   BM_Forces         the whole ComputeForces, for reference
//   BM_EwaldReciprocal  the Ewald reciprocal sums alone, per k-vector and particle
//   BM_MeshFftBackends  the own FFTs at each instruction set against FFTW, per mesh point
//   BM_Contacts       overlap detection (ContactDetector::Find) at packing fraction 0.1 and 0.3
//   BM_RadialDistribution  one g(r) sample with the default r_max (L/2 up to N = 20000, else
//                     4 mean spacings; granq/model/defaults.h), to be read against BM_Forces
// Each phase runs on the state left by the previous ones (set up once before timing).
// GRANQ_BENCH_KERNELS=portable runs the kernels of a CPU without AVX-512 (Kernels::kPortable:
// the AVX2 variants where this CPU has AVX2), to compare the two kinds on one machine.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <numbers>
#include <string_view>
#include <utility>
#include <vector>

#include "granq/collision/contact_detector.h"
#include "granq/coulomb/ewald_coulomb.h"
#include "granq/coulomb/ewald_real_space.h"
#include "granq/coulomb/fftw_mesh_fft.h"
#include "granq/coulomb/fftw_plan.h"
#include "granq/coulomb/own_mesh_fft.h"
#include "granq/coulomb/pppm_coulomb.h"
#include "granq/initial_state.h"
#include "granq/observe/radial_distribution.h"

namespace granq {

// Befriended by PppmCoulomb: runs its phases one at a time.
struct PppmPhaseAccess {
  static double RealSpace(PppmCoulomb& p, const Eigen::ArrayX3d& position, Eigen::ArrayX3d& force) {
    return p.real_space_->AddForces(position, p.charge_, force);
  }
  static void Assign(PppmCoulomb& p, const Eigen::ArrayX3d& position) { p.AssignCharges(position); }
  static double Forward(PppmCoulomb& p) { return p.ForwardTransform(); }
  static void Field(PppmCoulomb& p, int component) { p.FieldComponent(component); }
  static void Interpolate(PppmCoulomb& p, Eigen::ArrayX3d& force) {
    p.InterpolateForces();
    p.AddMeshForces(force);
  }
};

namespace {

constexpr double kDensityPackingFraction = 0.1 * std::numbers::pi / 6.0;

Kernels BenchKernels() {
  const char* value = std::getenv("GRANQ_BENCH_KERNELS");
  return value != nullptr && std::string_view(value) == "portable" ? Kernels::kPortable
                                                                   : Kernels::kAuto;
}

struct Gas {
  PeriodicBox box;
  Eigen::ArrayX3d position;
};

const Gas& GasOf(int n, double packing_fraction) {
  static std::map<std::pair<int, double>, std::unique_ptr<Gas>> cache;
  auto& slot = cache[{n, packing_fraction}];
  if (!slot) {
    SimulationConfig c;
    c.particles = n;
    c.packing_fraction = packing_fraction;
    c.diameter = 1.0;
    c.seed = 1;
    const PeriodicBox box{BoxLength(c)};
    slot = std::make_unique<Gas>(Gas{box, PlaceSpheres(c, box)});
  }
  return *slot;
}

// A solver for (N, threads, acc) with every phase run once, so that each phase benchmark starts
// from the state the previous phases leave.
struct Setup {
  const Gas& gas;
  PppmCoulomb pppm;
  Eigen::ArrayX3d force;
  explicit Setup(const benchmark::State& state)
      : gas(GasOf(static_cast<int>(state.range(0)), kDensityPackingFraction)),
        pppm(gas.box, Eigen::ArrayXd::Ones(gas.position.rows()),
             std::pow(10.0, -static_cast<double>(state.range(2))), 1.0,
             static_cast<int>(state.range(1)), BenchKernels()) {
    pppm.ComputeForces(gas.position, force);
  }
  void Report(benchmark::State& state) const {
    const PppmParameters& p = pppm.pppm_parameters();
    state.counters["M"] = p.mesh;
    state.counters["p"] = p.order;
    state.counters["rc"] = p.cutoff;
  }
};

void BM_RealSpace(benchmark::State& state) {
  Setup s(state);
  for (auto _ : state) {
    s.force.setZero();
    benchmark::DoNotOptimize(PppmPhaseAccess::RealSpace(s.pppm, s.gas.position, s.force));
  }
  s.Report(state);
}

void BM_Assign(benchmark::State& state) {
  Setup s(state);
  for (auto _ : state) PppmPhaseAccess::Assign(s.pppm, s.gas.position);
  s.Report(state);
}

void BM_ForwardFft(benchmark::State& state) {
  Setup s(state);
  for (auto _ : state) benchmark::DoNotOptimize(PppmPhaseAccess::Forward(s.pppm));
  s.Report(state);
}

void BM_FieldFfts(benchmark::State& state) {
  Setup s(state);
  for (auto _ : state) {
    for (int d = 0; d < 3; ++d) PppmPhaseAccess::Field(s.pppm, d);
  }
  s.Report(state);
}

void BM_Interpolate(benchmark::State& state) {
  Setup s(state);
  for (auto _ : state) PppmPhaseAccess::Interpolate(s.pppm, s.force);
  s.Report(state);
}

void BM_Forces(benchmark::State& state) {
  Setup s(state);
  for (auto _ : state) benchmark::DoNotOptimize(s.pppm.ComputeForces(s.gas.position, s.force));
  s.Report(state);
}

void PhaseArgs(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{8000, 64000, 1000000}, {1, 2}, {4, 5}})
      ->ArgNames({"N", "threads", "acc"})
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime();
}
BENCHMARK(BM_RealSpace)->Apply(PhaseArgs);
BENCHMARK(BM_Assign)->Apply(PhaseArgs);
BENCHMARK(BM_ForwardFft)->Apply(PhaseArgs);
BENCHMARK(BM_FieldFfts)->Apply(PhaseArgs);
BENCHMARK(BM_Interpolate)->Apply(PhaseArgs);
BENCHMARK(BM_Forces)->Apply(PhaseArgs);
// PPPM forces at the N of BM_RadialDistribution below.
BENCHMARK(BM_Forces)
    ->ArgsProduct({{10000, 100000}, {1, 2}, {4}})
    ->ArgNames({"N", "threads", "acc"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The erfc pair sum alone at a given cutoff (third argument: r_c in tenths of the mean spacing
// n^(-1/3)), alpha = 3.2 / r_c (real-space error ~1e-5): cost against the cutoff, for tuning.
void BM_ErfcSum(benchmark::State& state) {
  const Gas& gas = GasOf(static_cast<int>(state.range(0)), kDensityPackingFraction);
  const Eigen::Index n = gas.position.rows();
  const double cutoff = state.range(2) / 10.0 * std::cbrt(gas.box.Volume() / n);
  EwaldRealSpace real(gas.box, n, 3.2 / cutoff, cutoff, static_cast<int>(state.range(1)),
                      RealSpaceKernel(BenchKernels()));
  const Eigen::ArrayXd charge = Eigen::ArrayXd::Ones(n);
  Eigen::ArrayX3d force = Eigen::ArrayX3d::Zero(n, 3);
  for (auto _ : state) benchmark::DoNotOptimize(real.AddForces(gas.position, charge, force));
  const double pairs = n * 4.0 / 3.0 * std::numbers::pi * std::pow(cutoff, 3) * n /
                       gas.box.Volume();  // ordered pairs inside r_c
  state.counters["pairs/s"] =
      benchmark::Counter(pairs, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["cells"] = real.cells_per_side();
}
BENCHMARK(BM_ErfcSum)
    ->ArgsProduct({{8000, 64000}, {1, 2}, {15, 20, 25, 30, 35, 40, 50}})
    ->ArgNames({"N", "threads", "rc10"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
// N = 1000 with r_c = L/2 (5 mean spacings): all pairs by minimum image (one cell).
BENCHMARK(BM_ErfcSum)
    ->ArgsProduct({{1000}, {1, 2}, {50}})
    ->ArgNames({"N", "threads", "rc10"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// One forward and three inverse 3D FFTs (with the k-space multiplies) on a mesh of M^3 points,
// M the first argument: the transform cost against the mesh size, for tuning.
void BM_MeshFfts(benchmark::State& state) {
  const Gas& gas = GasOf(8000, kDensityPackingFraction);
  const int mesh = static_cast<int>(state.range(0));
  PppmCoulomb pppm(gas.box, Eigen::ArrayXd::Ones(gas.position.rows()),
                   PppmParameters{.alpha = 0.5, .cutoff = 6.0, .mesh = mesh, .order = 5},
                   static_cast<int>(state.range(1)), BenchKernels());
  Eigen::ArrayX3d force;
  pppm.ComputeForces(gas.position, force);
  for (auto _ : state) {
    benchmark::DoNotOptimize(PppmPhaseAccess::Forward(pppm));
    for (int d = 0; d < 3; ++d) PppmPhaseAccess::Field(pppm, d);
  }
  state.counters["ns/point"] =
      benchmark::Counter(std::pow(mesh, 3.0), benchmark::Counter::kIsIterationInvariantRate |
                                                  benchmark::Counter::kInvert);
}
BENCHMARK(BM_MeshFfts)
    ->ArgsProduct({{20,  24,  28,  30,  32,  36,  40,  42,  44,  48,  50,  54,  56,
                    60,  64,  70,  72,  80,  84,  88,  90,  96,  100, 108, 112, 120,
                    128, 144, 160, 168, 176, 180, 192, 200, 216, 224, 240, 256},
                   {1, 2}})
    ->ArgNames({"M", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The Ewald reciprocal sums alone (r_c = 1 mean spacing, so the real space is negligible) at
// N = 8000 and |n| <= n_max (second argument): the cost per half-space k-vector and particle of
// the Ewald tuner's model (ewald_coulomb.cc).
void BM_EwaldReciprocal(benchmark::State& state) {
  const Gas& gas = GasOf(8000, kDensityPackingFraction);
  const Eigen::Index n = gas.position.rows();
  const int n_max = static_cast<int>(state.range(0));
  const double spacing = std::cbrt(gas.box.Volume() / n);
  EwaldCoulomb ewald(gas.box, Eigen::ArrayXd::Ones(n),
                     EwaldParameters{.alpha = 3.0 / spacing, .cutoff = spacing, .n_max = n_max}, 1,
                     BenchKernels());
  Eigen::ArrayX3d force;
  for (auto _ : state) benchmark::DoNotOptimize(ewald.ComputeForces(gas.position, force));
  // Half-space k-vectors with 0 < |n| <= n_max.
  int vectors = 0;
  for (int a = -n_max; a <= n_max; ++a) {
    for (int b = -n_max; b <= n_max; ++b) {
      for (int c = -n_max; c <= n_max; ++c) {
        const int n2 = a * a + b * b + c * c;
        if (n2 > 0 && n2 <= n_max * n_max) ++vectors;
      }
    }
  }
  state.counters["ns/(k particle)"] = benchmark::Counter(
      0.5 * vectors * static_cast<double>(n),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_EwaldReciprocal)
    ->Arg(4)
    ->Arg(8)
    ->ArgName("nmax")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The mesh FFT backends on the same mesh (one forward and three backward transforms, with
// random influence values and wavevectors): backend 0 = FFTW (FFTW_ESTIMATE plans, its own
// codelets for this CPU), 1 = the own transforms compiled for AVX2, 2 = for AVX-512 (skipped on
// CPUs without), 3 = for baseline x86-64. Behind the fixed rule of MakeMeshFft (mesh_fft.h).
void BM_MeshFftBackends(benchmark::State& state) {
  const int mesh = static_cast<int>(state.range(0)), backend = static_cast<int>(state.range(1));
  const int threads = static_cast<int>(state.range(2));
  if (backend == 2 && CpuIsaLevel() != IsaLevel::kV4) {
    state.SkipWithError("no AVX-512");
    return;
  }
  const MeshLayout layout = MeshLayout::Of(mesh);
  fftw::RealBuffer charge(layout.real_size()), field(layout.real_size());
  for (std::size_t i = 0; i < layout.real_size(); ++i) charge.data()[i] = std::sin(0.1 * i);
  std::unique_ptr<MeshFft> fft;
  if (backend == 0) {
    fft = std::make_unique<FftwMeshFft>(layout, charge.data(), threads);
  } else {
    const IsaLevel isa = backend == 1   ? IsaLevel::kV3
                         : backend == 2 ? IsaLevel::kV4
                                        : IsaLevel::kBaseline;
    fft = std::make_unique<OwnMeshFft>(layout, threads, isa);
  }
  const std::size_t modes = static_cast<std::size_t>(mesh) * layout.columns();
  std::vector<double> g(modes, 1e-3), weight(layout.columns(), 2.0);
  std::vector<double> k_x(mesh), k_column(layout.columns());
  for (int i = 0; i < mesh; ++i) k_x[i] = 0.01 * i;
  for (int c = 0; c < layout.columns(); ++c) k_column[c] = 0.02 * (c % mesh);
  for (auto _ : state) {
    benchmark::DoNotOptimize(fft->Forward(charge.data(), g.data(), weight.data(), false));
    fft->Backward(k_x.data(), nullptr, field.data(), false);
    fft->Backward(nullptr, k_column.data(), field.data(), false);
    fft->Backward(nullptr, k_column.data(), field.data(), false);
  }
  state.counters["ns/point"] =
      benchmark::Counter(std::pow(mesh, 3.0), benchmark::Counter::kIsIterationInvariantRate |
                                                  benchmark::Counter::kInvert);
}
BENCHMARK(BM_MeshFftBackends)
    ->ArgsProduct({{32, 54, 64, 98, 128, 200}, {0, 1, 2, 3}, {1, 2}})
    ->ArgNames({"M", "backend", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Charge assignment plus force interpolation with fixed parameters (second argument the order
// p, third the mesh M): their cost against p and the mesh, for tuning.
void BM_SpreadInterpolate(benchmark::State& state) {
  const Gas& gas = GasOf(static_cast<int>(state.range(0)), kDensityPackingFraction);
  const int order = static_cast<int>(state.range(1)), mesh = static_cast<int>(state.range(2));
  PppmCoulomb pppm(gas.box, Eigen::ArrayXd::Ones(gas.position.rows()),
                   PppmParameters{.alpha = 0.5, .cutoff = 6.0, .mesh = mesh, .order = order}, 1,
                   BenchKernels());
  Eigen::ArrayX3d force;
  pppm.ComputeForces(gas.position, force);
  for (auto _ : state) {
    PppmPhaseAccess::Assign(pppm, gas.position);
    PppmPhaseAccess::Interpolate(pppm, force);
  }
  state.counters["ns/particle"] = benchmark::Counter(
      static_cast<double>(gas.position.rows()),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_SpreadInterpolate)
    ->ArgsProduct({{8000, 64000}, {3, 4, 5, 6, 7}, {32, 64}})
    ->ArgNames({"N", "p", "M"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Second argument: packing fraction * 100.
void BM_Contacts(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Gas& gas = GasOf(n, state.range(1) / 100.0);
  ContactDetector detector(gas.box, 1.0, n);
  std::vector<Contact> contacts;
  for (auto _ : state) benchmark::DoNotOptimize(detector.Find(gas.position, &contacts));
  state.counters["contacts"] = static_cast<double>(contacts.size());
}
BENCHMARK(BM_Contacts)
    ->ArgsProduct({{8000, 64000, 1000000}, {5, 10, 30}})
    ->ArgNames({"N", "pf100"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// One g(r) sample of the gas of the PPPM benchmarks (the default r_max holds about 134
// neighbours per particle at any density). Counters: r_max, whether cells are searched, and
// the pairs binned per sample.
void BM_RadialDistribution(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const Gas& gas = GasOf(n, kDensityPackingFraction);
  const double r_max = DefaultRdfMaxDistance(n, gas.box.length, /*all_pairs_forces=*/false);
  RadialDistribution rdf(n, gas.box, 100, 0, r_max, threads);
  for (auto _ : state) rdf.Accumulate(gas.position, threads);
  int64_t pairs = 0;
  for (const int64_t count : rdf.accumulator().total) pairs += count;
  state.counters["r_max"] = r_max;
  state.counters["cells"] = rdf.uses_cells();
  state.counters["pairs"] = static_cast<double>(pairs) / rdf.accumulator().samples_taken;
}
BENCHMARK(BM_RadialDistribution)
    ->ArgsProduct({{10000, 100000, 1000000}, {1, 2}})
    ->ArgNames({"N", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace granq
