#include "service/fair_queue.h"

#include <algorithm>

namespace granq::server {

bool FairQueue::Push(const std::string& owner, const std::string& run_id) {
  if (!queued_.insert(run_id).second) return false;
  auto& runs = by_owner_[owner];
  if (runs.empty()) turns_.push_back(owner);
  runs.push_back(run_id);
  return true;
}

bool FairQueue::PushFront(const std::string& owner, const std::string& run_id) {
  if (!queued_.insert(run_id).second) return false;
  auto& runs = by_owner_[owner];
  if (!runs.empty()) turns_.erase(std::find(turns_.begin(), turns_.end(), owner));
  turns_.push_front(owner);
  runs.push_front(run_id);
  return true;
}

std::optional<std::string> FairQueue::Pop(const std::function<bool(const std::string&)>& may_start,
                                          std::string* owner_out) {
  return Pop(
      [&may_start](const std::string& owner, const std::string&) {
        return may_start(owner) ? Admit::kStart : Admit::kPass;
      },
      owner_out);
}

std::optional<std::string> FairQueue::Pop(
    const std::function<Admit(const std::string&, const std::string&)>& admit,
    std::string* owner_out) {
  for (auto turn = turns_.begin(); turn != turns_.end(); ++turn) {
    const Admit verdict = admit(*turn, by_owner_[*turn].front());
    if (verdict == Admit::kWait) return std::nullopt;
    if (verdict == Admit::kPass) continue;
    const std::string owner = *turn;
    if (owner_out != nullptr) *owner_out = owner;
    turns_.erase(turn);
    auto& runs = by_owner_[owner];
    std::string run_id = runs.front();
    runs.pop_front();
    queued_.erase(run_id);
    if (runs.empty()) {
      by_owner_.erase(owner);
    } else {
      turns_.push_back(owner);
    }
    return run_id;
  }
  return std::nullopt;
}

bool FairQueue::Remove(const std::string& owner, const std::string& run_id) {
  auto it = by_owner_.find(owner);
  if (it == by_owner_.end()) return false;
  auto& runs = it->second;
  const auto found = std::find(runs.begin(), runs.end(), run_id);
  if (found == runs.end()) return false;
  runs.erase(found);
  queued_.erase(run_id);
  if (runs.empty()) {
    by_owner_.erase(it);
    turns_.erase(std::find(turns_.begin(), turns_.end(), owner));
  }
  return true;
}

size_t FairQueue::Count(const std::string& owner) const {
  const auto it = by_owner_.find(owner);
  return it == by_owner_.end() ? 0 : it->second.size();
}

}  // namespace granq::server
