// Minimum-image Coulomb sum, seed eq. (3.8): every pair once, through its nearest periodic
// image (cube truncation, not a sphere), Newton's third law. O(N^2); valid for Gamma < 10
// (Brush, Sahlin & Teller 1966; seed sec. 3.2.2).
//
// The energy adds the background term -(N^2 q^2 / 2L) C with C = 3 ln(2 + sqrt 3) - pi/2, the
// integral of 1/r over the unit cube centred on the charge (docs/physics.md, Coulomb), so that it is
// comparable with the Ewald energy of the One Component Plasma.
//
// The pair sum runs in box units s = r / L (the nearest image is then s - round(s)), and the
// forces and energy are scaled back by q^2 / L^2 and q^2 / L at the end. Two kernels:
//  - kAvx512 (picked when the CPU has AVX-512F): explicit intrinsics; a register block of 4 rows
//    against 8 columns per iteration, so that each column load and each Newton's-third-law
//    update of the column forces serves 4 pairs; columns in tiles of kTile particles that stay in
//    L1 while a chunk's rows sweep them; 1/r from vrsqrt14pd refined by two Newton-Raphson steps
//    (relative error ~1e-16, i.e. within a few ulp of 1/sqrt);
//  - kPortable: the same sums in plain C++ (8 fixed partial-sum lanes, IEEE sqrt and division),
//    compiled for AVX2 and baseline x86-64 (target_clones); for machines without AVX-512.
// The two differ in the last bits (FMA and the refined reciprocal square root), not more.
//
// Determinism: the pair triangle is cut into a fixed number of row chunks (multiples of the row
// block), independent of the thread count; each chunk accumulates into its own force buffer and
// the buffers are summed in chunk order, so the result is bit-identical for any number of threads
// (for a given kernel). Not thread-safe: one instance per Simulation.
#pragma once

#include <vector>

#include "granq/coulomb/coulomb_solver.h"

namespace granq {

class MinimumImageCoulomb final : public CoulombSolver {
 public:
  // kBackgroundConstant = 3 ln(2 + sqrt 3) - pi / 2.
  static constexpr double kBackgroundConstant = 2.380077363979553;

  enum class Kernel { kAuto, kAvx512, kPortable };

  // kAuto picks kAvx512 where the CPU supports it; asking for kAvx512 on a CPU without it throws.
  MinimumImageCoulomb(const PeriodicBox& box, double charge, Eigen::Index particles, int threads,
                      Kernel kernel = Kernel::kAuto);

  double ComputeForces(const Eigen::ArrayX3d& position, Eigen::ArrayX3d& force) override;
  CoulombParameters Parameters() const override { return {.method = "minimum_image"}; }

  // Energy of the background term alone (a constant of the run).
  double BackgroundEnergy() const;

  Kernel kernel() const { return kernel_; }
  static bool CpuHasAvx512();

 private:
  PeriodicBox box_;
  double charge_squared_;
  Eigen::Index particles_;
  int threads_;
  Kernel kernel_;
  std::vector<Eigen::Index> chunk_begin_;  // row ranges, chunk c = [begin[c], begin[c + 1])
  Eigen::ArrayX3d scaled_;                 // positions in box units, [0, 1)
  Eigen::ArrayXXd chunk_force_;            // N x (3 * chunks)
  std::vector<double> chunk_energy_;
};

}  // namespace granq
