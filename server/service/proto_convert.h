// The only code that touches both engine types and granq.v1 protos: the proto is the versioned contract, the engine types its implementation.
#pragma once

#include "granq/coulomb/coulomb_solver.h"
#include "granq/observe/radial_distribution.h"
#include "granq/observe/telemetry.h"
#include "granq/v1/simulation_service.pb.h"

namespace granq::server {

granq::v1::TelemetrySample ToProto(const granq::TelemetrySample& sample);
granq::TelemetrySample FromProto(const granq::v1::TelemetrySample& sample);
granq::v1::RadialDistribution ToProto(const granq::RadialDistributionFrame& frame);
granq::v1::CoulombParameters ToProto(const granq::CoulombParameters& parameters);

}  // namespace granq::server
