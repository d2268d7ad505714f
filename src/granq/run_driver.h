// Drives a Simulation to its stop condition and schedules its outputs by step number
// (HOOMD's periodic triggers): telemetry every output.telemetry_every steps and at the end,
// g(r) samples every output.rdf_every steps (not at step 0, the unrelaxed start), snapshots
// at step 0, every output.snapshot_every steps and at the end, checkpoints every
// output.checkpoint_every steps and at the end. Outputs of a step are emitted in the order
// telemetry, g(r), snapshot, checkpoint; a checkpoint holds everything emitted before it, so a
// run resumed from it emits exactly what the uninterrupted run emits after it.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "granq/interrupt.h"
#include "granq/simulation.h"

namespace granq {

// Receives a run's outputs, on the thread that drives the run. Implementations must not block
// for long: the simulation waits for them.
class RunSink {
 public:
  virtual ~RunSink() = default;
  virtual void OnTelemetry(const TelemetrySample&) {}
  virtual void OnRadialDistribution(const RadialDistributionFrame&) {}
  virtual void OnSnapshot(const Snapshot&) {}
  virtual void OnCheckpoint(int64_t /*step*/, const std::string& /*bytes*/) {}
  virtual void OnWarning(const std::string&) {}
};

// Requests from other threads, looked at between steps, and by long computations within a
// step's outputs (a g(r) sample) through stop_token().
struct RunControl {
  // Cancel: stop now, emit a last telemetry sample and a checkpoint.
  std::atomic<bool> cancel{false};
  // Suspend: stop now with only a checkpoint (to resume later, bit-identically).
  std::atomic<bool> suspend{false};
  // Write a checkpoint at the next step boundary (e.g. by wall-clock policy), then go on.
  std::atomic<bool> checkpoint_now{false};

  // Set by cancel or suspend: for a ScopedStopToken around a long computation, such as the
  // construction of a large Simulation.
  StopToken stop_token() const { return StopToken(&cancel, &suspend); }
};

enum class RunOutcome { kCompleted, kCancelled, kSuspended };

// How far a run is towards its first stop condition, 0..1 (time, steps, or the logarithmic
// distance from T0 to stop.temperature), judged from its latest sample.
double RunProgress(const SimulationConfig& config, const TelemetrySample& latest);

// Runs until a stop condition or a control request. A fresh simulation (step 0, nothing
// emitted) first emits its initial state; a resumed one continues after its checkpoint.
// A request that interrupts a step's outputs (a long g(r) sample; interrupt.h) ends the run at
// once: a cancel as between steps; a suspend without a checkpoint, since the step's remaining
// outputs were not emitted: the last checkpoint stays the point to resume from, and the outputs
// after it are emitted again, bit for bit.
RunOutcome DriveRun(Simulation& simulation, RunSink& sink, RunControl* control = nullptr);

}  // namespace granq
