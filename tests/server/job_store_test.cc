// JobStore and the SQLite wrapper against real database files, each test in a fresh temporary
// directory (removed afterwards).
#include "store/job_store.h"

#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <atomic>
#include <fstream>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "store/sqlite.h"

namespace granq::server {
namespace {

namespace fs = std::filesystem;
using google::protobuf::util::MessageDifferencer;
using granq::v1::RadialDistribution;
using granq::v1::RunState;
using granq::v1::TelemetrySample;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

v1::Run MakeRun(const std::string& id, const std::string& owner = "alice",
                RunState state = granq::v1::QUEUED) {
  v1::Run run;
  run.set_id(id);
  run.set_owner(owner);
  run.set_state(state);
  run.mutable_spec()->set_particles(100);
  return run;
}

// A run with every field of granq.v1.Run set, so that a lossy round trip shows up.
v1::Run FullRun(const std::string& id) {
  v1::Run run = MakeRun(id, "carol", granq::v1::RUNNING);
  auto* spec = run.mutable_spec();
  spec->set_name("dense charged gas");
  spec->set_particles(4000);
  spec->set_packing_fraction(0.3);
  spec->set_diameter(1.0);
  spec->set_mass(2.5);
  spec->set_charge(-0.75);
  spec->set_restitution(0.9);
  spec->set_tangential_restitution(0.2);
  spec->set_friction(0.4);
  spec->set_temperature(1.5);
  spec->set_seed(18446744073709551615ull);
  spec->mutable_coulomb()->set_method(granq::v1::PPPM);
  spec->mutable_coulomb()->set_accuracy(1e-5);
  spec->set_time_step(0.0);
  spec->set_max_overlap(0.02);
  spec->mutable_stop()->set_time(100.0);
  spec->mutable_stop()->set_steps(1000000);
  spec->mutable_output()->set_telemetry_every(50);
  spec->mutable_output()->set_rdf_bins(200);
  spec->mutable_initial()->add_positions(0.5);
  spec->mutable_initial()->add_positions(1.5);
  spec->mutable_initial()->add_positions(2.5);
  run.mutable_submit_time()->set_seconds(1700000000);
  run.mutable_submit_time()->set_nanos(123456789);
  run.mutable_start_time()->set_seconds(1700000010);
  run.mutable_finish_time()->set_seconds(1700000020);
  run.set_progress(0.625);
  run.set_step(123456);
  run.set_time(61.25);
  run.set_temperature(0.03125);
  auto* coulomb = run.mutable_coulomb();
  coulomb->set_method("pppm");
  coulomb->set_alpha(3.1);
  coulomb->set_real_cutoff(2.2);
  coulomb->set_k_cutoff(7);
  coulomb->set_mesh(32);
  coulomb->set_assignment_order(5);
  coulomb->set_estimated_error(8e-6);
  run.add_warnings("Gamma >= 10 under minimum image");
  run.add_warnings("overlap > maxOverlap");
  run.set_error("none yet");
  run.set_telemetry_samples(10);
  return run;
}

TelemetrySample Sample(int64_t seq) {
  TelemetrySample sample;
  sample.set_seq(seq);
  sample.set_step(100 * seq);
  sample.set_time(0.5 * static_cast<double>(seq));
  sample.set_dt(0.005);
  sample.set_temperature(1.0 / static_cast<double>(seq + 1));
  sample.set_rotational_temperature(0.25);
  sample.set_kinetic_energy(3.0);
  sample.set_potential_energy(-1.0);
  sample.set_total_energy(2.0);
  sample.set_collisions(7 * seq);
  sample.set_collision_rate(0.125);
  sample.set_enskog_ratio(1.0625);
  sample.set_coupling(2.5);
  sample.set_max_overlap(1e-3);
  return sample;
}

std::vector<TelemetrySample> Samples(int64_t first, int64_t count) {
  std::vector<TelemetrySample> samples;
  for (int64_t seq = first; seq < first + count; ++seq) samples.push_back(Sample(seq));
  return samples;
}

RadialDistribution MakeRdf(const std::string& run_id, int64_t step) {
  RadialDistribution rdf;
  rdf.set_run_id(run_id);
  rdf.set_step(step);
  rdf.set_time(0.01 * static_cast<double>(step));
  rdf.set_samples(4);
  for (int i = 0; i < 5; ++i) {
    rdf.add_r(0.1 * (i + 0.5));
    rdf.add_g(1.0 + 0.01 * i);
  }
  return rdf;
}

Artifact MakeArtifact(const std::string& run_id, const std::string& kind, int index) {
  Artifact artifact;
  artifact.run_id = run_id;
  artifact.kind = kind;
  artifact.index = index;
  artifact.step = 1000 * index;
  artifact.time = 2.5 * index;
  artifact.particles = 4000;
  artifact.path = "runs/" + run_id + "/" + kind + "-" + std::to_string(index) + ".bin";
  artifact.bytes = 96000 + index;
  artifact.sha256 = Sha256Hex(artifact.path);
  return artifact;
}

void ExpectSameArtifact(const Artifact& a, const Artifact& b) {
  EXPECT_EQ(a.run_id, b.run_id);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.index, b.index);
  EXPECT_EQ(a.step, b.step);
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.particles, b.particles);
  EXPECT_EQ(a.path, b.path);
  EXPECT_EQ(a.bytes, b.bytes);
  EXPECT_EQ(a.sha256, b.sha256);
}

std::vector<std::string> Ids(const std::vector<v1::Run>& runs) {
  std::vector<std::string> ids;
  for (const auto& run : runs) ids.push_back(run.id());
  return ids;
}

// Runs one statement on a separate read-only connection (not through the code under test) and
// returns column 0 of the first row as text.
std::string RawQuery(const fs::path& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  std::string result = "<error>";
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK) {
    result = sqlite3_step(stmt) == SQLITE_ROW
                 ? reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0))
                 : "<no row>";
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return result;
}

class JobStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "granq_store_test_XXXXXX").string();
    ASSERT_NE(mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
    path_ = dir_ / "jobs.db";
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }

  std::unique_ptr<JobStore> Open() { return JobStore::Open(path_); }

  fs::path dir_;
  fs::path path_;
};

TEST_F(JobStoreTest, OpenCreatesSchemaVersion5InWalMode) {
  auto store = Open();
  EXPECT_EQ(store->schema_version(), JobStore::kSchemaVersion);
  EXPECT_EQ(JobStore::kSchemaVersion, 5);
  EXPECT_TRUE(fs::exists(path_));
  EXPECT_EQ(RawQuery(path_, "PRAGMA user_version"), "5");
  EXPECT_EQ(RawQuery(path_, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(RawQuery(path_,
                     "SELECT group_concat(name, ',') FROM (SELECT name FROM sqlite_schema WHERE "
                     "type = 'table' ORDER BY name)"),
            "artifacts,executor_jobs,rdf,rdf_frames,run_inline_initial,run_specs,runs,studies,"
            "study_points,telemetry");
  EXPECT_EQ(RawQuery(path_,
                     "SELECT group_concat(name, ',') FROM (SELECT name FROM sqlite_schema WHERE "
                     "type = 'index' AND sql IS NOT NULL ORDER BY name)"),
            "executor_jobs_open,runs_by_owner,runs_by_request,runs_by_state,runs_by_study,"
            "studies_by_owner,studies_by_request");
}

TEST_F(JobStoreTest, ExecutorJobsAreKeptPerAttemptUntilTheyEnd) {
  auto store = Open();
  store->InsertRun(MakeRun("run-a", "alice", granq::v1::QUEUED));
  ExecutorJob job;
  job.run_id = "run-a";
  job.attempt = 0;
  job.executor = "slurm";
  job.job_name = "granq-run-a-0";
  store->PutExecutorJob(job);  // recorded before the submit: no job id yet
  auto open = store->OpenExecutorJobs("slurm");
  ASSERT_EQ(open.size(), 1u);
  EXPECT_EQ(open[0].job_id, "");
  EXPECT_EQ(open[0].submitted_ns, 0);
  job.job_id = "17_3";
  job.submitted_ns = 1000;
  job.scheduler_state = "RUNNING";
  store->PutExecutorJob(job);
  job.ended_ns = 2000;
  job.scheduler_state = "TIMEOUT";
  job.reason = "TimeLimit";
  store->PutExecutorJob(job);
  ExecutorJob retry = job;
  retry.attempt = 1;
  retry.job_name = "granq-run-a-1";
  retry.job_id = "18";
  retry.ended_ns = 0;
  retry.scheduler_state = "PENDING";
  retry.reason = "";
  retry.cancel_requested = true;
  store->PutExecutorJob(retry);
  store.reset();  // the daemon restarts
  store = Open();
  open = store->OpenExecutorJobs("slurm");
  ASSERT_EQ(open.size(), 1u);
  EXPECT_EQ(open[0].attempt, 1);
  EXPECT_EQ(open[0].job_id, "18");
  EXPECT_TRUE(open[0].cancel_requested);
  EXPECT_TRUE(store->OpenExecutorJobs("other").empty());
  const auto all = store->ExecutorJobsOf("run-a");
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].job_id, "17_3");
  EXPECT_EQ(all[0].ended_ns, 2000);
  EXPECT_EQ(all[0].scheduler_state, "TIMEOUT");
  EXPECT_EQ(all[0].reason, "TimeLimit");
  EXPECT_FALSE(all[0].cancel_requested);
}

TEST_F(JobStoreTest, ReopenKeepsEverything) {
  const v1::Run full = FullRun("run-full");
  {
    auto store = Open();
    store->InsertRun(MakeRun("run-a", "alice", granq::v1::SUCCEEDED));
    store->InsertRun(full);
    store->AppendTelemetry("run-full", Samples(0, 10));
    store->PutRdf("run-full", MakeRdf("run-full", 5000));
    store->PutArtifact(MakeArtifact("run-full", "snapshot", 0));
    store->PutArtifact(MakeArtifact("run-full", "snapshot", 1));
    store->PutArtifact(MakeArtifact("run-full", "checkpoint", 0));
  }  // the daemon stops

  auto store = Open();
  EXPECT_EQ(store->schema_version(), JobStore::kSchemaVersion);
  const auto run = store->GetRun("run-full", RunView::kFull);
  ASSERT_TRUE(run.has_value());
  EXPECT_TRUE(MessageDifferencer::Equals(*run, full)) << run->DebugString();

  EXPECT_EQ(store->TelemetryCount("run-full"), 10);
  const auto samples = store->ReadTelemetry("run-full", 0, 0);
  ASSERT_EQ(samples.size(), 10u);
  for (int64_t i = 0; i < 10; ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(samples[i], Sample(i))) << i;
  }

  const auto rdf = store->GetRdf("run-full");
  ASSERT_TRUE(rdf.has_value());
  EXPECT_TRUE(MessageDifferencer::Equals(*rdf, MakeRdf("run-full", 5000)));

  const auto snapshots = store->ListArtifacts("run-full", "snapshot");
  ASSERT_EQ(snapshots.size(), 2u);
  ExpectSameArtifact(snapshots[0], MakeArtifact("run-full", "snapshot", 0));
  ExpectSameArtifact(snapshots[1], MakeArtifact("run-full", "snapshot", 1));
  const auto checkpoint = store->LatestArtifact("run-full", "checkpoint");
  ASSERT_TRUE(checkpoint.has_value());
  ExpectSameArtifact(*checkpoint, MakeArtifact("run-full", "checkpoint", 0));

  // Submission order survives the restart: a run submitted afterwards is the newest.
  store->InsertRun(MakeRun("run-b"));
  std::string next;
  EXPECT_EQ(Ids(store->ListRuns({}, &next)),
            (std::vector<std::string>{"run-b", "run-full", "run-a"}));
  EXPECT_EQ(store->RunsInState(granq::v1::SUCCEEDED).size(), 1u);
  // Telemetry continues where it stopped.
  store->AppendTelemetry("run-full", Samples(10, 5));
  EXPECT_EQ(store->TelemetryCount("run-full"), 15);
}

TEST_F(JobStoreTest, NewerSchemaVersionIsRefused) {
  Open().reset();
  {
    sqlite::Database db(path_);
    db.Exec("PRAGMA user_version = 6");
  }
  try {
    Open();
    FAIL() << "a version 6 database was opened";
  } catch (const StoreError& e) {
    const std::string message = e.what();
    EXPECT_TRUE(Contains(message, "version 6")) << message;
    EXPECT_TRUE(Contains(message, "version 5")) << message;
  }
  EXPECT_EQ(RawQuery(path_, "PRAGMA user_version"), "6");  // left untouched
}

TEST_F(JobStoreTest, FileThatIsNotADatabaseIsAStoreError) {
  {
    std::ofstream out(path_, std::ios::binary);
    for (int i = 0; i < 200; ++i) out << "this is a text file, not a SQLite database\n";
  }
  try {
    Open();
    FAIL() << "a text file was opened as a database";
  } catch (const StoreError& e) {
    const std::string message = e.what();
    EXPECT_TRUE(Contains(message, "not a database")) << message;
    EXPECT_TRUE(Contains(message, path_.string())) << message;
  }
}

TEST_F(JobStoreTest, PathThatIsADirectoryIsAStoreError) {
  EXPECT_THROW(JobStore::Open(dir_), StoreError);
  EXPECT_THROW(JobStore::Open(dir_ / "missing" / "jobs.db"), StoreError);
}

TEST_F(JobStoreTest, DuplicateInsertIsRefused) {
  auto store = Open();
  store->InsertRun(MakeRun("run-1", "alice"));
  try {
    store->InsertRun(MakeRun("run-1", "mallory", granq::v1::FAILED));
    FAIL() << "duplicate accepted";
  } catch (const StoreError& e) {
    EXPECT_TRUE(Contains(e.what(), "already exists")) << e.what();
  }
  EXPECT_EQ(store->GetRun("run-1")->owner(), "alice");
  EXPECT_EQ(store->ListRuns({}, nullptr).size(), 1u);
  EXPECT_THROW(store->InsertRun(MakeRun("")), StoreError);
}

TEST_F(JobStoreTest, GetRunOfUnknownIdIsEmpty) {
  auto store = Open();
  EXPECT_FALSE(store->GetRun("nope").has_value());
}

TEST_F(JobStoreTest, UpdateRunReplacesEveryFieldButIdAndSpec) {
  auto store = Open();
  store->InsertRun(MakeRun("run-1", "alice", granq::v1::QUEUED));
  store->InsertRun(MakeRun("run-2", "alice", granq::v1::QUEUED));

  v1::Run updated = FullRun("run-1");
  updated.set_state(granq::v1::FAILED);
  updated.set_owner("bob");
  updated.set_error("diverged");
  store->UpdateRun(updated);

  const auto run = store->GetRun("run-1");
  ASSERT_TRUE(run.has_value());
  // The spec is the one inserted: an update never rewrites it.
  v1::Run expected = updated;
  *expected.mutable_spec() = MakeRun("run-1").spec();
  EXPECT_TRUE(MessageDifferencer::Equals(*run, expected)) << run->DebugString();
  // The query columns follow the blob.
  EXPECT_EQ(Ids(store->RunsInState(granq::v1::FAILED)), std::vector<std::string>{"run-1"});
  EXPECT_EQ(Ids(store->RunsInState(granq::v1::QUEUED)), std::vector<std::string>{"run-2"});
  ListQuery by_bob;
  by_bob.owner = "bob";
  EXPECT_EQ(Ids(store->ListRuns(by_bob, nullptr)), std::vector<std::string>{"run-1"});
  // The submission order is kept: run-2 is still the newer one.
  EXPECT_EQ(Ids(store->ListRuns({}, nullptr)), (std::vector<std::string>{"run-2", "run-1"}));

  EXPECT_THROW(store->UpdateRun(MakeRun("missing")), StoreError);
}

TEST_F(JobStoreTest, ListRunsIsNewestFirstAndFilters) {
  auto store = Open();
  store->InsertRun(MakeRun("r1", "alice", granq::v1::QUEUED));
  store->InsertRun(MakeRun("r2", "bob", granq::v1::RUNNING));
  store->InsertRun(MakeRun("r3", "alice", granq::v1::SUCCEEDED));
  store->InsertRun(MakeRun("r4", "bob", granq::v1::QUEUED));
  store->InsertRun(MakeRun("r5", "alice", granq::v1::QUEUED));
  store->InsertRun(MakeRun("r6", "carol", granq::v1::FAILED));

  std::string next = "stale";
  EXPECT_EQ(Ids(store->ListRuns({}, &next)),
            (std::vector<std::string>{"r6", "r5", "r4", "r3", "r2", "r1"}));
  EXPECT_EQ(next, "");

  ListQuery alice;
  alice.owner = "alice";
  EXPECT_EQ(Ids(store->ListRuns(alice, &next)), (std::vector<std::string>{"r5", "r3", "r1"}));

  ListQuery queued;
  queued.state = granq::v1::QUEUED;
  EXPECT_EQ(Ids(store->ListRuns(queued, &next)), (std::vector<std::string>{"r5", "r4", "r1"}));

  ListQuery alice_queued = alice;
  alice_queued.state = granq::v1::QUEUED;
  EXPECT_EQ(Ids(store->ListRuns(alice_queued, &next)), (std::vector<std::string>{"r5", "r1"}));

  ListQuery nobody;
  nobody.owner = "dave";
  EXPECT_TRUE(store->ListRuns(nobody, &next).empty());
  EXPECT_EQ(next, "");

  ListQuery cancelled;
  cancelled.state = granq::v1::CANCELLED;
  EXPECT_TRUE(store->ListRuns(cancelled, &next).empty());
}

TEST_F(JobStoreTest, ListRunsPaginatesWithoutDuplicatesOrGaps) {
  auto store = Open();
  std::vector<std::string> newest_first;
  for (int i = 0; i < 25; ++i) {
    const std::string id = "run-" + std::to_string(i);
    store->InsertRun(MakeRun(id, i % 5 == 0 ? "bob" : "alice"));
    newest_first.insert(newest_first.begin(), id);
  }

  ListQuery query;
  query.page_size = 10;
  std::vector<std::string> seen;
  std::vector<size_t> page_sizes;
  std::string next;
  do {
    const auto page = store->ListRuns(query, &next);
    page_sizes.push_back(page.size());
    for (const auto& run : page) seen.push_back(run.id());
    query.page_token = next;
  } while (!next.empty() && page_sizes.size() < 10);
  EXPECT_EQ(page_sizes, (std::vector<size_t>{10, 10, 5}));
  EXPECT_EQ(seen, newest_first);
  EXPECT_EQ(std::set<std::string>(seen.begin(), seen.end()).size(), 25u);

  // An exact multiple of the page size ends without an empty extra page.
  ListQuery alice;
  alice.owner = "alice";  // 20 runs
  alice.page_size = 10;
  EXPECT_EQ(store->ListRuns(alice, &next).size(), 10u);
  ASSERT_FALSE(next.empty());
  alice.page_token = next;
  EXPECT_EQ(store->ListRuns(alice, &next).size(), 10u);
  EXPECT_EQ(next, "");

  // A run submitted between pages does not disturb the pages that follow.
  ListQuery first;
  first.page_size = 10;
  const auto page1 = store->ListRuns(first, &next);
  store->InsertRun(MakeRun("late"));
  first.page_token = next;
  const auto page2 = store->ListRuns(first, &next);
  ASSERT_EQ(page2.size(), 10u);
  EXPECT_EQ(page2.front().id(), newest_first[10]);

  // Page size: 0 is the default 50, below 1 is 1.
  ListQuery all;
  all.page_size = 0;
  EXPECT_EQ(store->ListRuns(all, &next).size(), 26u);
  EXPECT_EQ(next, "");
  ListQuery one;
  one.page_size = -7;
  EXPECT_EQ(Ids(store->ListRuns(one, &next)), std::vector<std::string>{"late"});
  EXPECT_FALSE(next.empty());
  ListQuery huge;
  huge.page_size = 1000000;
  EXPECT_EQ(store->ListRuns(huge, &next).size(), 26u);
}

TEST_F(JobStoreTest, ListRunsRejectsABadPageToken) {
  auto store = Open();
  store->InsertRun(MakeRun("r1"));
  for (const std::string token : {"abc", "-1", "0", "12x", " 5", "+5", "99999999999999999999"}) {
    ListQuery query;
    query.page_token = token;
    try {
      store->ListRuns(query, nullptr);
      ADD_FAILURE() << "token \"" << token << "\" accepted";
    } catch (const StoreError& e) {
      EXPECT_TRUE(Contains(e.what(), "invalid page_token")) << e.what();
    }
  }
}

TEST_F(JobStoreTest, RunsInStateIsOldestFirst) {
  auto store = Open();
  store->InsertRun(MakeRun("q1", "alice", granq::v1::QUEUED));
  store->InsertRun(MakeRun("x1", "alice", granq::v1::RUNNING));
  store->InsertRun(MakeRun("q2", "bob", granq::v1::QUEUED));
  store->InsertRun(MakeRun("x2", "bob", granq::v1::RUNNING));
  store->InsertRun(MakeRun("q3", "carol", granq::v1::QUEUED));
  EXPECT_EQ(Ids(store->RunsInState(granq::v1::QUEUED)),
            (std::vector<std::string>{"q1", "q2", "q3"}));
  EXPECT_EQ(Ids(store->RunsInState(granq::v1::RUNNING)), (std::vector<std::string>{"x1", "x2"}));
  EXPECT_TRUE(store->RunsInState(granq::v1::CANCELLED).empty());
}

TEST_F(JobStoreTest, AppendTelemetryMustBeContiguous) {
  auto store = Open();
  store->InsertRun(MakeRun("run"));
  store->InsertRun(MakeRun("other"));
  EXPECT_EQ(store->TelemetryCount("run"), 0);

  EXPECT_THROW(store->AppendTelemetry("run", Samples(1, 3)), StoreError);  // must start at 0
  store->AppendTelemetry("run", Samples(0, 5));
  EXPECT_EQ(store->TelemetryCount("run"), 5);

  EXPECT_THROW(store->AppendTelemetry("run", Samples(6, 2)), StoreError);  // gap
  EXPECT_THROW(store->AppendTelemetry("run", Samples(4, 2)), StoreError);  // duplicate
  EXPECT_THROW(store->AppendTelemetry("run", Samples(0, 5)), StoreError);  // replay

  // 5 and 6 are fine but 8 is not: the whole batch is rolled back.
  std::vector<TelemetrySample> broken = Samples(5, 2);
  broken.push_back(Sample(8));
  try {
    store->AppendTelemetry("run", broken);
    FAIL() << "gap inside a batch accepted";
  } catch (const StoreError& e) {
    EXPECT_TRUE(Contains(e.what(), "seq 8")) << e.what();
    EXPECT_TRUE(Contains(e.what(), "expected 7")) << e.what();
  }
  EXPECT_EQ(store->TelemetryCount("run"), 5);
  EXPECT_EQ(store->ReadTelemetry("run", 0, 0).size(), 5u);

  store->AppendTelemetry("run", Samples(5, 3));
  EXPECT_EQ(store->TelemetryCount("run"), 8);
  store->AppendTelemetry("run", {});  // nothing to do
  EXPECT_EQ(store->TelemetryCount("run"), 8);

  // Counts are per run.
  EXPECT_EQ(store->TelemetryCount("other"), 0);
  store->AppendTelemetry("other", Samples(0, 2));
  EXPECT_EQ(store->TelemetryCount("other"), 2);
  EXPECT_EQ(store->TelemetryCount("run"), 8);

  // A run that does not exist has no telemetry (foreign key).
  EXPECT_THROW(store->AppendTelemetry("ghost", Samples(0, 1)), StoreError);
  EXPECT_EQ(store->TelemetryCount("ghost"), 0);
}

TEST_F(JobStoreTest, ReadTelemetryHonoursFromSeqAndLimit) {
  auto store = Open();
  store->InsertRun(MakeRun("run"));
  store->AppendTelemetry("run", Samples(0, 20));

  auto seqs = [&](int64_t from, int limit) {
    std::vector<int64_t> out;
    for (const auto& s : store->ReadTelemetry("run", from, limit)) out.push_back(s.seq());
    return out;
  };
  EXPECT_EQ(seqs(0, 0).size(), 20u);
  EXPECT_EQ(seqs(0, -1).size(), 20u);
  EXPECT_EQ(seqs(5, 3), (std::vector<int64_t>{5, 6, 7}));
  EXPECT_EQ(seqs(18, 10), (std::vector<int64_t>{18, 19}));
  EXPECT_EQ(seqs(17, 0), (std::vector<int64_t>{17, 18, 19}));
  EXPECT_TRUE(seqs(20, 0).empty());
  EXPECT_TRUE(seqs(100, 5).empty());
  EXPECT_EQ(seqs(-3, 2), (std::vector<int64_t>{0, 1}));
  EXPECT_TRUE(store->ReadTelemetry("unknown", 0, 0).empty());

  const auto samples = store->ReadTelemetry("run", 12, 1);
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_TRUE(MessageDifferencer::Equals(samples[0], Sample(12)));
}

TEST_F(JobStoreTest, TruncateTelemetryDropsTheTail) {
  auto store = Open();
  store->InsertRun(MakeRun("run"));
  store->AppendTelemetry("run", Samples(0, 10));
  store->TruncateTelemetry("run", 6);
  EXPECT_EQ(store->TelemetryCount("run"), 6);
  EXPECT_EQ(store->ReadTelemetry("run", 0, 0).back().seq(), 5);
  // A resumed run recomputes from the checkpoint's seq.
  EXPECT_THROW(store->AppendTelemetry("run", Samples(10, 1)), StoreError);
  store->AppendTelemetry("run", Samples(6, 4));
  EXPECT_EQ(store->TelemetryCount("run"), 10);
  store->TruncateTelemetry("run", 20);  // beyond the end: nothing
  EXPECT_EQ(store->TelemetryCount("run"), 10);
  store->TruncateTelemetry("run", 0);
  EXPECT_EQ(store->TelemetryCount("run"), 0);
  store->AppendTelemetry("run", Samples(0, 1));
  EXPECT_EQ(store->TelemetryCount("run"), 1);
}

TEST_F(JobStoreTest, PutRdfReplacesTheFrame) {
  auto store = Open();
  store->InsertRun(MakeRun("run"));
  EXPECT_FALSE(store->GetRdf("run").has_value());
  store->PutRdf("run", MakeRdf("run", 1000));
  EXPECT_TRUE(MessageDifferencer::Equals(*store->GetRdf("run"), MakeRdf("run", 1000)));
  store->PutRdf("run", MakeRdf("run", 2000));
  EXPECT_TRUE(MessageDifferencer::Equals(*store->GetRdf("run"), MakeRdf("run", 2000)));
  EXPECT_EQ(RawQuery(path_, "SELECT COUNT(*) FROM rdf"), "1");
  EXPECT_THROW(store->PutRdf("ghost", MakeRdf("ghost", 1)), StoreError);
}

// Every frame is kept by step; a frame of a step stored again (a resumed run recomputes it)
// replaces the earlier one; frames are read in order of step.
TEST_F(JobStoreTest, RdfFramesAreKeptByStep) {
  auto store = Open();
  store->InsertRun(MakeRun("run"));
  store->InsertRun(MakeRun("other"));
  EXPECT_EQ(store->CountRdfFrames("run"), 0);
  EXPECT_FALSE(store->GetRdfFrame("run", 0).has_value());
  store->PutRdf("run", MakeRdf("run", 2000));
  store->PutRdf("run", MakeRdf("run", 1000));
  store->PutRdf("run", MakeRdf("run", 3000));
  store->PutRdf("run", MakeRdf("run", 2000));
  store->PutRdf("other", MakeRdf("other", 500));
  EXPECT_EQ(store->CountRdfFrames("run"), 3);
  for (int64_t k = 0; k < 3; ++k) {
    const auto frame = store->GetRdfFrame("run", k);
    ASSERT_TRUE(frame.has_value()) << k;
    EXPECT_TRUE(MessageDifferencer::Equals(*frame, MakeRdf("run", 1000 * (k + 1)))) << k;
  }
  EXPECT_FALSE(store->GetRdfFrame("run", 3).has_value());
  EXPECT_EQ(store->GetRdf("run")->step(), 2000);  // the latest written
  EXPECT_EQ(store->CountRdfFrames("other"), 1);
}

TEST_F(JobStoreTest, ArtifactsUpsertListAndLatest) {
  auto store = Open();
  store->InsertRun(MakeRun("run"));
  store->InsertRun(MakeRun("other"));
  EXPECT_TRUE(store->ListArtifacts("run", "snapshot").empty());
  EXPECT_FALSE(store->LatestArtifact("run", "snapshot").has_value());

  store->PutArtifact(MakeArtifact("run", "snapshot", 2));
  store->PutArtifact(MakeArtifact("run", "snapshot", 0));
  store->PutArtifact(MakeArtifact("run", "snapshot", 1));
  store->PutArtifact(MakeArtifact("run", "checkpoint", 0));
  store->PutArtifact(MakeArtifact("other", "snapshot", 7));

  auto snapshots = store->ListArtifacts("run", "snapshot");
  ASSERT_EQ(snapshots.size(), 3u);
  for (int i = 0; i < 3; ++i) ExpectSameArtifact(snapshots[i], MakeArtifact("run", "snapshot", i));
  ExpectSameArtifact(*store->LatestArtifact("run", "snapshot"), MakeArtifact("run", "snapshot", 2));
  ExpectSameArtifact(*store->LatestArtifact("run", "checkpoint"),
                     MakeArtifact("run", "checkpoint", 0));
  ExpectSameArtifact(*store->LatestArtifact("other", "snapshot"),
                     MakeArtifact("other", "snapshot", 7));

  Artifact rewritten = MakeArtifact("run", "snapshot", 1);
  rewritten.path = "runs/run/snapshot-1.rewritten.bin";
  rewritten.bytes = 12;
  rewritten.sha256 = Sha256Hex("rewritten");
  rewritten.step = 1111;
  rewritten.time = 3.75;
  rewritten.particles = 3999;
  store->PutArtifact(rewritten);
  snapshots = store->ListArtifacts("run", "snapshot");
  ASSERT_EQ(snapshots.size(), 3u);
  ExpectSameArtifact(snapshots[1], rewritten);
  EXPECT_FALSE(store->LatestArtifact("run", "movie").has_value());
  EXPECT_THROW(store->PutArtifact(MakeArtifact("ghost", "snapshot", 0)), StoreError);
}

// The v1 schema as it was released, with one run whose spec sits inside its row.
void CreateVersion1Database(const fs::path& path, const v1::Run& run) {
  sqlite::Database db(path);
  db.Exec(R"sql(
CREATE TABLE runs (id TEXT NOT NULL PRIMARY KEY, submit_order INTEGER NOT NULL UNIQUE,
  owner TEXT NOT NULL, state INTEGER NOT NULL, run BLOB NOT NULL);
CREATE INDEX runs_by_owner ON runs (owner, submit_order);
CREATE INDEX runs_by_state ON runs (state, submit_order);
CREATE TABLE telemetry (run_id TEXT NOT NULL REFERENCES runs (id), seq INTEGER NOT NULL,
  sample BLOB NOT NULL, PRIMARY KEY (run_id, seq)) WITHOUT ROWID;
CREATE TABLE rdf (run_id TEXT NOT NULL PRIMARY KEY REFERENCES runs (id), frame BLOB NOT NULL);
CREATE TABLE artifacts (run_id TEXT NOT NULL REFERENCES runs (id), kind TEXT NOT NULL,
  idx INTEGER NOT NULL, step INTEGER NOT NULL, time REAL NOT NULL, particles INTEGER NOT NULL,
  path TEXT NOT NULL, bytes INTEGER NOT NULL, sha256 TEXT NOT NULL,
  PRIMARY KEY (run_id, kind, idx));
PRAGMA user_version = 1;
)sql");
  sqlite::Statement insert(db,
                           "INSERT INTO runs (id, submit_order, owner, state, run) "
                           "VALUES (?1, 1, ?2, ?3, ?4)");
  const std::string bytes = run.SerializeAsString();
  insert.Bind(1, run.id());
  insert.Bind(2, run.owner());
  insert.Bind(3, static_cast<int>(run.state()));
  insert.Bind(4, sqlite::Blob{bytes});
  insert.Execute();
}

TEST_F(JobStoreTest, MigrationToVersion2MovesSpecsOutOfTheRunRows) {
  const v1::Run full = FullRun("old-run");  // with inline positions
  CreateVersion1Database(path_, full);
  auto store = Open();
  EXPECT_EQ(store->schema_version(), JobStore::kSchemaVersion);  // through 2 and 3 to 4
  const auto whole = store->GetRun("old-run", RunView::kFull);
  ASSERT_TRUE(whole.has_value());
  EXPECT_TRUE(MessageDifferencer::Equals(*whole, full)) << whole->DebugString();
  const auto basic = store->GetRun("old-run");
  ASSERT_TRUE(basic.has_value());
  EXPECT_TRUE(basic->inline_initial_omitted());
  EXPECT_EQ(basic->spec().initial().positions_size(), 0);
  EXPECT_EQ(basic->spec().name(), "dense charged gas");
  // The row keeps the mutable fields only.
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM run_specs"), "1");
  EXPECT_EQ(RawQuery(path_, "SELECT inline_values FROM run_specs"), "3");
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM run_inline_initial"), "1");
  v1::Run without_spec = full;
  without_spec.clear_spec();
  EXPECT_EQ(RawQuery(path_, "SELECT length(run) FROM runs"),
            std::to_string(without_spec.ByteSizeLong()));
  // Version 3: an old run has no g(r) history; new frames go into it.
  EXPECT_EQ(store->CountRdfFrames("old-run"), 0);
  store->PutRdf("old-run", MakeRdf("old-run", 100));
  EXPECT_EQ(store->CountRdfFrames("old-run"), 1);
}

TEST_F(JobStoreTest, ViewsLeaveInlineArraysOutUnlessFullAndUpdatesNeverRewriteTheSpec) {
  auto store = Open();
  v1::Run run = MakeRun("big", "alice", granq::v1::QUEUED);
  for (int k = 0; k < 30000; ++k) {
    run.mutable_spec()->mutable_initial()->add_positions(0.5 * k);
    run.mutable_spec()->mutable_initial()->add_velocities(-0.25 * k);
  }
  const v1::Run submitted = run;
  store->InsertRun(run);
  store->InsertRun(MakeRun("small"));
  const auto basic = store->GetRun("big");
  ASSERT_TRUE(basic.has_value());
  EXPECT_TRUE(basic->inline_initial_omitted());
  EXPECT_EQ(basic->spec().initial().positions_size(), 0);
  EXPECT_EQ(basic->spec().particles(), 100);
  EXPECT_FALSE(store->GetRun("small")->inline_initial_omitted());
  const auto full = store->GetRun("big", RunView::kFull);
  EXPECT_TRUE(MessageDifferencer::Equals(*full, submitted));
  EXPECT_TRUE(MessageDifferencer::Equals(*store->GetRunSpec("big"), submitted.spec()));
  ASSERT_EQ(store->ListRuns({}, nullptr).size(), 2u);
  EXPECT_EQ(store->ListRuns({}, nullptr)[1].spec().initial().positions_size(), 0);
  EXPECT_EQ(store->RunsInState(granq::v1::QUEUED)[0].spec().initial().velocities_size(), 0);
  // A progress update (with the basic spec it was read with) leaves the arrays alone, and the
  // row stays small.
  v1::Run progress = *basic;
  progress.set_state(granq::v1::RUNNING);
  progress.set_step(1000);
  store->UpdateRun(progress);
  EXPECT_LT(std::stoi(RawQuery(path_, "SELECT length(run) FROM runs WHERE id = 'big'")), 200);
  EXPECT_TRUE(MessageDifferencer::Equals(*store->GetRunSpec("big"), submitted.spec()));
  EXPECT_EQ(store->GetRunState("big"), granq::v1::RUNNING);
  EXPECT_FALSE(store->GetRunState("missing").has_value());
}

TEST_F(JobStoreTest, EndedRunsAreFinal) {
  auto store = Open();
  store->InsertRun(MakeRun("done", "alice", granq::v1::RUNNING));
  v1::Run run = *store->GetRun("done");
  run.set_state(granq::v1::SUCCEEDED);
  store->UpdateRun(run);
  for (auto state : {granq::v1::RUNNING, granq::v1::QUEUED, granq::v1::FAILED}) {
    run.set_state(state);
    try {
      store->UpdateRun(run);
      ADD_FAILURE() << "an ended run became " << granq::v1::RunState_Name(state);
    } catch (const StoreError& e) {
      EXPECT_TRUE(Contains(e.what(), "SUCCEEDED")) << e.what();
      EXPECT_TRUE(Contains(e.what(), "final")) << e.what();
    }
  }
  EXPECT_EQ(store->GetRunState("done"), granq::v1::SUCCEEDED);
}

TEST_F(JobStoreTest, RecordProgressStoresSamplesAndTheRunTogetherWithTheTrueCount) {
  auto store = Open();
  store->InsertRun(MakeRun("run", "alice", granq::v1::RUNNING));
  v1::Run run = *store->GetRun("run");
  run.set_step(500);
  run.set_telemetry_samples(99);  // what the caller believes; the store counts
  store->RecordProgress(run, Samples(0, 5));
  EXPECT_EQ(store->GetRun("run")->telemetry_samples(), 5);
  EXPECT_EQ(store->GetRun("run")->step(), 500);
  // A bad batch leaves both as they were.
  run.set_step(900);
  EXPECT_THROW(store->RecordProgress(run, Samples(7, 2)), StoreError);
  EXPECT_EQ(store->TelemetryCount("run"), 5);
  EXPECT_EQ(store->GetRun("run")->step(), 500);
}

TEST_F(JobStoreTest, ASubmitKeyReturnsTheRunItMadeForItsOwnerOnly) {
  auto store = Open();
  const SubmitKey key{"req-1", "digest-a"};
  const auto first = store->InsertRun(MakeRun("r1", "alice"), &key);
  EXPECT_TRUE(first.inserted);
  const auto again = store->InsertRun(MakeRun("r2", "alice"), &key);
  EXPECT_FALSE(again.inserted);
  EXPECT_EQ(again.run_id, "r1");
  EXPECT_EQ(again.request_sha256, "digest-a");
  EXPECT_FALSE(store->GetRun("r2").has_value());
  const auto found = store->FindSubmit("alice", "req-1");
  ASSERT_TRUE(found.has_value());
  EXPECT_EQ(found->run_id, "r1");
  // Another user's identical key is another request.
  EXPECT_FALSE(store->FindSubmit("bob", "req-1").has_value());
  EXPECT_TRUE(store->InsertRun(MakeRun("r3", "bob"), &key).inserted);
  // The key survives a restart.
  store.reset();
  store = Open();
  EXPECT_EQ(store->FindSubmit("alice", "req-1")->run_id, "r1");
  // An initial artifact goes in with the run, in the same transaction.
  Artifact initial = MakeArtifact("r4", "initial", 0);
  store->InsertRun(MakeRun("r4"), nullptr, &initial);
  ASSERT_TRUE(store->LatestArtifact("r4", "initial").has_value());
  EXPECT_EQ(store->AllArtifactPaths(), std::vector<std::string>{initial.path});
}

TEST(Sha256HexTest, KnownDigests) {
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  const std::string with_nul("a\0b", 3);
  EXPECT_NE(Sha256Hex(with_nul), Sha256Hex("a"));
}

TEST_F(JobStoreTest, ConcurrentWritersAndReaders) {
  constexpr int kWriters = 4;
  constexpr int kSamples = 200;
  constexpr int kBatch = 10;
  auto store = Open();
  for (int w = 0; w < kWriters; ++w) store->InsertRun(MakeRun("run-" + std::to_string(w)));

  std::atomic<int> errors{0};
  std::atomic<int> writers_left{kWriters};
  std::mutex message_mu;
  std::string first_error;
  auto record = [&](const std::string& what) {
    if (errors.fetch_add(1) == 0) {
      std::lock_guard lock(message_mu);
      first_error = what;
    }
  };

  std::vector<std::thread> threads;
  for (int w = 0; w < kWriters; ++w) {
    threads.emplace_back([&, w] {
      const std::string id = "run-" + std::to_string(w);
      try {
        for (int first = 0; first < kSamples; first += kBatch) {
          store->AppendTelemetry(id, Samples(first, kBatch));
          v1::Run run = *store->GetRun(id);
          run.set_telemetry_samples(first + kBatch);
          run.set_state(granq::v1::RUNNING);
          store->UpdateRun(run);
        }
      } catch (const std::exception& e) {
        record(e.what());
      }
      writers_left.fetch_sub(1);
    });
  }
  for (int r = 0; r < 2; ++r) {
    threads.emplace_back([&, r] {
      try {
        while (writers_left.load() > 0) {
          for (int w = 0; w < kWriters; ++w) {
            const std::string id = "run-" + std::to_string(w);
            const int64_t count = store->TelemetryCount(id);
            const auto samples = store->ReadTelemetry(id, 0, r == 0 ? 0 : 25);
            // Readers only ever see whole batches, as a contiguous prefix.
            if (r == 0 &&
                (samples.size() % kBatch != 0 || static_cast<int64_t>(samples.size()) < count)) {
              record("torn read of " + id + ": " + std::to_string(samples.size()) + " samples");
            }
            for (size_t i = 0; i < samples.size(); ++i) {
              if (samples[i].seq() != static_cast<int64_t>(i)) record("out of order in " + id);
            }
          }
          store->ListRuns({}, nullptr);
        }
      } catch (const std::exception& e) {
        record(e.what());
      }
    });
  }
  for (auto& thread : threads) thread.join();

  EXPECT_EQ(errors.load(), 0) << first_error;
  for (int w = 0; w < kWriters; ++w) {
    const std::string id = "run-" + std::to_string(w);
    EXPECT_EQ(store->TelemetryCount(id), kSamples);
    const auto samples = store->ReadTelemetry(id, 0, 0);
    ASSERT_EQ(samples.size(), static_cast<size_t>(kSamples));
    for (int i = 0; i < kSamples; ++i) {
      EXPECT_TRUE(MessageDifferencer::Equals(samples[i], Sample(i)));
    }
    EXPECT_EQ(store->GetRun(id)->telemetry_samples(), kSamples);
  }
}

// The wrapper itself.
class SqliteWrapperTest : public JobStoreTest {};

TEST_F(SqliteWrapperTest, ErrorsNameTheSqlAndSqliteMessage) {
  sqlite::Database db(path_);
  try {
    sqlite::Statement statement(db, "SELEC 1 FROM nowhere");
    FAIL() << "bad SQL prepared";
  } catch (const StoreError& e) {
    EXPECT_TRUE(Contains(e.what(), "SELEC 1 FROM nowhere")) << e.what();
    EXPECT_TRUE(Contains(e.what(), "syntax error")) << e.what();
  }
  db.Exec("CREATE TABLE t (x INTEGER PRIMARY KEY)");
  db.Exec("INSERT INTO t VALUES (1)");
  try {
    db.Exec("INSERT INTO t VALUES (1)");
    FAIL() << "duplicate key inserted";
  } catch (const StoreError& e) {
    EXPECT_TRUE(Contains(e.what(), "UNIQUE constraint failed: t.x")) << e.what();
    EXPECT_TRUE(Contains(e.what(), "INSERT INTO t VALUES (1)")) << e.what();
  }
  EXPECT_THROW(sqlite::Statement(db, "SELECT 1; SELECT 2"), StoreError);
  EXPECT_EQ(db.QueryText("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(db.QueryInt64("PRAGMA synchronous"), 2);
  EXPECT_EQ(db.QueryInt64("PRAGMA foreign_keys"), 1);
  EXPECT_EQ(db.QueryInt64("PRAGMA busy_timeout"), sqlite::Database::kBusyTimeoutMs);
}

TEST_F(SqliteWrapperTest, TransactionRollsBackUnlessCommitted) {
  sqlite::Database db(path_);
  db.Exec("CREATE TABLE t (x INTEGER)");
  {
    sqlite::Transaction transaction(db);
    db.Exec("INSERT INTO t VALUES (1)");
  }
  EXPECT_EQ(db.QueryInt64("SELECT COUNT(*) FROM t"), 0);
  try {
    sqlite::Transaction transaction(db);
    db.Exec("INSERT INTO t VALUES (2)");
    throw std::runtime_error("boom");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(db.QueryInt64("SELECT COUNT(*) FROM t"), 0);
  {
    sqlite::Transaction transaction(db);
    db.Exec("INSERT INTO t VALUES (3)");
    transaction.Commit();
  }
  EXPECT_EQ(db.QueryInt64("SELECT COUNT(*) FROM t"), 1);
}

TEST_F(SqliteWrapperTest, StatementBindsAndReadsTypedValues) {
  sqlite::Database db(path_);
  db.Exec("CREATE TABLE t (i INTEGER, d REAL, s TEXT, b BLOB, n INTEGER)");
  const std::string blob("\x00\x01\xff", 3);
  {
    sqlite::Statement insert(db, "INSERT INTO t VALUES (?1, ?2, ?3, ?4, ?5)");
    insert.Bind(1, int64_t{-9007199254740993});
    insert.Bind(2, 0.1);
    insert.Bind(3, std::string_view("h\xc3\xa9llo"));
    insert.Bind(4, sqlite::Blob{blob});
    insert.BindNull(5);
    insert.Execute();
    EXPECT_EQ(db.Changes(), 1);
    insert.Reset();
    insert.Bind(1, 7);
    insert.Bind(2, 2.0);
    insert.Bind(3, std::string_view(""));
    insert.Bind(4, sqlite::Blob{""});
    insert.Execute();  // ?5 was cleared by Reset: NULL
  }
  sqlite::Statement select(db, "SELECT i, d, s, b, n, typeof(b) FROM t ORDER BY rowid");
  ASSERT_TRUE(select.Step());
  EXPECT_EQ(select.ColumnInt64(0), -9007199254740993);
  EXPECT_EQ(select.ColumnDouble(1), 0.1);
  EXPECT_EQ(select.ColumnText(2), "h\xc3\xa9llo");
  EXPECT_EQ(select.ColumnBlob(3), blob);
  EXPECT_TRUE(select.ColumnIsNull(4));
  EXPECT_EQ(select.ColumnText(5), "blob");
  ASSERT_TRUE(select.Step());
  EXPECT_EQ(select.ColumnInt(0), 7);
  EXPECT_TRUE(select.ColumnIsNull(4));
  EXPECT_EQ(select.ColumnText(5), "blob");
  EXPECT_FALSE(select.Step());
}

}  // namespace
}  // namespace granq::server
