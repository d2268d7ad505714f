// The RunSink of a run executed by the JobManager (docs/service.md): what the engine emits goes
// to the store, the data dir and the live hub.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "granq/config.h"
#include "granq/run_driver.h"
#include "granq/v1/simulation_service.pb.h"
#include "service/store_writer.h"
#include "service/telemetry_hub.h"
#include "store/job_store.h"

namespace granq::server {

// A running run's progress rates, written by its simulation thread, read by scrapes.
struct RunRates {
  std::atomic<double> steps_per_second{0.0};
  std::atomic<double> collisions_per_second{0.0};
  std::atomic<int64_t> step{0};
};

// Outputs of one run: telemetry batched into the store and published live, g(r), snapshots
// and checkpoints as files under the run's directory indexed in the store. The simulation
// thread only converts and publishes; every store commit and file write runs in order on the
// run's StoreWriter, which waits out storage failures (the run pauses) per `policy`.
class StoreSink final : public granq::RunSink {
 public:
  StoreSink(JobStore& store, TelemetryHub& hub, granq::v1::Run& run,
            const granq::SimulationConfig& config, std::filesystem::path data_dir,
            std::filesystem::path run_dir, RunControl& control, RunRates& rates,
            std::chrono::seconds checkpoint_interval, const RetryPolicy& policy);

  void OnTelemetry(const granq::TelemetrySample& sample) override;

  void OnRadialDistribution(const granq::RadialDistributionFrame& frame) override;

  void OnSnapshot(const granq::Snapshot& snapshot) override;
  // A snapshot already in extended XYZ (written by a batch job): stored as it is.
  void OnSnapshotFile(int64_t step, double time, int64_t particles, std::string xyz);

  void OnCheckpoint(int64_t step, const std::string& bytes) override;

  void OnWarning(const std::string& warning) override;

  // Everything so far committed: the run's row and telemetry, g(r), files. Rethrows a failed
  // write. Called before the run's final state is recorded.
  void Flush();

 private:
  // Steps and collisions per wall-clock second over windows of at least a second.
  void UpdateRates(const granq::TelemetrySample& sample);

  // Queues the pending telemetry batch and the run's progress fields as one transaction.
  void PostFlush();

  JobStore& store_;
  TelemetryHub& hub_;
  granq::v1::Run& run_;  // updated by the simulation thread only; tasks get copies (no spec: small)
  const std::string run_id_;
  const granq::SimulationConfig& config_;
  std::filesystem::path data_dir_, run_dir_;
  RunControl& control_;
  RunRates& rates_;
  std::chrono::seconds checkpoint_interval_;
  bool rate_started_ = false;
  std::chrono::steady_clock::time_point rate_wall_;
  int64_t rate_step_ = 0, rate_collisions_ = 0;
  int64_t stored_;  // samples committed or queued for the writer
  int snapshots_;   // snapshot indices given out
  std::map<int64_t, int> snapshot_index_of_step_;
  std::vector<granq::v1::TelemetrySample> batch_;
  std::chrono::steady_clock::time_point last_flush_, last_checkpoint_;
  std::chrono::steady_clock::time_point last_checkpoint_log_{};  // writer thread only
  // Last member: destroyed (drained and joined) first, while the members its tasks use live.
  StoreWriter writer_;
};

}  // namespace granq::server
