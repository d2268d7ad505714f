// Tests of a run's resources: their validation, their JSON names, the estimates of
// spec/resources.h (cores, peak memory, time limit) and FillResources; one test checks the memory
// estimate against the growth of this process's peak RSS while the engine runs.
#include "spec/resources.h"

#include <gtest/gtest.h>
#include <malloc.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "granq/config.h"
#include "granq/simulation.h"
#include "granq/v1/run_spec.pb.h"
#include "spec/convert.h"
#include "spec/field_error.h"
#include "spec/spec_defaults.h"
#include "spec/validate.h"
#include "spec_test_support.h"
#include "wire/spec_json.h"

namespace granq::spec {
namespace {

using granq::FieldError;
using granq::v1::RunSpec;
using test_support::MinimalSpec;

std::string Describe(const std::vector<FieldError>& errors) {
  std::string text;
  for (const FieldError& e : errors) text += "\n  " + e.Message();
  return text.empty() ? " (none)" : text;
}

// A charged gas at packing fraction 0.1 (the measurements' setting), defaults applied.
RunSpec GasSpec(int64_t particles, granq::v1::CoulombMethod method, int64_t steps = 1000) {
  RunSpec spec;
  spec.set_particles(particles);
  spec.set_packing_fraction(0.1);
  spec.set_charge(0.5);
  spec.mutable_coulomb()->set_method(method);
  spec.mutable_stop()->set_steps(steps);
  return ApplyDefaults(spec);
}

// ---- Validation ---------------------------------------------------------------------------

struct ResourceCase {
  const char* name;
  int64_t cores = -1;      // -1 = unset
  int64_t memory_mb = -1;  // -1 = unset
  bool has_time = false;
  int64_t seconds = 0;
  int32_t nanos = 0;
  const char* field = "";
  const char* value = "";    // the reported value, exactly
  const char* allowed = "";  // a substring of the allowed range
};

RunSpec WithResources(const ResourceCase& c) {
  RunSpec spec = MinimalSpec();
  auto* resources = spec.mutable_resources();
  if (c.cores != -1) resources->set_cores(static_cast<int32_t>(c.cores));
  if (c.memory_mb != -1) resources->set_memory_mb(c.memory_mb);
  if (c.has_time) {
    resources->mutable_time_limit()->set_seconds(c.seconds);
    resources->mutable_time_limit()->set_nanos(c.nanos);
  }
  return spec;
}

constexpr char kTimeRange[] = "60s .. 31536000s (1 minute to 365 days)";

const ResourceCase kBadCases[] = {
    {.name = "CoresZero",
     .cores = 0,
     .field = "resources.cores",
     .value = "0",
     .allowed = "1 .. 1024"},
    {.name = "CoresNegative",
     .cores = -3,
     .field = "resources.cores",
     .value = "-3",
     .allowed = "1 .. 1024"},
    {.name = "CoresAboveMax",
     .cores = 1025,
     .field = "resources.cores",
     .value = "1025",
     .allowed = "1 .. 1024"},
    {.name = "MemoryZero",
     .memory_mb = 0,
     .field = "resources.memoryMb",
     .value = "0",
     .allowed = "1 .. 16777216 (MiB)"},
    {.name = "MemoryAboveMax",
     .memory_mb = 16777217,
     .field = "resources.memoryMb",
     .value = "16777217",
     .allowed = "1 .. 16777216 (MiB)"},
    {.name = "TimeBelowMin",
     .has_time = true,
     .seconds = 59,
     .field = "resources.timeLimit",
     .value = "59s",
     .allowed = kTimeRange},
    {.name = "TimeJustBelowMin",
     .has_time = true,
     .seconds = 59,
     .nanos = 999999999,
     .field = "resources.timeLimit",
     .value = "59.999999999s",
     .allowed = kTimeRange},
    {.name = "TimeZero",
     .has_time = true,
     .seconds = 0,
     .field = "resources.timeLimit",
     .value = "0s",
     .allowed = kTimeRange},
    {.name = "TimeNegative",
     .has_time = true,
     .seconds = -3600,
     .field = "resources.timeLimit",
     .value = "-3600s",
     .allowed = kTimeRange},
    {.name = "TimeNegativeNanos",
     .has_time = true,
     .seconds = 0,
     .nanos = -500000000,
     .field = "resources.timeLimit",
     .value = "-0.500s",
     .allowed = kTimeRange},
    {.name = "TimeAboveMax",
     .has_time = true,
     .seconds = 31536001,
     .field = "resources.timeLimit",
     .value = "31536001s",
     .allowed = kTimeRange},
    {.name = "TimeJustAboveMax",
     .has_time = true,
     .seconds = 31536000,
     .nanos = 1000,
     .field = "resources.timeLimit",
     .value = "31536000.000001s",
     .allowed = kTimeRange},
    {.name = "NanosTooLarge",
     .has_time = true,
     .seconds = 100,
     .nanos = 1000000000,
     .field = "resources.timeLimit",
     .value = "seconds 100, nanos 1000000000",
     .allowed = "nanos in -999999999 .. 999999999"},
    {.name = "NanosOfTheOtherSign",
     .has_time = true,
     .seconds = 100,
     .nanos = -1,
     .field = "resources.timeLimit",
     .value = "seconds 100, nanos -1",
     .allowed = "of the sign of its seconds"},
};

void PrintTo(const ResourceCase& c, std::ostream* os) { *os << c.name; }

class SpecResourcesValidationTest : public ::testing::TestWithParam<ResourceCase> {};

TEST_P(SpecResourcesValidationTest, NamesTheFieldTheValueAndTheRange) {
  const ResourceCase& c = GetParam();
  const std::vector<FieldError> errors = ValidateRunSpec(WithResources(c));
  ASSERT_EQ(errors.size(), 1u) << Describe(errors);
  EXPECT_EQ(errors[0].field, c.field);
  EXPECT_EQ(errors[0].value, c.value);
  EXPECT_NE(errors[0].allowed.find(c.allowed), std::string::npos) << errors[0].allowed;
  if (std::string_view(c.field) == "resources.timeLimit") {
    EXPECT_NE(errors[0].allowed.find(kTimeRange), std::string::npos) << errors[0].allowed;
  }
}

INSTANTIATE_TEST_SUITE_P(EachFieldAndBound, SpecResourcesValidationTest,
                         ::testing::ValuesIn(kBadCases),
                         [](const ::testing::TestParamInfo<ResourceCase>& info) {
                           return std::string(info.param.name);
                         });

TEST(SpecResourcesValidationTest, InclusiveBoundsAndFractionsAreAccepted) {
  for (const ResourceCase& c : {
           ResourceCase{.name = "low", .cores = 1, .memory_mb = 1, .has_time = true, .seconds = 60},
           ResourceCase{.name = "high",
           .cores = 1024,
           .memory_mb = 16777216,
           .has_time = true,
           .seconds = 31536000},
           ResourceCase{.name = "fraction", .has_time = true, .seconds = 3600, .nanos = 500000000},
       }) {
    const std::vector<FieldError> errors = ValidateRunSpec(WithResources(c));
    EXPECT_TRUE(errors.empty()) << c.name << Describe(errors);
  }
  // An empty resources message is valid: everything is estimated.
  RunSpec spec = MinimalSpec();
  spec.mutable_resources();
  EXPECT_TRUE(ValidateRunSpec(spec).empty());
}

TEST(SpecResourcesValidationTest, AllThreeErrorsAtOnce) {
  ResourceCase c{.name = "all", .cores = 0, .memory_mb = 0, .has_time = true, .seconds = 1};
  const std::vector<FieldError> errors = ValidateRunSpec(WithResources(c));
  ASSERT_EQ(errors.size(), 3u) << Describe(errors);
  EXPECT_EQ(errors[0].Message(), "resources.cores = 0: must be 1 .. 1024");
  EXPECT_EQ(errors[1].Message(), "resources.memoryMb = 0: must be 1 .. 16777216 (MiB)");
  EXPECT_EQ(errors[2].Message(),
            "resources.timeLimit = 1s: must be 60s .. 31536000s (1 minute to 365 days)");
}

// ---- JSON -----------------------------------------------------------------------------------

TEST(SpecResourcesJsonTest, LowerCamelNamesAndDurationParseAndPrint) {
  RunSpec spec;
  std::string error;
  ASSERT_TRUE(wire::ParseRunSpecJson(
      R"({"particles": 100, "packingFraction": 0.1, "stop": {"time": 10},
          "resources": {"cores": 2, "memoryMb": 512, "timeLimit": "3600s"}})",
      &spec, &error))
      << error;
  ASSERT_TRUE(spec.has_resources());
  EXPECT_EQ(spec.resources().cores(), 2);
  EXPECT_EQ(spec.resources().memory_mb(), 512);
  EXPECT_EQ(spec.resources().time_limit().seconds(), 3600);
  EXPECT_EQ(spec.resources().time_limit().nanos(), 0);
  EXPECT_TRUE(ValidateRunSpec(spec).empty()) << Describe(ValidateRunSpec(spec));

  const std::string json = wire::RunSpecToJson(spec);
  EXPECT_NE(json.find("\"memoryMb\": \"512\""), std::string::npos) << json;  // int64: a string
  EXPECT_NE(json.find("\"timeLimit\": \"3600s\""), std::string::npos) << json;
  RunSpec back;
  ASSERT_TRUE(wire::ParseRunSpecJson(json, &back, &error)) << error;
  EXPECT_EQ(back.SerializeAsString(), spec.SerializeAsString());

  // Fractions of a second, and the snake-case name is accepted too (protobuf's JSON parser).
  ASSERT_TRUE(wire::ParseRunSpecJson(
      R"({"particles": 100, "packingFraction": 0.1, "stop": {"time": 10},
          "resources": {"time_limit": "90.5s"}})",
      &spec, &error))
      << error;
  EXPECT_EQ(spec.resources().time_limit().seconds(), 90);
  EXPECT_EQ(spec.resources().time_limit().nanos(), 500000000);
  EXPECT_FALSE(spec.resources().has_cores());

  // A Duration that is not one is a parse error.
  EXPECT_FALSE(wire::ParseRunSpecJson(
      R"({"particles": 100, "resources": {"timeLimit": "an hour"}})", &spec, &error));
}

TEST(SpecResourcesJsonTest, ApplyDefaultsLeavesResourcesAlone) {
  EXPECT_FALSE(ApplyDefaults(MinimalSpec()).has_resources());
  RunSpec spec = MinimalSpec();
  spec.mutable_resources()->set_cores(3);
  const RunSpec full = ApplyDefaults(spec);
  EXPECT_EQ(full.resources().cores(), 3);
  EXPECT_FALSE(full.resources().has_memory_mb());
  EXPECT_FALSE(full.resources().has_time_limit());
}

// ---- Estimates ------------------------------------------------------------------------------

TEST(SpecResourcesEstimateTest, CoresByParticleCount) {
  EXPECT_EQ(EstimateCores(1), 1);
  EXPECT_EQ(EstimateCores(19999), 1);
  EXPECT_EQ(EstimateCores(20000), 2);
  EXPECT_EQ(EstimateCores(199999), 2);
  EXPECT_EQ(EstimateCores(200000), 4);
  EXPECT_EQ(EstimateCores(1999999), 4);
  EXPECT_EQ(EstimateCores(2000000), 8);
  EXPECT_EQ(EstimateCores(kMaxParticles), 8);
}

TEST(SpecResourcesEstimateTest, EveryFieldIsSetAndValid) {
  for (const auto method : {granq::v1::MINIMUM_IMAGE, granq::v1::EWALD, granq::v1::PPPM}) {
    for (const int64_t n : {1, 1000, 100000}) {
      RunSpec spec = GasSpec(n, method);
      const granq::v1::Resources r = EstimateResources(spec);
      EXPECT_TRUE(r.has_cores() && r.has_memory_mb() && r.has_time_limit());
      EXPECT_EQ(r.cores(), EstimateCores(n));
      EXPECT_GE(r.memory_mb(), kMinEstimatedMemoryMb);
      EXPECT_EQ(r.time_limit().nanos(), 0);
      EXPECT_EQ(r.time_limit().seconds() % 60, 0);
      *spec.mutable_resources() = r;
      EXPECT_TRUE(ValidateRunSpec(spec).empty()) << Describe(ValidateRunSpec(spec));
    }
  }
}

TEST(SpecResourcesEstimateTest, MonotoneInParticles) {
  for (const auto method : {granq::v1::MINIMUM_IMAGE, granq::v1::EWALD, granq::v1::PPPM}) {
    double bytes = 0.0, seconds = 0.0;
    int64_t memory_mb = 0, limit = 0;
    int cores = 0;
    for (const int64_t n : {100, 1000, 3000, 10000, 30000, 100000, 300000, 1000000}) {
      SCOPED_TRACE(granq::v1::CoulombMethod_Name(method) + " N = " + std::to_string(n));
      const RunSpec spec = GasSpec(n, method);
      const granq::v1::Resources r = EstimateResources(spec);
      EXPECT_GT(EstimatePeakBytes(spec, 1), bytes);
      EXPECT_GT(EstimateSeconds(spec, 1), seconds);
      EXPECT_GE(r.memory_mb(), memory_mb);
      EXPECT_GE(r.time_limit().seconds(), limit);
      EXPECT_GE(r.cores(), cores);
      bytes = EstimatePeakBytes(spec, 1);
      seconds = EstimateSeconds(spec, 1);
      memory_mb = r.memory_mb();
      limit = r.time_limit().seconds();
      cores = r.cores();
    }
    EXPECT_GT(memory_mb, kMinEstimatedMemoryMb);  // 10^6 particles are above the floor
  }
}

TEST(SpecResourcesEstimateTest, PppmNeedsAtLeastTheMemoryOfMinimumImage) {
  for (const int64_t n : {1000, 10000, 100000, 1000000}) {
    SCOPED_TRACE("N = " + std::to_string(n));
    const RunSpec pppm = GasSpec(n, granq::v1::PPPM);
    const RunSpec minimum_image = GasSpec(n, granq::v1::MINIMUM_IMAGE);
    EXPECT_GE(EstimatePeakBytes(pppm, 1), EstimatePeakBytes(minimum_image, 1));
    EXPECT_GE(EstimateResources(pppm).memory_mb(), EstimateResources(minimum_image).memory_mb());
  }
  // A finer accuracy takes a finer mesh.
  RunSpec fine = GasSpec(100000, granq::v1::PPPM);
  fine.mutable_coulomb()->set_accuracy(1e-6);
  EXPECT_GT(EstimatePeakBytes(fine, 1), EstimatePeakBytes(GasSpec(100000, granq::v1::PPPM), 1));
}

TEST(SpecResourcesEstimateTest, UnchargedRunsNeedNoSolverMemory) {
  RunSpec spec = GasSpec(100000, granq::v1::PPPM);
  spec.set_charge(0.0);
  RunSpec minimum_image = spec;
  minimum_image.mutable_coulomb()->set_method(granq::v1::MINIMUM_IMAGE);
  EXPECT_EQ(EstimatePeakBytes(spec, 1), EstimatePeakBytes(minimum_image, 1));
  EXPECT_LT(EstimatePeakBytes(spec, 1), EstimatePeakBytes(GasSpec(100000, granq::v1::PPPM), 1));
}

TEST(SpecResourcesEstimateTest, StepsFromStopStepsOrFixedTimeStep) {
  RunSpec spec = GasSpec(1000, granq::v1::PPPM, 500);
  EXPECT_EQ(EstimateSteps(spec), 500);
  spec.mutable_stop()->set_time(1.0);  // adaptive dt: stop.steps is the bound
  EXPECT_EQ(EstimateSteps(spec), 500);
  spec.set_time_step(0.01);  // 100 steps to t = 1
  EXPECT_EQ(EstimateSteps(spec), 100);
  spec.mutable_stop()->clear_steps();
  EXPECT_EQ(EstimateSteps(spec), 100);
  spec.set_time_step(0.3);  // rounded up
  EXPECT_EQ(EstimateSteps(spec), 4);
  spec.set_time_step(0.0);
  EXPECT_EQ(EstimateSteps(spec), -1);
  EXPECT_EQ(EstimateSeconds(spec, 1), -1.0);
}

TEST(SpecResourcesEstimateTest, TimeLimitFloorCapAndUnknownSteps) {
  // A short run: the 10 minute floor.
  EXPECT_EQ(EstimateResources(GasSpec(100, granq::v1::PPPM, 10)).time_limit().seconds(), 600);
  // An endless one: the 7 day cap.
  EXPECT_EQ(EstimateResources(GasSpec(1000000, granq::v1::MINIMUM_IMAGE, 1000000000))
                .time_limit()
                .seconds(),
            7 * 86400);
  EXPECT_EQ(EstimateResources(GasSpec(100, granq::v1::PPPM, kMaxStopSteps)).time_limit().seconds(),
            7 * 86400);
  // Adaptive time step and a stop on time, or on temperature only: 24 h.
  RunSpec adaptive = GasSpec(1000000, granq::v1::PPPM);
  adaptive.mutable_stop()->clear_steps();
  adaptive.mutable_stop()->set_time(100.0);
  EXPECT_EQ(EstimateResources(adaptive).time_limit().seconds(), 86400);
  adaptive.mutable_stop()->clear_time();
  adaptive.mutable_stop()->set_temperature(0.1);
  EXPECT_EQ(EstimateResources(adaptive).time_limit().seconds(), 86400);
  adaptive.set_time_step(1e-3);  // a fixed step, but no stop on time: still unknown
  EXPECT_EQ(EstimateResources(adaptive).time_limit().seconds(), 86400);
  // In between: three times the estimate, rounded up to whole minutes.
  const RunSpec middle = GasSpec(100000, granq::v1::PPPM, 20000);
  const double seconds = EstimateSeconds(middle, EstimateCores(100000));
  const int64_t limit = EstimateResources(middle).time_limit().seconds();
  ASSERT_GT(3 * seconds, 600.0);
  ASSERT_LT(3 * seconds, 7 * 86400.0);
  EXPECT_EQ(limit % 60, 0);
  EXPECT_GE(limit, 3 * seconds);
  EXPECT_LT(limit, 3 * seconds + 60);
}

TEST(SpecResourcesEstimateTest, MoreCoresShortenTheTime) {
  const RunSpec spec = GasSpec(100000, granq::v1::PPPM, 100000);
  EXPECT_LT(EstimateSeconds(spec, 4), EstimateSeconds(spec, 1));
  RunSpec one = spec, four = spec;
  one.mutable_resources()->set_cores(1);
  four.mutable_resources()->set_cores(4);
  EXPECT_EQ(EstimateResources(one).cores(), 1);
  EXPECT_GT(EstimateResources(one).time_limit().seconds(),
            EstimateResources(four).time_limit().seconds());
}

TEST(SpecResourcesEstimateTest, ContinuingARunWithoutABoxTakesTheLargestTables) {
  RunSpec spec = GasSpec(100000, granq::v1::PPPM);
  spec.clear_packing_fraction();
  spec.mutable_initial()->mutable_from_run()->set_run_id("r0123456789ab");
  ASSERT_TRUE(ValidateRunSpec(spec).empty()) << Describe(ValidateRunSpec(spec));
  RunSpec with_box = GasSpec(100000, granq::v1::PPPM);
  with_box.mutable_initial()->mutable_from_run()->set_run_id("r0123456789ab");
  EXPECT_GE(EstimatePeakBytes(spec, 1), EstimatePeakBytes(with_box, 1));
  // The snapshot read at the start counts.
  EXPECT_GT(EstimatePeakBytes(with_box, 1), EstimatePeakBytes(GasSpec(100000, granq::v1::PPPM), 1));
}

TEST(SpecResourcesEstimateTest, GrWindowCounts) {
  RunSpec spec = GasSpec(1000, granq::v1::MINIMUM_IMAGE);
  spec.mutable_output()->set_rdf_bins(100000);
  spec.mutable_output()->set_rdf_window(100000);
  // 10^10 int64 counters: 80 GB.
  EXPECT_GT(EstimatePeakBytes(spec, 1), 8e10);
  spec.mutable_output()->set_rdf_every(0);
  EXPECT_LT(EstimatePeakBytes(spec, 1), 1e8);
}

// ---- FillResources --------------------------------------------------------------------------

// The time of g(r) follows its pairs: those within r_max on linked cells (the default r_max,
// 4 mean spacings, holds the same number per particle at every N), else all N (N - 1) / 2.
TEST(SpecResourcesEstimateTest, GrTimeFollowsThePairsWithinItsRange) {
  auto rdf_seconds = [](RunSpec spec) {
    spec.mutable_output()->set_rdf_every(1);
    const double with = EstimateSeconds(spec, 1);
    spec.mutable_output()->set_rdf_every(0);
    return with - EstimateSeconds(spec, 1);
  };
  const double pppm_5 = rdf_seconds(GasSpec(100000, granq::v1::PPPM));
  const double pppm_6 = rdf_seconds(GasSpec(1000000, granq::v1::PPPM));
  EXPECT_NEAR(pppm_6 / pppm_5, 10.0, 1e-6);
  // Minimum image with charge keeps L/2 (its forces sum all pairs anyway).
  const double all_4 = rdf_seconds(GasSpec(10000, granq::v1::MINIMUM_IMAGE));
  const double all_5 = rdf_seconds(GasSpec(100000, granq::v1::MINIMUM_IMAGE));
  EXPECT_NEAR(all_5 / all_4, 1e5 * (1e5 - 1) / (1e4 * (1e4 - 1)), 1e-6);
  // r_max = L/2 asked for: all pairs, about 60 times the default's cost at N = 10^5.
  RunSpec half = GasSpec(100000, granq::v1::PPPM);
  half.mutable_output()->set_rdf_max_distance(0.5 * granq::kinetics::BoxLength(100000, 1.0, 0.1));
  ASSERT_TRUE(ValidateRunSpec(half).empty()) << Describe(ValidateRunSpec(half));
  EXPECT_GT(rdf_seconds(half), 30.0 * pppm_5);
  // Continuing a run without a box: the dearest of the boxes it may have.
  RunSpec no_box = GasSpec(100000, granq::v1::PPPM);
  no_box.clear_packing_fraction();
  no_box.mutable_output()->clear_rdf_max_distance();
  no_box.mutable_initial()->mutable_from_run()->set_run_id("r0123456789ab");
  EXPECT_GE(rdf_seconds(no_box), pppm_5 * (1.0 - 1e-9));
}

TEST(SpecResourcesFillTest, FillsUnsetFieldsAndCapsTheCores) {
  RunSpec spec = GasSpec(1000000, granq::v1::PPPM);  // estimate: 4 cores
  RunSpec uncapped = spec;
  FillResources(&uncapped, 0);
  EXPECT_EQ(uncapped.resources().cores(), 4);
  EXPECT_EQ(uncapped.resources().SerializeAsString(), EstimateResources(spec).SerializeAsString());
  RunSpec roomy = spec;
  FillResources(&roomy, 16);
  EXPECT_EQ(roomy.resources().cores(), 4);

  RunSpec capped = spec;
  FillResources(&capped, 2);
  EXPECT_EQ(capped.resources().cores(), 2);
  // Memory and time are those of the cores the run gets.
  RunSpec two = spec;
  two.mutable_resources()->set_cores(2);
  EXPECT_EQ(capped.resources().SerializeAsString(), EstimateResources(two).SerializeAsString());
  EXPECT_GE(capped.resources().time_limit().seconds(), uncapped.resources().time_limit().seconds());
  EXPECT_TRUE(ValidateRunSpec(capped).empty()) << Describe(ValidateRunSpec(capped));
}

TEST(SpecResourcesFillTest, KeepsGivenFields) {
  RunSpec spec = GasSpec(1000000, granq::v1::PPPM);
  spec.mutable_resources()->set_cores(16);  // above the cap: kept (granqd refuses it)
  spec.mutable_resources()->set_memory_mb(1234);
  spec.mutable_resources()->mutable_time_limit()->set_seconds(3600);
  spec.mutable_resources()->mutable_time_limit()->set_nanos(5);
  const std::string given = spec.resources().SerializeAsString();
  FillResources(&spec, 2);
  EXPECT_EQ(spec.resources().SerializeAsString(), given);

  // One field given, the others filled.
  RunSpec partial = GasSpec(1000000, granq::v1::PPPM);
  partial.mutable_resources()->set_memory_mb(1234);
  FillResources(&partial, 2);
  EXPECT_EQ(partial.resources().memory_mb(), 1234);
  EXPECT_EQ(partial.resources().cores(), 2);
  EXPECT_TRUE(partial.resources().has_time_limit());

  RunSpec time_only = GasSpec(100, granq::v1::PPPM);
  time_only.mutable_resources()->mutable_time_limit()->set_seconds(120);
  FillResources(&time_only, 0);
  EXPECT_EQ(time_only.resources().time_limit().seconds(), 120);
  EXPECT_EQ(time_only.resources().cores(), 1);
  EXPECT_EQ(time_only.resources().memory_mb(), kMinEstimatedMemoryMb);
}

// ---- The memory estimate against the engine ---------------------------------------------------

// This process's "VmRSS" or "VmHWM" (peak) from /proc/self/status, in bytes (-1 if unknown).
double StatusBytes(const std::string& key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::stod(line.substr(key.size() + 1)) * 1024.0;
  }
  return -1.0;
}

// Resets VmHWM to the current RSS (Linux: "5" to /proc/self/clear_refs).
bool ResetPeak() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  out.close();
  return out.good();
}

// The estimate, less what it counts for a process without particles, exceeds the growth of the
// peak RSS while a Simulation of 20000 charged spheres is built, steps and writes its snapshot
// and checkpoint, for each method.
TEST(SpecResourcesEstimateTest, MemoryEstimateExceedsTheEnginesMeasuredPeak) {
  RunSpec empty;
  empty.set_particles(1);
  empty.set_packing_fraction(0.1);
  empty.mutable_stop()->set_steps(2);
  empty = ApplyDefaults(empty);
  for (const auto method : {granq::v1::MINIMUM_IMAGE, granq::v1::EWALD, granq::v1::PPPM}) {
    SCOPED_TRACE(granq::v1::CoulombMethod_Name(method));
    const RunSpec spec = GasSpec(20000, method, 2);
    const double estimate = EstimatePeakBytes(spec, 1) - EstimatePeakBytes(empty, 1);
    // The previous method's memory, freed, goes back to the system first, or this one would
    // reuse it without growing the RSS.
    malloc_trim(0);
    if (!ResetPeak()) GTEST_SKIP() << "/proc/self/clear_refs is not writable";
    const double before = StatusBytes("VmRSS");
    ASSERT_GT(before, 0.0);
    double growth = 0.0;
    {
      SimulationConfig config = ToSimulationConfig(spec);
      Simulation simulation(std::move(config));
      simulation.Step();
      simulation.Step();
      const Snapshot snapshot = simulation.TakeSnapshot();
      (void)snapshot;
      const std::string checkpoint = simulation.SaveCheckpoint();
      ASSERT_FALSE(checkpoint.empty());
      growth = StatusBytes("VmHWM") - before;
    }
    EXPECT_GT(growth, 1e6);  // the measurement sees the engine at all
    std::printf("%s: estimated %.0f B, measured %.0f B\n",
                granq::v1::CoulombMethod_Name(method).c_str(), estimate, growth);
    EXPECT_GT(estimate, growth) << "estimated " << estimate << " B, measured " << growth << " B";
  }
}

}  // namespace
}  // namespace granq::spec
