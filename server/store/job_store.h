// Durable job metadata in SQLite (docs/service.md): runs, their telemetry samples, g(r), and the
// index of snapshot and checkpoint files that the daemon names itself under its data dir.
// WAL journal, synchronous=FULL (a run is durable before SubmitRun returns), busy timeout,
// schema version in PRAGMA user_version with forward-only migrations.
//
// A run's spec is stored once, at InsertRun, apart from the run's mutable fields (state,
// progress, warnings), so that the frequent progress writes and reads never copy or parse the
// up to 10^7 particles of an inline initial state. Views choose whether those arrays come back.
// Thread-safe: one connection, calls serialised by an internal mutex.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "granq/v1/simulation_service.pb.h"

namespace granq::server {

class StoreError : public std::runtime_error {
 public:
  // sqlite_code: SQLite's extended result code (0 if the error is not SQLite's); reason: its
  // text without any SQL, fit for a client ("database or disk is full").
  explicit StoreError(const std::string& message, int sqlite_code = 0, std::string reason = "")
      : std::runtime_error(message), sqlite_code_(sqlite_code), reason_(std::move(reason)) {}
  int sqlite_code() const { return sqlite_code_; }
  const std::string& reason() const { return reason_; }
  // A failure of the storage itself (disk or quota full, I/O error, read-only or busy file),
  // which a retry can get past once the operator frees space; not a broken invariant.
  bool storage_failure() const;

 private:
  int sqlite_code_;
  std::string reason_;
};

// A file the daemon wrote for a run: kind "snapshot", "checkpoint" or "initial".
struct Artifact {
  std::string run_id;
  std::string kind;
  int index = 0;  // 0, 1, 2, ... per run and kind
  int64_t step = 0;
  double time = 0.0;
  int64_t particles = 0;
  std::string path;  // relative to the data dir, chosen by the daemon
  int64_t bytes = 0;
  std::string sha256;  // lower-case hex of the file contents
};

// One attempt of a run handed to an external scheduler (docs/slurm.md): a batch job, recorded
// before it is submitted (job_id empty until the scheduler answers), so that a restarted granqd
// finds every job it may have submitted.
struct ExecutorJob {
  std::string run_id;
  int attempt = 0;       // 0, 1, ...: each a job of its own, resumed from the last checkpoint
  std::string executor;  // "slurm"
  std::string job_name;  // unique per attempt: how a job whose id was not recorded is found
  std::string job_id;    // the scheduler's ("1234", or "1234_5" for an array task)
  int64_t submitted_ns = 0;
  int64_t ended_ns = 0;         // 0 while the attempt has not ended
  std::string scheduler_state;  // the scheduler's last state (PENDING, RUNNING, TIMEOUT, ...)
  std::string reason;
  bool cancel_requested = false;  // granq cancelled it (else a CANCELLED job came from outside)
};

struct ListQuery {
  std::optional<std::string> owner;                              // nullopt = every owner
  granq::v1::RunState state = granq::v1::RUN_STATE_UNSPECIFIED;  // UNSPECIFIED = all
  std::optional<std::string> study_id;                           // nullopt = any run
  int page_size = 50;
  std::string page_token;  // opaque, from the previous page
};

// Runs per state of a study, over all of it and per point, counted by SQL (GROUP BY on the
// runs' columns; no blob is parsed). Points without runs are absent from per_point.
struct StudyProgress {
  granq::v1::StudyRunCounts total;
  std::map<int, granq::v1::StudyRunCounts> per_point;
  int64_t last_end_unix_ns = 0;  // the latest finish time of an ended run (0: none ended)
};

// One point of a study: where it sits (a StudyPointStatus without counts) and the study's
// replicas per point.
struct StudyPointRow {
  granq::v1::StudyPointStatus where;
  int replicas = 0;
};

// A point's stored results and how many SUCCEEDED runs they were computed from.
struct StoredPointResults {
  int point = 0;
  int succeeded = 0;
  granq::v1::StudyPointResults results;
};

// How much of the spec a Run read from the store carries.
enum class RunView {
  kBasic,  // the spec without its inline initial arrays (Run.inline_initial_omitted says so)
  kFull,   // the spec as submitted
};

// A client's idempotency key for a submit: its request_id, and a digest of what it asked for.
struct SubmitKey {
  std::string request_id;
  std::string request_sha256;
};

struct InsertOutcome {
  bool inserted = false;
  std::string run_id;          // the new run, or the one the same key made before
  std::string request_sha256;  // what that earlier request asked for
};

class JobStore {
 public:
  static constexpr int kSchemaVersion = 5;

  // Opens or creates the database and migrates it to kSchemaVersion. Throws StoreError.
  static std::unique_ptr<JobStore> Open(const std::filesystem::path& path);
  ~JobStore();

  int schema_version() const;
  const std::filesystem::path& path() const;

  // Inserts the run with its spec (taken apart, not copied: pass an rvalue for a large one), and
  // `initial` (an artifact of the run, e.g. the state a fromRun spec continues from) in one
  // transaction. With a key its owner used before, inserts nothing and returns that run
  // instead. Fails (StoreError) on a duplicate id.
  InsertOutcome InsertRun(granq::v1::Run run, const SubmitKey* key = nullptr,
                          const Artifact* initial = nullptr);
  // The run an earlier submit with this key made, if any.
  std::optional<InsertOutcome> FindSubmit(const std::string& owner,
                                          const std::string& request_id) const;
  // Replaces every field but id and spec (stored once by InsertRun). A run that has ended
  // (SUCCEEDED, FAILED, CANCELLED) is final: updating it fails with StoreError.
  void UpdateRun(const granq::v1::Run& run);
  std::optional<granq::v1::Run> GetRun(const std::string& id, RunView view = RunView::kBasic) const;
  // The state alone (no blob parsed): what telemetry followers poll.
  std::optional<granq::v1::RunState> GetRunState(const std::string& id) const;
  // The spec as submitted, inline arrays included.
  std::optional<granq::v1::RunSpec> GetRunSpec(const std::string& id) const;
  // Newest first (by submission order), view kBasic; next_page_token empty on the last page.
  std::vector<granq::v1::Run> ListRuns(const ListQuery& query, std::string* next_page_token) const;
  // Oldest first, view kBasic: the queue, and the runs left RUNNING by a crash.
  std::vector<granq::v1::Run> RunsInState(granq::v1::RunState state) const;

  // Telemetry: seq must continue exactly where the stored samples end (StoreError otherwise).
  void AppendTelemetry(const std::string& run_id,
                       std::span<const granq::v1::TelemetrySample> samples);
  // AppendTelemetry and UpdateRun in one transaction, with run.telemetry_samples set to the
  // number of samples stored: a reader never sees a count the store does not hold.
  void RecordProgress(const granq::v1::Run& run,
                      std::span<const granq::v1::TelemetrySample> samples);
  std::vector<granq::v1::TelemetrySample> ReadTelemetry(const std::string& run_id, int64_t from_seq,
                                                        int limit) const;
  int64_t TelemetryCount(const std::string& run_id) const;
  // Drops samples with seq >= from_seq (a run resumed from an older checkpoint recomputes them).
  void TruncateTelemetry(const std::string& run_id, int64_t from_seq);

  // The latest g(r) average (GetRdf), and every frame emitted, by step (GetRdfFrame: index 0
  // = the earliest; CountRdfFrames). A frame of a step stored before replaces that one.
  void PutRdf(const std::string& run_id, const granq::v1::RadialDistribution& rdf);
  std::optional<granq::v1::RadialDistribution> GetRdf(const std::string& run_id) const;
  std::optional<granq::v1::RadialDistribution> GetRdfFrame(const std::string& run_id,
                                                           int64_t index) const;
  int64_t CountRdfFrames(const std::string& run_id) const;

  // Upsert by (run_id, kind, index).
  void PutArtifact(const Artifact& artifact);
  std::vector<Artifact> ListArtifacts(const std::string& run_id, const std::string& kind) const;
  std::optional<Artifact> LatestArtifact(const std::string& run_id, const std::string& kind) const;
  // The path of every artifact of every run (relative to the data dir).
  std::vector<std::string> AllArtifactPaths() const;

  // Studies (docs/studies.md). InsertStudy stores the study (id, owner, spec, submit_time,
  // points, replicas; point_status[p].coordinates per point, counts ignored) and every one of
  // its runs (each with study_id, point and replica set, QUEUED) and their `initial` artifacts in
  // ONE transaction: a crash leaves all of the study or none of it. With a key its owner used
  // for a study before, inserts nothing and returns that study (outcome.run_id is its id).
  InsertOutcome InsertStudy(const granq::v1::Study& study, std::vector<granq::v1::Run> runs,
                            const SubmitKey* key = nullptr,
                            const std::vector<Artifact>& initials = {});
  std::optional<InsertOutcome> FindStudySubmit(const std::string& owner,
                                               const std::string& request_id) const;
  // The study as inserted, with point_status holding each point's coordinates (counts unset).
  std::optional<granq::v1::Study> GetStudy(const std::string& id) const;
  // One point alone (what a run's end needs), without reading the study's other points.
  std::optional<StudyPointRow> GetStudyPoint(const std::string& study_id, int point) const;
  // The owner alone (authorization), without parsing anything.
  std::optional<std::string> GetStudyOwner(const std::string& id) const;
  // Newest first, point_status left out; ListQuery.state and study_id are ignored.
  std::vector<granq::v1::Study> ListStudies(const ListQuery& query,
                                            std::string* next_page_token) const;
  StudyProgress CountStudyRuns(const std::string& study_id) const;
  // The runs of one point (or, with point < 0, of the whole study) by point and replica, view
  // kBasic.
  std::vector<granq::v1::Run> StudyRuns(const std::string& study_id, int point = -1) const;
  // Stores a point's results computed from `succeeded` SUCCEEDED runs, unless results from more
  // runs are stored already (two runs of a point ending at once: the later count wins).
  void PutStudyPointResults(const std::string& study_id, int succeeded,
                            const granq::v1::StudyPointResults& results);
  // The stored results of every point that has any, by point.
  std::vector<StoredPointResults> GetStudyPointResults(const std::string& study_id) const;

  // Executor jobs: inserted or updated by (run_id, attempt).
  void PutExecutorJob(const ExecutorJob& job);
  // The attempts of `executor` not ended, by run and attempt.
  std::vector<ExecutorJob> OpenExecutorJobs(const std::string& executor) const;
  // Every attempt of one run, oldest first.
  std::vector<ExecutorJob> ExecutorJobsOf(const std::string& run_id) const;

  // Number of runs in each state that has any.
  std::map<granq::v1::RunState, int64_t> CountRunsByState() const;

  // Called with the duration in seconds of every write (each one transaction, an fsync under
  // synchronous=FULL), lock wait excluded. Set once, before the store is shared.
  void SetWriteObserver(std::function<void(double)> observer);

 private:
  struct Impl;
  explicit JobStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Moves the inline initial arrays (positions, velocities, angular velocities) from `from` to
// `to` without copying them; `to`'s arrays go to `from`.
void SwapInlineArrays(granq::v1::InitialState* from, granq::v1::InitialState* to);
bool HasInlineArrays(const granq::v1::InitialState& initial);

// SHA-256 of data as lower-case hex.
std::string Sha256Hex(std::string_view data);

}  // namespace granq::server
