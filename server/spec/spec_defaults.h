// The one place that holds the defaults and limits of a granq.v1.RunSpec (docs/interfaces.md).
// Used by validation (ranges), ApplyDefaults and ToSimulationConfig (defaults), so that the three
// can never disagree.
#pragma once

#include <cstdint>
#include <limits>

namespace granq::spec {

// Defaults of the optional fields; an unset field means exactly this value.
inline constexpr double kDefaultDiameter = 1.0;
inline constexpr double kDefaultMass = 1.0;
inline constexpr double kDefaultCharge = 0.0;
inline constexpr double kDefaultRestitution = 1.0;             // elastic
inline constexpr double kDefaultTangentialRestitution = -1.0;  // smooth spheres, no rotation
inline constexpr double kDefaultFriction = std::numeric_limits<double>::infinity();  // no cap
inline constexpr double kDefaultTemperature = 1.0;
inline constexpr double kDefaultCoulombAccuracy = 1e-4;
inline constexpr double kDefaultTimeStep = 0.0;  // adaptive
inline constexpr double kDefaultMaxOverlap = 0.01;
inline constexpr int64_t kDefaultTelemetryEvery = 100;
inline constexpr int32_t kDefaultRdfBins = 100;
inline constexpr int64_t kDefaultRdfEvery = 1000;
inline constexpr int32_t kDefaultRdfWindow = 0;      // average over all samples
inline constexpr int64_t kDefaultSnapshotEvery = 0;  // final snapshot only
inline constexpr int64_t kDefaultCheckpointEvery = 10000;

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
inline constexpr int kMaxRunIdLength = 64;


}  // namespace granq::spec
