// Plain C++ description of one run: what the engine needs, nothing of protobuf or JSON.
// The spec layer (server/spec) converts a validated granq.v1.RunSpec into this struct.
// Units: Gaussian with k_B = 1 (docs/physics.md, Model); lengths in any unit, usually d = 1.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace granq {

enum class CoulombMethod { kMinimumImage, kEwald, kPppm };

// Stop conditions: the run ends at whichever is reached first. A negative value means "not set".
struct StopCondition {
  double time = -1.0;         // simulated time
  int64_t steps = -1;         // steps; 0 = evaluate the initial state only (one sample, seq 0)
  double temperature = -1.0;  // stop once T <= this
};

// Output periods, in steps. 0 disables the output (telemetry: 0 = only first and last sample).
struct OutputSchedule {
  int64_t telemetry_every = 100;
  int rdf_bins = 100;          // histogram bins over [0, L/2]
  int64_t rdf_every = 0;       // 0 = no g(r)
  int rdf_window = 0;          // g(r) averages the last rdf_window samples; 0 = all samples
  int64_t snapshot_every = 0;  // 0 = only the final snapshot
  int64_t checkpoint_every =
      0;  // 0 = only the final checkpoint (granq-sim) / wall-clock policy (server)
};

struct SimulationConfig {
  std::string name;
  int64_t particles = 0;
  // Exactly one of these is > 0; the box side follows from the other (nu = N pi d^3 / (6 L^3)).
  double packing_fraction = 0.0;
  double box_length = 0.0;
  double diameter = 1.0;
  double mass = 1.0;
  double charge = 0.0;
  double restitution = 1.0;              // normal restitution e_n, (0, 1]
  double tangential_restitution = -1.0;  // beta in [-1, 1]; -1 = smooth spheres, no rotation
  double friction = std::numeric_limits<double>::infinity();  // Coulomb mu >= 0; inf = no cap
  double temperature = 1.0;  // initial T0 (ignored when velocities are given)
  uint64_t seed = 1;
  CoulombMethod coulomb_method = CoulombMethod::kMinimumImage;
  double coulomb_accuracy = 1e-4;  // relative RMS force error (Ewald, PPPM)
  double time_step = 0.0;          // 0 = adaptive (docs/physics.md, Algorithm)
  double max_overlap = 0.01;       // largest overlap allowed, in units of d
  StopCondition stop;
  OutputSchedule output;
  // Inline initial state, flat [x0, y0, z0, x1, ...] in box coordinates. Empty = generated.
  std::vector<double> initial_positions;
  std::vector<double> initial_velocities;          // empty = Maxwell-Boltzmann at temperature
  std::vector<double> initial_angular_velocities;  // empty = Maxwell-Boltzmann at temperature
                                                   // (rough spheres only)
  int threads = 1;  // OpenMP threads for this run; results do not depend on it

  // Rotation is simulated only for rough spheres (beta > -1).
  bool rotation() const { return tangential_restitution > -1.0; }
};

// Side of the periodic cube implied by the config.
double BoxLength(const SimulationConfig& config);

}  // namespace granq
