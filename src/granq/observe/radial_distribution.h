// Radial distribution function by the histogram of seed eqs. (3.14)-(3.15):
//   g(r + dr/2) = h(r, dr) / h_id(r, dr),  h_id = (N - 1)/2 (4 pi / 3) n [(r + dr)^3 - r^3],
// pairs by minimum image, bins of width dr = r_max / bins over [0, r_max] (r_max <= L/2), h
// averaged over the samples of a window (the last `window` samples, or all of them for
// window = 0). The pairs within r_max come from linked cells of side >= r_max / 2, O(N) per
// sample at fixed r_max n^(1/3); with fewer than 3 cells of side r_max across the box, from all
// N(N-1)/2 pairs. Not thread-safe; one per Simulation.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "granq/formats/records.h"
#include "granq/interrupt.h"
#include "granq/periodic_box.h"

namespace granq {

class RadialDistribution {
 public:
  // max_distance <= 0 means L/2. The buffers of a sample are allocated here for up to `threads`
  // threads; threads = 0 defers them to the first sample (a run that never samples g(r)).
  RadialDistribution(Eigen::Index particles, const PeriodicBox& box, int bins, int window,
                     double max_distance = 0.0, int threads = 1);

  // Adds one sample of the pair distances below r_max. Integer counts: any thread count gives
  // the same histogram, the cell search the same as all pairs. Polls `stop` per row of cells
  // (or per particle of the all-pairs loop) and throws Interrupted with the accumulator as
  // before the call.
  void Accumulate(const Eigen::ArrayX3d& position, int threads,
                  const StopToken& stop = CurrentStopToken());
  RadialDistributionFrame Average(int64_t step, double time) const;

  int samples_in_average() const;
  int bins() const { return bins_; }
  double max_distance() const { return max_distance_; }
  bool uses_cells() const { return cells_per_side_ > 0; }
  // Whether a sample searches linked cells (else all pairs); the same rule as the constructor's.
  static bool UsesCells(double box_length, double max_distance, int64_t particles);

  // Checkpoint access: the raw accumulator state.
  struct Accumulator {
    int64_t samples_taken = 0;
    std::vector<int64_t> total;  // bins
    std::vector<int64_t> ring;   // window x bins
  };
  const Accumulator& accumulator() const { return acc_; }
  void Restore(Accumulator acc);

 private:
  struct Cells {
    int per_side = 0;  // 0 = all pairs
    int reach = 0;     // neighbour cells searched on each side
  };
  static Cells ChooseCells(double box_length, double max_distance, int64_t particles);
  void Reserve(int threads);
  void ReserveRows(Eigen::Index rows);
  void SortIntoCells(const Eigen::ArrayX3d& position);
  bool CountAllPairs(const Eigen::ArrayX3d& position, int threads, const StopToken& stop);
  bool CountCellPairs(int threads, const StopToken& stop);

  Eigen::Index particles_;
  PeriodicBox box_;
  int bins_;
  int window_;
  double max_distance_;
  double bin_width_;
  int cells_per_side_ = 0;  // m, 0 = all pairs
  int reach_ = 0;           // K: cells cx - K .. cx + K are searched
  Accumulator acc_;
  std::vector<int64_t> scratch_;      // threads x bins, one sample's counts
  std::vector<int> cell_start_;       // m^3 + 1 offsets into the sorted coordinates
  std::vector<int> cell_of_;          // per particle
  std::vector<double> sx_, sy_, sz_;  // coordinates (grouped by cell), padded for whole vectors
};

}  // namespace granq
