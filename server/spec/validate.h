// Validation of a granq.v1.RunSpec before any engine object exists (docs/interfaces.md, Run
// specification). Thread-safe (no shared state).
#pragma once

#include <optional>
#include <vector>

#include "granq/v1/run_spec.pb.h"
#include "spec/field_error.h"

namespace granq::spec {

// Checks every field of `spec` and returns all violations at once (empty = valid). Each error names
// the JSON field path (e.g. "stop.time", "initial.positions[7]"), the value given (doubles as
// %.17g, so NaN and infinities show) and the allowed range. The limits and defaults are those of
// spec_defaults.h; intervals are written as "(0, 1]" with round brackets for exclusive bounds.
// Inline positions are checked for overlaps (minimum image, O(N) with linked cells). At most
// kMaxErrorsPerArray offending entries are listed per array, followed by a count. Safe on hostile
// input: sizes are checked before they are used, and work and memory stay O(array size).
// A fromRun reference is checked for form only; only the service can resolve it. Given
// resources are checked against their ranges; unset ones are estimated at submit (resources.h).
[[nodiscard]] std::vector<granq::FieldError> ValidateRunSpec(const granq::v1::RunSpec& spec);

// output.rdfMaxDistance = value against a box of side box_length: nullopt when it is in
// (0, L/2] (up to 1e-12 above L/2: L computed elsewhere may differ in the last bits, and the
// engine takes L/2), else the error naming the allowed range, e.g. "(0, 8.06] (half the box
// side)".
[[nodiscard]] std::optional<granq::FieldError> CheckRdfMaxDistance(double value, double box_length);

// The characters of a run's or a study's name: [A-Za-z0-9 ._:-] (no quotes, no control
// characters: names end up in file names, logs and plot titles).
bool IsNameChar(char c);

// How many offending entries (values, or overlapping pairs) are listed per array.
inline constexpr int kMaxErrorsPerArray = 5;

}  // namespace granq::spec
