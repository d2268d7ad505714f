// Studies through real granqd processes (docs/studies.md, In granqd): a 2 x 2 points x 2
// replicas study survives a kill -9 of granqd in its middle (every run ends SUCCEEDED once
// granqd is back, results for 4 points of 2 replicas each); CancelStudy in the middle ends the
// unfinished runs and keeps the finished ones; the HTTP API's study views with the same tokens.
#include <google/protobuf/util/json_util.h>
#include <signal.h>

#include <chrono>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "daemon_harness.h"
#include "service/auth.h"
// Last: it includes <resolv.h>, whose `_res` macro breaks Eigen headers included after it.
#include <httplib.h>

namespace {

using namespace granq_test;
using Clock = std::chrono::steady_clock;
using granq::v1::Study;

constexpr auto kDeadline = std::chrono::seconds(50);

// Small runs of about a tenth of a second each, checkpointed often enough that a kill finds a
// checkpoint to resume from.
granq::v1::StudySpec TwoByTwoStudy() {
  granq::v1::StudySpec study;
  const std::string json = R"({"name": "e2e-study",
    "base": {"particles": 250, "packingFraction": 0.1, "restitution": 0.9, "seed": 5,
             "stop": {"steps": 6000},
             "output": {"telemetryEvery": 100, "rdfEvery": 1000, "snapshotEvery": 0,
                        "checkpointEvery": 1000}},
    "vary": [{"field": "charge", "values": [0, 0.5]},
             {"field": "restitution", "values": [0.8, 0.95]}],
    "replicas": 2})";
  const auto status = google::protobuf::util::JsonStringToMessage(json, &study);
  EXPECT_TRUE(status.ok()) << status.ToString();
  return study;
}

// Retried on UNAVAILABLE with the same request_id, as `granq submit` does: the first call on a
// channel to a restarted granqd may find the dead daemon's connection.
Study SubmitStudy(Daemon& d, const granq::v1::StudySpec& spec, const std::string& token = "") {
  granq::v1::SubmitStudyRequest request;
  *request.mutable_study() = spec;
  request.set_request_id("e2e-study-1");
  const auto deadline = Clock::now() + std::chrono::seconds(20);
  while (true) {
    grpc::ClientContext ctx;
    if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
    ctx.set_wait_for_ready(true);
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    Study study;
    const auto status = d.stub().SubmitStudy(&ctx, request, &study);
    if (status.error_code() == grpc::StatusCode::UNAVAILABLE && Clock::now() < deadline) continue;
    EXPECT_TRUE(status.ok()) << status.error_message();
    return study;
  }
}

grpc::Status GetStudy(Daemon& d, const std::string& id, Study* study) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  granq::v1::GetStudyRequest request;
  request.set_study_id(id);
  return d.stub().GetStudy(&ctx, request, study);
}

// Polls GetStudy until `done` holds; the last study seen.
Study WaitForStudy(Daemon& d, const std::string& id, const std::function<bool(const Study&)>& done,
                   const char* what) {
  const auto deadline = Clock::now() + kDeadline;
  Study study;
  while (Clock::now() < deadline) {
    Study seen;
    if (GetStudy(d, id, &seen).ok()) {
      study = seen;
      if (done(study)) return study;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << "study " << id << " never got " << what << ": " << study.ShortDebugString();
  return study;
}

std::vector<granq::v1::Run> StudyRuns(Daemon& d, const std::string& id) {
  grpc::ClientContext ctx;
  granq::v1::ListRunsRequest request;
  request.set_study_id(id);
  request.set_page_size(1000);
  granq::v1::ListRunsResponse response;
  const auto status = d.stub().ListRuns(&ctx, request, &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return {response.runs().begin(), response.runs().end()};
}

granq::v1::StudyResults Results(Daemon& d, const std::string& id) {
  grpc::ClientContext ctx;
  granq::v1::GetStudyResultsRequest request;
  request.set_study_id(id);
  granq::v1::StudyResults results;
  const auto status = d.stub().GetStudyResults(&ctx, request, &results);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return results;
}

class StudyService : public Service {};

TEST_F(StudyService, AKillNineInTheMiddleOfAStudyAndARestartFinishEveryRun) {
  Daemon d(dir_ / "data", 2);
  const Study submitted = SubmitStudy(d, TwoByTwoStudy());
  ASSERT_EQ(submitted.points(), 4);
  ASSERT_EQ(submitted.runs(), 8);
  // The middle: a run has finished, another is running with a checkpoint behind it or not and
  // at least half of its 6000 steps to go (so that it is still running at the kill, also on a
  // loaded machine: a run that ends between the look and the kill is recovered as finished).
  std::string victim;
  const Study middle = WaitForStudy(
      d, submitted.id(),
      [&](const Study& s) {
        if (s.counts().succeeded() < 1 || s.counts().running() < 1) return false;
        for (const auto& run : StudyRuns(d, submitted.id())) {
          if (run.state() == granq::v1::RUNNING && run.step() <= 3000) victim = run.id();
        }
        return !victim.empty();
      },
      "a finished run and a running one with half of its steps to go");
  ASSERT_LT(middle.counts().succeeded(), 8) << "the study ended before the kill";
  ASSERT_EQ(d.Stop(SIGKILL), 128 + SIGKILL);

  d.Start(2);
  // The retried submit (same request_id) finds the study that the first call made.
  EXPECT_EQ(SubmitStudy(d, TwoByTwoStudy()).id(), submitted.id());
  const Study done = WaitForStudy(
      d, submitted.id(),
      [](const Study& s) {
        return granq::v1::RunState_IsValid(s.state()) && s.state() >= granq::v1::SUCCEEDED;
      },
      "an end");
  EXPECT_EQ(done.state(), granq::v1::SUCCEEDED);
  EXPECT_EQ(done.counts().succeeded(), 8);
  ASSERT_EQ(done.point_status_size(), 4);
  for (const auto& point : done.point_status()) EXPECT_EQ(point.counts().succeeded(), 2);

  const auto runs = StudyRuns(d, submitted.id());
  ASSERT_EQ(runs.size(), 8u);
  std::set<std::pair<int, int>> cells;
  int resumed = 0;
  for (const auto& run : runs) {
    EXPECT_EQ(run.state(), granq::v1::SUCCEEDED) << run.id();
    EXPECT_EQ(run.step(), 6000) << run.id();
    EXPECT_EQ(run.telemetry_samples(), 61) << run.id();  // steps 0, 100, ..., 6000: no duplicate
    cells.insert({run.point(), run.replica()});
    bool restarted = false;
    for (const auto& warning : run.warnings()) {
      if (warning.find("granqd restarted") != std::string::npos) restarted = true;
    }
    resumed += restarted;
    if (run.id() == victim) {
      EXPECT_TRUE(restarted) << "Recover did not resume " << victim;
    }
  }
  EXPECT_EQ(cells.size(), 8u);
  EXPECT_GE(resumed, 1) << "no run was running at the kill, or Recover did not resume it";

  const auto results = Results(d, submitted.id());
  EXPECT_EQ(results.state(), granq::v1::SUCCEEDED);
  ASSERT_EQ(results.points_size(), 4);
  for (int p = 0; p < 4; ++p) {
    const auto& point = results.points(p);
    EXPECT_EQ(point.point(), p);
    EXPECT_EQ(point.replicas(), 2);
    EXPECT_EQ(point.replicas_planned(), 2);
    ASSERT_EQ(point.runs_size(), 2);
    EXPECT_EQ(point.runs(0).replica(), 0);
    EXPECT_EQ(point.runs(1).replica(), 1);
    EXPECT_GT(point.time_size(), 2);
    EXPECT_EQ(point.coordinates_size(), 2);
    EXPECT_FALSE(point.rdf_g().empty());
  }
  EXPECT_EQ(results.points(3).coordinates(0).value(), "0.5");
  EXPECT_EQ(results.points(3).coordinates(1).value(), "0.95");
}

TEST_F(StudyService, CancelStudyInTheMiddleEndsTheUnfinishedRunsAndKeepsTheFinishedOnes) {
  Daemon d(dir_ / "data", 2);
  const Study submitted = SubmitStudy(d, TwoByTwoStudy());
  WaitForStudy(
      d, submitted.id(),
      [](const Study& s) { return s.counts().succeeded() >= 1 && s.counts().running() >= 1; },
      "a finished and a running run");
  std::set<std::string> finished_before;
  for (const auto& run : StudyRuns(d, submitted.id())) {
    if (run.state() == granq::v1::SUCCEEDED) finished_before.insert(run.id());
  }
  ASSERT_FALSE(finished_before.empty());
  ASSERT_LT(finished_before.size(), 8u);

  grpc::ClientContext ctx;
  granq::v1::CancelStudyRequest request;
  request.set_study_id(submitted.id());
  Study reply;
  const auto status = d.stub().CancelStudy(&ctx, request, &reply);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(reply.id(), submitted.id());

  const Study ended = WaitForStudy(
      d, submitted.id(),
      [](const Study& s) { return s.counts().queued() == 0 && s.counts().running() == 0; },
      "every run ended");
  EXPECT_EQ(ended.state(), granq::v1::CANCELLED);
  EXPECT_GE(ended.counts().cancelled(), 1);
  EXPECT_EQ(ended.counts().succeeded() + ended.counts().cancelled(), 8);
  for (const auto& run : StudyRuns(d, submitted.id())) {
    if (finished_before.count(run.id())) {
      EXPECT_EQ(run.state(), granq::v1::SUCCEEDED) << run.id();
    } else {
      // A run may have finished between the look and the cancel; none is left unfinished.
      EXPECT_TRUE(run.state() == granq::v1::CANCELLED || run.state() == granq::v1::SUCCEEDED)
          << run.id() << " " << granq::v1::RunState_Name(run.state());
    }
  }
  const auto results = Results(d, submitted.id());
  EXPECT_EQ(results.state(), granq::v1::CANCELLED);
  ASSERT_EQ(results.points_size(), 4);
  int replicas = 0;
  for (const auto& point : results.points()) replicas += point.replicas();
  EXPECT_EQ(replicas, ended.counts().succeeded());
}

// The dashboard's JSON: /api/studies, /api/studies/ID (per-point counts), its runs and results,
// with the tokens of gRPC: another user gets 403 as for a run, a bad id 400 or 404.
TEST_F(StudyService, TheHttpApiShowsStudiesToTheirOwners) {
  const fs::path tokens = dir_ / "tokens";
  const std::string alice = granq::server::Authenticator::AddToken(tokens, "alice", false);
  const std::string bob = granq::server::Authenticator::AddToken(tokens, "bob", false);
  const int http_port = FreePort();
  Daemon d(dir_ / "data", 1, tokens.string(), {"--http", "127.0.0.1:" + std::to_string(http_port)});
  granq::v1::StudySpec spec = TwoByTwoStudy();
  spec.set_replicas(1);
  const Study study = SubmitStudy(d, spec, alice);
  ASSERT_FALSE(study.id().empty());

  httplib::Client client("127.0.0.1", http_port);
  client.set_read_timeout(20, 0);
  const httplib::Headers as_alice = {{"Authorization", "Bearer " + alice}};
  const httplib::Headers as_bob = {{"Authorization", "Bearer " + bob}};

  auto list = client.Get("/api/studies", as_alice);
  ASSERT_TRUE(list);
  ASSERT_EQ(list->status, 200) << list->body;
  granq::v1::ListStudiesResponse studies;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(list->body, &studies).ok());
  ASSERT_EQ(studies.studies_size(), 1);
  EXPECT_EQ(studies.studies(0).id(), study.id());
  EXPECT_EQ(studies.studies(0).runs(), 4);
  list = client.Get("/api/studies", as_bob);
  ASSERT_TRUE(list);
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(list->body, &studies).ok());
  EXPECT_EQ(studies.studies_size(), 0);

  const std::string path = "/api/studies/" + study.id();
  auto one = client.Get(path, as_alice);
  ASSERT_TRUE(one);
  ASSERT_EQ(one->status, 200) << one->body;
  Study shown;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(one->body, &shown).ok());
  ASSERT_EQ(shown.point_status_size(), 4);
  EXPECT_EQ(shown.point_status(1).coordinates(1).field(), "restitution");
  auto foreign = client.Get(path, as_bob);
  ASSERT_TRUE(foreign);
  EXPECT_EQ(foreign->status, 403) << foreign->body;
  auto runs = client.Get("/api/runs?studyId=" + study.id(), as_bob);
  ASSERT_TRUE(runs);
  EXPECT_EQ(runs->status, 403) << runs->body;
  auto missing = client.Get("/api/studies/s000000000000", as_alice);
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404) << missing->body;
  auto unauthenticated = client.Get(path);
  ASSERT_TRUE(unauthenticated);
  EXPECT_EQ(unauthenticated->status, 401);
  auto bad_size = client.Get("/api/studies?pageSize=0", as_alice);
  ASSERT_TRUE(bad_size);
  EXPECT_EQ(bad_size->status, 400);
  EXPECT_NE(bad_size->body.find("pageSize"), std::string::npos) << bad_size->body;

  // Once it has run: its runs by study, and its results.
  const auto deadline = Clock::now() + kDeadline;
  while (Clock::now() < deadline) {
    one = client.Get(path, as_alice);
    ASSERT_TRUE(one);
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(one->body, &shown).ok());
    if (shown.state() == granq::v1::SUCCEEDED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_EQ(shown.state(), granq::v1::SUCCEEDED) << one->body;
  runs = client.Get("/api/runs?studyId=" + study.id(), as_alice);
  ASSERT_TRUE(runs);
  ASSERT_EQ(runs->status, 200);
  granq::v1::ListRunsResponse run_list;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(runs->body, &run_list).ok());
  EXPECT_EQ(run_list.runs_size(), 4);
  auto results = client.Get(path + "/results", as_alice);
  ASSERT_TRUE(results);
  ASSERT_EQ(results->status, 200) << results->body.substr(0, 500);
  granq::v1::StudyResults parsed;
  google::protobuf::util::JsonParseOptions options;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(results->body, &parsed, options).ok());
  EXPECT_EQ(parsed.points_size(), 4);
}

}  // namespace
