// The transport-free heart of granqd (docs/service.md): accepts runs, keeps them durable in the
// JobStore, runs them on a pool of workers in submission order, publishes their telemetry to
// the TelemetryHub and their g(r), snapshots and checkpoints to the store and the data dir.
//
// One daemon per data dir: the constructor locks it (DataDirLock). On start it removes files
// the store does not name, then finds runs a crash left RUNNING and resumes each from its last
// checkpoint (or marks it FAILED if that checkpoint is damaged); on Shutdown it checkpoints
// running runs and requeues them.
//
// Writes that fail for a storage reason (full disk, I/O error) never lose a run: a running run
// pauses (Run.pause_reason says what could not be written, where, and how much space is left)
// and goes on by itself once writes succeed; a run that cannot start stays queued in its place;
// SubmitRun answers RESOURCE_EXHAUSTED. Below `min_free_bytes` of free space new runs are
// refused before the disk is full. Studies (docs/studies.md) are admitted whole, and their
// runs are ordinary runs tagged with the study, point and replica. Thread-safe.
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

#include "granq/formats/extended_xyz.h"
#include "granq/run_driver.h"
#include "service/data_dir.h"
#include "service/fair_queue.h"
#include "service/metrics.h"
#include "service/run_executor.h"
#include "service/status.h"
#include "service/store_sink.h"
#include "service/store_writer.h"
#include "service/stream_slots.h"
#include "service/telemetry_hub.h"
#include "store/job_store.h"

namespace granq::server {

struct ManagerOptions {
  std::filesystem::path data_dir = "granq-data";
  // The local executor's core budget (runs are packed by resources.cores), when `executor` is
  // not given.
  int workers = 2;
  // Where runs execute (docs/service.md, Executors); null: a LocalExecutor(workers).
  std::function<std::unique_ptr<RunExecutor>()> executor;
  // Checkpoint a running run at least this often (besides output.checkpointEvery).
  std::chrono::seconds checkpoint_interval{60};
  // Per-user quotas (RESOURCE_EXHAUSTED names the limit); 0 = no limit.
  int max_queued_per_user = 1000;
  int max_running_per_user = 0;  // 0: any number of the workers
  int64_t max_particles = 0;     // per run (the spec allows up to 10^7)
  int64_t max_steps = 0;         // per run, when the run stops on steps
  // New runs are refused while the data dir's file system has less free space (0 = never).
  int64_t min_free_bytes = 100'000'000;
  // Telemetry streams open at once (gRPC and SSE together), per user and for the node; 0 = no
  // limit. A dashboard opens one feed per tab, and browsers hold at most 6 per server.
  int max_streams_per_user = 64;
  int max_streams = 1024;
};

// How ReadTelemetry's caller knows a run's stream is complete: the run has ended and every
// sample it stored has been read. `state` is then the run's final state.
struct TelemetryEnd {
  bool ended = false;
  granq::v1::RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
};

class JobManager final : private RunHost {
 public:
  // Locks the data dir, checks its free space against min_free_bytes, opens (or creates)
  // data_dir/granq.sqlite3, removes unrecorded run files and recovers interrupted runs. Throws
  // (std::runtime_error or StoreError) with a message for the operator.
  explicit JobManager(ManagerOptions options);
  ~JobManager();  // Shutdown()

  // Starts handing queued runs to the executor.
  void Start();
  // Stops handing out runs and shuts the executor down: local runs are suspended with a
  // checkpoint and requeued (a run paused by failing writes is left as the store holds it, to
  // resume at the next start); runs of a Slurm executor go on and are reattached at the next
  // start.
  void Shutdown();

  // The run belongs to `owner`; a fromRun source must be readable by `may_read(source owner)`.
  // A non-empty request_id that `owner` used before returns that run (view BASIC).
  Result<granq::v1::Run> Submit(const granq::v1::RunSpec& spec, const std::string& owner,
                                const std::string& request_id,
                                const std::function<bool(const std::string&)>& may_read);
  Result<granq::v1::Run> Get(const std::string& run_id, RunView view = RunView::kBasic) const;
  // Runs of `owner` (nullopt: of everyone), view BASIC.
  Result<granq::v1::ListRunsResponse> List(const granq::v1::ListRunsRequest& request,
                                           const std::optional<std::string>& owner) const;
  // `by` (the caller's user name) goes into the operator log.
  Result<granq::v1::Run> Cancel(const std::string& run_id, const std::string& by);
  // The latest g(r) average, or frame `frame` (0 = the earliest) of the run's history.
  Result<granq::v1::RadialDistribution> GetRdf(const std::string& run_id,
                                               std::optional<int> frame = std::nullopt) const;
  Result<granq::v1::ListSnapshotsResponse> ListSnapshots(const std::string& run_id) const;
  // Snapshot `index` of a run (-1: the latest): its file (extended XYZ), verified against its
  // recorded SHA-256, and parsed; the mass and charges that files of older versions lack are
  // the run's.
  struct StoredSnapshot {
    granq::v1::SnapshotInfo info;
    std::string xyz;
    granq::Snapshot snapshot;
  };
  Result<StoredSnapshot> ReadSnapshot(const std::string& run_id, int index) const;

  // Studies (docs/studies.md). A study's runs are ordinary runs of its owner (the fair queue,
  // quotas, recovery and cancel treat them as any other), tagged with study_id, point and
  // replica. SubmitStudy expands and validates the whole study (INVALID_ARGUMENT lists every
  // error with its point) and applies the quotas to all of its runs at once before any exists
  // (RESOURCE_EXHAUSTED names the limit and the numbers); the study and all of its runs are
  // stored in one transaction, then queued. A request_id `owner` used before returns that study.
  Result<granq::v1::Study> SubmitStudy(const granq::v1::StudySpec& spec, const std::string& owner,
                                       const std::string& request_id,
                                       const std::function<bool(const std::string&)>& may_read);
  // With counts and state derived from its runs' states, and point_status per point.
  Result<granq::v1::Study> GetStudy(const std::string& study_id) const;
  // The owner of a study (for authorization), or NOT_FOUND.
  Result<std::string> StudyOwner(const std::string& study_id) const;
  // Studies of `owner` (nullopt: of everyone), newest first, without point_status.
  Result<granq::v1::ListStudiesResponse> ListStudies(const granq::v1::ListStudiesRequest& request,
                                                     const std::optional<std::string>& owner) const;
  // Cancels every run of the study not yet ended, through Cancel; runs that ended are kept.
  // Running runs end within a step, so the study returned may still count them running.
  Result<granq::v1::Study> CancelStudy(const std::string& study_id, const std::string& by);
  // Every point's results: the stored ones, with those missing or stale (computed from fewer
  // SUCCEEDED runs than the point has now) recomputed and stored.
  Result<granq::v1::StudyResults> GetStudyResults(const std::string& study_id);

  // Telemetry samples with seq >= from_seq: from the store, then the live tail. Blocks up to
  // `wait` for new samples; `end` tells the caller that no more will come, and why.
  Result<std::vector<granq::v1::TelemetrySample>> ReadTelemetry(const std::string& run_id,
                                                                int64_t from_seq, int limit,
                                                                std::chrono::milliseconds wait,
                                                                TelemetryEnd* end);

  // Runs by state, queues per user, the running runs' rates and the data dir's state, for
  // /metrics.
  NodeState Node() const;

  TelemetryHub& hub() override { return hub_; }
  StreamSlots& streams() { return streams_; }
  JobStore& store() override { return *store_; }
  const std::filesystem::path& data_dir() const override { return options_.data_dir; }
  const RunExecutor& executor() const { return *executor_; }

 private:
  // Queues what the store holds QUEUED or RUNNING, or hands it back to the executor that
  // still executes it.
  void Recover();
  // Hands queued runs to the executor as their owners' turns come and their cores fit.
  void DispatchLoop();
  // RunHost.
  std::filesystem::path RunDir(const std::string& run_id) const override;
  std::chrono::seconds checkpoint_interval() const override { return options_.checkpoint_interval; }
  RetryPolicy PolicyFor(ActiveRun& active) override;
  // Why `e` is a storage failure worth waiting out (with the data dir's free space), or nullopt.
  std::optional<std::string> StorageFailure(const std::exception& e) const override;
  void StartRecorded(const std::optional<std::string>& failure) override;
  void Released(const std::shared_ptr<ActiveRun>& active, RunRelease how) override;
  // Records the run's final state, retrying storage failures.
  void Finish(granq::v1::Run& run, granq::v1::RunState state, const std::string& error,
              const RetryPolicy& policy) override;
  // Queues a run (under mutex_), remembering its cores.
  void Enqueue(const std::string& owner, const std::string& run_id, int cores, bool front);
  // Places in an owner's queue that a submit holds (in submitting_per_user_) from its quota
  // check until its runs are queued (Release under mutex_) or the submit fails (destructor).
  class QueuePlaces {
   public:
    QueuePlaces(JobManager& manager, std::string owner, int places);
    ~QueuePlaces() { Release(false); }
    QueuePlaces(const QueuePlaces&) = delete;
    QueuePlaces& operator=(const QueuePlaces&) = delete;
    // Gives the places up; `locked`: the caller holds mutex_.
    void Release(bool locked);

   private:
    JobManager& manager_;
    std::string owner_;
    int places_;
    bool held_ = true;
  };
  // Why new runs are refused for a storage reason (free space under min_free_bytes, or writes
  // failing), with `suffix` after the free-space message; nullopt if they are not.
  std::optional<Status> StorageRefusal(const std::string& suffix) const;
  // The id of what an earlier submit with `key`'s request_id made (`what`: "run" or "study",
  // found by `find`), nullopt if none, or why the request is refused (another spec).
  Result<std::optional<std::string>> EarlierSubmit(
      const SubmitKey& key, const char* what,
      const std::function<std::optional<InsertOutcome>()>& find) const;
  // Computes a study point's results from its SUCCEEDED runs and stores them; returns them.
  granq::v1::StudyPointResults RefreshPointResults(const std::string& study_id,
                                                   const granq::v1::StudyPointStatus& point,
                                                   int replicas_planned);
  // The study as stored, with counts, state and finish time from its runs (point_status kept
  // only if `per_point`).
  granq::v1::Study WithProgress(granq::v1::Study study, bool per_point) const;
  // The run with the in-memory overlay (pause_reason) that the store does not hold.
  granq::v1::Run WithOverlay(granq::v1::Run run) const;

  ManagerOptions options_;
  DataDirLock lock_;  // before the store: nothing touches the data dir without it
  std::unique_ptr<JobStore> store_;
  TelemetryHub hub_;
  StreamSlots streams_;
  mutable std::mutex mutex_;
  std::condition_variable queue_changed_;
  FairQueue queue_;  // round-robin across users, submission order within a user
  std::map<std::string, int> queued_cores_;  // resources.cores of every run in queue_
  int cores_in_use_ = 0;                     // of the runs in active_
  std::map<std::string, std::shared_ptr<ActiveRun>> active_;
  std::map<std::string, int> running_per_user_;
  // Submits past the queue-quota check whose run is not in queue_ yet, per owner: they count
  // against max_queued_per_user, so concurrent submits cannot overrun it.
  std::map<std::string, int> submitting_per_user_;
  std::map<std::string, std::string> paused_;  // run id -> why its writes wait
  // A run could not start because the store cannot write: no new start before this.
  std::chrono::steady_clock::time_point starts_blocked_until_{};
  bool starts_blocked_ = false;  // since the last start that could be recorded
  std::string blocked_reason_;
  // Runs whose cancel came while they could not start: cancelled at their next start.
  std::map<std::string, std::string> cancel_on_start_;  // run id -> by whom
  std::thread dispatcher_;
  bool stopping_ = false;
  bool started_ = false;
  // Last: destroyed first, while what its threads use lives.
  std::unique_ptr<RunExecutor> executor_;
};

}  // namespace granq::server
