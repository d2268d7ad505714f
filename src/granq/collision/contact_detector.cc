#include "granq/collision/contact_detector.h"

#include <algorithm>
#include <cmath>

namespace granq {

ContactDetector::ContactDetector(const PeriodicBox& box, double diameter, int64_t particles,
                                 double skin)
    : box_(box),
      diameter_(diameter),
      half_skin2_(0.25 * skin * skin * diameter * diameter),
      grid_(box, diameter * (1.0 + skin), particles) {}

bool ContactDetector::MovedBeyondSkin(const Eigen::ArrayX3d& position) const {
  if (reference_.rows() != position.rows()) return true;
  const Eigen::Index n = position.rows();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double dx = box_.MinimumImage(position(i, 0) - reference_(i, 0));
    const double dy = box_.MinimumImage(position(i, 1) - reference_(i, 1));
    const double dz = box_.MinimumImage(position(i, 2) - reference_(i, 2));
    if (dx * dx + dy * dy + dz * dz > half_skin2_) return true;
  }
  return false;
}

void ContactDetector::Rebuild(const Eigen::ArrayX3d& position) {
  candidates_.clear();
  grid_.Build(position);
  grid_.ForEachPairWithin([&](int i, int j, double, double, double, double) {
    candidates_.emplace_back(std::min(i, j), std::max(i, j));
  });
  std::sort(candidates_.begin(), candidates_.end());
  reference_ = position;
  ++rebuilds_;
}

double ContactDetector::Find(const Eigen::ArrayX3d& position, std::vector<Contact>* contacts) {
  contacts->clear();
  if (MovedBeyondSkin(position)) Rebuild(position);
  const double d2 = diameter_ * diameter_;
  double min_distance = diameter_;
  // Candidates are sorted by (i, j), so the contacts are too.
  for (const auto& [i, j] : candidates_) {
    const double dx = box_.MinimumImage(position(i, 0) - position(j, 0));
    const double dy = box_.MinimumImage(position(i, 1) - position(j, 1));
    const double dz = box_.MinimumImage(position(i, 2) - position(j, 2));
    const double r2 = dx * dx + dy * dy + dz * dz;
    if (r2 >= d2) continue;
    const double r = std::sqrt(r2);
    const double inv = r > 0.0 ? 1.0 / r : 0.0;
    // n points from j to i.
    contacts->push_back({i, j, dx * inv, dy * inv, dz * inv, r});
    min_distance = std::min(min_distance, r);
  }
  return (diameter_ - min_distance) / diameter_;
}

}  // namespace granq
