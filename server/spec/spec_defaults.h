// The limits of a granq.v1.RunSpec (docs/interfaces.md), used by validation; the defaults are
// the engine's (granq/model/defaults.h), used by ApplyDefaults and ToSimulationConfig, so that
// the three can never disagree.
#pragma once

#include <cstdint>
#include <limits>

#include "granq/model/defaults.h"

namespace granq::spec {

// Limits (see validate.h for which bounds are inclusive).
inline constexpr int kMaxNameLength = 128;
inline constexpr int64_t kMaxParticles = 10'000'000;
inline constexpr double kMaxPackingFraction = 0.45;
inline constexpr double kMaxDiameter = 1e6;
inline constexpr double kMaxMass = 1e12;
inline constexpr double kMaxAbsCharge = 1e6;
inline constexpr double kMaxTemperature = 1e12;
inline constexpr double kMinCoulombAccuracy = 1e-10;
inline constexpr double kMaxCoulombAccuracy = 0.1;
inline constexpr double kMaxTimeStep = 1e6;  // exclusive
inline constexpr double kMaxMaxOverlap = 0.5;
inline constexpr double kMaxStopTime = 1e12;
inline constexpr int64_t kMaxStopSteps = 1'000'000'000'000;
inline constexpr int64_t kMaxPeriod = 1'000'000'000'000;  // every output period, in steps
inline constexpr int32_t kMaxRdfBins = 100'000;
inline constexpr int32_t kMaxRdfWindow = 100'000;
inline constexpr int32_t kMaxSamplesPerDecade = 1000;
inline constexpr int kMaxRunIdLength = 64;
// resources (resources.h estimates the unset ones)
inline constexpr int32_t kMaxCores = 1024;
inline constexpr int64_t kMaxMemoryMb = 16'777'216;  // MiB: 16 TiB
inline constexpr int64_t kMinTimeLimitSeconds = 60;
inline constexpr int64_t kMaxTimeLimitSeconds = 365 * 86'400;

}  // namespace granq::spec
