// Where runs execute (docs/service.md, Executors): the JobManager admits, queues and records
// runs; a RunExecutor, chosen once at granqd's start (`--executor local|slurm`), takes the runs
// the manager's fair queue hands it and makes each end. The local executor runs them in threads
// of granqd (service/local_executor.h), the Slurm executor as batch jobs of a cluster
// (service/slurm_executor.h). Both write a run's outputs through a StoreSink, so the store
// holds the same rows whichever ran it.
#pragma once

#include <atomic>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "granq/run_driver.h"
#include "granq/v1/simulation_service.pb.h"
#include "service/store_sink.h"
#include "service/store_writer.h"
#include "service/telemetry_hub.h"
#include "store/job_store.h"

namespace granq::server {

// A run from its hand-over to an executor until the executor releases it.
struct ActiveRun {
  std::string id;
  std::string owner;
  int cores = 1;  // resources.cores
  RunControl control;
  std::string cancelled_by;  // under the manager's lock
  RunRates rates;
  std::atomic<bool> abandon_writes{false};  // shutting down: storage failures end the run
};

// How an executor gave a run back.
enum class RunRelease {
  kEnded,      // its final state is recorded (RunHost::Finish), or it is left RUNNING in the
               // store after a shutdown abandoned its writes (resumed at the next start)
  kRequeued,   // the store could not record its start: back to the head of its owner's queue
  kSuspended,  // checkpointed for a shutdown: first in its owner's queue at the next start
  kDetached,   // still executing outside granqd (a Slurm job at shutdown): reattached at the
               // next start, not queued again
};

// What the JobManager offers its executor. Thread-safe.
class RunHost {
 public:
  virtual ~RunHost() = default;
  virtual JobStore& store() = 0;
  virtual TelemetryHub& hub() = 0;
  virtual const std::filesystem::path& data_dir() const = 0;
  // The run's directory under the data dir (runs/<id>).
  virtual std::filesystem::path RunDir(const std::string& run_id) const = 0;
  virtual std::chrono::seconds checkpoint_interval() const = 0;
  // The retry policy of one run's writes: pauses are reported in Run.pause_reason.
  virtual RetryPolicy PolicyFor(ActiveRun& active) = 0;
  // Why `e` is a storage failure worth waiting out, or nullopt.
  virtual std::optional<std::string> StorageFailure(const std::exception& e) const = 0;
  // Records the run's final state (retrying storage failures), closes its live feed and
  // refreshes its study point's results.
  virtual void Finish(granq::v1::Run& run, granq::v1::RunState state, const std::string& error,
                      const RetryPolicy& policy) = 0;
  // Whether the store could record a run's start: a failure holds back further starts.
  virtual void StartRecorded(const std::optional<std::string>& failure) = 0;
  // The executor is done with the run; called once per Launch, from any thread.
  virtual void Released(const std::shared_ptr<ActiveRun>& active, RunRelease how) = 0;
};

// Wall-clock time to the nanosecond (protobuf's GetCurrentTime has whole seconds here).
google::protobuf::Timestamp WallClockNow();
// What a run error says to its owner: a store error without its SQL.
std::string RunErrorMessage(const std::exception& e);
// The method as specs name it (UNSPECIFIED is MINIMUM_IMAGE); protobuf's static names.
const char* CoulombMethodName(granq::v1::CoulombMethod method);

class RunExecutor {
 public:
  virtual ~RunExecutor() = default;
  // "local" or "slurm".
  virtual const char* name() const = 0;
  // The most cores one run may ask for (resources.cores), 0 = no limit of granqd's.
  virtual int max_cores() const = 0;
  // Cores that may be in use at once over all launched runs, 0 = no limit of granqd's.
  virtual int core_budget() const = 0;
  // Called once, when the store is open and before any Launch: the ids of runs not ended that
  // execute outside granqd already (Slurm jobs a previous granqd submitted). The manager
  // launches them again (an executor takes a run it executes already over, without starting
  // it twice) and queues the rest.
  virtual std::vector<std::string> Attach(RunHost& host) = 0;
  // Takes runs to execute (QUEUED in the store), in the order given; returns at once or after
  // a short submission. Each is released once through RunHost::Released.
  virtual void Launch(const std::vector<std::shared_ptr<ActiveRun>>& runs) = 0;
  // A cancel of a launched run (active.cancelled_by is set): it ends CANCELLED soon.
  virtual void Cancel(ActiveRun& active) = 0;
  // Ends the executor: local runs are checkpointed and suspended, remote ones detached; every
  // launched run is released before it returns.
  virtual void Shutdown() = 0;
};

}  // namespace granq::server
