// Live fan-out of telemetry samples to any number of subscribers per run (docs/service.md).
// The simulation only appends to a per-run channel under a short lock and never waits for a
// reader; readers copy what they need and catch up from the store for anything older than the
// channel's in-memory tail, so a slow subscriber never slows the run and never sees a gap.
// Readers either block in ReadFrom (a thread each) or register with a listener that hears of
// every change (FeedWaiter, no thread per reader). Thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "granq/v1/simulation_service.pb.h"

namespace granq::server {

class TelemetryHub {
 public:
  // Samples kept in memory per run; older ones are read back from the store.
  static constexpr size_t kTail = 4096;
  // Sequence numbers stay below 2^53, so that JSON readers hold them exactly (a run has at most
  // 10^12 steps); a from_seq or Last-Event-ID beyond is refused.
  static constexpr int64_t kMaxSeq = int64_t{1} << 53;

  // Called (outside the hub's lock, on the publishing thread) after each Publish, Open and
  // Close with the run's id; must be cheap. Set once, before the hub is shared.
  void SetListener(std::function<void(const std::string& run_id)> listener);

  // Publishes a sample (seq must follow the previous one of the run).
  void Publish(const std::string& run_id, const granq::v1::TelemetrySample& sample);
  // No more samples will come for this run (finished, failed, cancelled, or suspended).
  void Close(const std::string& run_id);
  // A run starts (again): subscribers may wait for its samples from `next_seq`.
  void Open(const std::string& run_id, int64_t next_seq);

  // Samples with seq >= from_seq held in memory (at most `limit`), the first seq the tail
  // holds, and whether the run is closed. Waits up to `wait` if there is nothing new yet.
  struct Read {
    std::vector<granq::v1::TelemetrySample> samples;
    int64_t tail_begin = 0;  // samples before this seq are only in the store
    int64_t next_seq = 0;    // one past the newest published sample
    bool open = false;       // a worker is producing samples
  };
  Read ReadFrom(const std::string& run_id, int64_t from_seq, size_t limit,
                std::chrono::milliseconds wait);

 private:
  struct Channel {
    std::deque<granq::v1::TelemetrySample> tail;
    int64_t next_seq = 0;
    bool open = false;
    int64_t version = 0;  // bumped by Open and Close, so waiters wake for either
    std::condition_variable changed;
  };
  std::shared_ptr<Channel> Get(const std::string& run_id);
  void Notify(const std::string& run_id);  // calls the listener, outside the lock

  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Channel>> channels_;
  std::shared_ptr<const std::function<void(const std::string&)>> listener_;
};

}  // namespace granq::server
