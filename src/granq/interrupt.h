// Stop requests inside long computations: a g(r) sample, and building a large run (placement,
// the Coulomb tuners). The thread that runs them installs a StopToken (ScopedStopToken); they
// poll it once per chunk of work, never per pair, and throw Interrupted when it is set. The
// token is per thread so that the tuners need no extra parameter and runs on other threads go
// on; code inside an OpenMP region takes CurrentStopToken() on the calling thread before it.
#pragma once

#include <atomic>

#include "granq/error.h"

namespace granq {

// A computation gave up because a stop was requested; the object it was working on is left as
// before the call (e.g. the g(r) accumulator) or is not constructed.
class Interrupted : public Error {
 public:
  Interrupted() : Error("interrupted by a stop request") {}
};

// Set when any of its flags is (e.g. RunControl's cancel and suspend). Empty = never set.
class StopToken {
 public:
  StopToken() = default;
  explicit StopToken(const std::atomic<bool>* first, const std::atomic<bool>* second = nullptr)
      : flags_{first, second} {}

  bool requested() const {
    for (const auto* flag : flags_) {
      if (flag != nullptr && flag->load(std::memory_order_relaxed)) return true;
    }
    return false;
  }
  void ThrowIfRequested() const {
    if (requested()) throw Interrupted();
  }

 private:
  const std::atomic<bool>* flags_[2] = {nullptr, nullptr};
};

namespace interrupt_detail {
inline thread_local StopToken current;
}  // namespace interrupt_detail

// This thread's token (empty unless a ScopedStopToken is alive).
inline StopToken CurrentStopToken() { return interrupt_detail::current; }

// Throws Interrupted if this thread's token is set.
inline void CheckStop() { interrupt_detail::current.ThrowIfRequested(); }

// Installs a token for this thread for the scope's lifetime, then restores the previous one.
class ScopedStopToken {
 public:
  explicit ScopedStopToken(StopToken token) : previous_(interrupt_detail::current) {
    interrupt_detail::current = token;
  }
  ~ScopedStopToken() { interrupt_detail::current = previous_; }
  ScopedStopToken(const ScopedStopToken&) = delete;
  ScopedStopToken& operator=(const ScopedStopToken&) = delete;

 private:
  StopToken previous_;
};

}  // namespace granq
