// What a run needs (docs/interfaces.md, "Resources"): its engine threads, the engine's peak
// resident memory and its wall-clock time, estimated from a spec with its defaults applied.
// granqd fills the unset fields of a submitted run's `resources` with FillResources, capped by
// the node; ApplyDefaults leaves them alone. Pure and thread-safe. For EWALD and PPPM with a
// charge, the engine's own tuners (TuneEwald, TunePppm) give n_max and the mesh as the run will
// choose them, on a CPU with AVX-512 and on one without (their cost models differ; the larger
// tables count); no Simulation is built. That takes milliseconds at accuracy 1e-4 (plus ~0.1 s
// once per process for the PPPM tuner's table), but seconds for the finest meshes (3.4 s per
// kind for PPPM at N = 10^6, packing fraction 0.45, accuracy 1e-8 on the development machine),
// four times over for a fromRun spec without a box.
#pragma once

#include <cstdint>

#include "granq/v1/run_spec.pb.h"

namespace granq::spec {

// All three fields set, for resources.cores if the spec gives it, else for EstimateCores:
// cores, memoryMb = max(256, ceil(1.5 x EstimatePeakBytes / 2^20)), and timeLimit =
// max(10 min, 3 x EstimateSeconds), at most 7 days, in whole minutes, or 24 h when the number
// of steps is not known. Precondition: ValidateRunSpec(full_spec) is empty; full_spec comes
// from ApplyDefaults (unset defaulted fields are read with their defaults all the same).
[[nodiscard]] granq::v1::Resources EstimateResources(const granq::v1::RunSpec& full_spec);

// Sets every unset field of full_spec->resources from EstimateResources, with cores =
// min(estimate, max_cores) (max_cores <= 0: no cap) and the memory and time limit estimated for
// the cores the run gets. Fields already set are kept as they are, even above max_cores.
void FillResources(granq::v1::RunSpec* full_spec, int max_cores);

// The pieces of the estimate, exposed for tests.

// Engine threads: 1 below 20000 particles, 2 below 200000, 4 below 2000000, else 8.
[[nodiscard]] int EstimateCores(int64_t particles);

// The engine's peak resident memory in bytes on `cores` threads, without the margin.
[[nodiscard]] double EstimatePeakBytes(const granq::v1::RunSpec& full_spec, int cores);

// The number of steps the run takes at most: stop.steps, or stop.time / timeStep (rounded up)
// with a fixed time step, whichever is smaller; -1 when neither is known (adaptive time step,
// stop on time or temperature only).
[[nodiscard]] int64_t EstimateSteps(const granq::v1::RunSpec& full_spec);

// The run's wall-clock time in seconds on `cores` threads, without the margin; -1 when
// EstimateSteps is -1.
[[nodiscard]] double EstimateSeconds(const granq::v1::RunSpec& full_spec, int cores);

inline constexpr int64_t kMinEstimatedMemoryMb = 256;
inline constexpr double kMemoryMargin = 1.5;
inline constexpr double kTimeMargin = 3.0;
inline constexpr int64_t kMinEstimatedTimeLimitSeconds = 10 * 60;
inline constexpr int64_t kMaxEstimatedTimeLimitSeconds = 7 * 86'400;
inline constexpr int64_t kUnknownStepsTimeLimitSeconds = 24 * 3600;

}  // namespace granq::spec
