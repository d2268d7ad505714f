// Fuzz target for the run-spec parser and validation: any byte string goes through
// protobuf's JSON parser and, if it parses, through ValidateRunSpec, ApplyDefaults, the
// conversion to the engine config and FillResources. Nothing may crash, hang or allocate without
// bound.
//   libFuzzer (clang, -DGRANQ_FUZZ=ON): build/fuzz/bin/spec_fuzzer tests/fuzz/corpus
//   replay (any compiler, in CTest):    spec_fuzz_replay FILE...
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "spec/convert.h"
#include "spec/resources.h"
#include "spec/validate.h"
#include "wire/spec_json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  granq::v1::RunSpec spec;
  std::string error;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  if (!granq::wire::ParseRunSpecJson(text, &spec, &error)) return 0;
  const auto errors = granq::spec::ValidateRunSpec(spec);
  for (const auto& e : errors) (void)e.Message();
  if (!errors.empty()) return 0;
  const auto full = granq::spec::ApplyDefaults(spec);
  // The filled-in spec must validate too, and convert.
  if (!granq::spec::ValidateRunSpec(full).empty()) __builtin_trap();
  const auto config = granq::spec::ToSimulationConfig(full);
  (void)config;
  (void)granq::wire::RunSpecToJson(full);
  // The estimated resources are within their ranges, whatever the cap.
  auto filled = full;
  granq::spec::FillResources(&filled, static_cast<int>(size % 3));
  if (!granq::spec::ValidateRunSpec(filled).empty()) __builtin_trap();
  return 0;
}
