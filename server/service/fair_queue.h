// The queue of runs waiting for a worker, fair across users (docs/service.md): users with queued
// work take turns (round-robin), each user's own runs go in submission order, and a user already at
// the running limit is passed over. So one user's 500 queued runs and another's single run both
// progress. A run is queued at most once. Not thread-safe: JobManager holds its lock around
// every call.
#pragma once

#include <cstddef>
#include <deque>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <string>

namespace granq::server {

class FairQueue {
 public:
  // Appends to the owner's runs; false (and nothing changes) if the run is queued already.
  bool Push(const std::string& owner, const std::string& run_id);
  // Puts a run that could not start back where it was: first of its owner's runs, and the
  // owner first in turn. False if the run is queued already.
  bool PushFront(const std::string& owner, const std::string& run_id);
  // The next run of the first user in turn for whom `may_start(owner)` holds; that user goes
  // to the back of the turn order, and into *owner if given. nullopt if no one may start.
  std::optional<std::string> Pop(const std::function<bool(const std::string&)>& may_start,
                                 std::string* owner = nullptr);
  // What a pop may do with the first run of the user in turn.
  enum class Admit {
    kStart,  // take it
    kPass,   // the user may not start now (a quota): ask the next user
    kWait,   // it does not fit yet (cores): nobody starts before it, so it cannot starve
  };
  // The first run of the first user in turn for whom `admit(owner, run)` is kStart, stopping
  // at the first kWait.
  std::optional<std::string> Pop(
      const std::function<Admit(const std::string& owner, const std::string& run_id)>& admit,
      std::string* owner = nullptr);
  // Takes a queued run out (cancelled); false if it was not queued.
  bool Remove(const std::string& owner, const std::string& run_id);
  size_t Count(const std::string& owner) const;
  // Queued runs per user with any queued.
  std::map<std::string, size_t> CountsByOwner() const {
    std::map<std::string, size_t> counts;
    for (const auto& [owner, runs] : by_owner_) counts[owner] = runs.size();
    return counts;
  }
  bool empty() const { return turns_.empty(); }

 private:
  std::map<std::string, std::deque<std::string>> by_owner_;
  std::deque<std::string> turns_;  // owners with queued runs, next first
  std::set<std::string> queued_;   // every run id above
};

}  // namespace granq::server
