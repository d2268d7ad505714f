// Stop requests inside long computations (granq/interrupt.h): a g(r) sample and the
// construction of a run end within a second of the request, leaving nothing half done, and
// DriveRun ends a run whose outputs were interrupted as a cancel or a suspend says.
#include "granq/interrupt.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "granq/observe/radial_distribution.h"
#include "granq/random.h"
#include "granq/run_driver.h"
#include "granq/simulation.h"
#include "test_support.h"

namespace granq {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Sets `flag` after `delay` on a thread of its own, and records when.
class DelayedStop {
 public:
  DelayedStop(std::atomic<bool>& flag, std::chrono::milliseconds delay)
      : thread_([this, &flag, delay] {
          std::this_thread::sleep_for(delay);
          set_at_ = Clock::now();
          set_.store(true);
          flag.store(true);
        }) {}
  ~DelayedStop() { thread_.join(); }
  bool set() const { return set_.load(); }
  Clock::time_point set_at() const { return set_at_; }

 private:
  Clock::time_point set_at_;
  std::atomic<bool> set_{false};
  std::thread thread_;
};

Eigen::ArrayX3d UniformPositions(int n, double length) {
  Random rng(7, RandomPurpose::kPlacement);
  Eigen::ArrayX3d r(n, 3);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) r(i, k) = length * rng.Uniform();
  return r;
}

TEST(Interrupt, TokenIsSetByEitherFlagAndScopesNest) {
  std::atomic<bool> a{false}, b{false};
  EXPECT_FALSE(StopToken().requested());
  EXPECT_FALSE(CurrentStopToken().requested());
  {
    const ScopedStopToken outer{StopToken(&a, &b)};
    EXPECT_NO_THROW(CheckStop());
    b = true;
    EXPECT_THROW(CheckStop(), Interrupted);
    {
      const ScopedStopToken inner{StopToken()};
      EXPECT_NO_THROW(CheckStop());
    }
    EXPECT_THROW(CheckStop(), Interrupted);
  }
  EXPECT_NO_THROW(CheckStop());
  // Other threads have tokens of their own.
  const ScopedStopToken scope{StopToken(&b)};
  bool other_thread_stopped = true;
  std::thread([&] { other_thread_stopped = CurrentStopToken().requested(); }).join();
  EXPECT_FALSE(other_thread_stopped);
}

TEST(Interrupt, RequestBeforeASampleThrowsAndLeavesTheAccumulator) {
  const PeriodicBox box{10.0};
  const Eigen::ArrayX3d r = UniformPositions(500, box.length);
  RadialDistribution rdf(500, box, 20, 3, 0.0, 1);
  rdf.Accumulate(r, 1);
  const RadialDistribution::Accumulator before = rdf.accumulator();
  std::atomic<bool> stop{true};
  EXPECT_THROW(rdf.Accumulate(r, 2, StopToken(&stop)), Interrupted);
  EXPECT_EQ(rdf.accumulator().samples_taken, before.samples_taken);
  EXPECT_EQ(rdf.accumulator().total, before.total);
  EXPECT_EQ(rdf.accumulator().ring, before.ring);
  // The token of the thread is the default.
  const ScopedStopToken scope{StopToken(&stop)};
  EXPECT_THROW(rdf.Accumulate(r, 1), Interrupted);
  EXPECT_EQ(rdf.accumulator().samples_taken, 1);
}

// All pairs of 80000 particles (3.2e9) take several seconds; the request ends the sample
// within a second (the loop polls once per particle row), the accumulator untouched.
TEST(Interrupt, RequestDuringALongSampleEndsItWithinASecond) {
  const int n = 80000;
  const PeriodicBox box{80.0};
  const Eigen::ArrayX3d r = UniformPositions(n, box.length);
  for (const int threads : {1, 2}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    RadialDistribution rdf(n, box, 50, 0, 0.0, threads);
    ASSERT_FALSE(rdf.uses_cells());
    std::atomic<bool> stop{false};
    const auto start = Clock::now();
    {
      DelayedStop request(stop, std::chrono::milliseconds(300));
      EXPECT_THROW(rdf.Accumulate(r, threads, StopToken(&stop)), Interrupted)
          << "the sample ended in " << SecondsSince(start) << " s, before the request";
      ASSERT_TRUE(request.set());
      EXPECT_LT(SecondsSince(request.set_at()), 1.0);
    }
    EXPECT_EQ(rdf.accumulator().samples_taken, 0);
    for (const int64_t count : rdf.accumulator().total) EXPECT_EQ(count, 0);
  }
}

// Building a run at packing fraction 0.35 (a lattice melted by 200 Monte Carlo sweeps) takes
// seconds at N = 50000: the placement polls the token of the constructing thread.
TEST(Interrupt, RequestDuringConstructionEndsItWithinASecond) {
  SimulationConfig c;
  c.particles = 50000;
  c.packing_fraction = 0.35;
  c.seed = 3;
  std::atomic<bool> stop{false};
  const ScopedStopToken scope{StopToken(&stop)};
  DelayedStop request(stop, std::chrono::milliseconds(300));
  const auto start = Clock::now();
  EXPECT_THROW(Simulation{c}, Interrupted)
      << "construction took " << SecondsSince(start) << " s, before the request";
  ASSERT_TRUE(request.set());
  EXPECT_LT(SecondsSince(request.set_at()), 1.0);
}

// A run whose every g(r) sample is all pairs of 60000 particles (seconds each).
SimulationConfig LongSampleRun() {
  SimulationConfig c;
  c.particles = 60000;
  c.packing_fraction = 0.1;
  c.seed = 5;
  c.stop.steps = 3;
  c.output.telemetry_every = 1;
  c.output.rdf_every = 1;
  c.output.rdf_bins = 20;
  c.output.rdf_max_distance = 0.5 * BoxLength(c);
  c.threads = 2;
  return c;
}

// Sets a control flag 200 ms after the telemetry of step 1, i.e. during that step's g(r).
class StopAfterFirstStep : public testing::RecordingSink {
 public:
  explicit StopAfterFirstStep(std::atomic<bool>& flag) : flag_(flag) {}
  void OnTelemetry(const TelemetrySample& s) override {
    RecordingSink::OnTelemetry(s);
    if (s.step == 1 && !request_) {
      request_ = std::make_unique<DelayedStop>(flag_, std::chrono::milliseconds(200));
    }
  }
  std::unique_ptr<DelayedStop> request_;

 private:
  std::atomic<bool>& flag_;
};

TEST(Interrupt, SuspendDuringASampleEndsTheRunWithoutACheckpoint) {
  Simulation sim(LongSampleRun());
  RunControl control;
  StopAfterFirstStep sink(control.suspend);
  EXPECT_EQ(DriveRun(sim, sink, &control), RunOutcome::kSuspended);
  ASSERT_TRUE(sink.request_ && sink.request_->set());
  EXPECT_LT(SecondsSince(sink.request_->set_at()), 1.0);
  // Step 1's telemetry is out, its g(r) and checkpoint are not: the last checkpoint (here none)
  // is where the run resumes, and step 1 is emitted again.
  ASSERT_EQ(sink.telemetry.size(), 2u);
  EXPECT_EQ(sink.telemetry.back().step, 1);
  EXPECT_TRUE(sink.rdf.empty());
  EXPECT_TRUE(sink.checkpoint_steps.empty());
  EXPECT_EQ(sim.rdf_samples(), 0);
}

TEST(Interrupt, CancelDuringASampleEndsTheRunAsBetweenSteps) {
  Simulation sim(LongSampleRun());
  RunControl control;
  StopAfterFirstStep sink(control.cancel);
  EXPECT_EQ(DriveRun(sim, sink, &control), RunOutcome::kCancelled);
  ASSERT_TRUE(sink.request_ && sink.request_->set());
  EXPECT_LT(SecondsSince(sink.request_->set_at()), 1.0);
  // The step's sample, once, then a checkpoint of the step without its g(r) sample.
  ASSERT_EQ(sink.telemetry.size(), 2u);
  EXPECT_EQ(sink.telemetry.back().step, 1);
  EXPECT_TRUE(sink.rdf.empty());
  EXPECT_EQ(sink.checkpoint_steps, std::vector<int64_t>{1});
  EXPECT_EQ(sim.rdf_samples(), 0);
}

}  // namespace
}  // namespace granq
