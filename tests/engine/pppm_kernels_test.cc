// The PPPM particle-mesh kernels (charge spreading, force interpolation) compiled for each
// instruction set this CPU runs (vectors of 8, 4 or 2 doubles): the same bits at every level,
// for every assignment order.
#include "granq/coulomb/pppm_kernels.h"

#include <gtest/gtest.h>

#include <vector>

#include "granq/random.h"
#include "test_systems.h"

namespace granq {
namespace {

TEST(PppmKernels, SameBitsAtEveryInstructionSet) {
  constexpr int kMesh = 12, kRowStride = kMesh + 8, kPlaneStride = kMesh * kRowStride;
  constexpr int kParticles = 300;
  Random rng(21, RandomPurpose::kPlacement);
  std::vector<double> offset(3 * kParticles), charge(kParticles);
  std::vector<double> ex(kMesh * kPlaneStride), ey(ex.size()), ez(ex.size());
  for (double& v : ex) v = rng.Uniform() - 0.5;
  for (double& v : ey) v = rng.Uniform() - 0.5;
  for (double& v : ez) v = rng.Uniform() - 0.5;
  for (double& v : charge) v = rng.Uniform() - 0.3;
  for (double& v : offset) v = rng.Uniform();
  std::vector<IsaLevel> levels;
  for (IsaLevel level : {IsaLevel::kV4, IsaLevel::kV3, IsaLevel::kBaseline}) {
    if (level <= CpuIsaLevel()) levels.push_back(level);
  }
  for (int order = 1; order <= kPppmMaxOrder; ++order) {
    // First points wrapped into [0, M); each stencil row reaches 8 points past its first, into
    // the row's ghost points.
    std::vector<int> first(3 * kParticles);
    for (int& f : first) f = static_cast<int>(rng.Uniform() * kMesh) % kMesh;
    std::vector<std::vector<double>> rho_by_level, force_by_level;
    for (const IsaLevel level : levels) {
      std::vector<double> rho(kMesh * kPlaneStride, 0.0);
      const pppm_detail::SpreadArgs spread{.mesh = kMesh,
                                           .order = order,
                                           .row_stride = kRowStride,
                                           .plane_stride = kPlaneStride,
                                           .first = first.data(),
                                           .offset = offset.data(),
                                           .charge = charge.data(),
                                           .rho = rho.data()};
      pppm_detail::SpreadCharges(spread, 0, kParticles, level);
      std::vector<double> f(3 * kParticles);
      const pppm_detail::InterpolateArgs interpolate{.mesh = kMesh,
                                                     .order = order,
                                                     .row_stride = kRowStride,
                                                     .plane_stride = kPlaneStride,
                                                     .first = first.data(),
                                                     .offset = offset.data(),
                                                     .charge = charge.data(),
                                                     .ex = ex.data(),
                                                     .ey = ey.data(),
                                                     .ez = ez.data(),
                                                     .fx = f.data(),
                                                     .fy = f.data() + kParticles,
                                                     .fz = f.data() + 2 * kParticles};
      pppm_detail::InterpolateFields(interpolate, 0, kParticles, level);
      rho_by_level.push_back(rho);
      force_by_level.push_back(f);
    }
    double total = 0.0;
    for (double v : rho_by_level[0]) total += v;
    EXPECT_NE(total, 0.0) << "order " << order;  // the kernels wrote something
    for (std::size_t l = 1; l < levels.size(); ++l) {
      EXPECT_TRUE(testing::SameBits(rho_by_level[l], rho_by_level[0]))
          << "spread, order " << order << ", level " << l;
      EXPECT_TRUE(testing::SameBits(force_by_level[l], force_by_level[0]))
          << "interpolate, order " << order << ", level " << l;
    }
  }
}

}  // namespace
}  // namespace granq
