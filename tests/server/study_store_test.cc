// The studies of the job store (schema v4, docs/service.md): the v3 -> v4 migration, the one
// transaction of InsertStudy, counts per point by SQL, listings and stored point results,
// against real SQLite files in fresh temporary directories.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "store/job_store.h"
#include "store/sqlite.h"

namespace granq::server {
namespace {

namespace fs = std::filesystem;
using granq::v1::RunState;

std::string RawQuery(const fs::path& path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* stmt = nullptr;
  std::string result = "<error>";
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK) {
    result = sqlite3_step(stmt) == SQLITE_ROW && sqlite3_column_text(stmt, 0) != nullptr
                 ? reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0))
                 : "<no row>";
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return result;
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

// A study of `points` x `replicas` runs, ids "<id>-p<point>-r<replica>".
struct StudyRows {
  v1::Study study;
  std::vector<v1::Run> runs;
};

StudyRows MakeStudy(const std::string& id, const std::string& owner, int points, int replicas) {
  StudyRows rows;
  rows.study.set_id(id);
  rows.study.set_owner(owner);
  rows.study.mutable_spec()->set_name(id);
  rows.study.mutable_spec()->mutable_base()->set_particles(100);
  rows.study.mutable_spec()->set_replicas(replicas);
  rows.study.mutable_submit_time()->set_seconds(1'800'000'000);
  rows.study.mutable_submit_time()->set_nanos(123);
  rows.study.set_points(points);
  rows.study.set_replicas(replicas);
  rows.study.set_runs(points * replicas);
  for (int p = 0; p < points; ++p) {
    auto* status = rows.study.add_point_status();
    status->set_point(p);
    auto* c = status->add_coordinates();
    c->set_field("charge");
    c->set_value(std::to_string(p));
    for (int k = 0; k < replicas; ++k) {
      v1::Run run = MakeRun(id + "-p" + std::to_string(p) + "-r" + std::to_string(k), owner);
      run.set_study_id(id);
      run.set_point(p);
      run.set_replica(k);
      rows.runs.push_back(run);
    }
  }
  return rows;
}

std::vector<std::string> StudyIds(const std::vector<v1::Study>& studies) {
  std::vector<std::string> ids;
  for (const auto& s : studies) ids.push_back(s.id());
  return ids;
}

class StudyStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "granq_study_store_XXXXXX").string();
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

// The v3 schema as it was released (v1 + v2 + v3), with one finished run in it.
void CreateVersion3Database(const fs::path& path, const v1::Run& run) {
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
CREATE TABLE run_specs (run_id TEXT NOT NULL PRIMARY KEY REFERENCES runs (id),
  spec BLOB NOT NULL, inline_values INTEGER NOT NULL);
CREATE TABLE run_inline_initial (run_id TEXT NOT NULL PRIMARY KEY REFERENCES runs (id),
  arrays BLOB NOT NULL);
ALTER TABLE runs ADD COLUMN request_id TEXT;
ALTER TABLE runs ADD COLUMN request_sha256 TEXT;
CREATE UNIQUE INDEX runs_by_request ON runs (owner, request_id) WHERE request_id IS NOT NULL;
CREATE TABLE rdf_frames (run_id TEXT NOT NULL REFERENCES runs (id), step INTEGER NOT NULL,
  frame BLOB NOT NULL, PRIMARY KEY (run_id, step)) WITHOUT ROWID;
PRAGMA user_version = 3;
)sql");
  v1::Run row = run;
  row.clear_spec();
  const std::string bytes = row.SerializeAsString();
  const std::string spec = run.spec().SerializeAsString();
  sqlite::Statement insert(db,
                           "INSERT INTO runs (id, submit_order, owner, state, run) "
                           "VALUES (?1, 1, ?2, ?3, ?4)");
  insert.Bind(1, run.id());
  insert.Bind(2, run.owner());
  insert.Bind(3, static_cast<int>(run.state()));
  insert.Bind(4, sqlite::Blob{bytes});
  insert.Execute();
  sqlite::Statement insert_spec(
      db, "INSERT INTO run_specs (run_id, spec, inline_values) VALUES (?1, ?2, 0)");
  insert_spec.Bind(1, run.id());
  insert_spec.Bind(2, sqlite::Blob{spec});
  insert_spec.Execute();
}

TEST_F(StudyStoreTest, MigrationFromVersion3KeepsRunsAndAddsStudies) {
  v1::Run old = MakeRun("old-run", "bob", granq::v1::SUCCEEDED);
  old.mutable_finish_time()->set_seconds(1'700'000'000);
  CreateVersion3Database(path_, old);
  {
    auto store = Open();
    EXPECT_EQ(store->schema_version(), JobStore::kSchemaVersion);
    const auto run = store->GetRun("old-run");
    ASSERT_TRUE(run.has_value());
    EXPECT_EQ(run->owner(), "bob");
    EXPECT_EQ(run->state(), granq::v1::SUCCEEDED);
    EXPECT_TRUE(run->study_id().empty());
    EXPECT_EQ(RawQuery(path_, "SELECT COALESCE(study_id, 'null') FROM runs"), "null");
    // The old run belongs to no study, and a study goes in beside it.
    auto rows = MakeStudy("s1", "bob", 2, 1);
    ASSERT_TRUE(store->InsertStudy(rows.study, rows.runs).inserted);
    EXPECT_EQ(store->CountStudyRuns("s1").total.queued(), 2);
    ListQuery query;
    query.study_id = "s1";
    EXPECT_EQ(store->ListRuns(query, nullptr).size(), 2u);
    query.study_id.reset();
    EXPECT_EQ(store->ListRuns(query, nullptr).size(), 3u);
  }
  // Reopening the migrated database migrates nothing again.
  auto store = Open();
  EXPECT_EQ(store->schema_version(), JobStore::kSchemaVersion);
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM studies"), "1");
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM study_points"), "2");
}

TEST_F(StudyStoreTest, InsertStudyStoresTheStudyAndEveryRunOrNothing) {
  auto store = Open();
  auto rows = MakeStudy("s1", "alice", 3, 2);
  const auto outcome = store->InsertStudy(rows.study, rows.runs);
  EXPECT_TRUE(outcome.inserted);
  EXPECT_EQ(outcome.run_id, "s1");
  const auto study = store->GetStudy("s1");
  ASSERT_TRUE(study.has_value());
  EXPECT_EQ(study->owner(), "alice");
  EXPECT_EQ(study->points(), 3);
  EXPECT_EQ(study->replicas(), 2);
  EXPECT_EQ(study->runs(), 6);
  EXPECT_EQ(study->submit_time().seconds(), 1'800'000'000);
  EXPECT_EQ(study->submit_time().nanos(), 123);
  EXPECT_EQ(study->spec().name(), "s1");
  ASSERT_EQ(study->point_status_size(), 3);
  EXPECT_EQ(study->point_status(2).point(), 2);
  EXPECT_EQ(study->point_status(2).coordinates(0).value(), "2");
  EXPECT_EQ(store->GetStudyOwner("s1"), "alice");
  const auto runs = store->StudyRuns("s1");
  ASSERT_EQ(runs.size(), 6u);
  for (size_t k = 0; k < runs.size(); ++k) {
    EXPECT_EQ(runs[k].study_id(), "s1");
    EXPECT_EQ(runs[k].point(), static_cast<int>(k / 2));
    EXPECT_EQ(runs[k].replica(), static_cast<int>(k % 2));
    EXPECT_EQ(runs[k].spec().particles(), 100);
  }
  EXPECT_EQ(store->StudyRuns("s1", 1).size(), 2u);
  EXPECT_EQ(store->StudyRuns("s1", 1)[1].id(), "s1-p1-r1");
  const auto point = store->GetStudyPoint("s1", 2);
  ASSERT_TRUE(point.has_value());
  EXPECT_EQ(point->replicas, 2);
  EXPECT_EQ(point->where.point(), 2);
  EXPECT_EQ(point->where.coordinates(0).field(), "charge");
  EXPECT_FALSE(store->GetStudyPoint("s1", 3).has_value());

  // A study whose last run cannot be inserted (its id exists) leaves nothing behind.
  auto bad = MakeStudy("s2", "alice", 2, 2);
  bad.runs.back().set_id(rows.runs.front().id());
  EXPECT_THROW(store->InsertStudy(bad.study, bad.runs), StoreError);
  EXPECT_FALSE(store->GetStudy("s2").has_value());
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM studies"), "1");
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM study_points WHERE study_id = 's2'"), "0");
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM runs"), "6");
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM run_specs"), "6");
  // A run not tagged with the study is refused too.
  auto untagged = MakeStudy("s3", "alice", 1, 1);
  untagged.runs[0].set_study_id("other");
  EXPECT_THROW(store->InsertStudy(untagged.study, untagged.runs), StoreError);
  EXPECT_FALSE(store->GetStudy("s3").has_value());
  EXPECT_THROW(store->InsertStudy(rows.study, {}), StoreError);  // a duplicate study id
}

TEST_F(StudyStoreTest, CountsAreGroupedByPointAndStateWithTheLastEnd) {
  auto store = Open();
  auto rows = MakeStudy("s1", "alice", 2, 3);
  store->InsertStudy(rows.study, rows.runs);
  auto progress = store->CountStudyRuns("s1");
  EXPECT_EQ(progress.total.queued(), 6);
  EXPECT_EQ(progress.last_end_unix_ns, 0);
  const auto set = [&](int index, RunState state, int64_t end_seconds) {
    v1::Run run = rows.runs[static_cast<size_t>(index)];
    run.clear_spec();
    run.set_state(state);
    if (end_seconds > 0) run.mutable_finish_time()->set_seconds(end_seconds);
    store->UpdateRun(run);
  };
  set(0, granq::v1::SUCCEEDED, 100);
  set(1, granq::v1::RUNNING, 0);
  set(2, granq::v1::FAILED, 300);
  set(4, granq::v1::CANCELLED, 200);
  progress = store->CountStudyRuns("s1");
  EXPECT_EQ(progress.total.queued(), 2);
  EXPECT_EQ(progress.total.running(), 1);
  EXPECT_EQ(progress.total.succeeded(), 1);
  EXPECT_EQ(progress.total.failed(), 1);
  EXPECT_EQ(progress.total.cancelled(), 1);
  ASSERT_EQ(progress.per_point.size(), 2u);
  EXPECT_EQ(progress.per_point[0].succeeded(), 1);
  EXPECT_EQ(progress.per_point[0].running(), 1);
  EXPECT_EQ(progress.per_point[0].failed(), 1);
  EXPECT_EQ(progress.per_point[0].queued(), 0);
  EXPECT_EQ(progress.per_point[1].queued(), 2);
  EXPECT_EQ(progress.per_point[1].cancelled(), 1);
  EXPECT_EQ(progress.last_end_unix_ns, 300'000'000'000);
  // A run of no study, and another study, count for neither.
  store->InsertRun(MakeRun("lonely"));
  auto other = MakeStudy("s2", "alice", 1, 1);
  store->InsertStudy(other.study, other.runs);
  EXPECT_EQ(store->CountStudyRuns("s1").total.queued(), 2);
  EXPECT_EQ(store->CountStudyRuns("s2").total.queued(), 1);
  EXPECT_TRUE(store->CountStudyRuns("nope").per_point.empty());
}

TEST_F(StudyStoreTest, ListStudiesIsNewestFirstPagedAndFilteredByOwner) {
  auto store = Open();
  for (int k = 0; k < 7; ++k) {
    auto rows = MakeStudy("s" + std::to_string(k), k % 2 ? "bob" : "alice", 1, 1);
    store->InsertStudy(rows.study, rows.runs);
  }
  ListQuery query;
  query.page_size = 3;
  std::vector<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    query.page_token = token;
    for (const auto& id : StudyIds(store->ListStudies(query, &token))) seen.push_back(id);
    ++pages;
  } while (!token.empty() && pages < 10);
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(seen, (std::vector<std::string>{"s6", "s5", "s4", "s3", "s2", "s1", "s0"}));
  query = {};
  query.owner = "bob";
  EXPECT_EQ(StudyIds(store->ListStudies(query, &token)),
            (std::vector<std::string>{"s5", "s3", "s1"}));
  EXPECT_TRUE(token.empty());
  const auto listed = store->ListStudies(query, nullptr);
  EXPECT_EQ(listed[0].point_status_size(), 0);  // a listing leaves the points out
  EXPECT_EQ(listed[0].runs(), 1);
  query.page_token = "x1";
  EXPECT_THROW(store->ListStudies(query, nullptr), StoreError);
}

TEST_F(StudyStoreTest, ListRunsFiltersByStudy) {
  auto store = Open();
  store->InsertRun(MakeRun("alone"));
  auto a = MakeStudy("sa", "alice", 2, 2);
  auto b = MakeStudy("sb", "alice", 1, 1);
  store->InsertStudy(a.study, a.runs);
  store->InsertStudy(b.study, b.runs);
  ListQuery query;
  query.study_id = "sa";
  query.page_size = 3;
  std::string token;
  const auto first = store->ListRuns(query, &token);
  ASSERT_EQ(first.size(), 3u);
  EXPECT_EQ(first[0].id(), "sa-p1-r1");  // newest first
  EXPECT_FALSE(token.empty());
  query.page_token = token;
  const auto second = store->ListRuns(query, &token);
  ASSERT_EQ(second.size(), 1u);
  EXPECT_EQ(second[0].id(), "sa-p0-r0");
  EXPECT_TRUE(token.empty());
  query = {};
  query.study_id = "sb";
  query.owner = "bob";
  EXPECT_TRUE(store->ListRuns(query, nullptr).empty());
}

TEST_F(StudyStoreTest, ASubmitKeyReturnsTheStudyItMadeForItsOwnerOnly) {
  auto store = Open();
  const SubmitKey key{"req-1", "digest-1"};
  auto first = MakeStudy("s1", "alice", 1, 2);
  EXPECT_TRUE(store->InsertStudy(first.study, first.runs, &key).inserted);
  auto again = MakeStudy("s2", "alice", 1, 2);
  const auto outcome = store->InsertStudy(again.study, again.runs, &key);
  EXPECT_FALSE(outcome.inserted);
  EXPECT_EQ(outcome.run_id, "s1");
  EXPECT_EQ(outcome.request_sha256, "digest-1");
  EXPECT_FALSE(store->GetStudy("s2").has_value());
  EXPECT_EQ(RawQuery(path_, "SELECT count(*) FROM runs"), "2");
  const auto found = store->FindStudySubmit("alice", "req-1");
  ASSERT_TRUE(found.has_value());
  EXPECT_EQ(found->run_id, "s1");
  EXPECT_FALSE(store->FindStudySubmit("bob", "req-1").has_value());
  // The same key by another user is that user's own; a run's key is not a study's.
  auto bobs = MakeStudy("s3", "bob", 1, 1);
  EXPECT_TRUE(store->InsertStudy(bobs.study, bobs.runs, &key).inserted);
  EXPECT_FALSE(store->FindSubmit("alice", "req-1").has_value());
}

TEST_F(StudyStoreTest, PointResultsAreStoredAndTheLargerCountWins) {
  auto store = Open();
  auto rows = MakeStudy("s1", "alice", 2, 2);
  store->InsertStudy(rows.study, rows.runs);
  EXPECT_TRUE(store->GetStudyPointResults("s1").empty());
  v1::StudyPointResults results;
  results.set_point(1);
  results.set_replicas(2);
  results.add_time(0.5);
  store->PutStudyPointResults("s1", 2, results);
  // An older computation (from one run) arriving late does not replace it.
  v1::StudyPointResults older;
  older.set_point(1);
  older.set_replicas(1);
  store->PutStudyPointResults("s1", 1, older);
  auto stored = store->GetStudyPointResults("s1");
  ASSERT_EQ(stored.size(), 1u);
  EXPECT_EQ(stored[0].point, 1);
  EXPECT_EQ(stored[0].succeeded, 2);
  EXPECT_EQ(stored[0].results.replicas(), 2);
  EXPECT_EQ(stored[0].results.time_size(), 1);
  // A recomputation from as many runs replaces it (GetStudyResults of a stale point).
  results.add_time(1.5);
  store->PutStudyPointResults("s1", 2, results);
  stored = store->GetStudyPointResults("s1");
  EXPECT_EQ(stored[0].results.time_size(), 2);
  // A point that does not exist stores nothing.
  results.set_point(9);
  store->PutStudyPointResults("s1", 2, results);
  EXPECT_EQ(store->GetStudyPointResults("s1").size(), 1u);
}

}  // namespace
}  // namespace granq::server
