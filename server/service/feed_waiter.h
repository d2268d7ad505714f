// Wakes telemetry followers that wait for a run's next sample, without a thread per follower:
// a follower registers a wake-up for a run, and it is called once, on the waiter's own thread,
// when the TelemetryHub publishes a sample of that run (or opens or closes its channel), when
// WakeAll or WakeNow asks for it, or when the timeout passes (so that followers of a queued run,
// which has no channel yet, look again). Wake-ups must not block: they post work. Thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace granq::server {

class FeedWaiter {
 public:
  using Id = uint64_t;
  FeedWaiter();
  // Drops the wake-ups still registered and joins the thread.
  ~FeedWaiter();
  FeedWaiter(const FeedWaiter&) = delete;
  FeedWaiter& operator=(const FeedWaiter&) = delete;

  Id Wait(const std::string& run_id, std::chrono::milliseconds timeout, std::function<void()> wake);
  // Something happened to the run: wakes its waiters (cheap: called by the simulation thread).
  void Notify(const std::string& run_id);
  // Wakes one waiter now, if it still waits.
  void WakeNow(Id id);
  // Wakes everyone (the tokens were reloaded: streams check their caller again).
  void WakeAll();
  size_t waiting() const;

 private:
  struct Entry {
    std::string run_id;
    std::chrono::steady_clock::time_point deadline;
    std::function<void()> wake;
  };
  void Loop();
  void ReadyLocked(Id id);  // moves a waiter from the tables to ready_

  mutable std::mutex mutex_;
  std::condition_variable changed_;
  Id next_id_ = 1;
  std::map<Id, Entry> entries_;
  std::multimap<std::string, Id> by_run_;
  std::set<std::pair<std::chrono::steady_clock::time_point, Id>> by_deadline_;
  std::vector<std::function<void()>> ready_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace granq::server
