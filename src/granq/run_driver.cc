#include "granq/run_driver.h"

#include <algorithm>
#include <cmath>
#include <optional>

namespace granq {
namespace {

bool Due(int64_t step, int64_t every) { return every > 0 && step % every == 0; }

// Is a telemetry sample due at the current step (besides the first and the last)? Linear: every
// telemetry_every steps. Logarithmic: when the last step crossed a grid time 10^(k / s), i.e.
// floor(s log10 t) grew. The previous time is t - dt of the last step, so a resumed run decides
// exactly as the uninterrupted one (both numbers are in the checkpoint).
bool TelemetryDue(const Simulation& sim) {
  const auto& out = sim.config().output;
  if (!out.telemetry_log_spacing) return Due(sim.step(), out.telemetry_every);
  if (sim.step() == 0) return true;
  const double now = sim.time(), before = now - sim.last_time_step();
  const double s = out.samples_per_decade;
  if (!(now > 0.0)) return false;
  if (!(before > 0.0)) return true;  // the first step
  return std::floor(s * std::log10(now)) > std::floor(s * std::log10(before));
}

void EmitWarnings(Simulation& sim, RunSink& sink) {
  for (const auto& warning : sim.TakeWarnings()) sink.OnWarning(warning);
}

// Outputs scheduled at the current step; `last` adds the end-of-run ones.
void EmitScheduled(Simulation& sim, RunSink& sink, bool last) {
  const auto& out = sim.config().output;
  const int64_t step = sim.step();
  if (TelemetryDue(sim) || last || step == 0) sink.OnTelemetry(sim.Sample());
  if (step > 0 && Due(step, out.rdf_every)) {
    sim.SampleRadialDistribution();
    sink.OnRadialDistribution(sim.RadialDistributionAverage());
  } else if (last && sim.rdf_samples() > 0 && out.rdf_every > 0) {
    sink.OnRadialDistribution(sim.RadialDistributionAverage());
  }
  if (step == 0 || Due(step, out.snapshot_every) || last) sink.OnSnapshot(sim.TakeSnapshot());
  if ((step > 0 && Due(step, out.checkpoint_every)) || last) {
    sink.OnCheckpoint(step, sim.SaveCheckpoint());
  }
}

}  // namespace

double RunProgress(const SimulationConfig& config, const TelemetrySample& s) {
  const auto& stop = config.stop;
  double fraction = 0.0;
  if (stop.time > 0.0) fraction = std::max(fraction, s.time / stop.time);
  if (stop.steps > 0) {
    fraction = std::max(fraction, static_cast<double>(s.step) / static_cast<double>(stop.steps));
  }
  if (stop.steps == 0) fraction = 1.0;
  if (stop.temperature > 0.0 && s.temperature > 0.0 && config.temperature > stop.temperature) {
    fraction = std::max(fraction, std::log(config.temperature / s.temperature) /
                                      std::log(config.temperature / stop.temperature));
  }
  return std::clamp(fraction, 0.0, 1.0);
}

RunOutcome DriveRun(Simulation& sim, RunSink& sink, RunControl* control) {
  // Long computations among the outputs (a g(r) sample) watch the control's requests.
  const ScopedStopToken scope(control != nullptr ? control->stop_token() : CurrentStopToken());
  // The step's outputs, or how the run ends when a request interrupted them.
  auto emit = [&](bool last) -> std::optional<RunOutcome> {
    try {
      EmitScheduled(sim, sink, last);
      return std::nullopt;
    } catch (const Interrupted&) {
      if (control == nullptr) throw;
      if (control->cancel.load(std::memory_order_relaxed)) {
        // As a cancel between steps; this step's sample is out if it was due.
        if (!(TelemetryDue(sim) || last || sim.step() == 0)) sink.OnTelemetry(sim.Sample());
        sink.OnCheckpoint(sim.step(), sim.SaveCheckpoint());
        return RunOutcome::kCancelled;
      }
      // A checkpoint now would skip the outputs of this step not yet emitted.
      if (control->suspend.load(std::memory_order_relaxed)) return RunOutcome::kSuspended;
      throw;
    }
  };
  const bool fresh = sim.step() == 0 && sim.next_seq() == 0;
  if (!fresh && sim.StopReached()) return RunOutcome::kCompleted;  // checkpoint of the end
  if (fresh) {
    EmitWarnings(sim, sink);
    if (const auto ended = emit(sim.StopReached())) return *ended;
  }
  while (!sim.StopReached()) {
    if (control != nullptr) {
      if (control->cancel.load(std::memory_order_relaxed)) {
        // A last sample unless this step's scheduled one was just emitted.
        if (!TelemetryDue(sim)) sink.OnTelemetry(sim.Sample());
        sink.OnCheckpoint(sim.step(), sim.SaveCheckpoint());
        return RunOutcome::kCancelled;
      }
      if (control->suspend.load(std::memory_order_relaxed)) {
        sink.OnCheckpoint(sim.step(), sim.SaveCheckpoint());
        return RunOutcome::kSuspended;
      }
      if (control->checkpoint_now.exchange(false, std::memory_order_relaxed)) {
        sink.OnCheckpoint(sim.step(), sim.SaveCheckpoint());
      }
    }
    sim.Step();
    EmitWarnings(sim, sink);
    if (const auto ended = emit(sim.StopReached())) return *ended;
  }
  return RunOutcome::kCompleted;
}

}  // namespace granq
