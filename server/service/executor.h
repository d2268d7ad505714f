// A fixed pool of threads with a bounded queue: where granqd's gRPC handlers do their work (store
// reads and commits, validation), so that gRPC's own threads never block. Tasks run in the order
// posted, several at a time. Thread-safe.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace granq::server {

class Executor {
 public:
  Executor(int threads, size_t max_queued);
  // Runs what was posted, then joins.
  ~Executor();
  Executor(const Executor&) = delete;
  Executor& operator=(const Executor&) = delete;

  // False (the task is not taken) when max_queued tasks wait already.
  bool Post(std::function<void()> task);

 private:
  void Loop();

  const size_t max_queued_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::function<void()>> tasks_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace granq::server
