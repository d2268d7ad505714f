// g(r) by seed eqs. (3.14)-(3.15): the ideal gas gives 1 within the counting error; an elastic
// hard-sphere fluid gives the Carnahan-Starling contact value; the linked-cell search counts
// exactly the pairs of the all-pairs loop; the range r_max follows the default rule.
#include "granq/observe/radial_distribution.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "granq/error.h"
#include "granq/random.h"
#include "granq/simulation.h"

namespace granq {
namespace {

// n uniform random positions in [0, L)^3, with a few on the faces of the box.
// Uniform positions; with edge_pair, spheres 0 and 1 are put at the corners of the box, a
// pair at distance ~0 across the periodic boundary (an edge case of the cells, not an ideal gas).
Eigen::ArrayX3d UniformPositions(int n, const PeriodicBox& box, uint64_t seed,
                                 bool edge_pair = true) {
  Random rng(seed, RandomPurpose::kPlacement);
  Eigen::ArrayX3d r(n, 3);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) r(i, k) = box.length * rng.Uniform();
  if (!edge_pair) return r;
  r.row(0) << 0.0, 0.0, 0.0;
  r.row(1) << std::nextafter(box.length, 0.0), 0.0, std::nextafter(box.length, 0.0);
  return r;
}

// The histogram of seed eq. (3.14) by the definition: every pair, minimum image, the bin of
// sqrt(r^2) in bins of width r_max / bins.
std::vector<int64_t> AllPairsCounts(const Eigen::ArrayX3d& r, const PeriodicBox& box, double r_max,
                                    int bins) {
  std::vector<int64_t> counts(bins, 0);
  const double inv_width = 1.0 / (r_max / bins);
  for (Eigen::Index i = 0; i < r.rows(); ++i) {
    for (Eigen::Index j = i + 1; j < r.rows(); ++j) {
      const double dx = box.MinimumImage(r(i, 0) - r(j, 0));
      const double dy = box.MinimumImage(r(i, 1) - r(j, 1));
      const double dz = box.MinimumImage(r(i, 2) - r(j, 2));
      const double r2 = dx * dx + dy * dy + dz * dz;
      if (r2 < r_max * r_max) {
        ++counts[std::min(static_cast<int>(std::sqrt(r2) * inv_width), bins - 1)];
      }
    }
  }
  return counts;
}

struct CellCase {
  const char* name;
  int particles;
  double box;
  double r_max;
  int bins;
  bool cells;  // the cell search is used (else the all-pairs fallback)
};

class RadialDistributionCells : public ::testing::TestWithParam<CellCase> {};

// Integer counts: the cell search must find every pair below r_max, once, and bin it as the
// all-pairs loop does, for any thread count.
TEST_P(RadialDistributionCells, CountsExactlyThePairsOfTheAllPairsLoop) {
  const CellCase& c = GetParam();
  const PeriodicBox box{c.box};
  ASSERT_EQ(RadialDistribution::UsesCells(c.box, c.r_max, c.particles), c.cells);
  for (uint64_t seed : {1, 2}) {
    const Eigen::ArrayX3d r = UniformPositions(c.particles, box, seed);
    const std::vector<int64_t> expected = AllPairsCounts(r, box, c.r_max, c.bins);
    for (int threads : {1, 2}) {
      SCOPED_TRACE("seed " + std::to_string(seed) + ", threads " + std::to_string(threads));
      RadialDistribution rdf(c.particles, box, c.bins, 0, c.r_max, threads);
      EXPECT_EQ(rdf.uses_cells(), c.cells);
      rdf.Accumulate(r, threads);
      EXPECT_EQ(rdf.accumulator().total, expected);
      rdf.Accumulate(r, threads);  // the buffers of one sample are reused for the next
      std::vector<int64_t> twice = expected;
      for (auto& count : twice) count *= 2;
      EXPECT_EQ(rdf.accumulator().total, twice);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    SizesAndRanges, RadialDistributionCells,
    ::testing::Values(
        // Cells of side >= r_max / 2, 2 neighbours out.
        CellCase{"Dense", 4000, 12.0, 2.5, 50, true},
        // r_max sqrt(3), in no ratio to the box or the bins.
        CellCase{"IrrationalRange", 3000, 17.3, 1.7320508075688772, 37, true},
        // L / r_max = 3 exactly: the largest range with cells (5 per side).
        CellCase{"ThirdOfTheBox", 2000, 15.0, 5.0, 40, true},
        // Fewer cells than r_max / 2 allows (at most N^(1/3) per side): wider cells, 1 out.
        CellCase{"FewParticlesShortRange", 300, 8.0, 0.9, 20, true},
        // Near L/2: fewer than 3 cells of side r_max, the all-pairs loop.
        CellCase{"NearHalfTheBoxFallsBackToAllPairs", 2000, 15.0, 0.45 * 15.0, 60, false},
        CellCase{"HalfTheBox", 1000, 10.0, 5.0, 30, false},
        // 2 L / r_max a whole number up to rounding: the cell reach computes as 2 + 4e-16, and
        // must be taken as 2 (3 overran the neighbour ranges).
        CellCase{"ReachRoundsAboveTwoCells", 10000, 24.56249010133272, 2.889704717514879, 30,
                 true}),
    [](const ::testing::TestParamInfo<CellCase>& param_info) {
      return std::string(param_info.param.name);
    });

// An ideal gas (uniform positions, no hard core) has g(r) = 1. Every configuration is
// independent and, in a periodic box, so is every pair, so a bin's count over the samples is
// binomial, Poisson to within its tiny p: sigma_g = 1 / sqrt(h_id * samples). 4 sigma in each
// of 80 bins (the first expects 47 pairs, enough for the normal approximation): a false alarm
// for about 1 % of seeds (and this seed is fixed).
TEST(RadialDistribution, IdealGasWithCellsIsOneWithinPoissonError) {
  const int n = 6000, bins = 80, samples = 30;
  const PeriodicBox box{20.0};
  const double density = n / box.Volume();
  const double r_max = kRdfMeanSpacings * std::cbrt(1.0 / density);
  RadialDistribution rdf(n, box, bins, 0, r_max, 2);
  ASSERT_TRUE(rdf.uses_cells());
  for (int s = 0; s < samples; ++s) {
    rdf.Accumulate(UniformPositions(n, box, 100 + s, /*edge_pair=*/false), 2);
  }
  const auto frame = rdf.Average(0, 0.0);
  ASSERT_EQ(frame.samples, samples);
  const double dr = r_max / bins;
  double chi2 = 0.0;
  for (int b = 0; b < bins; ++b) {
    const double expected = 0.5 * (n - 1) * 4 * std::numbers::pi / 3 * density *
                            (std::pow((b + 1) * dr, 3) - std::pow(b * dr, 3)) * samples;
    const double sigma = 1.0 / std::sqrt(expected);
    chi2 += std::pow((frame.g[b] - 1.0) / sigma, 2);
    EXPECT_LT(std::abs(frame.g[b] - 1.0), 4.0 * sigma) << "bin " << b << ", " << expected;
    EXPECT_NEAR(frame.r[b], (b + 0.5) * dr, 1e-12);
  }
  // chi^2 over the bins: mean `bins`, sd sqrt(2 bins).
  EXPECT_NEAR(chi2, bins, 5 * std::sqrt(2.0 * bins));
}

TEST(RadialDistribution, DefaultRangeIsHalfTheBoxWhereAllPairsCostNoMoreThanTheForces) {
  const double length = 50.0;
  // Minimum image with charge (its forces sum all pairs anyway): L/2 at any N.
  EXPECT_EQ(DefaultRdfMaxDistance(1000000, length, true), 25.0);
  // Else 4 mean spacings n^(-1/3) = L / N^(1/3), at most L/2: at N = 10^6, L / 25; L/2 up to
  // N = 8^3 = 512.
  EXPECT_DOUBLE_EQ(DefaultRdfMaxDistance(1000000, length, false), 2.0);
  EXPECT_EQ(DefaultRdfMaxDistance(512, length, false), 25.0);
  EXPECT_EQ(DefaultRdfMaxDistance(100, length, false), 25.0);
  EXPECT_DOUBLE_EQ(DefaultRdfMaxDistance(20001, length, false), 4.0 * length / std::cbrt(20001.0));
  EXPECT_LT(DefaultRdfMaxDistance(20001, length, false), 0.2 * length);

  // The config's resolution: the method and charge decide, a value of its own wins.
  SimulationConfig c;
  c.particles = 100000;
  c.box_length = length;
  c.charge = 0.5;
  c.coulomb_method = CoulombMethod::kMinimumImage;
  EXPECT_EQ(RdfMaxDistance(c), 25.0);
  c.coulomb_method = CoulombMethod::kPppm;
  EXPECT_DOUBLE_EQ(RdfMaxDistance(c), 4.0 * length / std::cbrt(100000.0));
  c.coulomb_method = CoulombMethod::kMinimumImage;
  c.charge = 0.0;
  EXPECT_DOUBLE_EQ(RdfMaxDistance(c), 4.0 * length / std::cbrt(100000.0));
  c.output.rdf_max_distance = 7.5;
  EXPECT_EQ(RdfMaxDistance(c), 7.5);
}

TEST(RadialDistribution, SimulationBinsTheResolvedRangeAndCheckpointsOnlyAnOtherThanHalfTheBox) {
  SimulationConfig c;
  c.particles = 500;
  c.packing_fraction = 0.1;
  c.seed = 4;
  c.output.rdf_bins = 20;
  Simulation half(c);
  EXPECT_NEAR(half.RadialDistributionAverage().r.back(), 0.5 * half.box().length * 39 / 40, 1e-12);
  // L/2 given explicitly is the old fingerprint: the checkpoints of either resume in the other.
  SimulationConfig explicit_half = c;
  explicit_half.output.rdf_max_distance = 0.5 * half.box().length;
  EXPECT_NO_THROW(Simulation(explicit_half, half.SaveCheckpoint()));

  SimulationConfig shorter = c;
  shorter.output.rdf_max_distance = 3.0;
  Simulation sim(shorter);
  sim.Step();
  sim.SampleRadialDistribution();
  const auto frame = sim.RadialDistributionAverage();
  EXPECT_NEAR(frame.r.front(), 3.0 / 40, 1e-12);
  EXPECT_NEAR(frame.r.back(), 3.0 * 39 / 40, 1e-12);
  EXPECT_NO_THROW(Simulation(shorter, sim.SaveCheckpoint()));
  EXPECT_THROW(Simulation(c, sim.SaveCheckpoint()), CheckpointError);
  EXPECT_THROW(Simulation(shorter, half.SaveCheckpoint()), CheckpointError);
}

TEST(RadialDistribution, IdealGasIsOneWithinCountingError) {
  const int n = 400, bins = 50, samples = 200;
  const PeriodicBox box{10.0};
  RadialDistribution rdf(n, box, bins, 0);
  Random rng(3, RandomPurpose::kPlacement);
  Eigen::ArrayX3d r(n, 3);
  for (int s = 0; s < samples; ++s) {
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) r(i, k) = box.length * rng.Uniform();
    rdf.Accumulate(r, 2);
  }
  const auto frame = rdf.Average(0, 0.0);
  ASSERT_EQ(frame.samples, samples);
  // Expected pair count per bin: h_id * samples; independent configurations, so the count is
  // binomial, nearly Poisson: chi^2 over the bins has mean `bins` and sd sqrt(2 bins).
  double chi2 = 0;
  const double dr = box.length / 2 / bins, density = n / box.Volume();
  for (int b = 0; b < bins; ++b) {
    const double ideal = 0.5 * (n - 1) * 4 * std::numbers::pi / 3 * density *
                         (std::pow((b + 1) * dr, 3) - std::pow(b * dr, 3)) * samples;
    const double sigma = 1.0 / std::sqrt(ideal);
    chi2 += std::pow((frame.g[b] - 1) / sigma, 2);
    EXPECT_NEAR(frame.g[b], 1.0, 5 * sigma) << "bin " << b;
    EXPECT_NEAR(frame.r[b], (b + 0.5) * dr, 1e-12);
  }
  EXPECT_NEAR(chi2, bins, 5 * std::sqrt(2.0 * bins));
}

TEST(RadialDistribution, WindowAveragesTheLastSamplesOnly) {
  const PeriodicBox box{4.0};
  RadialDistribution rdf(2, box, 4, 2);
  Eigen::ArrayX3d near(2, 3), far(2, 3);
  near << 0, 0, 0, 0.25, 0, 0;  // r = 0.25: bin 0
  far << 0, 0, 0, 1.75, 0, 0;   // r = 1.75: bin 3
  rdf.Accumulate(near, 1);
  rdf.Accumulate(far, 1);
  rdf.Accumulate(far, 1);  // the window of 2 now holds two "far" samples
  const auto frame = rdf.Average(0, 0);
  EXPECT_EQ(frame.samples, 2);
  EXPECT_EQ(frame.g[0], 0.0);
  EXPECT_GT(frame.g[3], 0.0);
}

TEST(RadialDistribution, HardSphereContactValueIsCarnahanStarling) {
  // Box side chosen so that r = d falls on a bin edge: dr = 0.05, L = 2 * bins * dr.
  const int bins = 138;
  SimulationConfig c;
  c.particles = 1000;
  c.box_length = 2 * bins * 0.05;
  c.restitution = 1.0;
  c.seed = 12;
  c.output.rdf_bins = bins;
  c.output.rdf_max_distance = 0.5 * c.box_length;
  const double nu = c.particles * std::numbers::pi / (6 * std::pow(c.box_length, 3));
  Simulation sim(c);
  const double omega =
      kinetics::EnskogFrequency(1.0, c.particles / std::pow(c.box_length, 3), nu, 1.0, 1.0);
  auto advance = [&](double duration) {
    const double end = sim.time() + duration;
    while (sim.time() < end) sim.Step();
  };
  advance(10.0 / omega);
  for (int s = 0; s < 300; ++s) {
    advance(0.3 / omega);
    sim.SampleRadialDistribution();
  }
  const auto frame = sim.RadialDistributionAverage();
  // Quadratic through the first four bins above contact, evaluated at r = d.
  const int first = 20;  // bin [1.00, 1.05)
  ASSERT_NEAR(frame.r[first], 1.025, 1e-12);
  Eigen::Matrix<double, 4, 3> a;
  Eigen::Vector4d y;
  for (int k = 0; k < 4; ++k) {
    const double x = frame.r[first + k] - 1.0;
    a.row(k) << 1, x, x * x;
    y[k] = frame.g[first + k];
  }
  const Eigen::Vector3d fit = a.colPivHouseholderQr().solve(y);
  const double contact = fit[0], expected = kinetics::CarnahanStarlingContact(nu);
  std::printf("nu = %.4f: g(d+) = %.4f, Carnahan-Starling %.4f\n", nu, contact, expected);
  // About 60000 pairs per bin in all (0.4 %), correlated samples and the extrapolation: 3 %.
  EXPECT_NEAR(contact / expected, 1.0, 0.03);
  // Far away the fluid is uncorrelated.
  EXPECT_NEAR(frame.g[bins - 5], 1.0, 0.03);
}

// Before output.rdfMaxDistance every run binned g(r) up to L/2. A run of the default range
// checkpointed then (whose default is now 4 mean spacings) resumes, to L/2 as it began.
TEST(RadialDistribution, CheckpointFromBeforeTheDefaultRangeResumesToHalfTheBox) {
  SimulationConfig c;
  c.particles = 20001;
  c.box_length = 50.0;  // packing fraction 0.084
  c.seed = 6;
  c.output.rdf_bins = 10;
  const double half = 25.0;
  ASSERT_LT(RdfMaxDistance(c), 0.2 * c.box_length);
  SimulationConfig before = c;
  before.output.rdf_max_distance = half;  // the fingerprint of a run without the field
  const std::string checkpoint = Simulation(before).SaveCheckpoint();

  Simulation resumed(c, checkpoint);
  EXPECT_EQ(resumed.config().output.rdf_max_distance, half);
  EXPECT_NEAR(resumed.RadialDistributionAverage().r.back(), half * 19 / 20, 1e-12);
  EXPECT_EQ(resumed.TakeWarnings().size(), 1u);
  EXPECT_EQ(resumed.SaveCheckpoint(), checkpoint);  // the same fingerprint again
  // The default rule's value spelled out (as ApplyDefaults writes it) resumes alike.
  SimulationConfig spelled = c;
  spelled.output.rdf_max_distance = RdfMaxDistance(c);
  EXPECT_NO_THROW(Simulation(spelled, checkpoint));
  // Another range is another run.
  SimulationConfig other = c;
  other.output.rdf_max_distance = 3.0;
  EXPECT_THROW(Simulation(other, checkpoint), CheckpointError);
}

}  // namespace
}  // namespace granq
