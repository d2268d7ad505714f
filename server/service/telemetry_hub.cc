#include "service/telemetry_hub.h"

#include <thread>

namespace granq::server {

std::shared_ptr<TelemetryHub::Channel> TelemetryHub::Get(const std::string& run_id) {
  auto& channel = channels_[run_id];
  if (!channel) channel = std::make_shared<Channel>();
  return channel;
}

void TelemetryHub::SetListener(std::function<void(const std::string& run_id)> listener) {
  std::lock_guard lock(mutex_);
  listener_ = std::make_shared<const std::function<void(const std::string&)>>(std::move(listener));
}

void TelemetryHub::Notify(const std::string& run_id) {
  std::shared_ptr<const std::function<void(const std::string&)>> listener;
  {
    std::lock_guard lock(mutex_);
    listener = listener_;
  }
  if (listener && *listener) (*listener)(run_id);
}

void TelemetryHub::Open(const std::string& run_id, int64_t next_seq) {
  {
    std::lock_guard lock(mutex_);
    auto channel = Get(run_id);
    if (channel->next_seq != next_seq) channel->tail.clear();
    channel->next_seq = next_seq;
    channel->open = true;
    ++channel->version;
    channel->changed.notify_all();
  }
  Notify(run_id);
}

void TelemetryHub::Publish(const std::string& run_id, const granq::v1::TelemetrySample& sample) {
  {
    std::lock_guard lock(mutex_);
    auto channel = Get(run_id);
    channel->tail.push_back(sample);
    if (channel->tail.size() > kTail) channel->tail.pop_front();
    channel->next_seq = sample.seq() + 1;
    channel->changed.notify_all();
  }
  Notify(run_id);
}

void TelemetryHub::Close(const std::string& run_id) {
  {
    std::lock_guard lock(mutex_);
    auto it = channels_.find(run_id);
    if (it == channels_.end()) return;
    // Every sample is in the store by now (the run flushed before closing): drop the tail.
    it->second->open = false;
    ++it->second->version;
    it->second->changed.notify_all();
    channels_.erase(it);
  }
  Notify(run_id);
}

TelemetryHub::Read TelemetryHub::ReadFrom(const std::string& run_id, int64_t from_seq, size_t limit,
                                          std::chrono::milliseconds wait) {
  std::unique_lock lock(mutex_);
  auto found = channels_.find(run_id);
  if (found == channels_.end()) {
    // Not running (queued, or ended and flushed): nothing live; callers read the store.
    lock.unlock();
    if (wait.count() > 0) std::this_thread::sleep_for(wait);
    return {};
  }
  auto channel = found->second;  // keeps the channel alive while we wait
  if (channel->next_seq <= from_seq) {
    const int64_t version = channel->version;
    channel->changed.wait_for(
        lock, wait, [&] { return channel->version != version || channel->next_seq > from_seq; });
  }
  Read read;
  read.next_seq = channel->next_seq;
  read.open = channel->open;
  read.tail_begin = channel->tail.empty() ? channel->next_seq : channel->tail.front().seq();
  for (const auto& sample : channel->tail) {
    if (read.samples.size() >= limit) break;
    if (sample.seq() >= from_seq) read.samples.push_back(sample);
  }
  return read;
}

}  // namespace granq::server
