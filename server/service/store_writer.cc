#include "service/store_writer.h"

#include <algorithm>
#include <chrono>
#include <utility>

namespace granq::server {

void RunWithRetry(const std::function<void()>& task, const RetryPolicy& policy) {
  using std::chrono::milliseconds;
  milliseconds delay(50);
  bool paused = false;
  while (true) {
    try {
      task();
      if (paused && policy.on_resume) policy.on_resume();
      return;
    } catch (const WritesAbandoned&) {
      throw;
    } catch (const std::exception& e) {
      const auto reason = policy.classify ? policy.classify(e) : std::nullopt;
      if (!reason) throw;
      if (policy.abandoned && policy.abandoned()) {
        throw WritesAbandoned("granqd is shutting down while writes fail: " + *reason);
      }
      if (!paused && policy.on_pause) policy.on_pause(*reason);
      paused = true;
    }
    // Sleep in short slices, so that a shutdown does not wait out a long delay.
    const auto until = std::chrono::steady_clock::now() + delay;
    while (std::chrono::steady_clock::now() < until) {
      if (policy.abandoned && policy.abandoned()) break;
      std::this_thread::sleep_for(std::min(milliseconds(50), delay));
    }
    delay = std::min(delay * 2, milliseconds(2000));
  }
}

StoreWriter::StoreWriter(size_t max_pending, RetryPolicy policy)
    : max_pending_(max_pending == 0 ? 1 : max_pending),
      policy_(std::move(policy)),
      thread_([this] { Loop(); }) {}

StoreWriter::~StoreWriter() {
  {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [this] { return tasks_.empty() && !busy_; });
    stopping_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void StoreWriter::RethrowLocked() {
  if (failure_) std::rethrow_exception(failure_);
}

void StoreWriter::Post(std::function<void()> task) {
  {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [this] { return tasks_.size() < max_pending_ || failure_; });
    RethrowLocked();
    tasks_.push_back(std::move(task));
  }
  changed_.notify_all();
}

void StoreWriter::Drain() {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [this] { return (tasks_.empty() && !busy_) || failure_; });
  RethrowLocked();
}

void StoreWriter::Loop() {
  std::unique_lock lock(mutex_);
  while (true) {
    changed_.wait(lock, [this] { return stopping_ || !tasks_.empty(); });
    if (tasks_.empty()) return;  // stopping, nothing left
    auto task = std::move(tasks_.front());
    tasks_.pop_front();
    busy_ = true;
    lock.unlock();
    changed_.notify_all();  // a slot is free for Post()
    std::exception_ptr failure;
    try {
      RunWithRetry(task, policy_);
    } catch (...) {
      failure = std::current_exception();
    }
    lock.lock();
    busy_ = false;
    if (failure && !failure_) {
      failure_ = failure;
      tasks_.clear();  // nothing after a failed write may claim what it wrote
    }
    changed_.notify_all();
  }
}

}  // namespace granq::server
