// The transport-free heart of granqd (STYLE.md 2.9): accepts runs, keeps them durable in the
// JobStore, runs them on a pool of workers in submission order, publishes their telemetry to
// the TelemetryHub and their g(r), snapshots and checkpoints to the store and the data dir.
// On start it finds runs a crash left RUNNING and resumes each from its last checkpoint (or
// marks it FAILED if that checkpoint is damaged); on Shutdown it checkpoints running runs and
// requeues them. Thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "granq/observe/snapshot.h"
#include "granq/run_driver.h"
#include "service/fair_queue.h"
#include "service/metrics.h"
#include "service/status.h"
#include "service/telemetry_hub.h"
#include "store/job_store.h"

namespace granq::server {

// A running run's progress rates, written by its simulation thread, read by scrapes.
struct RunRates {
  std::atomic<double> steps_per_second{0.0};
  std::atomic<double> collisions_per_second{0.0};
  std::atomic<int64_t> step{0};
};

struct ManagerOptions {
  std::filesystem::path data_dir = "granq-data";
  int workers = 2;
  // Checkpoint a running run at least this often (besides output.checkpointEvery).
  std::chrono::seconds checkpoint_interval{60};
  // Per-user quotas (RESOURCE_EXHAUSTED names the limit); 0 = no limit.
  int max_queued_per_user = 1000;
  int max_running_per_user = 0;  // 0: any number of the workers
  int64_t max_particles = 0;     // per run (the spec allows up to 10^7)
  int64_t max_steps = 0;         // per run, when the run stops on steps
};

class JobManager {
 public:
  // Opens (or creates) data_dir/granq.sqlite3 and recovers interrupted runs. Throws StoreError.
  explicit JobManager(ManagerOptions options);
  ~JobManager();  // Shutdown()

  // Starts the workers.
  void Start();
  // Suspends running runs with a checkpoint, requeues them, and joins the workers.
  void Shutdown();

  // The run belongs to `owner`; a fromRun source must be readable by `may_read(source owner)`.
  Result<granq::v1::Run> Submit(const granq::v1::RunSpec& spec, const std::string& owner,
                                const std::function<bool(const std::string&)>& may_read);
  Result<granq::v1::Run> Get(const std::string& run_id) const;
  // Runs of `owner` (nullopt: of everyone).
  Result<granq::v1::ListRunsResponse> List(const granq::v1::ListRunsRequest& request,
                                           const std::optional<std::string>& owner) const;
  Result<granq::v1::Run> Cancel(const std::string& run_id);
  Result<granq::v1::RadialDistribution> GetRdf(const std::string& run_id) const;
  Result<granq::v1::ListSnapshotsResponse> ListSnapshots(const std::string& run_id) const;
  // The snapshot file's contents (extended XYZ), verified against its recorded SHA-256.
  Result<granq::v1::SnapshotChunk> SnapshotHeader(const std::string& run_id, int index,
                                                  std::string* xyz) const;

  // Telemetry samples with seq >= from_seq: from the store, then the live tail. Blocks up to
  // `wait` for new samples; `finished` tells the caller no more will come.
  Result<std::vector<granq::v1::TelemetrySample>> ReadTelemetry(const std::string& run_id,
                                                                int64_t from_seq, int limit,
                                                                std::chrono::milliseconds wait,
                                                                bool* finished);

  // Runs by state, queues per user and the running runs' rates, for /metrics.
  NodeState Node() const;

  TelemetryHub& hub() { return hub_; }
  JobStore& store() { return *store_; }
  const std::filesystem::path& data_dir() const { return options_.data_dir; }

 private:
  struct Active {
    RunControl control;
    std::string owner;
    RunRates rates;
  };
  void Recover();
  void WorkerLoop();
  void Execute(granq::v1::Run run);
  void Finish(granq::v1::Run& run, granq::v1::RunState state, const std::string& error);
  std::filesystem::path RunDir(const std::string& run_id) const;

  ManagerOptions options_;
  std::unique_ptr<JobStore> store_;
  TelemetryHub hub_;
  mutable std::mutex mutex_;
  std::condition_variable queue_changed_;
  FairQueue queue_;  // round-robin across users, submission order within a user
  std::map<std::string, std::shared_ptr<Active>> active_;
  std::map<std::string, int> running_per_user_;
  std::vector<std::thread> workers_;
  bool stopping_ = false;
  bool started_ = false;
};

// Checks spec.initial.fromRun against the snapshot it names (-1 = the last): same particle
// count and diameter, the same box (set into the spec if it gave none). Returns the snapshot's
// extended XYZ, which becomes the continued run's initial state.
Status ResolveFromRun(const JobManager& manager, granq::v1::RunSpec* spec, std::string* xyz);

// The initial positions, velocities (and spins, for rough spheres) of a snapshot.
void FillInitialState(const granq::Snapshot& snapshot, granq::SimulationConfig* config);

}  // namespace granq::server
