// JobManager in-process (server/service/job_manager.h, docs/service.md), each test with its own
// temporary data dir and small, fast runs under minimum image: a run's telemetry is contiguous
// from seq 0 and the engine's, bit for bit, as are its g(r) and last snapshot; validation errors
// name the fields; the node's quotas; cancels of queued and running runs (and of a run still
// being built, stopped within a second, as by a shutdown); owners, and their
// enforcement by SimulationService over an in-process gRPC channel; idempotent submits; a
// Shutdown and a new manager on the same data dir resume a running run without a gap or a
// duplicate; ReadTelemetry of ended, queued and unknown runs; the data dir lock.
#include "service/job_manager.h"

#include <google/protobuf/util/time_util.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "engine_rows.h"
#include "granq/formats/extended_xyz.h"
#include "granq/io/output_directory.h"
#include "granq/run_driver.h"
#include "granq/simulation.h"
#include "granq/v1/simulation_service.grpc.pb.h"
#include "in_process_service.h"
#include "service/auth.h"
#include "service/log.h"
#include "service/simulation_service.h"
#include "spec/convert.h"
#include "wire/spec_json.h"

namespace granq::server {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using RunProto = granq::v1::Run;
using granq::v1::RunSpec;
using granq::v1::RunState;
using granq::v1::TelemetrySample;
using granq_test::EngineRows;
using granq_test::Rows;
using std::chrono::milliseconds;

// Generous: a loaded 2-core machine may run other builds and tests beside this one.
constexpr auto kDeadline = std::chrono::seconds(60);

// 100 charged spheres, 1000 steps: 51 samples (every 20 steps), g(r) every 250 steps,
// snapshots at steps 0, 500 and 1000. Well under a second.
constexpr char kSpec[] = R"({"name": "manager-test", "particles": 100, "packingFraction": 0.1,
  "mass": 2.5, "charge": 0.5, "restitution": 0.9, "seed": 7, "stop": {"steps": 1000},
  "output": {"telemetryEvery": 20, "rdfEvery": 250, "snapshotEvery": 500}})";
constexpr int64_t kSpecSamples = 51;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

RunSpec Spec(const std::string& json = kSpec) {
  RunSpec spec;
  std::string error;
  if (!granq::wire::ParseRunSpecJson(json, &spec, &error)) {
    ADD_FAILURE() << error;
  }
  return spec;
}

// kSpec that runs for ever (10^9 steps), to be cancelled or interrupted.
RunSpec LongSpec() {
  RunSpec spec = Spec();
  spec.mutable_stop()->set_steps(1'000'000'000);
  return spec;
}

bool AnyOwner(const std::string&) { return true; }

// The engine run directly on a spec: the reference every manager path must reproduce.
struct EngineRun {
  std::vector<std::string> rows;
  granq::RadialDistributionFrame rdf;
  std::vector<granq::RadialDistributionFrame> rdf_frames;  // every frame, in order
  std::vector<granq::Snapshot> snapshots;
};

EngineRun RunEngine(const RunSpec& spec) {
  granq::Simulation sim(granq::spec::ToSimulationConfig(spec));
  struct Sink : granq::RunSink {
    EngineRun out;
    void OnTelemetry(const granq::TelemetrySample& s) override {
      out.rows.push_back(granq::TelemetryCsvRow(s));
    }
    void OnRadialDistribution(const granq::RadialDistributionFrame& f) override {
      out.rdf = f;
      out.rdf_frames.push_back(f);
    }
    void OnSnapshot(const granq::Snapshot& s) override { out.snapshots.push_back(s); }
  } sink;
  granq::DriveRun(sim, sink);
  return sink.out;
}

class JobManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SetLogLevel(LogLevel::kWarning);  // keeps the output to what goes wrong
    std::string pattern = (fs::temp_directory_path() / "granq_job_manager_test_XXXXXX").string();
    ASSERT_NE(mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
    data_dir_ = dir_ / "data";
  }
  void TearDown() override {
    manager_.reset();
    SetLogLevel(LogLevel::kInfo);
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }

  ManagerOptions Options(int workers = 1) const {
    ManagerOptions options;
    options.data_dir = data_dir_;
    options.workers = workers;
    options.min_free_bytes = 0;  // a nearly full /tmp must not refuse the test's runs
    return options;
  }
  // A new manager on the data dir (the previous one destroyed first: it holds the lock).
  JobManager& Make(ManagerOptions options, bool start = true) {
    manager_.reset();
    manager_ = std::make_unique<JobManager>(std::move(options));
    if (start) manager_->Start();
    return *manager_;
  }
  JobManager& Make(int workers = 1) { return Make(Options(workers)); }

  // Submits for `owner` and expects success.
  RunProto Submit(const RunSpec& spec, const std::string& owner = "alice",
                  const std::string& request_id = "") {
    auto result = manager_->Submit(spec, owner, request_id, AnyOwner);
    EXPECT_TRUE(result.ok()) << result.status.message;
    return result.value;
  }

  RunProto Get(const std::string& id) {
    auto result = manager_->Get(id);
    EXPECT_TRUE(result.ok()) << result.status.message;
    return result.value;
  }

  // Polls the run until `done` holds or the deadline passes; returns the last state seen.
  RunProto WaitFor(const std::string& id, const std::function<bool(const RunProto&)>& done) {
    const auto deadline = Clock::now() + kDeadline;
    RunProto run;
    while (Clock::now() < deadline) {
      auto result = manager_->Get(id);
      if (!result.ok()) {
        ADD_FAILURE() << result.status.message;
        return run;
      }
      run = result.value;
      if (done(run)) return run;
      std::this_thread::sleep_for(milliseconds(5));
    }
    ADD_FAILURE() << "run " << id << " timed out in state " << RunState_Name(run.state())
                  << " at step " << run.step();
    return run;
  }
  RunProto WaitForState(const std::string& id, RunState state) {
    return WaitFor(id, [state](const RunProto& r) { return r.state() == state; });
  }
  // Running, with at least `samples` samples stored.
  RunProto WaitRunning(const std::string& id, int64_t samples = 1) {
    return WaitFor(id, [samples](const RunProto& r) {
      return r.state() == granq::v1::RUNNING && r.telemetry_samples() >= samples;
    });
  }

  // Follows the run's telemetry from `from_seq` as a stream does, until the end (or `max`
  // samples); `state` gets the final state.
  std::vector<TelemetrySample> Follow(const std::string& id, int64_t from_seq = 0,
                                      RunState* state = nullptr, int64_t max = -1) {
    std::vector<TelemetrySample> samples;
    const auto deadline = Clock::now() + kDeadline;
    int64_t next = from_seq;
    while (Clock::now() < deadline && (max < 0 || static_cast<int64_t>(samples.size()) < max)) {
      TelemetryEnd end;
      auto batch = manager_->ReadTelemetry(id, next, 97, milliseconds(200), &end);
      if (!batch.ok()) {
        ADD_FAILURE() << batch.status.message;
        break;
      }
      if (end.ended) {
        EXPECT_TRUE(batch.value.empty());
        if (state != nullptr) *state = end.state;
        return samples;
      }
      for (auto& s : batch.value) {
        if (max >= 0 && static_cast<int64_t>(samples.size()) >= max) break;
        samples.push_back(std::move(s));
      }
      if (!samples.empty()) next = samples.back().seq() + 1;
    }
    if (max < 0) ADD_FAILURE() << "the telemetry of run " << id << " did not end in time";
    return samples;
  }

  static void ExpectContiguousFrom0(const std::vector<TelemetrySample>& samples) {
    for (size_t k = 0; k < samples.size(); ++k) {
      ASSERT_EQ(samples[k].seq(), static_cast<int64_t>(k)) << "at index " << k;
    }
  }

  fs::path dir_, data_dir_;
  std::unique_ptr<JobManager> manager_;
};

TEST_F(JobManagerTest, ARunSucceedsWithTheEnginesTelemetryBitForBit) {
  Make();
  const RunProto submitted = Submit(Spec());
  EXPECT_EQ(submitted.state(), granq::v1::QUEUED);
  EXPECT_EQ(submitted.owner(), "alice");
  EXPECT_FALSE(submitted.id().empty());
  EXPECT_TRUE(submitted.has_submit_time());
  // The reply holds the spec as stored, defaults applied.
  EXPECT_EQ(submitted.spec().particles(), 100);
  EXPECT_TRUE(submitted.spec().has_diameter());
  EXPECT_TRUE(submitted.spec().output().has_checkpoint_every());

  RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
  const auto samples = Follow(submitted.id(), 0, &state);  // live, then from the store
  EXPECT_EQ(state, granq::v1::SUCCEEDED);
  ASSERT_EQ(static_cast<int64_t>(samples.size()), kSpecSamples);
  ExpectContiguousFrom0(samples);
  EXPECT_EQ(samples.back().step(), 1000);
  EXPECT_DOUBLE_EQ(samples.back().progress(), 1.0);

  const RunProto done = Get(submitted.id());
  EXPECT_EQ(done.state(), granq::v1::SUCCEEDED);
  EXPECT_EQ(done.step(), 1000);
  EXPECT_DOUBLE_EQ(done.progress(), 1.0);
  EXPECT_EQ(done.telemetry_samples(), kSpecSamples);
  EXPECT_TRUE(done.has_start_time());
  EXPECT_TRUE(done.has_finish_time());
  EXPECT_TRUE(done.error().empty());
  EXPECT_EQ(done.coulomb().method(), "minimum_image");
  EXPECT_EQ(done.temperature(), samples.back().temperature());

  EXPECT_EQ(Rows(samples), EngineRows(done.spec()));
  EXPECT_EQ(Rows(samples), RunEngine(done.spec()).rows);
}

TEST_F(JobManagerTest, ReadTelemetryOfAnEndedRunComesFromTheStoreAndThenSaysItEnded) {
  Make();
  const RunProto run = Submit(Spec());
  WaitForState(run.id(), granq::v1::SUCCEEDED);
  const auto all = Follow(run.id());
  ASSERT_EQ(static_cast<int64_t>(all.size()), kSpecSamples);

  TelemetryEnd end;
  auto page = manager_->ReadTelemetry(run.id(), 0, 10, milliseconds(0), &end);
  ASSERT_TRUE(page.ok());
  EXPECT_FALSE(end.ended);
  ASSERT_EQ(page.value.size(), 10u);
  ExpectContiguousFrom0(page.value);
  page = manager_->ReadTelemetry(run.id(), 45, 100, milliseconds(0), &end);
  ASSERT_TRUE(page.ok());
  ASSERT_EQ(page.value.size(), 6u);
  EXPECT_EQ(page.value.front().seq(), 45);
  EXPECT_EQ(page.value.back().seq(), 50);
  EXPECT_EQ(Rows(page.value), Rows({all.begin() + 45, all.end()}));
  // Past the last sample: the end, at once, whatever the wait.
  for (int64_t from : {kSpecSamples, kSpecSamples + 1000}) {
    const auto start = Clock::now();
    page = manager_->ReadTelemetry(run.id(), from, 100, std::chrono::seconds(30), &end);
    EXPECT_LT(Clock::now() - start, std::chrono::seconds(10));
    ASSERT_TRUE(page.ok());
    EXPECT_TRUE(page.value.empty());
    EXPECT_TRUE(end.ended);
    EXPECT_EQ(end.state, granq::v1::SUCCEEDED);
  }
  // Bad arguments.
  page = manager_->ReadTelemetry(run.id(), -1, 100, milliseconds(0), &end);
  EXPECT_EQ(page.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(page.status.message, "from_seq")) << page.status.message;
  page = manager_->ReadTelemetry("r000000000000", 0, 100, milliseconds(0), &end);
  EXPECT_EQ(page.status.code, StatusCode::kNotFound);
  // A new manager on the same data dir reads the same telemetry from the store.
  Make();
  EXPECT_EQ(Rows(Follow(run.id())), Rows(all));
  EXPECT_EQ(Get(run.id()).state(), granq::v1::SUCCEEDED);
}

TEST_F(JobManagerTest, ReadTelemetryOfAQueuedRunWaitsAndDoesNotEnd) {
  Make(Options(), /*start=*/false);  // no worker: the run stays queued
  const RunProto run = Submit(Spec());
  TelemetryEnd end;
  const auto start = Clock::now();
  auto page = manager_->ReadTelemetry(run.id(), 0, 100, milliseconds(150), &end);
  EXPECT_GE(Clock::now() - start, milliseconds(140));
  ASSERT_TRUE(page.ok());
  EXPECT_TRUE(page.value.empty());
  EXPECT_FALSE(end.ended);
  // Once it runs, the same reader gets everything.
  manager_->Start();
  RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
  const auto samples = Follow(run.id(), 0, &state);
  EXPECT_EQ(state, granq::v1::SUCCEEDED);
  EXPECT_EQ(static_cast<int64_t>(samples.size()), kSpecSamples);
}

TEST_F(JobManagerTest, GetRdfAndReadSnapshotOfAFinishedRunAreTheEngines) {
  Make();
  const RunProto run = Submit(Spec());
  const RunProto done = WaitForState(run.id(), granq::v1::SUCCEEDED);
  const EngineRun engine = RunEngine(done.spec());

  const auto rdf = manager_->GetRdf(run.id());
  ASSERT_TRUE(rdf.ok()) << rdf.status.message;
  EXPECT_EQ(rdf.value.run_id(), run.id());
  EXPECT_EQ(rdf.value.step(), 1000);
  EXPECT_EQ(rdf.value.step(), engine.rdf.step);
  EXPECT_EQ(rdf.value.samples(), engine.rdf.samples);
  EXPECT_EQ(rdf.value.samples(), 4);  // steps 250, 500, 750, 1000
  EXPECT_EQ(std::vector<double>(rdf.value.r().begin(), rdf.value.r().end()), engine.rdf.r);
  EXPECT_EQ(std::vector<double>(rdf.value.g().begin(), rdf.value.g().end()), engine.rdf.g);
  // Every frame is kept, in order of step, and each is the engine's average at that sample.
  ASSERT_EQ(engine.rdf_frames.size(), 4u);
  EXPECT_EQ(rdf.value.frames(), 4);
  EXPECT_EQ(rdf.value.frame(), 3);
  for (int k = 0; k < 4; ++k) {
    const auto frame = manager_->GetRdf(run.id(), k);
    ASSERT_TRUE(frame.ok()) << frame.status.message;
    EXPECT_EQ(frame.value.step(), 250 * (k + 1));
    EXPECT_EQ(frame.value.frame(), k);
    EXPECT_EQ(frame.value.samples(), engine.rdf_frames[k].samples);
    EXPECT_EQ(std::vector<double>(frame.value.g().begin(), frame.value.g().end()),
              engine.rdf_frames[k].g)
        << k;
  }
  for (int bad : {-1, 4}) {
    const auto frame = manager_->GetRdf(run.id(), bad);
    EXPECT_EQ(frame.status.code, StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(frame.status.message.find("4 g(r) frames (indices 0 .. 3"), std::string::npos)
        << frame.status.message;
  }

  const auto list = manager_->ListSnapshots(run.id());
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list.value.snapshots_size(), 3);
  ASSERT_EQ(engine.snapshots.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(list.value.snapshots(k).index(), k);
    EXPECT_EQ(list.value.snapshots(k).step(), 500 * k);
    EXPECT_EQ(list.value.snapshots(k).particles(), 100);
  }

  // The latest (-1), parsed, with the run's mass and charges, equal to the engine's last state.
  const auto latest = manager_->ReadSnapshot(run.id(), -1);
  ASSERT_TRUE(latest.ok()) << latest.status.message;
  EXPECT_EQ(latest.value.info.index(), 2);
  EXPECT_EQ(latest.value.info.step(), 1000);
  EXPECT_EQ(latest.value.info.particles(), 100);
  const granq::Snapshot& snapshot = latest.value.snapshot;
  const granq::Snapshot& last = engine.snapshots.back();
  EXPECT_EQ(snapshot.step, 1000);
  EXPECT_EQ(snapshot.mass, 2.5);
  ASSERT_EQ(snapshot.charge.size(), 100);
  EXPECT_TRUE((snapshot.charge == 0.5).all());
  EXPECT_EQ(snapshot.box_length, last.box_length);
  EXPECT_EQ(snapshot.diameter, 1.0);
  ASSERT_EQ(snapshot.position.rows(), 100);
  EXPECT_TRUE((snapshot.position == last.position).all());
  EXPECT_TRUE((snapshot.velocity == last.velocity).all());
  // The text is the stored file, and parses to the same snapshot.
  EXPECT_EQ(latest.value.xyz,
            granq::ReadFile(data_dir_ / "runs" / run.id() / "snapshots" / "000002.xyz"));
  EXPECT_TRUE((granq::FromExtendedXyz(latest.value.xyz).position == last.position).all());

  const auto first = manager_->ReadSnapshot(run.id(), 0);
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first.value.info.step(), 0);
  EXPECT_TRUE((first.value.snapshot.position == engine.snapshots.front().position).all());

  EXPECT_EQ(manager_->ReadSnapshot(run.id(), 7).status.code, StatusCode::kNotFound);
  EXPECT_EQ(manager_->ReadSnapshot("r000000000000", -1).status.code, StatusCode::kNotFound);
  EXPECT_EQ(manager_->GetRdf("r000000000000").status.code, StatusCode::kNotFound);
  EXPECT_EQ(manager_->ListSnapshots("r000000000000").status.code, StatusCode::kNotFound);
}

TEST_F(JobManagerTest, GetRdfAndReadSnapshotBeforeThereIsAnyAreFailedPrecondition) {
  Make(Options(), /*start=*/false);
  RunSpec no_rdf = Spec();
  no_rdf.mutable_output()->set_rdf_every(0);
  const RunProto queued = Submit(no_rdf);
  auto rdf = manager_->GetRdf(queued.id());
  EXPECT_EQ(rdf.status.code, StatusCode::kFailedPrecondition);
  EXPECT_TRUE(Contains(rdf.status.message, "rdfEvery")) << rdf.status.message;
  const RunProto other = Submit(Spec());
  rdf = manager_->GetRdf(other.id());
  EXPECT_EQ(rdf.status.code, StatusCode::kFailedPrecondition);
  EXPECT_TRUE(Contains(rdf.status.message, "250")) << rdf.status.message;
  const auto snapshot = manager_->ReadSnapshot(queued.id(), -1);
  EXPECT_EQ(snapshot.status.code, StatusCode::kFailedPrecondition);
  EXPECT_TRUE(Contains(snapshot.status.message, "no snapshot")) << snapshot.status.message;
  const auto list = manager_->ListSnapshots(queued.id());
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.snapshots_size(), 0);
}

TEST_F(JobManagerTest, InvalidSpecsAreInvalidArgumentNamingEveryFieldAndStoreNothing) {
  Make(Options(), /*start=*/false);
  auto result = manager_->Submit(Spec(R"({"particles": 0, "packingFraction": 0.9,
      "restitution": 2, "stop": {"time": -1}})"),
                                 "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument);
  for (const char* field : {"particles", "packingFraction", "restitution", "stop.time"}) {
    EXPECT_TRUE(Contains(result.status.message, field)) << result.status.message;
  }
  // No stop condition.
  result =
      manager_->Submit(Spec(R"({"particles": 10, "packingFraction": 0.1})"), "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(result.status.message, "stop")) << result.status.message;
  // Inline positions that overlap.
  result = manager_->Submit(Spec(R"({"particles": 2, "boxLength": 10,
      "initial": {"positions": [1, 1, 1, 1.5, 1, 1]}, "stop": {"steps": 1}})"),
                            "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(result.status.message, "initial.positions")) << result.status.message;
  // A request_id out of its alphabet.
  for (const std::string& id :
       {std::string("has space"), std::string(65, 'x'), std::string("a/b")}) {
    result = manager_->Submit(Spec(), "alice", id, AnyOwner);
    EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument) << id;
    EXPECT_TRUE(Contains(result.status.message, "request_id")) << result.status.message;
  }
  const auto list = manager_->List({}, std::nullopt);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 0);
  EXPECT_EQ(manager_->Node().runs_by_state.at("QUEUED"), 0);
}

TEST_F(JobManagerTest, QuotasRefuseWithResourceExhaustedNamingTheLimit) {
  ManagerOptions options = Options();
  options.max_particles = 150;
  options.max_steps = 5000;
  options.max_queued_per_user = 2;
  Make(options, /*start=*/false);  // nothing leaves the queue

  RunSpec big = Spec();
  big.set_particles(151);
  auto result = manager_->Submit(big, "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(result.status.message, "particles = 151")) << result.status.message;
  EXPECT_TRUE(Contains(result.status.message, "150")) << result.status.message;

  RunSpec many_steps = Spec();
  many_steps.mutable_stop()->set_steps(5001);
  result = manager_->Submit(many_steps, "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(result.status.message, "stop.steps = 5001")) << result.status.message;
  RunSpec by_time = Spec();
  by_time.mutable_stop()->clear_steps();
  by_time.mutable_stop()->set_time(10.0);
  result = manager_->Submit(by_time, "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(result.status.message, "stop.steps (unset)")) << result.status.message;

  // At the limits themselves: accepted.
  RunSpec edge = Spec();
  edge.set_particles(150);
  edge.mutable_stop()->set_steps(5000);
  const RunProto first = Submit(edge);
  const RunProto second = Submit(Spec());
  result = manager_->Submit(Spec(), "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(result.status.message, "max queued runs per user 2"))
      << result.status.message;
  // Per user: bob is not held up by alice's queue.
  Submit(Spec(), "bob");
  EXPECT_EQ(manager_->Node().queued_by_user.at("alice"), 2u);
  EXPECT_EQ(manager_->Node().queued_by_user.at("bob"), 1u);
  // A cancelled run leaves the queue and frees its place.
  ASSERT_TRUE(manager_->Cancel(second.id(), "alice").ok());
  EXPECT_EQ(manager_->Node().queued_by_user.at("alice"), 1u);
  Submit(Spec());
  // Nothing refused was stored.
  const auto list = manager_->List({}, std::nullopt);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 4);
  (void)first;
}

// The queued-runs quota holds for submits that arrive together, too: Submit releases its lock
// for the store's insert, so the check must hold a place in the queue until the run is queued
// (before that, 8 of 8 concurrent submits were accepted against a limit of 2).
TEST_F(JobManagerTest, TheQueuedRunsQuotaHoldsForConcurrentSubmits) {
  ManagerOptions options = Options();
  options.max_queued_per_user = 2;
  Make(options, /*start=*/false);
  constexpr int kSubmits = 8;
  std::vector<std::thread> threads;
  std::vector<StatusCode> codes(kSubmits);
  for (int k = 0; k < kSubmits; ++k) {
    threads.emplace_back([&, k] {
      RunSpec spec = Spec();
      spec.set_seed(static_cast<uint64_t>(k));
      codes[k] = manager_->Submit(spec, "alice", "", AnyOwner).status.code;
    });
  }
  for (auto& t : threads) t.join();
  int accepted = 0;
  for (StatusCode code : codes) {
    if (code == StatusCode::kOk) {
      ++accepted;
    } else {
      EXPECT_EQ(code, StatusCode::kResourceExhausted);
    }
  }
  EXPECT_EQ(accepted, 2);
  EXPECT_EQ(manager_->Node().queued_by_user["alice"], 2u);
  const auto list = manager_->List({}, std::string("alice"));
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 2);
}

// Retries of one submit that arrive together make one run.
TEST_F(JobManagerTest, ConcurrentSubmitsWithOneRequestIdMakeOneRun) {
  Make(Options(), /*start=*/false);
  constexpr int kSubmits = 8;
  std::vector<std::thread> threads;
  std::vector<Result<RunProto>> results(kSubmits, Status{StatusCode::kInternal, "not run"});
  for (int k = 0; k < kSubmits; ++k) {
    threads.emplace_back(
        [&, k] { results[k] = manager_->Submit(Spec(), "alice", "same-request", AnyOwner); });
  }
  for (auto& t : threads) t.join();
  std::set<std::string> ids;
  for (const auto& result : results) {
    ASSERT_TRUE(result.ok()) << result.status.message;
    ids.insert(result.value.id());
  }
  EXPECT_EQ(ids.size(), 1u);
  EXPECT_EQ(manager_->Node().queued_by_user["alice"], 1u);
  const auto list = manager_->List({}, std::nullopt);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 1);
}

TEST_F(JobManagerTest, MaxRunningPerUserHoldsAUsersFurtherRunsInTheQueue) {
  ManagerOptions options = Options(3);
  options.max_running_per_user = 1;
  Make(options, /*start=*/false);
  const RunProto alice1 = Submit(LongSpec(), "alice");
  const RunProto alice2 = Submit(LongSpec(), "alice");
  const RunProto bob = Submit(LongSpec(), "bob");
  manager_->Start();
  WaitRunning(alice1.id());
  WaitRunning(bob.id());
  // A worker is free, but alice is at her limit.
  std::this_thread::sleep_for(milliseconds(300));
  EXPECT_EQ(Get(alice2.id()).state(), granq::v1::QUEUED);
  EXPECT_EQ(manager_->Node().running.size(), 2u);
  // Once her first run ends, her second starts.
  ASSERT_TRUE(manager_->Cancel(alice1.id(), "alice").ok());
  WaitForState(alice1.id(), granq::v1::CANCELLED);
  WaitRunning(alice2.id());
  for (const auto& id : {alice2.id(), bob.id()}) {
    ASSERT_TRUE(manager_->Cancel(id, "test").ok());
    WaitForState(id, granq::v1::CANCELLED);
  }
}

// The local executor packs runs by resources.cores into the core budget (--workers), in the
// fair queue's order: a run whose cores do not fit yet waits, and the runs behind it wait too,
// so that a wide run is not starved by narrow ones. Unset resources are filled at submit, the
// cores at most the budget; asking for more is RESOURCE_EXHAUSTED naming the field.
TEST_F(JobManagerTest, RunsArePackedByTheirCoresInQueueOrder) {
  Make(Options(2), /*start=*/false);
  RunSpec narrow = LongSpec();
  narrow.mutable_resources()->set_cores(1);
  RunSpec wide = LongSpec();
  wide.mutable_resources()->set_cores(2);
  const RunProto first = Submit(narrow, "alice");
  const RunProto second = Submit(wide, "alice");
  const RunProto third = Submit(narrow, "alice");
  manager_->Start();
  WaitRunning(first.id());
  // One core is free, but the wide run is next and needs two: nothing overtakes it.
  std::this_thread::sleep_for(milliseconds(300));
  EXPECT_EQ(Get(second.id()).state(), granq::v1::QUEUED);
  EXPECT_EQ(Get(third.id()).state(), granq::v1::QUEUED);
  ASSERT_TRUE(manager_->Cancel(first.id(), "alice").ok());
  WaitForState(first.id(), granq::v1::CANCELLED);
  WaitRunning(second.id());
  std::this_thread::sleep_for(milliseconds(300));
  EXPECT_EQ(Get(third.id()).state(), granq::v1::QUEUED);  // the wide run holds both cores
  EXPECT_EQ(manager_->Node().running.size(), 1u);
  ASSERT_TRUE(manager_->Cancel(second.id(), "alice").ok());
  WaitForState(second.id(), granq::v1::CANCELLED);
  WaitRunning(third.id());
  ASSERT_TRUE(manager_->Cancel(third.id(), "alice").ok());
  WaitForState(third.id(), granq::v1::CANCELLED);

  // The estimate fills what is unset; given fields are kept.
  const RunProto estimated = Submit(Spec());
  EXPECT_EQ(estimated.spec().resources().cores(), 1);  // 100 particles
  EXPECT_GE(estimated.spec().resources().memory_mb(), 256);
  EXPECT_GE(estimated.spec().resources().time_limit().seconds(), 600);
  RunSpec given = Spec();
  given.mutable_resources()->set_memory_mb(1234);
  EXPECT_EQ(Submit(given).spec().resources().memory_mb(), 1234);
  EXPECT_EQ(Get(estimated.id()).spec().resources().cores(), 1);  // as stored
  RunSpec too_wide = Spec();
  too_wide.mutable_resources()->set_cores(3);
  const auto refused = manager_->Submit(too_wide, "alice", "", AnyOwner);
  EXPECT_EQ(refused.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(refused.status.message, "resources.cores = 3")) << refused.status.message;
  EXPECT_TRUE(Contains(refused.status.message, "at most 2 cores")) << refused.status.message;
  EXPECT_EQ(WaitForState(estimated.id(), granq::v1::SUCCEEDED).executor(), "local");
}

TEST_F(JobManagerTest, CancelOfAQueuedAndOfARunningRun) {
  Make(1);
  const RunProto running = Submit(LongSpec());
  const RunProto queued = Submit(Spec());  // one worker: waits behind the first
  const RunProto seen = WaitRunning(running.id(), 5);
  EXPECT_TRUE(seen.has_start_time());
  EXPECT_EQ(Get(queued.id()).state(), granq::v1::QUEUED);

  // Queued: cancelled at once, never started.
  auto cancelled = manager_->Cancel(queued.id(), "alice");
  ASSERT_TRUE(cancelled.ok()) << cancelled.status.message;
  EXPECT_EQ(cancelled.value.state(), granq::v1::CANCELLED);
  const RunProto q = Get(queued.id());
  EXPECT_EQ(q.state(), granq::v1::CANCELLED);
  EXPECT_TRUE(q.has_finish_time());
  EXPECT_FALSE(q.has_start_time());
  EXPECT_EQ(q.telemetry_samples(), 0);
  TelemetryEnd end;
  auto none = manager_->ReadTelemetry(queued.id(), 0, 100, milliseconds(0), &end);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none.value.empty());
  EXPECT_TRUE(end.ended);
  EXPECT_EQ(end.state, granq::v1::CANCELLED);

  // Running: the worker ends it within a step.
  ASSERT_TRUE(manager_->Cancel(running.id(), "alice").ok());
  const RunProto r = WaitForState(running.id(), granq::v1::CANCELLED);
  EXPECT_TRUE(r.has_finish_time());
  EXPECT_LT(r.step(), 1'000'000'000);
  RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
  const auto samples = Follow(running.id(), 0, &state);
  EXPECT_EQ(state, granq::v1::CANCELLED);
  ASSERT_GE(samples.size(), 5u);
  ExpectContiguousFrom0(samples);
  EXPECT_EQ(static_cast<int64_t>(samples.size()), r.telemetry_samples());
  EXPECT_EQ(samples.back().step(), r.step());
  // Up to its last periodic sample, the cancelled run is the engine's run of the same spec.
  RunSpec prefix = Get(running.id()).spec();
  const auto& before_last = samples[samples.size() - 2];
  prefix.mutable_stop()->set_steps(before_last.step());
  EXPECT_EQ(Rows({samples.begin(), samples.end() - 1}), EngineRows(prefix));

  // Cancelling again, or an unknown run.
  EXPECT_EQ(manager_->Cancel(running.id(), "alice").status.code, StatusCode::kFailedPrecondition);
  EXPECT_EQ(manager_->Cancel(queued.id(), "alice").status.code, StatusCode::kFailedPrecondition);
  EXPECT_EQ(manager_->Cancel("r000000000000", "alice").status.code, StatusCode::kNotFound);
  // The worker goes on with the queue.
  const RunProto next = Submit(Spec());
  WaitForState(next.id(), granq::v1::SUCCEEDED);
}

// Building a run at packing fraction 0.35 (a lattice melted by Monte Carlo) takes seconds at
// N = 50000: a cancel, or a shutdown, stops it within a second (granq/interrupt.h; 2 s here
// for a loaded machine), before any output.
constexpr char kSlowToBuildSpec[] = R"({"particles": 50000, "packingFraction": 0.35, "seed": 2,
  "stop": {"steps": 5}})";

TEST_F(JobManagerTest, CancelOrShutdownWhileARunIsBuiltStopsItAtOnce) {
  auto seconds_since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  Make(1);
  const RunProto cancelled = Submit(Spec(kSlowToBuildSpec));
  WaitRunning(cancelled.id(), 0);
  std::this_thread::sleep_for(milliseconds(300));
  auto start = Clock::now();
  ASSERT_TRUE(manager_->Cancel(cancelled.id(), "alice").ok());
  const RunProto c = WaitForState(cancelled.id(), granq::v1::CANCELLED);
  EXPECT_LT(seconds_since(start), 2.0);
  EXPECT_EQ(c.telemetry_samples(), 0);

  const RunProto suspended = Submit(Spec(kSlowToBuildSpec));
  WaitRunning(suspended.id(), 0);
  std::this_thread::sleep_for(milliseconds(300));
  start = Clock::now();
  manager_->Shutdown();
  EXPECT_LT(seconds_since(start), 2.0);
  const RunProto s = Get(suspended.id());
  EXPECT_EQ(s.state(), granq::v1::QUEUED);
  EXPECT_EQ(s.telemetry_samples(), 0);
}

TEST_F(JobManagerTest, RunsBelongToTheirSubmitterAndListShowsEachOwnersRuns) {
  Make(Options(), /*start=*/false);
  const RunProto a1 = Submit(Spec(), "alice");
  const RunProto b1 = Submit(Spec(), "bob");
  const RunProto a2 = Submit(Spec(), "alice");
  EXPECT_EQ(Get(a1.id()).owner(), "alice");
  EXPECT_EQ(Get(b1.id()).owner(), "bob");
  const auto ids = [](const granq::v1::ListRunsResponse& r) {
    std::vector<std::string> out;
    for (const auto& run : r.runs()) out.push_back(run.id());
    return out;
  };
  auto list = manager_->List({}, std::string("alice"));
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(ids(list.value), (std::vector<std::string>{a2.id(), a1.id()}));  // newest first
  list = manager_->List({}, std::string("bob"));
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(ids(list.value), (std::vector<std::string>{b1.id()}));
  list = manager_->List({}, std::string("carol"));
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 0);
  list = manager_->List({}, std::nullopt);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(ids(list.value), (std::vector<std::string>{a2.id(), b1.id(), a1.id()}));
  // Pages of one visit every run once.
  granq::v1::ListRunsRequest request;
  request.set_page_size(1);
  std::vector<std::string> paged;
  for (int k = 0; k < 10; ++k) {
    list = manager_->List(request, std::nullopt);
    ASSERT_TRUE(list.ok());
    for (const auto& id : ids(list.value)) paged.push_back(id);
    if (list.value.next_page_token().empty()) break;
    request.set_page_token(list.value.next_page_token());
  }
  EXPECT_EQ(paged, (std::vector<std::string>{a2.id(), b1.id(), a1.id()}));
  // Filtering by state, and bad requests.
  request.Clear();
  request.set_state(granq::v1::SUCCEEDED);
  list = manager_->List(request, std::nullopt);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 0);
  request.Clear();
  request.set_page_size(1001);
  EXPECT_EQ(manager_->List(request, std::nullopt).status.code, StatusCode::kInvalidArgument);
  request.Clear();
  request.set_page_token(std::string(33, 'x'));
  EXPECT_EQ(manager_->List(request, std::nullopt).status.code, StatusCode::kInvalidArgument);
}

TEST_F(JobManagerTest, AFromRunSourceMustBeReadableByTheSubmitter) {
  Make();
  const RunProto source = Submit(Spec(), "alice");
  WaitForState(source.id(), granq::v1::SUCCEEDED);
  RunSpec next = Spec(R"({"particles": 100, "mass": 2.5, "charge": 0.5, "restitution": 0.9,
      "stop": {"steps": 200}, "output": {"telemetryEvery": 20}})");
  next.mutable_initial()->mutable_from_run()->set_run_id(source.id());
  next.mutable_initial()->mutable_from_run()->set_snapshot(-1);
  // bob may not read alice's run.
  auto result =
      manager_->Submit(next, "bob", "", [](const std::string& owner) { return owner == "bob"; });
  EXPECT_EQ(result.status.code, StatusCode::kPermissionDenied);
  EXPECT_TRUE(Contains(result.status.message, "initial.fromRun")) << result.status.message;
  // An admin may; the continued run starts from alice's last snapshot, in its box.
  result = manager_->Submit(next, "admin", "", AnyOwner);
  ASSERT_TRUE(result.ok()) << result.status.message;
  EXPECT_EQ(result.value.owner(), "admin");
  const auto last = manager_->ReadSnapshot(source.id(), -1);
  ASSERT_TRUE(last.ok());
  EXPECT_EQ(result.value.spec().box_length(), last.value.snapshot.box_length);
  WaitForState(result.value.id(), granq::v1::SUCCEEDED);
  const auto first = manager_->ReadSnapshot(result.value.id(), 0);
  ASSERT_TRUE(first.ok()) << first.status.message;
  EXPECT_TRUE((first.value.snapshot.position == last.value.snapshot.position).all());
  // The g(r) range follows the source's box: unset, the default rule for it; given, at most
  // half of it (INVALID_ARGUMENT naming the field and the range).
  const double half_box = 0.5 * last.value.snapshot.box_length;
  EXPECT_EQ(result.value.spec().output().rdf_max_distance(), half_box);  // 100 spheres: L/2
  RunSpec too_far = next;
  too_far.mutable_output()->set_rdf_max_distance(1.01 * half_box);
  const auto refused = manager_->Submit(too_far, "admin", "", AnyOwner);
  EXPECT_EQ(refused.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(refused.status.message, "output.rdfMaxDistance")) << refused.status.message;
  EXPECT_TRUE(Contains(refused.status.message, "(half the box side) of initial.fromRun"))
      << refused.status.message;
  // A source that does not exist: INVALID_ARGUMENT naming the field.
  next.mutable_initial()->mutable_from_run()->set_run_id("r000000000000");
  result = manager_->Submit(next, "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(result.status.message, "initial.fromRun")) << result.status.message;
}

TEST_F(JobManagerTest, ARequestIdReturnsTheSameRunAndRefusesADifferentSpec) {
  Make(Options(), /*start=*/false);
  const RunProto first = Submit(Spec(), "alice", "req-1");
  const RunProto again = Submit(Spec(), "alice", "req-1");
  EXPECT_EQ(again.id(), first.id());
  EXPECT_EQ(again.owner(), "alice");
  EXPECT_EQ(again.state(), granq::v1::QUEUED);
  // The same id with another spec: INVALID_ARGUMENT naming the earlier run.
  RunSpec other = Spec();
  other.set_seed(8);
  auto result = manager_->Submit(other, "alice", "req-1", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(result.status.message, "request_id")) << result.status.message;
  EXPECT_TRUE(Contains(result.status.message, first.id())) << result.status.message;
  // Keys are per owner: bob's req-1 is a run of his own.
  const RunProto bobs = Submit(Spec(), "bob", "req-1");
  EXPECT_NE(bobs.id(), first.id());
  EXPECT_EQ(bobs.owner(), "bob");
  // Without a request_id, each submit is a new run.
  EXPECT_NE(Submit(Spec()).id(), Submit(Spec()).id());
  // The key is in the store: after a restart, and after the run ended, it still answers.
  Make();
  WaitForState(first.id(), granq::v1::SUCCEEDED);
  const RunProto later = Submit(Spec(), "alice", "req-1");
  EXPECT_EQ(later.id(), first.id());
  EXPECT_EQ(later.state(), granq::v1::SUCCEEDED);
  EXPECT_EQ(manager_->Submit(other, "alice", "req-1", AnyOwner).status.code,
            StatusCode::kInvalidArgument);
  const auto list = manager_->List({}, std::nullopt);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list.value.runs_size(), 4);
}

// A run interrupted by Shutdown and resumed by a new manager on the same data dir.
TEST_F(JobManagerTest, ShutdownSuspendsARunningRunAndANewManagerFinishesItIdentically) {
  Make(1);
  RunSpec spec = Spec();
  spec.mutable_stop()->set_steps(60000);
  spec.mutable_output()->set_telemetry_every(100);
  spec.mutable_output()->set_checkpoint_every(0);  // only the shutdown's checkpoint
  spec.mutable_output()->set_snapshot_every(0);
  const RunProto run = Submit(spec);
  WaitRunning(run.id(), 3);
  const auto before = Follow(run.id(), 0, nullptr, 3);
  ASSERT_EQ(before.size(), 3u);
  manager_->Shutdown();
  const RunProto suspended = Get(run.id());
  ASSERT_EQ(suspended.state(), granq::v1::QUEUED) << "the run ended before the shutdown";
  EXPECT_LT(suspended.step(), 60000);
  EXPECT_GE(suspended.telemetry_samples(), 3);
  const int64_t stored = suspended.telemetry_samples();

  Make(1);
  RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
  const auto all = Follow(run.id(), 0, &state);
  EXPECT_EQ(state, granq::v1::SUCCEEDED);
  ASSERT_EQ(all.size(), 601u);  // steps 0, 100, ..., 60000: no gap, no duplicate
  ExpectContiguousFrom0(all);
  EXPECT_EQ(Rows({all.begin(), all.begin() + 3}), Rows(before));
  EXPECT_GT(static_cast<int64_t>(all.size()), stored);
  const RunProto done = Get(run.id());
  EXPECT_EQ(done.state(), granq::v1::SUCCEEDED);
  EXPECT_EQ(done.telemetry_samples(), 601);
  EXPECT_EQ(Rows(all), EngineRows(done.spec()));
}

// The same on one manager: Shutdown "suspends running runs with a checkpoint, requeues them"
// and Start starts the workers again (job_manager.h), so the suspended run goes on (before,
// it was QUEUED in the store but not in the manager's queue, and never ran again here).
TEST_F(JobManagerTest, StartAfterShutdownOnTheSameManagerResumesTheSuspendedRun) {
  Make(1);
  RunSpec spec = Spec();
  spec.mutable_stop()->set_steps(60000);
  spec.mutable_output()->set_telemetry_every(100);
  const RunProto run = Submit(spec);
  WaitRunning(run.id(), 3);
  manager_->Shutdown();
  ASSERT_EQ(Get(run.id()).state(), granq::v1::QUEUED) << "the run ended before the shutdown";
  // Requeued: in the queue that the workers take runs from (checked first, as it fails fast).
  ASSERT_EQ(manager_->Node().queued_by_user["alice"], 1u)
      << "the suspended run is QUEUED in the store but not in the manager's queue";
  manager_->Start();
  RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
  const auto all = Follow(run.id(), 0, &state);
  EXPECT_EQ(state, granq::v1::SUCCEEDED);
  ASSERT_EQ(all.size(), 601u);
  ExpectContiguousFrom0(all);
  EXPECT_EQ(Rows(all), EngineRows(Get(run.id()).spec()));
}

TEST_F(JobManagerTest, QueuedRunsSurviveARestartAndRunInSubmissionOrder) {
  Make(Options(), /*start=*/false);
  const RunProto a = Submit(Spec(), "alice");
  const RunProto b = Submit(Spec(), "alice");
  Make(1);  // a new manager finds both queued
  const RunProto done_b = WaitForState(b.id(), granq::v1::SUCCEEDED);
  const RunProto done_a = Get(a.id());
  EXPECT_EQ(done_a.state(), granq::v1::SUCCEEDED);
  // One worker, submission order: a finished before b started.
  EXPECT_LE(google::protobuf::util::TimeUtil::TimestampToNanoseconds(done_a.finish_time()),
            google::protobuf::util::TimeUtil::TimestampToNanoseconds(done_b.start_time()));
  EXPECT_EQ(Rows(Follow(a.id())), Rows(Follow(b.id())));  // the same spec
}

TEST_F(JobManagerTest, TheDataDirTakesOneManagerAtATime) {
  Make(Options(), /*start=*/false);
  EXPECT_THROW(JobManager second(Options()), std::runtime_error);
  manager_.reset();
  JobManager third(Options());  // the lock went with the first
  EXPECT_TRUE(fs::exists(data_dir_ / "granq.sqlite3"));
}

TEST_F(JobManagerTest, AManagerRefusesToStartBelowTheFreeSpaceFloor) {
  ManagerOptions options = Options();
  options.min_free_bytes = int64_t{1} << 62;  // more than any disk
  try {
    JobManager manager(options);
    ADD_FAILURE() << "started below the floor";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(Contains(e.what(), "--min-free-mb")) << e.what();
  }
}

// Ownership is enforced above the manager, by SimulationService (a run's owner against the
// caller, docs/service.md): here through an in-process gRPC channel, with bearer tokens.
class OwnershipTest : public JobManagerTest, protected InProcessService {
 protected:
  void SetUp() override {
    JobManagerTest::SetUp();
    Make(Options(), /*start=*/false);  // runs stay queued: nothing to wait for
    StartService(*manager_, dir_);
  }
  void TearDown() override {
    StopService();
    JobManagerTest::TearDown();
  }
  grpc::Status SubmitAs(const std::string& token, RunProto* run) {
    granq::v1::SubmitRunRequest request;
    *request.mutable_spec() = Spec();
    return stub_->SubmitRun(As(token).get(), request, run);
  }
  grpc::Status GetAs(const std::string& token, const std::string& id, RunProto* run) {
    granq::v1::GetRunRequest request;
    request.set_run_id(id);
    return stub_->GetRun(As(token).get(), request, run);
  }
  grpc::Status CancelAs(const std::string& token, const std::string& id, RunProto* run) {
    granq::v1::CancelRunRequest request;
    request.set_run_id(id);
    return stub_->CancelRun(As(token).get(), request, run);
  }
  grpc::Status ListAs(const std::string& token, const std::string& owner,
                      granq::v1::ListRunsResponse* response) {
    granq::v1::ListRunsRequest request;
    request.set_owner(owner);
    return stub_->ListRuns(As(token).get(), request, response);
  }
};

TEST_F(OwnershipTest, AnotherUserCannotSeeOrCancelARunAndAnAdminCan) {
  RunProto run;
  ASSERT_TRUE(SubmitAs(alice_, &run).ok());
  EXPECT_EQ(run.owner(), "alice");
  EXPECT_EQ(Get(run.id()).owner(), "alice");  // the caller, as the manager stored it
  RunProto reply;
  EXPECT_TRUE(GetAs(alice_, run.id(), &reply).ok());

  EXPECT_EQ(GetAs(bob_, run.id(), &reply).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(CancelAs(bob_, run.id(), &reply).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Get(run.id()).state(), granq::v1::QUEUED);  // bob's cancel changed nothing
  granq::v1::GetRdfRequest rdf_request;
  rdf_request.set_run_id(run.id());
  granq::v1::RadialDistribution rdf;
  EXPECT_EQ(stub_->GetRdf(As(bob_).get(), rdf_request, &rdf).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(GetAs(bob_, "r000000000000", &reply).error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(GetAs("not-a-token", run.id(), &reply).error_code(), grpc::StatusCode::UNAUTHENTICATED);

  // Lists: each user their own; only admins another's or everyone's.
  granq::v1::ListRunsResponse list;
  RunProto bobs;
  ASSERT_TRUE(SubmitAs(bob_, &bobs).ok());
  ASSERT_TRUE(ListAs(bob_, "", &list).ok());
  ASSERT_EQ(list.runs_size(), 1);
  EXPECT_EQ(list.runs(0).id(), bobs.id());
  EXPECT_EQ(ListAs(bob_, "alice", &list).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  ASSERT_TRUE(ListAs(admin_, "", &list).ok());
  EXPECT_EQ(list.runs_size(), 2);
  ASSERT_TRUE(ListAs(admin_, "alice", &list).ok());
  ASSERT_EQ(list.runs_size(), 1);
  EXPECT_EQ(list.runs(0).id(), run.id());

  // The admin sees and cancels alice's run.
  ASSERT_TRUE(GetAs(admin_, run.id(), &reply).ok());
  EXPECT_EQ(reply.owner(), "alice");
  ASSERT_TRUE(CancelAs(admin_, run.id(), &reply).ok());
  EXPECT_EQ(reply.state(), granq::v1::CANCELLED);
  EXPECT_EQ(Get(run.id()).state(), granq::v1::CANCELLED);
  // alice cancels her own.
  RunProto mine;
  ASSERT_TRUE(SubmitAs(alice_, &mine).ok());
  EXPECT_TRUE(CancelAs(alice_, mine.id(), &reply).ok());
}

}  // namespace
}  // namespace granq::server
