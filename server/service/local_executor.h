// The local executor (docs/service.md, Executors): runs execute in threads of granqd, each with
// resources.cores engine threads, within the node's core budget (`--workers`). The manager
// launches a run only when its cores fit, so at most `core_budget` runs execute at once, each
// on a thread of this executor's pool. Shutdown checkpoints the running runs and suspends them.
#pragma once

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "service/run_executor.h"

namespace granq::server {

class LocalExecutor final : public RunExecutor {
 public:
  explicit LocalExecutor(int core_budget);
  ~LocalExecutor() override;

  const char* name() const override { return "local"; }
  int max_cores() const override { return core_budget_; }
  int core_budget() const override { return core_budget_; }
  std::vector<std::string> Attach(RunHost& host) override;
  void Launch(const std::vector<std::shared_ptr<ActiveRun>>& runs) override;
  void Cancel(ActiveRun& active) override;
  void Shutdown() override;

 private:
  void Loop();
  // Executes one run to its end (or its suspension) in this thread.
  RunRelease Execute(granq::v1::Run run, ActiveRun& active);

  const int core_budget_;
  RunHost* host_ = nullptr;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::shared_ptr<ActiveRun>> launched_;  // waiting for a pool thread
  std::vector<std::shared_ptr<ActiveRun>> running_;
  bool stopping_ = false;
  std::vector<std::thread> pool_;
};

}  // namespace granq::server
