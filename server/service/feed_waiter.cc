#include "service/feed_waiter.h"

namespace granq::server {

FeedWaiter::FeedWaiter() : thread_([this] { Loop(); }) {}

FeedWaiter::~FeedWaiter() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    entries_.clear();  // nobody to wake: the streams have ended (gRPC shut down first)
    by_run_.clear();
    by_deadline_.clear();
    ready_.clear();
  }
  changed_.notify_all();
  thread_.join();
}

FeedWaiter::Id FeedWaiter::Wait(const std::string& run_id, std::chrono::milliseconds timeout,
                                std::function<void()> wake) {
  std::lock_guard lock(mutex_);
  const Id id = next_id_++;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  entries_[id] = {run_id, deadline, std::move(wake)};
  by_run_.emplace(run_id, id);
  by_deadline_.emplace(deadline, id);
  changed_.notify_all();  // the deadline may be the earliest now
  return id;
}

void FeedWaiter::ReadyLocked(Id id) {
  const auto it = entries_.find(id);
  if (it == entries_.end()) return;
  by_deadline_.erase({it->second.deadline, id});
  for (auto [first, last] = by_run_.equal_range(it->second.run_id); first != last; ++first) {
    if (first->second == id) {
      by_run_.erase(first);
      break;
    }
  }
  ready_.push_back(std::move(it->second.wake));
  entries_.erase(it);
}

void FeedWaiter::Notify(const std::string& run_id) {
  std::lock_guard lock(mutex_);
  auto [first, last] = by_run_.equal_range(run_id);
  if (first == last) return;
  std::vector<Id> ids;
  for (; first != last; ++first) ids.push_back(first->second);
  for (Id id : ids) ReadyLocked(id);
  changed_.notify_all();
}

void FeedWaiter::WakeNow(Id id) {
  std::lock_guard lock(mutex_);
  ReadyLocked(id);
  changed_.notify_all();
}

void FeedWaiter::WakeAll() {
  std::lock_guard lock(mutex_);
  while (!entries_.empty()) ReadyLocked(entries_.begin()->first);
  changed_.notify_all();
}

size_t FeedWaiter::waiting() const {
  std::lock_guard lock(mutex_);
  return entries_.size();
}

void FeedWaiter::Loop() {
  std::unique_lock lock(mutex_);
  while (true) {
    const auto now = std::chrono::steady_clock::now();
    while (!by_deadline_.empty() && by_deadline_.begin()->first <= now) {
      ReadyLocked(by_deadline_.begin()->second);
    }
    if (!ready_.empty()) {
      auto wakes = std::move(ready_);
      ready_.clear();
      lock.unlock();
      for (auto& wake : wakes) wake();
      lock.lock();
      continue;
    }
    if (stopping_) return;
    if (by_deadline_.empty()) {
      changed_.wait(lock);
    } else {
      changed_.wait_until(lock, by_deadline_.begin()->first);
    }
  }
}

}  // namespace granq::server
