// Continuing a run from another run's snapshot (initial.fromRun; docs/service.md): the checks
// against the snapshot, and its state as the new run's initial state.
#pragma once

#include <string>

#include "granq/config.h"
#include "granq/formats/records.h"
#include "granq/v1/run_spec.pb.h"
#include "service/job_manager.h"
#include "service/status.h"

namespace granq::server {

// Checks spec.initial.fromRun against the snapshot it names (-1 = the last): same particle
// count and diameter, the same box (set into the spec if it gave none). Returns the snapshot's
// extended XYZ, which becomes the continued run's initial state.
Status ResolveFromRun(const JobManager& manager, granq::v1::RunSpec* spec, std::string* xyz);

}  // namespace granq::server
