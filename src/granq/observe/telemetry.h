// One telemetry sample, with the field names of docs/physics.md, Observables (proto and CSV columns).
#pragma once

#include <cstdint>
#include <string>

namespace granq {

struct TelemetrySample {
  int64_t seq = 0;  // 0, 1, 2, ... contiguous per run
  int64_t step = 0;
  double time = 0.0;
  double dt = 0.0;                      // the last step's time step (at seq 0: the first step's)
  double temperature = 0.0;             // T = (1 / 3N) sum m v^2
  double rotational_temperature = 0.0;  // (1 / 3N) sum I w^2, I = m d^2 / 10; 0 for smooth spheres
  double kinetic_energy = 0.0;          // translational + rotational, whole box
  double potential_energy = 0.0;        // Coulomb, background included, whole box
  double total_energy = 0.0;
  int64_t collisions = 0;       // since the start
  double collision_rate = 0.0;  // omega = 2 C / (N dt_window) over the last window
  double enskog_ratio = 0.0;    // omega / omega_Enskog, the latter averaged over the window
  double coupling = 0.0;        // Gamma = q^2 / (a T), a = (3 / (4 pi n))^(1/3)
  double max_overlap = 0.0;     // largest overlap / d since the last sample
};

// CSV header and row; doubles with 17 significant digits, so rows compare bit for bit.
std::string TelemetryCsvHeader();
std::string TelemetryCsvRow(const TelemetrySample& sample);

}  // namespace granq
