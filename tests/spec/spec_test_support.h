// What the spec tests share: the smallest valid spec.
#pragma once

#include "granq/v1/run_spec.pb.h"

namespace granq::spec::test_support {

// The smallest valid spec: N, packing fraction, one stop condition.
inline granq::v1::RunSpec MinimalSpec() {
  granq::v1::RunSpec spec;
  spec.set_particles(100);
  spec.set_packing_fraction(0.1);
  spec.mutable_stop()->set_time(10.0);
  return spec;
}

}  // namespace granq::spec::test_support
