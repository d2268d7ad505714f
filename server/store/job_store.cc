#include "store/job_store.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <chrono>
#include <limits>
#include <string_view>
#include <utility>

#include "store/sqlite.h"
#include "wire/journal.h"

namespace granq::server {
namespace {

using sqlite::Blob;
using sqlite::Database;
using sqlite::ScopedReset;
using sqlite::Statement;
using sqlite::Transaction;

// Forward-only migrations: kMigrations[v] takes a database from user_version v to v + 1: its SQL,
// then (if any) a conversion of the rows. Each runs in one transaction together with its
// PRAGMA user_version, so a crash mid-migration leaves the previous version intact. Never edit
// a released entry; append a new one.
//
// runs.run is the serialized granq.v1.Run without its spec (lossless, and new proto fields need
// no migration); owner, state and submit_order are copied into columns only so that they can be
// queried. run_specs holds each run's spec once, without its inline initial arrays (what every
// view shows), and how many inline values it has; run_inline_initial holds those arrays (a
// granq.v1.InitialState), in a table of their own so that no query of the others ever reads
// them (up to 10^7 particles, 240 MB). A progress update rewrites a few hundred bytes.
// request_id and request_sha256 are a submit's idempotency key and what it asked for.
struct Migration {
  const char* sql;
  void (*convert)(Database& db);
};

void SplitSpecsOutOfRuns(Database& db);

constexpr std::array<Migration, JobStore::kSchemaVersion> kMigrations = {{
    // v0 -> v1
    {R"sql(
CREATE TABLE runs (
  id TEXT NOT NULL PRIMARY KEY,
  submit_order INTEGER NOT NULL UNIQUE,
  owner TEXT NOT NULL,
  state INTEGER NOT NULL,
  run BLOB NOT NULL
);
CREATE INDEX runs_by_owner ON runs (owner, submit_order);
CREATE INDEX runs_by_state ON runs (state, submit_order);
CREATE TABLE telemetry (
  run_id TEXT NOT NULL REFERENCES runs (id),
  seq INTEGER NOT NULL,
  sample BLOB NOT NULL,
  PRIMARY KEY (run_id, seq)
) WITHOUT ROWID;
CREATE TABLE rdf (
  run_id TEXT NOT NULL PRIMARY KEY REFERENCES runs (id),
  frame BLOB NOT NULL
);
CREATE TABLE artifacts (
  run_id TEXT NOT NULL REFERENCES runs (id),
  kind TEXT NOT NULL,
  idx INTEGER NOT NULL,
  step INTEGER NOT NULL,
  time REAL NOT NULL,
  particles INTEGER NOT NULL,
  path TEXT NOT NULL,
  bytes INTEGER NOT NULL,
  sha256 TEXT NOT NULL,
  PRIMARY KEY (run_id, kind, idx)
);
)sql",
     nullptr},
    // v1 -> v2: specs apart from the runs' mutable fields; idempotency keys of submits.
    {R"sql(
CREATE TABLE run_specs (
  run_id TEXT NOT NULL PRIMARY KEY REFERENCES runs (id),
  spec BLOB NOT NULL,
  inline_values INTEGER NOT NULL
);
CREATE TABLE run_inline_initial (
  run_id TEXT NOT NULL PRIMARY KEY REFERENCES runs (id),
  arrays BLOB NOT NULL
);
ALTER TABLE runs ADD COLUMN request_id TEXT;
ALTER TABLE runs ADD COLUMN request_sha256 TEXT;
CREATE UNIQUE INDEX runs_by_request ON runs (owner, request_id) WHERE request_id IS NOT NULL;
)sql",
     SplitSpecsOutOfRuns},
    // v2 -> v3: every g(r) frame of a run, by step (rdf keeps the latest, as before). Runs of
    // earlier versions have their latest frame only.
    {R"sql(
CREATE TABLE rdf_frames (
  run_id TEXT NOT NULL REFERENCES runs (id),
  step INTEGER NOT NULL,
  frame BLOB NOT NULL,
  PRIMARY KEY (run_id, step)
) WITHOUT ROWID;
)sql",
     nullptr},
    // v3 -> v4: studies (docs/studies.md). A study's runs are ordinary runs tagged with the
    // study, point and replica in columns, so that counts per point are a GROUP BY on an index;
    // ended_ns (the finish time of an ended run, NULL before) gives a study's finish time the
    // same way. study_points holds each point's coordinates (a StudyPointStatus without counts)
    // and its results (StudyPointResults, NULL until computed) with the number of SUCCEEDED
    // runs they were computed from: fewer than the point has now means stale.
    {R"sql(
CREATE TABLE studies (
  id TEXT NOT NULL PRIMARY KEY,
  submit_order INTEGER NOT NULL UNIQUE,
  owner TEXT NOT NULL,
  submit_time_ns INTEGER NOT NULL,
  points INTEGER NOT NULL,
  replicas INTEGER NOT NULL,
  spec BLOB NOT NULL,
  request_id TEXT,
  request_sha256 TEXT
);
CREATE INDEX studies_by_owner ON studies (owner, submit_order);
CREATE UNIQUE INDEX studies_by_request ON studies (owner, request_id)
  WHERE request_id IS NOT NULL;
CREATE TABLE study_points (
  study_id TEXT NOT NULL REFERENCES studies (id),
  point INTEGER NOT NULL,
  coordinates BLOB NOT NULL,
  results_succeeded INTEGER,
  results BLOB,
  PRIMARY KEY (study_id, point)
) WITHOUT ROWID;
ALTER TABLE runs ADD COLUMN study_id TEXT REFERENCES studies (id);
ALTER TABLE runs ADD COLUMN point INTEGER;
ALTER TABLE runs ADD COLUMN replica INTEGER;
ALTER TABLE runs ADD COLUMN ended_ns INTEGER;
CREATE INDEX runs_by_study ON runs (study_id, point, replica);
)sql",
     nullptr},
    // v4 -> v5: the attempts of runs handed to an external scheduler (the Slurm executor).
    {R"sql(
CREATE TABLE executor_jobs (
  run_id TEXT NOT NULL REFERENCES runs (id),
  attempt INTEGER NOT NULL,
  executor TEXT NOT NULL,
  job_name TEXT NOT NULL,
  job_id TEXT,
  submitted_ns INTEGER,
  ended_ns INTEGER,
  scheduler_state TEXT,
  reason TEXT,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  PRIMARY KEY (run_id, attempt)
) WITHOUT ROWID;
CREATE INDEX executor_jobs_open ON executor_jobs (executor, ended_ns);
)sql",
     nullptr},
}};

constexpr int kDefaultPageSize = 50;
constexpr int kMaxPageSize = 1000;

// Telemetry seqs are contiguous from 0 (AppendTelemetry enforces it, TruncateTelemetry keeps
// it), so MAX(seq) + 1 is the count, found in O(log n) on the primary key.
constexpr const char* kTelemetryCountSql =
    "SELECT COALESCE(MAX(seq) + 1, 0) FROM telemetry WHERE run_id = ?1";
constexpr const char* kInsertTelemetrySql =
    "INSERT INTO telemetry (run_id, seq, sample) VALUES (?1, ?2, ?3)";
constexpr const char* kReadTelemetrySql =
    "SELECT sample FROM telemetry WHERE run_id = ?1 AND seq >= ?2 ORDER BY seq LIMIT ?3";
// Ended runs (SUCCEEDED, FAILED, CANCELLED: ?5..?7) are final.
constexpr const char* kUpdateRunSql =
    "UPDATE runs SET owner = ?2, state = ?3, run = ?4, ended_ns = ?8 "
    "WHERE id = ?1 AND state NOT IN (?5, ?6, ?7)";
// A run as the views read it: its row, its spec without arrays, whether it has arrays.
constexpr const char* kRunColumns =
    "SELECT r.run, s.spec, s.inline_values > 0, r.submit_order FROM runs r "
    "JOIN run_specs s ON s.run_id = r.id ";
constexpr const char* kFindSubmitSql =
    "SELECT id, request_sha256 FROM runs WHERE owner = ?1 AND request_id = ?2";
constexpr const char* kFindStudySubmitSql =
    "SELECT id, request_sha256 FROM studies WHERE owner = ?1 AND request_id = ?2";
constexpr const char* kStudyColumns =
    "SELECT id, owner, submit_time_ns, points, replicas, spec, submit_order FROM studies ";

bool Ended(granq::v1::RunState state) {
  return state == granq::v1::SUCCEEDED || state == granq::v1::FAILED ||
         state == granq::v1::CANCELLED;
}

int64_t UnixNanos(const google::protobuf::Timestamp& t) {
  return t.seconds() * 1'000'000'000 + t.nanos();
}

google::protobuf::Timestamp FromUnixNanos(int64_t ns) {
  google::protobuf::Timestamp t;
  int64_t seconds = ns / 1'000'000'000;
  int64_t nanos = ns % 1'000'000'000;
  if (nanos < 0) {
    nanos += 1'000'000'000;
    --seconds;
  }
  t.set_seconds(seconds);
  t.set_nanos(static_cast<int32_t>(nanos));
  return t;
}

// The finish time an ended run contributes to its study's (ended_ns), NULL while it runs.
void BindEndedNs(Statement& statement, int index, const granq::v1::Run& run) {
  if (Ended(run.state()) && run.has_finish_time()) {
    statement.Bind(index, UnixNanos(run.finish_time()));
  } else {
    statement.BindNull(index);
  }
}

std::string Serialize(const google::protobuf::MessageLite& message) {
  std::string bytes;
  if (!message.SerializeToString(&bytes)) {
    throw StoreError("cannot serialize " + message.GetTypeName());
  }
  return bytes;
}

template <typename Message>
Message Parse(std::string_view bytes, std::string_view what) {
  Message message;
  if (!message.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    throw StoreError("corrupt " + std::string(what) + " in the job database");
  }
  return message;
}

// The run's own fields, serialized without its spec (stored once, in run_specs).
std::string SerializeWithoutSpec(const granq::v1::Run& run) {
  if (!run.has_spec()) return Serialize(run);
  granq::v1::Run copy;
  copy.CopyFrom(run);  // callers' runs carry a basic spec at most: a small copy
  copy.clear_spec();
  return Serialize(copy);
}

// Stores a spec in run_specs, its inline arrays apart; `spec` is left as it was.
void InsertSpec(Database& db, const std::string& run_id, granq::v1::RunSpec* spec) {
  granq::v1::InitialState arrays;
  const bool has_initial = spec->has_initial();  // mutable_initial() would set it
  if (has_initial) SwapInlineArrays(spec->mutable_initial(), &arrays);
  const std::string basic = Serialize(*spec);
  const int64_t values =
      arrays.positions_size() + arrays.velocities_size() + arrays.angular_velocities_size();
  const std::string inline_bytes = values > 0 ? Serialize(arrays) : "";
  if (has_initial) SwapInlineArrays(spec->mutable_initial(), &arrays);
  Statement insert(db, "INSERT INTO run_specs (run_id, spec, inline_values) VALUES (?1, ?2, ?3)");
  insert.Bind(1, run_id);
  insert.Bind(2, Blob{basic});
  insert.Bind(3, values);
  insert.Execute();
  if (values == 0) return;
  Statement insert_arrays(db, "INSERT INTO run_inline_initial (run_id, arrays) VALUES (?1, ?2)");
  insert_arrays.Bind(1, run_id);
  insert_arrays.Bind(2, Blob{inline_bytes});
  insert_arrays.Execute();
}

// v1 -> v2: every run's spec moves from its row to run_specs.
void SplitSpecsOutOfRuns(Database& db) {
  // The ids first: a table must not be changed while a query over it is still stepping.
  std::vector<std::string> ids;
  {
    Statement select(db, "SELECT id FROM runs");
    while (select.Step()) ids.push_back(select.ColumnText(0));
  }
  Statement select(db, "SELECT run FROM runs WHERE id = ?1");
  Statement update(db, "UPDATE runs SET run = ?2 WHERE id = ?1");
  for (const auto& id : ids) {
    granq::v1::Run run;
    {
      ScopedReset reset(select);
      select.Bind(1, id);
      if (!select.Step()) continue;
      run = Parse<granq::v1::Run>(select.ColumnBlob(0), "run");
    }
    InsertSpec(db, id, run.mutable_spec());
    run.clear_spec();
    const std::string bytes = Serialize(run);
    ScopedReset reset(update);
    update.Bind(1, id);
    update.Bind(2, Blob{bytes});
    update.Execute();
  }
}

// Columns of kRunColumns: the run with its basic spec.
granq::v1::Run ReadRun(const Statement& row) {
  auto run = Parse<granq::v1::Run>(row.ColumnBlob(0), "run");
  *run.mutable_spec() = Parse<granq::v1::RunSpec>(row.ColumnBlob(1), "run spec");
  run.set_inline_initial_omitted(row.ColumnInt(2) != 0);
  return run;
}

// The page token is the submit_order of the last run on the previous page, in decimal.
int64_t ParsePageToken(const std::string& token) {
  if (token.empty()) return std::numeric_limits<int64_t>::max();
  int64_t value = 0;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, value);
  if (ec != std::errc() || ptr != end || value <= 0 || token.front() == '+') {
    // Not echoed: a token is the client's bytes, of any size.
    throw StoreError("invalid page_token (pass the next_page_token of the previous page)");
  }
  return value;
}

int ClampPageSize(int page_size) {
  if (page_size == 0) return kDefaultPageSize;
  if (page_size < 1) return 1;
  return page_size > kMaxPageSize ? kMaxPageSize : page_size;
}

// Columns 0..8 of "SELECT run_id, kind, idx, step, time, particles, path, bytes, sha256".
Artifact ReadArtifact(const Statement& row) {
  Artifact artifact;
  artifact.run_id = row.ColumnText(0);
  artifact.kind = row.ColumnText(1);
  artifact.index = row.ColumnInt(2);
  artifact.step = row.ColumnInt64(3);
  artifact.time = row.ColumnDouble(4);
  artifact.particles = row.ColumnInt64(5);
  artifact.path = row.ColumnText(6);
  artifact.bytes = row.ColumnInt64(7);
  artifact.sha256 = row.ColumnText(8);
  return artifact;
}

constexpr const char* kArtifactColumns =
    "SELECT run_id, kind, idx, step, time, particles, path, bytes, sha256 FROM artifacts ";

void UpsertArtifact(Database& db, const Artifact& artifact) {
  Statement upsert(db,
                   "INSERT INTO artifacts (run_id, kind, idx, step, time, particles, path, bytes, "
                   "sha256) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) "
                   "ON CONFLICT (run_id, kind, idx) DO UPDATE SET step = excluded.step, "
                   "time = excluded.time, particles = excluded.particles, path = excluded.path, "
                   "bytes = excluded.bytes, sha256 = excluded.sha256");
  upsert.Bind(1, artifact.run_id);
  upsert.Bind(2, artifact.kind);
  upsert.Bind(3, artifact.index);
  upsert.Bind(4, artifact.step);
  upsert.Bind(5, artifact.time);
  upsert.Bind(6, artifact.particles);
  upsert.Bind(7, artifact.path);
  upsert.Bind(8, artifact.bytes);
  upsert.Bind(9, artifact.sha256);
  upsert.Execute();
}

// Brings the schema to kSchemaVersion. Reading user_version inside BEGIN IMMEDIATE means two
// processes opening a new file at once cannot both run the same migration.
void Migrate(Database& db) {
  Transaction transaction(db);
  const int64_t version = db.QueryInt64("PRAGMA user_version");
  if (version > JobStore::kSchemaVersion) {
    throw StoreError("job database schema version " + std::to_string(version) +
                     " is newer than this granq's schema version " +
                     std::to_string(JobStore::kSchemaVersion) + "; refusing to open it");
  }
  if (version < 0) {
    throw StoreError("job database has an invalid schema version " + std::to_string(version));
  }
  if (version == JobStore::kSchemaVersion) return;  // nothing written; the destructor ends it
  for (int64_t v = version; v < JobStore::kSchemaVersion; ++v) {
    const Migration& migration = kMigrations[static_cast<size_t>(v)];
    db.Exec(migration.sql);
    if (migration.convert != nullptr) migration.convert(db);
    db.Exec("PRAGMA user_version = " + std::to_string(v + 1));
  }
  transaction.Commit();
}

Database OpenMigrated(const std::filesystem::path& path) {
  Database db(path);
  Migrate(db);
  return db;
}

// Reports a write's duration to the store's observer when it goes out of scope.
class WriteTimer {
 public:
  explicit WriteTimer(const std::function<void(double)>& observer)
      : observer_(observer), start_(std::chrono::steady_clock::now()) {}
  ~WriteTimer() {
    if (observer_)
      observer_(std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
  }

 private:
  const std::function<void(double)>& observer_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace

struct JobStore::Impl {
  explicit Impl(const std::filesystem::path& file)
      : path(file),
        db(OpenMigrated(file)),
        telemetry_count(db, kTelemetryCountSql),
        insert_telemetry(db, kInsertTelemetrySql),
        read_telemetry(db, kReadTelemetrySql),
        update_run(db, kUpdateRunSql),
        run_exists(db, "SELECT 1 FROM runs WHERE id = ?1"),
        insert_run(db,
                   "INSERT INTO runs (id, submit_order, owner, state, run, request_id, "
                   "request_sha256, study_id, point, replica, ended_ns) VALUES (?1, "
                   "(SELECT COALESCE(MAX(submit_order), 0) + 1 FROM runs), ?2, ?3, ?4, ?5, ?6, "
                   "?7, ?8, ?9, ?10)") {}

  int64_t TelemetryCountLocked(const std::string& run_id) {
    ScopedReset reset(telemetry_count);
    telemetry_count.Bind(1, run_id);
    return telemetry_count.Step() ? telemetry_count.ColumnInt64(0) : 0;
  }

  // Appends samples (contiguous seqs, checked row by row) inside the caller's transaction.
  void AppendTelemetryLocked(const std::string& run_id,
                             std::span<const granq::v1::TelemetrySample> samples) {
    const int64_t count = TelemetryCountLocked(run_id);
    for (size_t i = 0; i < samples.size(); ++i) {
      // Checked as the rows go in, so a bad seq late in the batch also undoes the earlier rows:
      // the transaction rolls back and the batch is all or nothing.
      const int64_t expected = count + static_cast<int64_t>(i);
      if (samples[i].seq() != expected) {
        throw StoreError("AppendTelemetry: run \"" + run_id + "\" sample " + std::to_string(i) +
                         " has seq " + std::to_string(samples[i].seq()) + ", expected " +
                         std::to_string(expected) + " (" + std::to_string(count) +
                         " samples stored; seqs must continue contiguously)");
      }
      const std::string bytes = Serialize(samples[i]);
      ScopedReset reset(insert_telemetry);
      insert_telemetry.Bind(1, run_id);
      insert_telemetry.Bind(2, expected);
      insert_telemetry.Bind(3, Blob{bytes});
      insert_telemetry.Execute();
    }
  }

  void UpdateRunLocked(const granq::v1::Run& run) {
    const std::string bytes = SerializeWithoutSpec(run);
    {
      ScopedReset reset(update_run);
      update_run.Bind(1, run.id());
      update_run.Bind(2, run.owner());
      update_run.Bind(3, static_cast<int>(run.state()));
      update_run.Bind(4, Blob{bytes});
      update_run.Bind(5, static_cast<int>(granq::v1::SUCCEEDED));
      update_run.Bind(6, static_cast<int>(granq::v1::FAILED));
      update_run.Bind(7, static_cast<int>(granq::v1::CANCELLED));
      BindEndedNs(update_run, 8, run);
      update_run.Execute();
    }
    if (db.Changes() > 0) return;
    Statement state(db, "SELECT state FROM runs WHERE id = ?1");
    state.Bind(1, run.id());
    if (!state.Step()) throw StoreError("UpdateRun: no run \"" + run.id() + "\"");
    throw StoreError(
        "UpdateRun: run \"" + run.id() + "\" has ended (" +
        granq::v1::RunState_Name(static_cast<granq::v1::RunState>(state.ColumnInt(0))) +
        "); its state is final");
  }

  // Inserts one run and its spec inside the caller's transaction.
  void InsertRunLocked(granq::v1::Run run, const SubmitKey* key) {
    if (run.id().empty()) throw StoreError("InsertRun: the run has no id");
    granq::v1::RunSpec spec;
    spec.Swap(run.mutable_spec());
    run.clear_spec();
    const std::string bytes = Serialize(run);
    {
      ScopedReset reset(run_exists);
      run_exists.Bind(1, run.id());
      if (run_exists.Step()) throw StoreError("InsertRun: run \"" + run.id() + "\" already exists");
    }
    // submit_order is assigned here, one more than any before it; the UNIQUE index makes MAX
    // cheap and the mutex (plus the write transaction) makes it monotonic.
    {
      ScopedReset reset(insert_run);
      insert_run.Bind(1, run.id());
      insert_run.Bind(2, run.owner());
      insert_run.Bind(3, static_cast<int>(run.state()));
      insert_run.Bind(4, Blob{bytes});
      if (key != nullptr) {
        insert_run.Bind(5, key->request_id);
        insert_run.Bind(6, key->request_sha256);
      } else {
        insert_run.BindNull(5);
        insert_run.BindNull(6);
      }
      if (!run.study_id().empty()) {
        insert_run.Bind(7, run.study_id());
        insert_run.Bind(8, run.point());
        insert_run.Bind(9, run.replica());
      } else {
        insert_run.BindNull(7);
        insert_run.BindNull(8);
        insert_run.BindNull(9);
      }
      BindEndedNs(insert_run, 10, run);
      insert_run.Execute();
    }
    InsertSpec(db, run.id(), &spec);
  }

  mutable std::mutex mu;
  std::function<void(double)> write_observer;
  const std::filesystem::path path;
  // Declared before the statements, so that they are finalized before the connection closes.
  Database db;
  // Prepared once: the hot calls (a sample batch per telemetry period, stream replays).
  Statement telemetry_count;
  Statement insert_telemetry;
  Statement read_telemetry;
  Statement update_run;
  Statement run_exists;
  Statement insert_run;
};

std::unique_ptr<JobStore> JobStore::Open(const std::filesystem::path& path) {
  try {
    return std::unique_ptr<JobStore>(new JobStore(std::make_unique<Impl>(path)));
  } catch (const StoreError& e) {
    throw StoreError("cannot open job database " + path.string() + ": " + e.what(), e.sqlite_code(),
                     e.reason());
  }
}

JobStore::JobStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

JobStore::~JobStore() = default;

int JobStore::schema_version() const {
  std::lock_guard lock(impl_->mu);
  return static_cast<int>(impl_->db.QueryInt64("PRAGMA user_version"));
}

const std::filesystem::path& JobStore::path() const { return impl_->path; }

InsertOutcome JobStore::InsertRun(granq::v1::Run run, const SubmitKey* key,
                                  const Artifact* initial) {
  if (run.id().empty()) throw StoreError("InsertRun: the run has no id");
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Transaction transaction(impl_->db);
  if (key != nullptr) {
    Statement earlier(impl_->db, kFindSubmitSql);
    earlier.Bind(1, run.owner());
    earlier.Bind(2, key->request_id);
    if (earlier.Step()) return {false, earlier.ColumnText(0), earlier.ColumnText(1)};
  }
  const std::string id = run.id();
  impl_->InsertRunLocked(std::move(run), key);
  if (initial != nullptr) UpsertArtifact(impl_->db, *initial);
  transaction.Commit();
  return {true, id, key != nullptr ? key->request_sha256 : ""};
}

std::optional<InsertOutcome> JobStore::FindSubmit(const std::string& owner,
                                                  const std::string& request_id) const {
  std::lock_guard lock(impl_->mu);
  Statement earlier(impl_->db, kFindSubmitSql);
  earlier.Bind(1, owner);
  earlier.Bind(2, request_id);
  if (!earlier.Step()) return std::nullopt;
  return InsertOutcome{false, earlier.ColumnText(0), earlier.ColumnText(1)};
}

void JobStore::UpdateRun(const granq::v1::Run& run) {
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  impl_->UpdateRunLocked(run);
}

std::optional<granq::v1::Run> JobStore::GetRun(const std::string& id, RunView view) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, std::string(kRunColumns) + "WHERE r.id = ?1");
  select.Bind(1, id);
  if (!select.Step()) return std::nullopt;
  granq::v1::Run run = ReadRun(select);
  if (view == RunView::kFull && run.inline_initial_omitted()) {
    Statement arrays(impl_->db, "SELECT arrays FROM run_inline_initial WHERE run_id = ?1");
    arrays.Bind(1, id);
    if (arrays.Step()) {
      auto inline_initial =
          Parse<granq::v1::InitialState>(arrays.ColumnBlob(0), "inline initial state");
      SwapInlineArrays(&inline_initial, run.mutable_spec()->mutable_initial());
    }
    run.set_inline_initial_omitted(false);
  }
  return run;
}

std::optional<granq::v1::RunState> JobStore::GetRunState(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT state FROM runs WHERE id = ?1");
  select.Bind(1, id);
  if (!select.Step()) return std::nullopt;
  return static_cast<granq::v1::RunState>(select.ColumnInt(0));
}

std::optional<granq::v1::RunSpec> JobStore::GetRunSpec(const std::string& id) const {
  auto run = GetRun(id, RunView::kFull);
  if (!run) return std::nullopt;
  granq::v1::RunSpec spec;
  spec.Swap(run->mutable_spec());
  return spec;
}

std::vector<granq::v1::Run> JobStore::ListRuns(const ListQuery& query,
                                               std::string* next_page_token) const {
  const int64_t before = ParsePageToken(query.page_token);
  const int page_size = ClampPageSize(query.page_size);

  std::string sql = std::string(kRunColumns) + "WHERE r.submit_order < ?";
  if (query.owner.has_value()) sql += " AND r.owner = ?";
  if (query.state != granq::v1::RUN_STATE_UNSPECIFIED) sql += " AND r.state = ?";
  if (query.study_id.has_value()) sql += " AND r.study_id = ?";
  sql += " ORDER BY r.submit_order DESC LIMIT ?";  // one extra row says whether a next page exists

  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, sql);
  int index = 1;
  select.Bind(index++, before);
  if (query.owner.has_value()) select.Bind(index++, std::string_view(*query.owner));
  if (query.state != granq::v1::RUN_STATE_UNSPECIFIED) {
    select.Bind(index++, static_cast<int>(query.state));
  }
  if (query.study_id.has_value()) select.Bind(index++, std::string_view(*query.study_id));
  select.Bind(index++, page_size + 1);

  std::vector<granq::v1::Run> runs;
  int64_t last_order = 0;
  bool more = false;
  while (select.Step()) {
    if (runs.size() == static_cast<size_t>(page_size)) {
      more = true;
      break;
    }
    runs.push_back(ReadRun(select));
    last_order = select.ColumnInt64(3);
  }
  if (next_page_token != nullptr) *next_page_token = more ? std::to_string(last_order) : "";
  return runs;
}

std::vector<granq::v1::Run> JobStore::RunsInState(granq::v1::RunState state) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db,
                   std::string(kRunColumns) + "WHERE r.state = ?1 ORDER BY r.submit_order");
  select.Bind(1, static_cast<int>(state));
  std::vector<granq::v1::Run> runs;
  while (select.Step()) runs.push_back(ReadRun(select));
  return runs;
}

void JobStore::AppendTelemetry(const std::string& run_id,
                               std::span<const granq::v1::TelemetrySample> samples) {
  if (samples.empty()) return;
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Transaction transaction(impl_->db);
  impl_->AppendTelemetryLocked(run_id, samples);
  transaction.Commit();
}

void JobStore::RecordProgress(const granq::v1::Run& run,
                              std::span<const granq::v1::TelemetrySample> samples) {
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Transaction transaction(impl_->db);
  impl_->AppendTelemetryLocked(run.id(), samples);
  const int64_t stored = impl_->TelemetryCountLocked(run.id());
  if (run.telemetry_samples() == stored) {
    impl_->UpdateRunLocked(run);
  } else {
    granq::v1::Run counted;
    counted.CopyFrom(run);
    counted.set_telemetry_samples(stored);
    impl_->UpdateRunLocked(counted);
  }
  transaction.Commit();
}

std::vector<granq::v1::TelemetrySample> JobStore::ReadTelemetry(const std::string& run_id,
                                                                int64_t from_seq, int limit) const {
  std::lock_guard lock(impl_->mu);
  Statement& select = impl_->read_telemetry;
  ScopedReset reset(select);
  select.Bind(1, run_id);
  select.Bind(2, from_seq);
  select.Bind(3, limit > 0 ? limit : -1);  // a negative LIMIT is no limit in SQLite
  std::vector<granq::v1::TelemetrySample> samples;
  while (select.Step()) {
    samples.push_back(Parse<granq::v1::TelemetrySample>(select.ColumnBlob(0), "telemetry sample"));
  }
  return samples;
}

int64_t JobStore::TelemetryCount(const std::string& run_id) const {
  std::lock_guard lock(impl_->mu);
  return impl_->TelemetryCountLocked(run_id);
}

void JobStore::TruncateTelemetry(const std::string& run_id, int64_t from_seq) {
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Statement erase(impl_->db, "DELETE FROM telemetry WHERE run_id = ?1 AND seq >= ?2");
  erase.Bind(1, run_id);
  erase.Bind(2, from_seq);
  erase.Execute();
}

void JobStore::PutRdf(const std::string& run_id, const granq::v1::RadialDistribution& rdf) {
  const std::string bytes = Serialize(rdf);
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Transaction transaction(impl_->db);
  Statement upsert(impl_->db,
                   "INSERT INTO rdf (run_id, frame) VALUES (?1, ?2) "
                   "ON CONFLICT (run_id) DO UPDATE SET frame = excluded.frame");
  upsert.Bind(1, run_id);
  upsert.Bind(2, Blob{bytes});
  upsert.Execute();
  // A resumed run recomputes, bit for bit, frames it stored already: same step, same bytes.
  Statement history(impl_->db,
                    "INSERT OR REPLACE INTO rdf_frames (run_id, step, frame) VALUES (?1, ?2, ?3)");
  history.Bind(1, run_id);
  history.Bind(2, rdf.step());
  history.Bind(3, Blob{bytes});
  history.Execute();
  transaction.Commit();
}

int64_t JobStore::CountRdfFrames(const std::string& run_id) const {
  std::lock_guard lock(impl_->mu);
  Statement count(impl_->db, "SELECT COUNT(*) FROM rdf_frames WHERE run_id = ?1");
  count.Bind(1, run_id);
  return count.Step() ? count.ColumnInt64(0) : 0;
}

std::optional<granq::v1::RadialDistribution> JobStore::GetRdfFrame(const std::string& run_id,
                                                                   int64_t index) const {
  std::lock_guard lock(impl_->mu);
  Statement select(
      impl_->db, "SELECT frame FROM rdf_frames WHERE run_id = ?1 ORDER BY step LIMIT 1 OFFSET ?2");
  select.Bind(1, run_id);
  select.Bind(2, index);
  if (!select.Step()) return std::nullopt;
  return Parse<granq::v1::RadialDistribution>(select.ColumnBlob(0), "g(r) frame");
}

std::optional<granq::v1::RadialDistribution> JobStore::GetRdf(const std::string& run_id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT frame FROM rdf WHERE run_id = ?1");
  select.Bind(1, run_id);
  if (!select.Step()) return std::nullopt;
  return Parse<granq::v1::RadialDistribution>(select.ColumnBlob(0), "g(r) frame");
}

void JobStore::PutArtifact(const Artifact& artifact) {
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  UpsertArtifact(impl_->db, artifact);
}

std::vector<Artifact> JobStore::ListArtifacts(const std::string& run_id,
                                              const std::string& kind) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db,
                   std::string(kArtifactColumns) + "WHERE run_id = ?1 AND kind = ?2 ORDER BY idx");
  select.Bind(1, run_id);
  select.Bind(2, kind);
  std::vector<Artifact> artifacts;
  while (select.Step()) artifacts.push_back(ReadArtifact(select));
  return artifacts;
}

std::optional<Artifact> JobStore::LatestArtifact(const std::string& run_id,
                                                 const std::string& kind) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, std::string(kArtifactColumns) +
                                  "WHERE run_id = ?1 AND kind = ?2 ORDER BY idx DESC LIMIT 1");
  select.Bind(1, run_id);
  select.Bind(2, kind);
  if (!select.Step()) return std::nullopt;
  return ReadArtifact(select);
}

std::vector<std::string> JobStore::AllArtifactPaths() const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT path FROM artifacts");
  std::vector<std::string> paths;
  while (select.Step()) paths.push_back(select.ColumnText(0));
  return paths;
}

InsertOutcome JobStore::InsertStudy(const granq::v1::Study& study, std::vector<granq::v1::Run> runs,
                                    const SubmitKey* key, const std::vector<Artifact>& initials) {
  if (study.id().empty()) throw StoreError("InsertStudy: the study has no id");
  const std::string spec = Serialize(study.spec());
  std::vector<std::string> coordinates;
  coordinates.reserve(static_cast<size_t>(study.point_status_size()));
  for (const auto& point : study.point_status()) {
    granq::v1::StudyPointStatus where;
    where.set_point(point.point());
    *where.mutable_coordinates() = point.coordinates();
    coordinates.push_back(Serialize(where));
  }
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Transaction transaction(impl_->db);
  if (key != nullptr) {
    Statement earlier(impl_->db, kFindStudySubmitSql);
    earlier.Bind(1, study.owner());
    earlier.Bind(2, key->request_id);
    if (earlier.Step()) return {false, earlier.ColumnText(0), earlier.ColumnText(1)};
  }
  Statement exists(impl_->db, "SELECT 1 FROM studies WHERE id = ?1");
  exists.Bind(1, study.id());
  if (exists.Step()) throw StoreError("InsertStudy: study \"" + study.id() + "\" already exists");
  Statement insert(impl_->db,
                   "INSERT INTO studies (id, submit_order, owner, submit_time_ns, points, "
                   "replicas, spec, request_id, request_sha256) VALUES (?1, (SELECT "
                   "COALESCE(MAX(submit_order), 0) + 1 FROM studies), ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  insert.Bind(1, study.id());
  insert.Bind(2, study.owner());
  insert.Bind(3, UnixNanos(study.submit_time()));
  insert.Bind(4, study.points());
  insert.Bind(5, study.replicas());
  insert.Bind(6, Blob{spec});
  if (key != nullptr) {
    insert.Bind(7, key->request_id);
    insert.Bind(8, key->request_sha256);
  } else {
    insert.BindNull(7);
    insert.BindNull(8);
  }
  insert.Execute();
  Statement point(impl_->db,
                  "INSERT INTO study_points (study_id, point, coordinates) VALUES (?1, ?2, ?3)");
  for (size_t p = 0; p < coordinates.size(); ++p) {
    ScopedReset reset(point);
    point.Bind(1, study.id());
    point.Bind(2, study.point_status(static_cast<int>(p)).point());
    point.Bind(3, Blob{coordinates[p]});
    point.Execute();
  }
  for (auto& run : runs) {
    if (run.study_id() != study.id()) {
      throw StoreError("InsertStudy: run \"" + run.id() + "\" is not tagged with study \"" +
                       study.id() + "\"");
    }
    impl_->InsertRunLocked(std::move(run), nullptr);
  }
  for (const auto& artifact : initials) UpsertArtifact(impl_->db, artifact);
  transaction.Commit();
  return {true, study.id(), key != nullptr ? key->request_sha256 : ""};
}

std::optional<InsertOutcome> JobStore::FindStudySubmit(const std::string& owner,
                                                       const std::string& request_id) const {
  std::lock_guard lock(impl_->mu);
  Statement earlier(impl_->db, kFindStudySubmitSql);
  earlier.Bind(1, owner);
  earlier.Bind(2, request_id);
  if (!earlier.Step()) return std::nullopt;
  return InsertOutcome{false, earlier.ColumnText(0), earlier.ColumnText(1)};
}

namespace {

// Columns of kStudyColumns.
granq::v1::Study ReadStudy(const Statement& row) {
  granq::v1::Study study;
  study.set_id(row.ColumnText(0));
  study.set_owner(row.ColumnText(1));
  *study.mutable_submit_time() = FromUnixNanos(row.ColumnInt64(2));
  study.set_points(row.ColumnInt(3));
  study.set_replicas(row.ColumnInt(4));
  study.set_runs(static_cast<int64_t>(study.points()) * study.replicas());
  *study.mutable_spec() = Parse<granq::v1::StudySpec>(row.ColumnBlob(5), "study spec");
  return study;
}

void AddCount(granq::v1::StudyRunCounts* counts, granq::v1::RunState state, int n) {
  switch (state) {
    case granq::v1::QUEUED:
      counts->set_queued(counts->queued() + n);
      break;
    case granq::v1::RUNNING:
      counts->set_running(counts->running() + n);
      break;
    case granq::v1::SUCCEEDED:
      counts->set_succeeded(counts->succeeded() + n);
      break;
    case granq::v1::FAILED:
      counts->set_failed(counts->failed() + n);
      break;
    case granq::v1::CANCELLED:
      counts->set_cancelled(counts->cancelled() + n);
      break;
    default:
      break;
  }
}

}  // namespace

std::optional<granq::v1::Study> JobStore::GetStudy(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, std::string(kStudyColumns) + "WHERE id = ?1");
  select.Bind(1, id);
  if (!select.Step()) return std::nullopt;
  granq::v1::Study study = ReadStudy(select);
  Statement points(impl_->db,
                   "SELECT coordinates FROM study_points WHERE study_id = ?1 ORDER BY point");
  points.Bind(1, id);
  while (points.Step()) {
    *study.add_point_status() =
        Parse<granq::v1::StudyPointStatus>(points.ColumnBlob(0), "study point");
  }
  return study;
}

std::optional<StudyPointRow> JobStore::GetStudyPoint(const std::string& study_id, int point) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db,
                   "SELECT p.coordinates, s.replicas FROM study_points p JOIN studies s ON "
                   "s.id = p.study_id WHERE p.study_id = ?1 AND p.point = ?2");
  select.Bind(1, study_id);
  select.Bind(2, point);
  if (!select.Step()) return std::nullopt;
  return StudyPointRow{Parse<granq::v1::StudyPointStatus>(select.ColumnBlob(0), "study point"),
                       select.ColumnInt(1)};
}

std::optional<std::string> JobStore::GetStudyOwner(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT owner FROM studies WHERE id = ?1");
  select.Bind(1, id);
  if (!select.Step()) return std::nullopt;
  return select.ColumnText(0);
}

std::vector<granq::v1::Study> JobStore::ListStudies(const ListQuery& query,
                                                    std::string* next_page_token) const {
  const int64_t before = ParsePageToken(query.page_token);
  const int page_size = ClampPageSize(query.page_size);
  std::string sql = std::string(kStudyColumns) + "WHERE submit_order < ?1";
  if (query.owner.has_value()) sql += " AND owner = ?3";
  sql += " ORDER BY submit_order DESC LIMIT ?2";
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, sql);
  select.Bind(1, before);
  select.Bind(2, page_size + 1);  // one extra row says whether a next page exists
  if (query.owner.has_value()) select.Bind(3, std::string_view(*query.owner));
  std::vector<granq::v1::Study> studies;
  int64_t last_order = 0;
  bool more = false;
  while (select.Step()) {
    if (studies.size() == static_cast<size_t>(page_size)) {
      more = true;
      break;
    }
    studies.push_back(ReadStudy(select));
    last_order = select.ColumnInt64(6);
  }
  if (next_page_token != nullptr) *next_page_token = more ? std::to_string(last_order) : "";
  return studies;
}

StudyProgress JobStore::CountStudyRuns(const std::string& study_id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db,
                   "SELECT point, state, COUNT(*), MAX(ended_ns) FROM runs WHERE study_id = ?1 "
                   "GROUP BY point, state");
  select.Bind(1, study_id);
  StudyProgress progress;
  while (select.Step()) {
    const int point = select.ColumnInt(0);
    const auto state = static_cast<granq::v1::RunState>(select.ColumnInt(1));
    const int n = select.ColumnInt(2);
    AddCount(&progress.total, state, n);
    AddCount(&progress.per_point[point], state, n);
    if (!select.ColumnIsNull(3)) {
      progress.last_end_unix_ns = std::max(progress.last_end_unix_ns, select.ColumnInt64(3));
    }
  }
  return progress;
}

std::vector<granq::v1::Run> JobStore::StudyRuns(const std::string& study_id, int point) const {
  std::lock_guard lock(impl_->mu);
  // Two statements, so that a point's runs are a range of the (study_id, point, replica) index.
  Statement select(impl_->db, std::string(kRunColumns) +
                                  (point < 0 ? "WHERE r.study_id = ?1 ORDER BY r.point, r.replica"
                                             : "WHERE r.study_id = ?1 AND r.point = ?2 "
                                               "ORDER BY r.replica"));
  select.Bind(1, study_id);
  if (point >= 0) select.Bind(2, point);
  std::vector<granq::v1::Run> runs;
  while (select.Step()) runs.push_back(ReadRun(select));
  return runs;
}

void JobStore::PutStudyPointResults(const std::string& study_id, int succeeded,
                                    const granq::v1::StudyPointResults& results) {
  const std::string bytes = Serialize(results);
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Statement update(impl_->db,
                   "UPDATE study_points SET results_succeeded = ?3, results = ?4 "
                   "WHERE study_id = ?1 AND point = ?2 "
                   "AND (results_succeeded IS NULL OR results_succeeded <= ?3)");
  update.Bind(1, study_id);
  update.Bind(2, results.point());
  update.Bind(3, succeeded);
  update.Bind(4, Blob{bytes});
  update.Execute();
}

std::vector<StoredPointResults> JobStore::GetStudyPointResults(const std::string& study_id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db,
                   "SELECT point, results_succeeded, results FROM study_points "
                   "WHERE study_id = ?1 AND results IS NOT NULL ORDER BY point");
  select.Bind(1, study_id);
  std::vector<StoredPointResults> stored;
  while (select.Step()) {
    stored.push_back(
        {select.ColumnInt(0), select.ColumnInt(1),
         Parse<granq::v1::StudyPointResults>(select.ColumnBlob(2), "study point results")});
  }
  return stored;
}

std::map<granq::v1::RunState, int64_t> JobStore::CountRunsByState() const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT state, COUNT(*) FROM runs GROUP BY state");
  std::map<granq::v1::RunState, int64_t> counts;
  while (select.Step())
    counts[static_cast<granq::v1::RunState>(select.ColumnInt(0))] = select.ColumnInt64(1);
  return counts;
}

void JobStore::SetWriteObserver(std::function<void(double)> observer) {
  std::lock_guard lock(impl_->mu);
  impl_->write_observer = std::move(observer);
}

void SwapInlineArrays(granq::v1::InitialState* from, granq::v1::InitialState* to) {
  from->mutable_positions()->Swap(to->mutable_positions());
  from->mutable_velocities()->Swap(to->mutable_velocities());
  from->mutable_angular_velocities()->Swap(to->mutable_angular_velocities());
}

bool HasInlineArrays(const granq::v1::InitialState& initial) {
  return initial.positions_size() > 0 || initial.velocities_size() > 0 ||
         initial.angular_velocities_size() > 0;
}

std::string Sha256Hex(std::string_view data) { return granq::wire::Sha256Hex(data); }

// ---- Executor jobs ----

namespace {

constexpr const char* kExecutorJobColumns =
    "SELECT run_id, attempt, executor, job_name, job_id, submitted_ns, ended_ns, "
    "scheduler_state, reason, cancel_requested FROM executor_jobs ";

ExecutorJob ReadExecutorJob(const Statement& row) {
  ExecutorJob job;
  job.run_id = row.ColumnText(0);
  job.attempt = row.ColumnInt(1);
  job.executor = row.ColumnText(2);
  job.job_name = row.ColumnText(3);
  job.job_id = row.ColumnIsNull(4) ? "" : row.ColumnText(4);
  job.submitted_ns = row.ColumnIsNull(5) ? 0 : row.ColumnInt64(5);
  job.ended_ns = row.ColumnIsNull(6) ? 0 : row.ColumnInt64(6);
  job.scheduler_state = row.ColumnIsNull(7) ? "" : row.ColumnText(7);
  job.reason = row.ColumnIsNull(8) ? "" : row.ColumnText(8);
  job.cancel_requested = row.ColumnInt(9) != 0;
  return job;
}

}  // namespace

void JobStore::PutExecutorJob(const ExecutorJob& job) {
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Statement upsert(impl_->db,
                   "INSERT INTO executor_jobs (run_id, attempt, executor, job_name, job_id, "
                   "submitted_ns, ended_ns, scheduler_state, reason, cancel_requested) VALUES "
                   "(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10) ON CONFLICT (run_id, attempt) DO "
                   "UPDATE SET executor = excluded.executor, job_name = excluded.job_name, "
                   "job_id = excluded.job_id, submitted_ns = excluded.submitted_ns, "
                   "ended_ns = excluded.ended_ns, scheduler_state = excluded.scheduler_state, "
                   "reason = excluded.reason, cancel_requested = excluded.cancel_requested");
  upsert.Bind(1, job.run_id);
  upsert.Bind(2, job.attempt);
  upsert.Bind(3, job.executor);
  upsert.Bind(4, job.job_name);
  if (job.job_id.empty()) {
    upsert.BindNull(5);
  } else {
    upsert.Bind(5, job.job_id);
  }
  if (job.submitted_ns > 0) {
    upsert.Bind(6, job.submitted_ns);
  } else {
    upsert.BindNull(6);
  }
  if (job.ended_ns > 0) {
    upsert.Bind(7, job.ended_ns);
  } else {
    upsert.BindNull(7);
  }
  upsert.Bind(8, job.scheduler_state);
  upsert.Bind(9, job.reason);
  upsert.Bind(10, job.cancel_requested ? 1 : 0);
  upsert.Execute();
}

std::vector<ExecutorJob> JobStore::OpenExecutorJobs(const std::string& executor) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, std::string(kExecutorJobColumns) +
                                  "WHERE executor = ?1 AND ended_ns IS NULL ORDER BY run_id, "
                                  "attempt");
  select.Bind(1, executor);
  std::vector<ExecutorJob> jobs;
  while (select.Step()) jobs.push_back(ReadExecutorJob(select));
  return jobs;
}

std::vector<ExecutorJob> JobStore::ExecutorJobsOf(const std::string& run_id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db,
                   std::string(kExecutorJobColumns) + "WHERE run_id = ?1 ORDER BY attempt");
  select.Bind(1, run_id);
  std::vector<ExecutorJob> jobs;
  while (select.Step()) jobs.push_back(ReadExecutorJob(select));
  return jobs;
}

}  // namespace granq::server
