#include "service/store_sink.h"

#include <cstdio>
#include <system_error>

#include "granq/formats/extended_xyz.h"
#include "granq/formats/files.h"
#include "service/log.h"
#include "wire/records.h"

namespace granq::server {

namespace fs = std::filesystem;
using granq::v1::Run;

StoreSink::StoreSink(JobStore& store, TelemetryHub& hub, Run& run,
                     const granq::SimulationConfig& config, fs::path data_dir, fs::path run_dir,
                     RunControl& control, RunRates& rates, std::chrono::seconds checkpoint_interval,
                     const RetryPolicy& policy)
    : store_(store),
      hub_(hub),
      run_(run),
      run_id_(run.id()),
      config_(config),
      data_dir_(std::move(data_dir)),
      run_dir_(std::move(run_dir)),
      control_(control),
      rates_(rates),
      checkpoint_interval_(checkpoint_interval),
      stored_(store.TelemetryCount(run.id())),
      snapshots_(static_cast<int>(store.ListArtifacts(run.id(), "snapshot").size())),
      writer_(16, policy) {
  last_flush_ = last_checkpoint_ = std::chrono::steady_clock::now();
  for (const auto& a : store.ListArtifacts(run.id(), "snapshot"))
    snapshot_index_of_step_[a.step] = a.index;
}

void StoreSink::OnTelemetry(const granq::TelemetrySample& sample) {
  auto p = granq::wire::ToProto(sample);
  p.set_progress(granq::RunProgress(config_, sample));
  run_.set_step(sample.step);
  run_.set_time(sample.time);
  run_.set_temperature(sample.temperature);
  run_.set_progress(p.progress());
  UpdateRates(sample);
  // A run resumed from a checkpoint recomputes, bit for bit, samples it stored already.
  if (p.seq() < stored_ + static_cast<int64_t>(batch_.size())) return;
  batch_.push_back(p);
  hub_.Publish(run_.id(), p);
  const auto now = std::chrono::steady_clock::now();
  if (batch_.size() >= 64 || now - last_flush_ > std::chrono::milliseconds(250)) PostFlush();
  if (now - last_checkpoint_ > checkpoint_interval_) control_.checkpoint_now = true;
}

void StoreSink::OnRadialDistribution(const granq::RadialDistributionFrame& frame) {
  auto p = granq::wire::ToProto(frame);
  p.set_run_id(run_.id());
  writer_.Post([this, p = std::move(p)] { store_.PutRdf(run_id_, p); });
}

void StoreSink::OnSnapshot(const granq::Snapshot& snapshot) {
  OnSnapshotFile(snapshot.step, snapshot.time, snapshot.position.rows(),
                 granq::ToExtendedXyz(snapshot));
}

void StoreSink::OnSnapshotFile(int64_t step, double time, int64_t particles, std::string xyz) {
  int index = snapshots_;
  if (auto it = snapshot_index_of_step_.find(step); it != snapshot_index_of_step_.end()) {
    index = it->second;  // recomputed after a resume
  } else {
    snapshot_index_of_step_[step] = index;
    ++snapshots_;
  }
  char name[48];
  std::snprintf(name, sizeof name, "snapshots/%06d.xyz", index);
  writer_.Post(
      [this, name = std::string(name), xyz = std::move(xyz), index, particles, step, time] {
        fs::create_directories(run_dir_ / "snapshots");
        granq::WriteFileAtomically(run_dir_ / name, xyz);
        store_.PutArtifact({run_id_, "snapshot", index, step, time, particles,
                            fs::relative(run_dir_ / name, data_dir_),
                            static_cast<int64_t>(xyz.size()), Sha256Hex(xyz)});
      });
}

void StoreSink::OnCheckpoint(int64_t step, const std::string& bytes) {
  PostFlush();  // the telemetry a checkpoint claims is stored before the checkpoint
  // A new file per step, recorded in the store before the previous one goes: a crash at any
  // point leaves the store naming a complete file whose checksum matches (and at most one
  // unrecorded file, which the next start removes).
  char name[48];
  std::snprintf(name, sizeof name, "checkpoint-%012lld.bin", static_cast<long long>(step));
  writer_.Post([this, name = std::string(name), bytes, step, time = run_.time()] {
    const auto previous = store_.LatestArtifact(run_id_, "checkpoint");
    granq::WriteFileAtomically(run_dir_ / name, bytes);
    store_.PutArtifact({run_id_, "checkpoint", 0, step, time,
                        static_cast<int64_t>(config_.particles),
                        fs::relative(run_dir_ / name, data_dir_),
                        static_cast<int64_t>(bytes.size()), Sha256Hex(bytes)});
    if (previous && fs::path(previous->path).filename() != name) {
      std::error_code ignored;
      fs::remove(data_dir_ / previous->path, ignored);
    }
    // Checkpoints can come every few milliseconds: one INFO line a minute, the rest DEBUG.
    const auto now = std::chrono::steady_clock::now();
    const bool info = now - last_checkpoint_log_ >= std::chrono::minutes(1);
    if (info) last_checkpoint_log_ = now;
    Log(info ? LogLevel::kInfo : LogLevel::kDebug, "run %s checkpointed at step %lld (%s)",
        run_id_.c_str(), static_cast<long long>(step), name.c_str());
  });
  last_checkpoint_ = std::chrono::steady_clock::now();
}

void StoreSink::OnWarning(const std::string& warning) {
  // A resumed run raises again the warnings of the steps it recomputes.
  for (const auto& known : run_.warnings()) {
    if (known == warning) return;
  }
  run_.add_warnings(warning);
  Log(LogLevel::kInfo, "run %s warning: %s", run_id_.c_str(), warning.c_str());
  writer_.Post([this, copy = run_] { store_.UpdateRun(copy); });
}

void StoreSink::Flush() {
  PostFlush();
  writer_.Drain();
}

void StoreSink::UpdateRates(const granq::TelemetrySample& sample) {
  const auto now = std::chrono::steady_clock::now();
  rates_.step = sample.step;
  if (!rate_started_) {
    rate_started_ = true;
  } else if (const double wall = std::chrono::duration<double>(now - rate_wall_).count();
             wall >= 1.0) {
    rates_.steps_per_second = static_cast<double>(sample.step - rate_step_) / wall;
    rates_.collisions_per_second = static_cast<double>(sample.collisions - rate_collisions_) / wall;
  } else {
    return;
  }
  rate_wall_ = now;
  rate_step_ = sample.step;
  rate_collisions_ = sample.collisions;
}

void StoreSink::PostFlush() {
  stored_ += static_cast<int64_t>(batch_.size());
  run_.set_telemetry_samples(stored_);
  writer_.Post(
      [this, batch = std::move(batch_), copy = run_] { store_.RecordProgress(copy, batch); });
  batch_.clear();
  last_flush_ = std::chrono::steady_clock::now();
}

}  // namespace granq::server
