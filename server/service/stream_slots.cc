#include "service/stream_slots.h"

namespace granq::server {

StreamSlots::Slot& StreamSlots::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    Release();
    slots_ = other.slots_;
    user_ = std::move(other.user_);
    other.slots_ = nullptr;
  }
  return *this;
}

void StreamSlots::Slot::Release() {
  if (slots_ == nullptr) return;
  std::lock_guard lock(slots_->mutex_);
  if (--slots_->open_by_user_[user_] <= 0) slots_->open_by_user_.erase(user_);
  --slots_->open_;
  slots_ = nullptr;
}

Result<StreamSlots::Slot> StreamSlots::Acquire(const std::string& user) {
  std::lock_guard lock(mutex_);
  if (per_user_ > 0 && open_by_user_[user] >= per_user_) {
    return Status{StatusCode::kResourceExhausted,
                  "user " + user + " has " + std::to_string(open_by_user_[user]) +
                      " telemetry streams open, the limit of this node (--max-streams-per-user " +
                      std::to_string(per_user_) + ", gRPC and SSE together); close one first"};
  }
  if (total_ > 0 && open_ >= total_) {
    return Status{StatusCode::kResourceExhausted,
                  "this node serves at most " + std::to_string(total_) +
                      " telemetry streams at once (--max-streams); retry later"};
  }
  ++open_by_user_[user];
  ++open_;
  return Slot(this, user);
}

int StreamSlots::open() const {
  std::lock_guard lock(mutex_);
  return open_;
}

}  // namespace granq::server
