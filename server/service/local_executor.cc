#include "service/local_executor.h"

#include "granq/error.h"
#include "granq/formats/extended_xyz.h"
#include "granq/formats/files.h"
#include "granq/interrupt.h"
#include "granq/simulation.h"
#include "service/from_run.h"
#include "service/log.h"
#include "spec/convert.h"
#include "spec/proto_convert.h"

namespace granq::server {

namespace fs = std::filesystem;
using granq::v1::Run;

LocalExecutor::LocalExecutor(int core_budget) : core_budget_(std::max(1, core_budget)) {}

LocalExecutor::~LocalExecutor() { Shutdown(); }

std::vector<std::string> LocalExecutor::Attach(RunHost& host) {
  host_ = &host;
  return {};  // nothing executes outside this process
}

void LocalExecutor::Launch(const std::vector<std::shared_ptr<ActiveRun>>& runs) {
  {
    std::lock_guard lock(mutex_);
    if (pool_.empty()) {  // the first launch, or the first after a Shutdown
      stopping_ = false;
      // Runs take at least one core each: the budget bounds how many execute at once.
      for (int t = 0; t < core_budget_; ++t) pool_.emplace_back([this] { Loop(); });
    }
    for (const auto& run : runs) launched_.push_back(run);
  }
  changed_.notify_all();
}

void LocalExecutor::Cancel(ActiveRun& active) {
  active.control.cancel = true;  // the run's thread ends it within one step
}

void LocalExecutor::Shutdown() {
  std::vector<std::thread> pool;
  {
    std::lock_guard lock(mutex_);
    if (pool_.empty()) return;
    stopping_ = true;
    for (const auto& active : running_) {
      active->control.suspend = true;
      active->abandon_writes = true;  // a paused run must not hold up the shutdown
    }
    pool.swap(pool_);
  }
  changed_.notify_all();
  for (auto& thread : pool) thread.join();
  // Launched but never started: they are QUEUED in the store, in their owners' order.
  std::deque<std::shared_ptr<ActiveRun>> waiting;
  {
    std::lock_guard lock(mutex_);
    waiting.swap(launched_);
  }
  for (auto it = waiting.rbegin(); it != waiting.rend(); ++it) {
    host_->Released(*it, RunRelease::kSuspended);
  }
}

void LocalExecutor::Loop() {
  while (true) {
    std::shared_ptr<ActiveRun> active;
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [this] { return stopping_ || !launched_.empty(); });
      if (stopping_) return;
      active = launched_.front();
      launched_.pop_front();
      running_.push_back(active);
    }
    RunRelease release = RunRelease::kEnded;
    try {
      auto run = host_->store().GetRun(active->id);
      if (run && run->state() == granq::v1::QUEUED) release = Execute(std::move(*run), *active);
    } catch (const std::exception& e) {
      if (auto reason = host_->StorageFailure(e)) {
        Log(LogLevel::kWarning, "run %s stays queued: %s", active->id.c_str(), reason->c_str());
        release = RunRelease::kRequeued;
      } else {
        // Not a storage failure and not the run's own failure (Execute records those): a bug.
        Log(LogLevel::kError, "run %s: %s", active->id.c_str(), e.what());
      }
      host_->hub().Close(active->id);
    }
    {
      std::lock_guard lock(mutex_);
      running_.erase(std::find(running_.begin(), running_.end(), active));
    }
    host_->Released(active, release);
  }
}

RunRelease LocalExecutor::Execute(Run run, ActiveRun& active) {
  JobStore& store = host_->store();
  TelemetryHub& hub = host_->hub();
  run.clear_spec();  // the spec is read once, in full, below; progress copies stay small
  run.set_state(granq::v1::RUNNING);
  run.set_executor(name());
  if (!run.has_start_time()) *run.mutable_start_time() = WallClockNow();
  // The start is recorded first: a store that cannot write leaves the run queued.
  try {
    store.UpdateRun(run);
  } catch (const std::exception& e) {
    auto reason = host_->StorageFailure(e);
    if (!reason) throw;
    Log(LogLevel::kDebug, "run %s stays queued: %s", run.id().c_str(), reason->c_str());
    host_->StartRecorded(reason);
    return RunRelease::kRequeued;
  }
  host_->StartRecorded(std::nullopt);
  const RetryPolicy policy = host_->PolicyFor(active);
  struct CloseHub {  // however Execute ends, followers learn that this thread is done
    TelemetryHub& hub;
    const std::string id;
    ~CloseHub() { hub.Close(id); }
  } close_hub{hub, run.id()};
  try {
    const auto spec = store.GetRunSpec(run.id());
    if (!spec) throw StoreError("the spec of run " + run.id() + " is missing");
    granq::SimulationConfig config = granq::spec::ToSimulationConfig(*spec);
    // The run's cores are its engine threads; results do not depend on them.
    config.threads = std::max(1, active.cores);
    // A cancel or a shutdown stops long computations too: building a large run, a g(r) sample.
    const granq::ScopedStopToken stop(active.control.stop_token());
    std::unique_ptr<granq::Simulation> sim;
    if (auto checkpoint = store.LatestArtifact(run.id(), "checkpoint")) {
      std::string bytes;
      try {
        bytes = granq::ReadFile(host_->data_dir() / checkpoint->path);
      } catch (const granq::IoError& e) {
        if (host_->StorageFailure(e)) throw;  // an I/O error: the run waits, below
        host_->Finish(run, granq::v1::FAILED, std::string("checkpoint unreadable: ") + e.what(),
                      policy);
        return RunRelease::kEnded;
      }
      if (Sha256Hex(bytes) != checkpoint->sha256) {
        host_->Finish(run, granq::v1::FAILED,
                      "checkpoint damaged (SHA-256 mismatch); the run was not restarted", policy);
        return RunRelease::kEnded;
      }
      sim = std::make_unique<granq::Simulation>(config, bytes);
      Log(LogLevel::kInfo, "run %s (owner %s) resumed from its checkpoint at step %lld",
          run.id().c_str(), run.owner().c_str(), static_cast<long long>(checkpoint->step));
    } else {
      if (spec->initial().has_from_run()) {
        const auto initial = store.LatestArtifact(run.id(), "initial");
        std::string xyz;
        if (initial) xyz = granq::ReadFile(host_->data_dir() / initial->path);
        if (!initial || Sha256Hex(xyz) != initial->sha256) {
          host_->Finish(run, granq::v1::FAILED,
                        "the initial state taken from initial.fromRun is missing or damaged",
                        policy);
          return RunRelease::kEnded;
        }
        granq::spec::FillInitialState(granq::FromExtendedXyz(xyz), &config);
      }
      sim = std::make_unique<granq::Simulation>(config);
      Log(LogLevel::kInfo, "run %s (owner %s) started: N = %lld, %s, %d core(s)", run.id().c_str(),
          run.owner().c_str(), static_cast<long long>(config.particles),
          CoulombMethodName(spec->coulomb().method()), config.threads);
    }
    *run.mutable_coulomb() = granq::spec::ToProto(sim->coulomb_parameters());
    RunWithRetry([&] { store.UpdateRun(run); }, policy);
    const fs::path run_dir = host_->RunDir(run.id());
    RunWithRetry([&] { fs::create_directories(run_dir); }, policy);
    hub.Open(run.id(), sim->next_seq());
    RunOutcome outcome;
    {
      StoreSink sink(store, hub, run, config, host_->data_dir(), run_dir, active.control,
                     active.rates, host_->checkpoint_interval(), policy);
      outcome = granq::DriveRun(*sim, sink, &active.control);
      sink.Flush();
    }
    switch (outcome) {
      case granq::RunOutcome::kCompleted:
        run.set_progress(1.0);
        host_->Finish(run, granq::v1::SUCCEEDED, "", policy);
        break;
      case granq::RunOutcome::kCancelled:
        host_->Finish(run, granq::v1::CANCELLED, "", policy);
        break;
      case granq::RunOutcome::kSuspended:
        // Shutdown: resumes from its last checkpoint when granqd starts again (the one just
        // written, or an earlier one if a long g(r) sample was interrupted).
        run.set_state(granq::v1::QUEUED);
        RunWithRetry([&] { store.UpdateRun(run); }, policy);
        Log(LogLevel::kInfo,
            "run %s stopped at step %lld for the shutdown; it resumes from its last checkpoint "
            "at the next start",
            run.id().c_str(), static_cast<long long>(run.step()));
        return RunRelease::kSuspended;
    }
  } catch (const WritesAbandoned& e) {
    // Shutting down while writes fail: the store keeps a consistent prefix of the run (state
    // RUNNING), which the next start resumes from its last recorded checkpoint.
    Log(LogLevel::kWarning, "run %s left to resume at the next start: %s", run.id().c_str(),
        e.what());
  } catch (const granq::Interrupted&) {
    // Cancelled, or shut down, while the run was being built (nothing emitted yet).
    try {
      if (active.control.cancel) {
        host_->Finish(run, granq::v1::CANCELLED, "", policy);
      } else {
        run.set_state(granq::v1::QUEUED);
        RunWithRetry([&] { store.UpdateRun(run); }, policy);
        Log(LogLevel::kInfo, "run %s stopped before its first step for the shutdown",
            run.id().c_str());
        return RunRelease::kSuspended;
      }
    } catch (const WritesAbandoned&) {
      return RunRelease::kEnded;  // shutting down: RUNNING in the store, resumed at next start
    }
  } catch (const granq::CheckpointError& e) {
    host_->Finish(run, granq::v1::FAILED, std::string("cannot resume from checkpoint: ") + e.what(),
                  policy);
  } catch (const std::exception& e) {
    if (auto reason = host_->StorageFailure(e)) {
      // A read failed for a storage reason before the run got going (its spec, checkpoint or
      // outputs): the run goes back to the queue, in its place, once that can be recorded.
      Log(LogLevel::kWarning, "run %s goes back to the queue: %s", run.id().c_str(),
          reason->c_str());
      run.set_state(granq::v1::QUEUED);
      try {
        RunWithRetry([&] { store.UpdateRun(run); }, policy);
      } catch (const WritesAbandoned&) {
        return RunRelease::kEnded;  // shutting down: RUNNING in the store, resumed at next start
      }
      return RunRelease::kRequeued;
    }
    Log(LogLevel::kError, "run %s failed: %s", run.id().c_str(), e.what());
    host_->Finish(run, granq::v1::FAILED, RunErrorMessage(e), policy);
  }
  return RunRelease::kEnded;
}

}  // namespace granq::server
