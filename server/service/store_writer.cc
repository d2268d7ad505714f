#include "service/store_writer.h"

#include <utility>

namespace granq::server {

StoreWriter::StoreWriter(size_t max_pending)
    : max_pending_(max_pending == 0 ? 1 : max_pending), thread_([this] { Loop(); }) {}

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
      task();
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
