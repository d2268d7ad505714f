// A background writer for one run's store and file writes, so that SQLite commits (each an
// fsync under synchronous=FULL) and output files never stall the simulation thread. Tasks run
// one at a time in the order they were posted, which keeps the invariants of the synchronous
// code: telemetry is committed before a checkpoint that claims it, and a checkpoint file is
// recorded before its predecessor is deleted.
//
// Post() blocks while max_pending tasks wait (so the store lags the simulation by a bounded
// number of telemetry batches, well inside TelemetryHub's live tail). The first task that throws
// stops the writer: later tasks are dropped and Post()/Drain() rethrow that exception on the
// simulation thread, which fails the run as before.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>

namespace granq::server {

class StoreWriter {
 public:
  explicit StoreWriter(size_t max_pending = 16);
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
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::function<void()>> tasks_;
  bool busy_ = false;
  bool stopping_ = false;
  std::exception_ptr failure_;
  std::thread thread_;
};

}  // namespace granq::server
