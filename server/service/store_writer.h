// A background writer for one run's store and file writes, so that SQLite commits (each an
// fsync under synchronous=FULL) and output files never stall the simulation thread. Tasks run
// one at a time in the order they were posted, which keeps the invariants of the synchronous
// code: telemetry is committed before a checkpoint that claims it, and a checkpoint file is
// recorded before its predecessor is deleted.
//
// Post() blocks while max_pending tasks wait (so the store lags the simulation by a bounded
// number of telemetry batches, well inside TelemetryHub's live tail).
//
// Failures come in two kinds (docs/service.md, "Full disks"). A storage failure (the disk or
// quota is full, an I/O error, a read-only file system: RetryPolicy::classify says which, and
// why) pauses the writer: the task is retried with a growing delay (up to 2 s) until it
// succeeds, so the run waits, Post() blocks at the bound, and it all goes on by itself once
// space is freed. Every task must therefore be safe to run again (each is one transaction, or
// an atomic file replacement followed by an upsert). Any other failure stops the writer: later
// tasks are dropped and Post()/Drain() rethrow it on the simulation thread, which fails the run.
// Once RetryPolicy::abandoned() holds (the daemon is shutting down), a storage failure is no
// longer retried: the task is dropped and Post()/Drain() throw WritesAbandoned. What the store
// holds is then a consistent prefix of the run, which resumes from its last recorded checkpoint.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

namespace granq::server {

// Storage failures were not retried because the daemon is shutting down.
class WritesAbandoned : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct RetryPolicy {
  // The reason, for a storage failure worth retrying ("cannot write X: No space left on
  // device; the data dir D has 0.0 MB free"); nullopt for any other error. Unset: none is.
  std::function<std::optional<std::string>(const std::exception&)> classify;
  // The first retry of a paused stretch, with its reason; the success that ends it.
  std::function<void(const std::string& reason)> on_pause;
  std::function<void()> on_resume;
  // True once storage failures are to be given up on.
  std::function<bool()> abandoned;
};

// Runs `task`, retrying it per `policy` while it fails for a storage reason. Rethrows other
// errors; throws WritesAbandoned when the policy gives up.
void RunWithRetry(const std::function<void()>& task, const RetryPolicy& policy);

class StoreWriter {
 public:
  explicit StoreWriter(size_t max_pending = 16, RetryPolicy policy = {});
  // Runs what was posted (errors are dropped here; call Drain() to see them), then joins.
  ~StoreWriter();
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  void Post(std::function<void()> task);
  // Waits until every posted task has run; rethrows the first failure.
  void Drain();

 private:
  void Loop();
  void RethrowLocked();

  const size_t max_pending_;
  const RetryPolicy policy_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::function<void()>> tasks_;
  bool busy_ = false;
  bool stopping_ = false;
  std::exception_ptr failure_;
  std::thread thread_;
};

}  // namespace granq::server
