// Overlap detection after each position update (seed sec. 3.1.2, "Hybridalgorithmus"):
// every pair with |r_ij| < d, sorted by (i, j) so that the collision operator sees them in an
// order that does not depend on threads or cell layout.
//
// A Verlet list with a skin: the pairs closer than d (1 + skin) are collected on linked cells in
// O(N) and kept until some particle has moved more than skin d / 2 from where it was then (two
// particles approach by at most twice that), so every pair closer than d is on the list. Each step
// then only checks the listed pairs, about N pairs for a granular gas. The adaptive time step
// bounds the displacement per step by about maxOverlap d / 2, so with the default skin the list
// lives some 30 steps or more.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "granq/cell_grid.h"
#include "granq/periodic_box.h"

namespace granq {

// An overlapping pair i < j with the unit normal n = r_ij / |r_ij| (pointing from j to i,
// minimum image) and the centre distance.
struct Contact {
  int i;
  int j;
  double nx, ny, nz;
  double distance;
};

class ContactDetector {
 public:
  static constexpr double kDefaultSkin = 0.3;  // in units of d

  ContactDetector(const PeriodicBox& box, double diameter, int64_t particles,
                  double skin = kDefaultSkin);

  // Fills contacts (reusing its capacity) and returns the largest overlap (d - r) / d, 0 if none.
  double Find(const Eigen::ArrayX3d& position, std::vector<Contact>* contacts);

  // Number of times the pair list was rebuilt (for tests and benchmarks).
  int64_t rebuilds() const { return rebuilds_; }

 private:
  void Rebuild(const Eigen::ArrayX3d& position);
  bool MovedBeyondSkin(const Eigen::ArrayX3d& position) const;

  PeriodicBox box_;
  double diameter_;
  double half_skin2_;                            // (skin d / 2)^2
  CellGrid grid_;                                // range d (1 + skin)
  Eigen::ArrayX3d reference_;                    // positions at the last rebuild
  std::vector<std::pair<int, int>> candidates_;  // pairs i < j, sorted
  int64_t rebuilds_ = 0;
};

}  // namespace granq
