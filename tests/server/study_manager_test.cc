// Studies in JobManager, in-process (docs/studies.md, In granqd), each test with its own data
// dir and small runs: every point and replica runs, tagged, with seed base.seed + replica;
// invalid studies list every error and store nothing; the quotas refuse a whole study before
// any run exists; CancelStudy ends the unfinished runs and keeps the finished ones; results
// stored as runs end equal a recomputation, and missing or stale ones are recomputed;
// idempotent submits; queued study runs survive a new manager; ownership through
// SimulationService on an in-process gRPC channel.
#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <iterator>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "granq/v1/simulation_service.grpc.pb.h"
#include "in_process_service.h"
#include "service/auth.h"
#include "service/job_manager.h"
#include "service/log.h"
#include "service/simulation_service.h"
#include "store/sqlite.h"
#include "wire/spec_json.h"

namespace granq::server {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using granq::v1::RunState;
using granq::v1::Study;
using granq::v1::StudySpec;

constexpr auto kDeadline = std::chrono::seconds(60);

// 2 charges x 2 replicas of 60 spheres for 300 steps: a fraction of a second each.
constexpr char kBase[] = R"({"particles": 60, "packingFraction": 0.1, "restitution": 0.9,
  "seed": 11, "stop": {"steps": 300},
  "output": {"telemetryEvery": 20, "rdfEvery": 100, "snapshotEvery": 0}})";

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

StudySpec MakeStudy(const std::string& vary_json, int replicas,
                    const std::string& base_json = kBase) {
  StudySpec study;
  study.set_name("manager-study");
  std::string error;
  EXPECT_TRUE(granq::wire::ParseRunSpecJson(base_json, study.mutable_base(), &error)) << error;
  // The variations as a JSON fragment through the proto's own JSON parser.
  const std::string json = R"({"name": "manager-study", "vary": )" + vary_json + "}";
  StudySpec vary;
  const auto status = google::protobuf::util::JsonStringToMessage(json, &vary);
  EXPECT_TRUE(status.ok()) << status.ToString();
  *study.mutable_vary() = vary.vary();
  study.set_replicas(replicas);
  return study;
}

bool AnyOwner(const std::string&) { return true; }

class StudyManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SetLogLevel(LogLevel::kWarning);
    std::string pattern = (fs::temp_directory_path() / "granq_study_manager_XXXXXX").string();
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
  ManagerOptions Options(int workers = 2) const {
    ManagerOptions options;
    options.data_dir = data_dir_;
    options.workers = workers;
    options.min_free_bytes = 0;
    return options;
  }
  JobManager& Make(ManagerOptions options, bool start = true) {
    manager_.reset();
    manager_ = std::make_unique<JobManager>(std::move(options));
    if (start) manager_->Start();
    return *manager_;
  }

  Study SubmitStudy(const StudySpec& spec, const std::string& owner = "alice",
                    const std::string& request_id = "") {
    auto result = manager_->SubmitStudy(spec, owner, request_id, AnyOwner);
    EXPECT_TRUE(result.ok()) << result.status.message;
    return result.value;
  }

  Study WaitForStudy(const std::string& id, const std::function<bool(const Study&)>& done) {
    const auto deadline = Clock::now() + kDeadline;
    Study study;
    while (Clock::now() < deadline) {
      auto result = manager_->GetStudy(id);
      if (!result.ok()) {
        ADD_FAILURE() << result.status.message;
        return study;
      }
      study = result.value;
      if (done(study)) return study;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ADD_FAILURE() << "study " << id << " timed out: " << study.ShortDebugString();
    return study;
  }
  Study WaitForStudyState(const std::string& id, RunState state) {
    return WaitForStudy(id, [state](const Study& s) { return s.state() == state; });
  }

  std::vector<granq::v1::Run> RunsOf(const std::string& study_id) {
    granq::v1::ListRunsRequest request;
    request.set_study_id(study_id);
    request.set_page_size(1000);
    auto list = manager_->List(request, std::nullopt);
    EXPECT_TRUE(list.ok()) << list.status.message;
    return {list.value.runs().begin(), list.value.runs().end()};
  }
  size_t AllRuns() {
    auto list = manager_->List(granq::v1::ListRunsRequest(), std::nullopt);
    return static_cast<size_t>(list.value.runs_size());
  }
  size_t AllStudies() {
    auto list = manager_->ListStudies(granq::v1::ListStudiesRequest(), std::nullopt);
    return static_cast<size_t>(list.value.studies_size());
  }
  void Sql(const std::string& sql) {
    sqlite::Database db(data_dir_ / "granq.sqlite3");
    db.Exec(sql);
  }

  fs::path dir_, data_dir_;
  std::unique_ptr<JobManager> manager_;
};

TEST_F(StudyManagerTest, EveryPointAndReplicaRunsAndTheStoredResultsEqualARecomputation) {
  Make(Options(2));
  const Study submitted = SubmitStudy(MakeStudy(R"([{"field": "charge", "values": [0, 0.5]}])", 2));
  EXPECT_EQ(submitted.owner(), "alice");
  EXPECT_EQ(submitted.points(), 2);
  EXPECT_EQ(submitted.replicas(), 2);
  EXPECT_EQ(submitted.runs(), 4);
  EXPECT_EQ(submitted.spec().replicas(), 2);
  ASSERT_EQ(submitted.point_status_size(), 2);
  EXPECT_EQ(submitted.point_status(1).coordinates(0).field(), "charge");
  EXPECT_EQ(submitted.point_status(1).coordinates(0).value(), "0.5");
  EXPECT_EQ(
      submitted.counts().queued() + submitted.counts().running() + submitted.counts().succeeded(),
      4);

  const Study done = WaitForStudyState(submitted.id(), granq::v1::SUCCEEDED);
  EXPECT_EQ(done.counts().succeeded(), 4);
  EXPECT_TRUE(done.has_finish_time());
  for (const auto& point : done.point_status()) EXPECT_EQ(point.counts().succeeded(), 2);

  const auto runs = RunsOf(submitted.id());
  ASSERT_EQ(runs.size(), 4u);
  std::set<std::pair<int, int>> cells;
  int64_t last_end = 0;
  for (const auto& run : runs) {
    EXPECT_EQ(run.study_id(), submitted.id());
    EXPECT_EQ(run.owner(), "alice");
    EXPECT_EQ(run.spec().seed(), 11u + static_cast<uint64_t>(run.replica()));
    EXPECT_DOUBLE_EQ(run.spec().charge(), run.point() == 0 ? 0.0 : 0.5);
    cells.insert({run.point(), run.replica()});
    last_end =
        std::max(last_end, run.finish_time().seconds() * 1'000'000'000 + run.finish_time().nanos());
  }
  EXPECT_EQ(cells.size(), 4u);
  EXPECT_EQ(done.finish_time().seconds() * 1'000'000'000 + done.finish_time().nanos(), last_end);

  // Stored as the runs ended: every point from both of its replicas. A run's point is refreshed
  // just after its final state is recorded, so the last refresh may trail the study's state.
  auto stored = manager_->store().GetStudyPointResults(submitted.id());
  for (const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
       std::chrono::steady_clock::now() < deadline;
       stored = manager_->store().GetStudyPointResults(submitted.id())) {
    if (stored.size() == 2 && stored[0].succeeded == 2 && stored[1].succeeded == 2) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(stored.size(), 2u);
  for (const auto& point : stored) {
    EXPECT_EQ(point.succeeded, 2);
    EXPECT_EQ(point.results.replicas(), 2);
    EXPECT_EQ(point.results.replicas_planned(), 2);
    EXPECT_EQ(point.results.runs_size(), 2);
    EXPECT_GT(point.results.time_size(), 2);
    EXPECT_EQ(point.results.temperature().mean_size(), point.results.time_size());
  }
  auto results = manager_->GetStudyResults(submitted.id());
  ASSERT_TRUE(results.ok()) << results.status.message;
  EXPECT_EQ(results.value.state(), granq::v1::SUCCEEDED);
  ASSERT_EQ(results.value.points_size(), 2);
  for (int p = 0; p < 2; ++p) {
    EXPECT_EQ(results.value.points(p).SerializeAsString(), stored[p].results.SerializeAsString());
  }

  // Missing (point 0) and stale (point 1: stored as if from one run) are recomputed, equal.
  Sql("UPDATE study_points SET results = NULL, results_succeeded = NULL WHERE point = 0");
  Sql("UPDATE study_points SET results_succeeded = 1, results = X'' WHERE point = 1");
  auto recomputed = manager_->GetStudyResults(submitted.id());
  ASSERT_TRUE(recomputed.ok()) << recomputed.status.message;
  ASSERT_EQ(recomputed.value.points_size(), 2);
  for (int p = 0; p < 2; ++p) {
    EXPECT_EQ(recomputed.value.points(p).SerializeAsString(), stored[p].results.SerializeAsString())
        << "point " << p;
  }
  const auto restored = manager_->store().GetStudyPointResults(submitted.id());
  ASSERT_EQ(restored.size(), 2u);
  EXPECT_EQ(restored[1].succeeded, 2);
  EXPECT_EQ(restored[1].results.SerializeAsString(), stored[1].results.SerializeAsString());
}

TEST_F(StudyManagerTest, AnInvalidStudyListsEveryErrorWithItsPointAndStoresNothing) {
  Make(Options(1), /*start=*/false);
  auto result = manager_->SubmitStudy(
      MakeStudy(R"([{"field": "restitution", "values": [0.5, 1.5, 2.0]}])", 2), "alice", "",
      AnyOwner);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(result.status.message, "point 1 (restitution = 1.5)"))
      << result.status.message;
  EXPECT_TRUE(Contains(result.status.message, "point 2 (restitution = 2)"))
      << result.status.message;
  EXPECT_FALSE(Contains(result.status.message, "point 0")) << result.status.message;
  StudySpec bad_field = MakeStudy(R"([{"field": "nonsense", "values": [1]}])", 1);
  bad_field.set_replicas(0);
  result = manager_->SubmitStudy(bad_field, "alice", "", AnyOwner);
  ASSERT_FALSE(result.ok());
  EXPECT_TRUE(Contains(result.status.message, "vary[0].field")) << result.status.message;
  EXPECT_TRUE(Contains(result.status.message, "replicas")) << result.status.message;
  EXPECT_EQ(AllRuns(), 0u);
  EXPECT_EQ(AllStudies(), 0u);
  EXPECT_FALSE(manager_->SubmitStudy(MakeStudy("[]", 1), "alice", "bad id!", AnyOwner).ok());
}

TEST_F(StudyManagerTest, QuotasRefuseTheWholeStudyBeforeAnyRunExists) {
  ManagerOptions options = Options(1);
  options.max_queued_per_user = 5;
  options.max_particles = 1000;
  options.max_steps = 10'000;
  Make(options, /*start=*/false);  // runs stay queued
  ASSERT_TRUE(manager_->Submit(MakeStudy("[]", 1).base(), "alice", "", AnyOwner).ok());
  // 1 queued + 3 x 2 = 7 > 5.
  auto result = manager_->SubmitStudy(
      MakeStudy(R"([{"field": "charge", "values": [0, 0.5, 1]}])", 2), "alice", "", AnyOwner);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(result.status.message, "has 1 queued runs and this study 6 more"))
      << result.status.message;
  EXPECT_TRUE(Contains(result.status.message, "max queued runs per user 5"))
      << result.status.message;
  EXPECT_EQ(AllRuns(), 1u);
  EXPECT_EQ(AllStudies(), 0u);
  // Per point: one point over the particle limit, one over the step limit.
  result = manager_->SubmitStudy(MakeStudy(R"([{"field": "particles", "values": [60, 5000]}])", 1),
                                 "alice", "", AnyOwner);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(result.status.message, "point 1 (particles = 5000): particles = 5000"))
      << result.status.message;
  EXPECT_FALSE(Contains(result.status.message, "point 0")) << result.status.message;
  result = manager_->SubmitStudy(
      MakeStudy(R"([{"field": "stop.steps", "values": [300, 20000]}])", 1), "alice", "", AnyOwner);
  ASSERT_FALSE(result.ok());
  EXPECT_TRUE(Contains(result.status.message, "point 1 (stop.steps = 20000)"))
      << result.status.message;
  EXPECT_EQ(AllRuns(), 1u);
  EXPECT_EQ(AllStudies(), 0u);
  // Another user's queue is their own; and 1 + 2 x 2 = 5 fits exactly.
  EXPECT_TRUE(manager_
                  ->SubmitStudy(MakeStudy(R"([{"field": "charge", "values": [0, 0.5, 1]}])", 1),
                                "bob", "", AnyOwner)
                  .ok());
  const Study fits = SubmitStudy(MakeStudy(R"([{"field": "charge", "values": [0, 0.5]}])", 2));
  EXPECT_EQ(fits.counts().queued(), 4);
  EXPECT_EQ(fits.state(), granq::v1::QUEUED);
  EXPECT_EQ(AllRuns(), 8u);
  result = manager_->SubmitStudy(MakeStudy("[]", 1), "alice", "", AnyOwner);
  EXPECT_EQ(result.status.code, StatusCode::kResourceExhausted);
}

TEST_F(StudyManagerTest, CancelStudyEndsTheUnfinishedRunsAndKeepsTheFinishedOnes) {
  Make(Options(1));
  // Point 0 ends quickly; point 1 runs for ever. One worker: p0r0, p0r1, then p1r0 runs.
  const Study study =
      SubmitStudy(MakeStudy(R"([{"field": "stop.steps", "values": [300, 1000000000]}])", 2));
  const auto running = [&] {
    for (const auto& run : RunsOf(study.id())) {
      if (run.point() == 1 && run.state() == granq::v1::RUNNING && run.telemetry_samples() > 0)
        return true;
    }
    return false;
  };
  const auto deadline = Clock::now() + kDeadline;
  while (!running() && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_TRUE(running());
  auto cancelled = manager_->CancelStudy(study.id(), "alice");
  ASSERT_TRUE(cancelled.ok()) << cancelled.status.message;
  const Study ended = WaitForStudyState(study.id(), granq::v1::CANCELLED);
  EXPECT_EQ(ended.counts().succeeded(), 2);
  EXPECT_EQ(ended.counts().cancelled(), 2);
  EXPECT_EQ(ended.point_status(0).counts().succeeded(), 2);
  EXPECT_EQ(ended.point_status(1).counts().cancelled(), 2);
  EXPECT_TRUE(ended.has_finish_time());
  for (const auto& run : RunsOf(study.id())) {
    EXPECT_EQ(run.state(), run.point() == 0 ? granq::v1::SUCCEEDED : granq::v1::CANCELLED)
        << run.id();
  }
  // Results: point 0 from both replicas, point 1 from none.
  auto results = manager_->GetStudyResults(study.id());
  ASSERT_TRUE(results.ok()) << results.status.message;
  EXPECT_EQ(results.value.state(), granq::v1::CANCELLED);
  ASSERT_EQ(results.value.points_size(), 2);
  EXPECT_EQ(results.value.points(0).replicas(), 2);
  EXPECT_EQ(results.value.points(1).replicas(), 0);
  EXPECT_EQ(results.value.points(1).replicas_planned(), 2);
  // A second cancel changes nothing; an unknown study is NOT_FOUND.
  auto again = manager_->CancelStudy(study.id(), "alice");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again.value.counts().succeeded(), 2);
  EXPECT_EQ(manager_->CancelStudy("s000000000000", "alice").status.code, StatusCode::kNotFound);
}

TEST_F(StudyManagerTest, ARequestIdReturnsTheSameStudyAndRefusesADifferentOne) {
  Make(Options(1), /*start=*/false);
  const StudySpec spec = MakeStudy(R"([{"field": "charge", "values": [0, 0.5]}])", 2);
  const Study first = SubmitStudy(spec, "alice", "study-req-1");
  const Study again = SubmitStudy(spec, "alice", "study-req-1");
  EXPECT_EQ(again.id(), first.id());
  EXPECT_EQ(AllRuns(), 4u);
  EXPECT_EQ(AllStudies(), 1u);
  StudySpec other = spec;
  other.set_replicas(3);
  auto refused = manager_->SubmitStudy(other, "alice", "study-req-1", AnyOwner);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status.code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(refused.status.message, first.id())) << refused.status.message;
  // Another owner's same key makes that owner's own study.
  EXPECT_NE(SubmitStudy(spec, "bob", "study-req-1").id(), first.id());
  EXPECT_EQ(AllRuns(), 8u);
}

TEST_F(StudyManagerTest, QueuedStudyRunsRunInANewManager) {
  Make(Options(2), /*start=*/false);
  const Study study = SubmitStudy(MakeStudy(R"([{"field": "charge", "values": [0, 0.5]}])", 1));
  Make(Options(2));  // the first manager never started a run
  const Study done = WaitForStudyState(study.id(), granq::v1::SUCCEEDED);
  EXPECT_EQ(done.counts().succeeded(), 2);
  auto results = manager_->GetStudyResults(study.id());
  ASSERT_TRUE(results.ok());
  EXPECT_EQ(results.value.points(0).replicas(), 1);
  EXPECT_EQ(results.value.points(1).replicas(), 1);
}

TEST_F(StudyManagerTest, AFromRunStudyContinuesTheSourceInEveryRunItsSubmitterMayRead) {
  Make(Options(2));
  granq::v1::RunSpec source_spec;
  std::string error;
  ASSERT_TRUE(granq::wire::ParseRunSpecJson(
      R"({"particles": 60, "packingFraction": 0.1, "seed": 3, "stop": {"steps": 200},
          "output": {"snapshotEvery": 200, "rdfEvery": 0}})",
      &source_spec, &error))
      << error;
  auto source = manager_->Submit(source_spec, "alice", "", AnyOwner);
  ASSERT_TRUE(source.ok()) << source.status.message;
  const auto deadline = Clock::now() + kDeadline;
  while (manager_->Get(source.value.id()).value.state() != granq::v1::SUCCEEDED &&
         Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const std::string base = R"({"particles": 60, "restitution": 0.9, "stop": {"steps": 200},
      "initial": {"fromRun": {"runId": ")" +
                           source.value.id() + R"(", "snapshot": -1}},
      "output": {"telemetryEvery": 20, "rdfEvery": 0, "snapshotEvery": 0}})";
  const StudySpec spec = MakeStudy(R"([{"field": "restitution", "values": [0.8, 0.9]}])", 1, base);
  // Another user may not continue alice's run: refused before anything is stored.
  auto refused = manager_->SubmitStudy(spec, "bob", "",
                                       [](const std::string& owner) { return owner == "bob"; });
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status.code, StatusCode::kPermissionDenied);
  EXPECT_TRUE(Contains(refused.status.message, "initial.fromRun")) << refused.status.message;
  EXPECT_EQ(AllStudies(), 0u);
  // No initial file of a refused run stays behind: the source's own directory alone.
  EXPECT_EQ(std::distance(fs::directory_iterator(data_dir_ / "runs"), fs::directory_iterator{}), 1);

  const Study study = SubmitStudy(spec);
  const Study done = WaitForStudyState(study.id(), granq::v1::SUCCEEDED);
  EXPECT_EQ(done.counts().succeeded(), 2);
  for (const auto& run : RunsOf(study.id())) {
    const auto initial = manager_->store().LatestArtifact(run.id(), "initial");
    ASSERT_TRUE(initial.has_value()) << run.id();
    EXPECT_TRUE(fs::exists(data_dir_ / initial->path)) << initial->path;
    EXPECT_TRUE(run.spec().has_box_length());  // the source's box
  }
}

TEST_F(StudyManagerTest, InlineArraysOfTheBaseGoWithEveryRunNotWithTheStudy) {
  Make(Options(1), /*start=*/false);
  StudySpec spec = MakeStudy(R"([{"field": "charge", "values": [0, 0.5]}])", 1);
  for (int k = 0; k < 3 * 60; ++k) spec.mutable_base()->mutable_initial()->add_velocities(0.01 * k);
  const Study study = SubmitStudy(spec);
  EXPECT_EQ(study.spec().base().initial().velocities_size(), 0);
  EXPECT_EQ(manager_->GetStudy(study.id()).value.spec().base().initial().velocities_size(), 0);
  for (const auto& run : RunsOf(study.id())) {
    EXPECT_TRUE(run.inline_initial_omitted()) << run.id();
    const auto full = manager_->Get(run.id(), RunView::kFull);
    ASSERT_TRUE(full.ok());
    ASSERT_EQ(full.value.spec().initial().velocities_size(), 180) << run.id();
    EXPECT_EQ(full.value.spec().initial().velocities(179), 0.01 * 179);
  }
}

class StudyOwnershipTest : public StudyManagerTest, protected InProcessService {
 protected:
  void SetUp() override {
    StudyManagerTest::SetUp();
    Make(Options(1), /*start=*/false);
    StartService(*manager_, dir_);
  }
  void TearDown() override {
    StopService();
    StudyManagerTest::TearDown();
  }
  grpc::StatusCode GetAs(const std::string& token, const std::string& id, Study* study = nullptr) {
    granq::v1::GetStudyRequest request;
    request.set_study_id(id);
    Study reply;
    const auto status = stub_->GetStudy(As(token).get(), request, &reply);
    if (study != nullptr) *study = reply;
    return status.error_code();
  }
};

TEST_F(StudyOwnershipTest, AStudyIsItsSubmittersAndAnAdminsAsARunIs) {
  granq::v1::SubmitStudyRequest submit;
  *submit.mutable_study() = MakeStudy(R"([{"field": "charge", "values": [0, 0.5]}])", 1);
  Study study;
  ASSERT_TRUE(stub_->SubmitStudy(As(alice_).get(), submit, &study).ok());
  EXPECT_EQ(study.owner(), "alice");
  EXPECT_EQ(GetAs(alice_, study.id()), grpc::StatusCode::OK);
  EXPECT_EQ(GetAs(bob_, study.id()), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(GetAs(admin_, study.id()), grpc::StatusCode::OK);
  EXPECT_EQ(GetAs(bob_, "s000000000000"), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(GetAs("no-token", study.id()), grpc::StatusCode::UNAUTHENTICATED);

  granq::v1::GetStudyRequest empty;
  Study reply;
  const auto invalid = stub_->GetStudy(As(alice_).get(), empty, &reply);
  EXPECT_EQ(invalid.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(Contains(invalid.error_message(), "study_id")) << invalid.error_message();

  granq::v1::GetStudyResultsRequest results_request;
  results_request.set_study_id(study.id());
  granq::v1::StudyResults results;
  EXPECT_EQ(stub_->GetStudyResults(As(bob_).get(), results_request, &results).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  ASSERT_TRUE(stub_->GetStudyResults(As(alice_).get(), results_request, &results).ok());
  EXPECT_EQ(results.points_size(), 2);

  granq::v1::ListRunsRequest runs_request;
  runs_request.set_study_id(study.id());
  granq::v1::ListRunsResponse runs;
  EXPECT_EQ(stub_->ListRuns(As(bob_).get(), runs_request, &runs).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  ASSERT_TRUE(stub_->ListRuns(As(alice_).get(), runs_request, &runs).ok());
  EXPECT_EQ(runs.runs_size(), 2);

  granq::v1::ListStudiesRequest list_request;
  granq::v1::ListStudiesResponse list;
  ASSERT_TRUE(stub_->ListStudies(As(bob_).get(), list_request, &list).ok());
  EXPECT_EQ(list.studies_size(), 0);
  ASSERT_TRUE(stub_->ListStudies(As(alice_).get(), list_request, &list).ok());
  ASSERT_EQ(list.studies_size(), 1);
  EXPECT_EQ(list.studies(0).point_status_size(), 0);
  EXPECT_EQ(list.studies(0).counts().queued(), 2);
  list_request.set_owner("alice");
  EXPECT_EQ(stub_->ListStudies(As(bob_).get(), list_request, &list).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  ASSERT_TRUE(stub_->ListStudies(As(admin_).get(), list_request, &list).ok());
  EXPECT_EQ(list.studies_size(), 1);
  list_request.set_owner("");
  list_request.set_page_token("not-a-token");
  const auto bad_token = stub_->ListStudies(As(alice_).get(), list_request, &list);
  EXPECT_EQ(bad_token.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(Contains(bad_token.error_message(), "page_token")) << bad_token.error_message();

  granq::v1::CancelStudyRequest cancel;
  cancel.set_study_id(study.id());
  EXPECT_EQ(stub_->CancelStudy(As(bob_).get(), cancel, &reply).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(manager_->GetStudy(study.id()).value.counts().queued(), 2);  // bob changed nothing
  ASSERT_TRUE(stub_->CancelStudy(As(admin_).get(), cancel, &reply).ok());
  EXPECT_EQ(reply.state(), granq::v1::CANCELLED);
  EXPECT_EQ(reply.counts().cancelled(), 2);
}

}  // namespace
}  // namespace granq::server
