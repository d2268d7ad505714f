// The node's budget of concurrent telemetry streams (gRPC StreamTelemetry and SSE feeds
// together): at most `per_user` for one user and `total` for the node, so that one careless
// script cannot hold every connection the daemon serves. Thread-safe.
#pragma once

#include <map>
#include <mutex>
#include <string>

#include "service/status.h"

namespace granq::server {

class StreamSlots {
 public:
  // 0 = no limit.
  StreamSlots(int per_user, int total) : per_user_(per_user), total_(total) {}

  // One open stream; returned to the budget when destroyed. Move-only.
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept : slots_(other.slots_), user_(std::move(other.user_)) {
      other.slots_ = nullptr;
    }
    Slot& operator=(Slot&& other) noexcept;
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    ~Slot() { Release(); }
    void Release();

   private:
    friend class StreamSlots;
    Slot(StreamSlots* slots, std::string user) : slots_(slots), user_(std::move(user)) {}
    StreamSlots* slots_ = nullptr;
    std::string user_;
  };

  // A slot for `user`, or RESOURCE_EXHAUSTED naming the limit that was reached.
  Result<Slot> Acquire(const std::string& user);
  int open() const;

 private:
  const int per_user_, total_;
  mutable std::mutex mutex_;
  std::map<std::string, int> open_by_user_;
  int open_ = 0;
};

}  // namespace granq::server
