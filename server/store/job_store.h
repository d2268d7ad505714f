// Durable job metadata in SQLite (STYLE.md 2.10): runs, their telemetry samples, g(r), and the
// index of snapshot and checkpoint files that the daemon names itself under its data dir.
// WAL journal, synchronous=FULL (a run is durable before SubmitRun returns), busy timeout,
// schema version in PRAGMA user_version with forward-only migrations.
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
  using std::runtime_error::runtime_error;
};

// A file the daemon wrote for a run: kind "snapshot" or "checkpoint".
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

struct ListQuery {
  std::optional<std::string> owner;                              // nullopt = every owner
  granq::v1::RunState state = granq::v1::RUN_STATE_UNSPECIFIED;  // UNSPECIFIED = all
  int page_size = 50;
  std::string page_token;  // opaque, from the previous page
};

class JobStore {
 public:
  static constexpr int kSchemaVersion = 1;

  // Opens or creates the database and migrates it to kSchemaVersion. Throws StoreError.
  static std::unique_ptr<JobStore> Open(const std::filesystem::path& path);
  ~JobStore();

  int schema_version() const;

  // Runs. Insert fails (StoreError) on a duplicate id. Update replaces every field but id.
  void InsertRun(const granq::v1::Run& run);
  void UpdateRun(const granq::v1::Run& run);
  std::optional<granq::v1::Run> GetRun(const std::string& id) const;
  // Newest first (by submission order); next_page_token empty on the last page.
  std::vector<granq::v1::Run> ListRuns(const ListQuery& query, std::string* next_page_token) const;
  // Oldest first: the queue, and the runs left RUNNING by a crash.
  std::vector<granq::v1::Run> RunsInState(granq::v1::RunState state) const;

  // Telemetry: seq must continue exactly where the stored samples end (StoreError otherwise).
  void AppendTelemetry(const std::string& run_id,
                       std::span<const granq::v1::TelemetrySample> samples);
  std::vector<granq::v1::TelemetrySample> ReadTelemetry(const std::string& run_id, int64_t from_seq,
                                                        int limit) const;
  int64_t TelemetryCount(const std::string& run_id) const;
  // Drops samples with seq >= from_seq (a run resumed from an older checkpoint recomputes them).
  void TruncateTelemetry(const std::string& run_id, int64_t from_seq);

  void PutRdf(const std::string& run_id, const granq::v1::RadialDistribution& rdf);
  std::optional<granq::v1::RadialDistribution> GetRdf(const std::string& run_id) const;

  // Upsert by (run_id, kind, index).
  void PutArtifact(const Artifact& artifact);
  std::vector<Artifact> ListArtifacts(const std::string& run_id, const std::string& kind) const;
  std::optional<Artifact> LatestArtifact(const std::string& run_id, const std::string& kind) const;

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

// SHA-256 of data as lower-case hex.
std::string Sha256Hex(std::string_view data);

}  // namespace granq::server
