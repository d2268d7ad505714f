#include "service/from_run.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "granq/model/defaults.h"
#include "spec/convert.h"
#include "spec/validate.h"

namespace granq::server {

Status ResolveFromRun(const JobManager& manager, granq::v1::RunSpec* spec, std::string* xyz_out) {
  const auto& from = spec->initial().from_run();
  if (from.snapshot() > std::numeric_limits<int>::max()) {
    return {StatusCode::kInvalidArgument,
            "initial.fromRun.snapshot = " + std::to_string(from.snapshot()) +
                ": must be -1 (the last) or a snapshot index of that run"};
  }
  auto stored = manager.ReadSnapshot(from.run_id(), static_cast<int>(from.snapshot()));
  if (!stored.ok()) {
    Status s = stored.status;
    if (s.code == StatusCode::kNotFound || s.code == StatusCode::kFailedPrecondition) {
      s.code = StatusCode::kInvalidArgument;
      s.message = "initial.fromRun: " + s.message;
    }
    return s;
  }
  const granq::Snapshot& snapshot = stored.value.snapshot;
  if (snapshot.position.rows() != spec->particles()) {
    return {StatusCode::kInvalidArgument,
            "particles = " + std::to_string(spec->particles()) + ": must equal the " +
                std::to_string(snapshot.position.rows()) + " particles of initial.fromRun"};
  }
  // The box of the continued run is the snapshot's; a box given in the spec must agree.
  if (spec->has_box_length() || spec->has_packing_fraction()) {
    const double given = granq::BoxLength(granq::spec::ToSimulationConfig(*spec));
    if (std::abs(given - snapshot.box_length) > 1e-9 * snapshot.box_length) {
      char text[160];
      std::snprintf(text, sizeof text,
                    "boxLength/packingFraction: the box side %.17g must equal %.17g, the box of "
                    "initial.fromRun (or leave both unset)",
                    given, snapshot.box_length);
      return {StatusCode::kInvalidArgument, text};
    }
  }
  const double diameter = spec->has_diameter() ? spec->diameter() : granq::kDefaultDiameter;
  if (diameter != snapshot.diameter) {
    return {StatusCode::kInvalidArgument,
            "diameter = " + std::to_string(diameter) + ": must equal the diameter " +
                std::to_string(snapshot.diameter) + " of initial.fromRun"};
  }
  // output.rdfMaxDistance as ApplyDefaults resolved it for the given box (or unset: no box)
  // follows the snapshot's box, which may differ in the last digits; one of the user's stays,
  // at most half that box.
  const auto default_r_max = granq::spec::RdfMaxDistanceByDefault(*spec);
  auto* output = spec->mutable_output();
  const bool default_rule = !output->has_rdf_max_distance() ||
                            (default_r_max && output->rdf_max_distance() == *default_r_max);
  const double half_box = 0.5 * snapshot.box_length;
  if (!default_rule) {
    if (auto error =
            granq::spec::CheckRdfMaxDistance(output->rdf_max_distance(), snapshot.box_length)) {
      return {StatusCode::kInvalidArgument, error->Message() + " of initial.fromRun"};
    }
  }
  spec->clear_packing_fraction();
  spec->set_box_length(snapshot.box_length);
  if (default_rule) {
    output->clear_rdf_max_distance();
    if (const auto r_max = granq::spec::RdfMaxDistanceByDefault(*spec)) {
      output->set_rdf_max_distance(*r_max);
    }
  } else {
    output->set_rdf_max_distance(std::min(output->rdf_max_distance(), half_box));
  }
  *xyz_out = std::move(stored.value.xyz);
  return Status::Ok();
}

}  // namespace granq::server
