#include "store/job_store.h"

#include <openssl/evp.h>

#include <array>
#include <charconv>
#include <chrono>
#include <limits>
#include <string_view>
#include <utility>

#include "store/sqlite.h"

namespace granq::server {
namespace {

using sqlite::Blob;
using sqlite::Database;
using sqlite::ScopedReset;
using sqlite::Statement;
using sqlite::Transaction;

// Forward-only migrations: kMigrations[v] takes a database from user_version v to v + 1. Each
// runs in one transaction together with its PRAGMA user_version, so a crash mid-migration
// leaves the previous version intact. Never edit a released entry; append a new one.
//
// runs.run is the serialized granq.v1.Run (lossless, and new proto fields need no migration);
// owner, state and submit_order are copied into columns only so that they can be queried.
constexpr std::array<const char*, JobStore::kSchemaVersion> kMigrations = {
    // v0 -> v1
    R"sql(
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
};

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

// The page token is the submit_order of the last run on the previous page, in decimal.
int64_t ParsePageToken(const std::string& token) {
  if (token.empty()) return std::numeric_limits<int64_t>::max();
  int64_t value = 0;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, value);
  if (ec != std::errc() || ptr != end || value <= 0 || token.front() == '+') {
    throw StoreError("invalid page_token \"" + token + "\"");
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

std::vector<granq::v1::Run> ReadRuns(Statement& statement) {
  std::vector<granq::v1::Run> runs;
  while (statement.Step()) {
    runs.push_back(Parse<granq::v1::Run>(statement.ColumnBlob(0), "run"));
  }
  return runs;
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
    db.Exec(kMigrations[static_cast<size_t>(v)]);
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
  explicit Impl(const std::filesystem::path& path)
      : db(OpenMigrated(path)),
        telemetry_count(db, kTelemetryCountSql),
        insert_telemetry(db, kInsertTelemetrySql),
        read_telemetry(db, kReadTelemetrySql) {}

  int64_t TelemetryCountLocked(const std::string& run_id) {
    ScopedReset reset(telemetry_count);
    telemetry_count.Bind(1, run_id);
    return telemetry_count.Step() ? telemetry_count.ColumnInt64(0) : 0;
  }

  mutable std::mutex mu;
  std::function<void(double)> write_observer;
  // Declared before the statements, so that they are finalized before the connection closes.
  Database db;
  // Prepared once: the hot calls (a sample batch per telemetry period, stream replays).
  Statement telemetry_count;
  Statement insert_telemetry;
  Statement read_telemetry;
};

std::unique_ptr<JobStore> JobStore::Open(const std::filesystem::path& path) {
  try {
    return std::unique_ptr<JobStore>(new JobStore(std::make_unique<Impl>(path)));
  } catch (const StoreError& e) {
    throw StoreError("cannot open job database " + path.string() + ": " + e.what());
  }
}

JobStore::JobStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

JobStore::~JobStore() = default;

int JobStore::schema_version() const {
  std::lock_guard lock(impl_->mu);
  return static_cast<int>(impl_->db.QueryInt64("PRAGMA user_version"));
}

void JobStore::InsertRun(const granq::v1::Run& run) {
  if (run.id().empty()) throw StoreError("InsertRun: the run has no id");
  const std::string bytes = Serialize(run);
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Statement exists(impl_->db, "SELECT 1 FROM runs WHERE id = ?1");
  exists.Bind(1, run.id());
  if (exists.Step()) throw StoreError("InsertRun: run \"" + run.id() + "\" already exists");
  // submit_order is assigned here, one more than any before it; the UNIQUE index makes MAX cheap
  // and the mutex (plus the implicit write transaction) makes it monotonic.
  Statement insert(impl_->db,
                   "INSERT INTO runs (id, submit_order, owner, state, run) VALUES "
                   "(?1, (SELECT COALESCE(MAX(submit_order), 0) + 1 FROM runs), ?2, ?3, ?4)");
  insert.Bind(1, run.id());
  insert.Bind(2, run.owner());
  insert.Bind(3, static_cast<int>(run.state()));
  insert.Bind(4, Blob{bytes});
  insert.Execute();
}

void JobStore::UpdateRun(const granq::v1::Run& run) {
  const std::string bytes = Serialize(run);
  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Statement update(impl_->db, "UPDATE runs SET owner = ?2, state = ?3, run = ?4 WHERE id = ?1");
  update.Bind(1, run.id());
  update.Bind(2, run.owner());
  update.Bind(3, static_cast<int>(run.state()));
  update.Bind(4, Blob{bytes});
  update.Execute();
  if (impl_->db.Changes() == 0) throw StoreError("UpdateRun: no run \"" + run.id() + "\"");
}

std::optional<granq::v1::Run> JobStore::GetRun(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT run FROM runs WHERE id = ?1");
  select.Bind(1, id);
  if (!select.Step()) return std::nullopt;
  return Parse<granq::v1::Run>(select.ColumnBlob(0), "run");
}

std::vector<granq::v1::Run> JobStore::ListRuns(const ListQuery& query,
                                               std::string* next_page_token) const {
  const int64_t before = ParsePageToken(query.page_token);
  const int page_size = ClampPageSize(query.page_size);

  std::string sql = "SELECT run, submit_order FROM runs WHERE submit_order < ?";
  if (query.owner.has_value()) sql += " AND owner = ?";
  if (query.state != granq::v1::RUN_STATE_UNSPECIFIED) sql += " AND state = ?";
  sql += " ORDER BY submit_order DESC LIMIT ?";  // one extra row says whether a next page exists

  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, sql);
  int index = 1;
  select.Bind(index++, before);
  if (query.owner.has_value()) select.Bind(index++, std::string_view(*query.owner));
  if (query.state != granq::v1::RUN_STATE_UNSPECIFIED) {
    select.Bind(index++, static_cast<int>(query.state));
  }
  select.Bind(index++, page_size + 1);

  std::vector<granq::v1::Run> runs;
  int64_t last_order = 0;
  bool more = false;
  while (select.Step()) {
    if (runs.size() == static_cast<size_t>(page_size)) {
      more = true;
      break;
    }
    runs.push_back(Parse<granq::v1::Run>(select.ColumnBlob(0), "run"));
    last_order = select.ColumnInt64(1);
  }
  if (next_page_token != nullptr) *next_page_token = more ? std::to_string(last_order) : "";
  return runs;
}

std::vector<granq::v1::Run> JobStore::RunsInState(granq::v1::RunState state) const {
  std::lock_guard lock(impl_->mu);
  Statement select(impl_->db, "SELECT run FROM runs WHERE state = ?1 ORDER BY submit_order");
  select.Bind(1, static_cast<int>(state));
  return ReadRuns(select);
}

void JobStore::AppendTelemetry(const std::string& run_id,
                               std::span<const granq::v1::TelemetrySample> samples) {
  if (samples.empty()) return;
  std::vector<std::string> bytes;
  bytes.reserve(samples.size());
  for (const auto& sample : samples) bytes.push_back(Serialize(sample));

  std::lock_guard lock(impl_->mu);
  WriteTimer timer(impl_->write_observer);
  Transaction transaction(impl_->db);
  const int64_t count = impl_->TelemetryCountLocked(run_id);
  Statement& insert = impl_->insert_telemetry;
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
    ScopedReset reset(insert);
    insert.Bind(1, run_id);
    insert.Bind(2, expected);
    insert.Bind(3, Blob{bytes[i]});
    insert.Execute();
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
  Statement upsert(impl_->db,
                   "INSERT INTO rdf (run_id, frame) VALUES (?1, ?2) "
                   "ON CONFLICT (run_id) DO UPDATE SET frame = excluded.frame");
  upsert.Bind(1, run_id);
  upsert.Bind(2, Blob{bytes});
  upsert.Execute();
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
  Statement upsert(impl_->db,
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

std::string Sha256Hex(std::string_view data) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int size = 0;
  if (EVP_Digest(data.data(), data.size(), digest.data(), &size, EVP_sha256(), nullptr) != 1) {
    throw StoreError("SHA-256 failed (OpenSSL EVP_Digest)");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * size);
  for (unsigned int i = 0; i < size; ++i) {
    hex.push_back(kHex[digest[i] >> 4]);
    hex.push_back(kHex[digest[i] & 0xf]);
  }
  return hex;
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

}  // namespace granq::server
