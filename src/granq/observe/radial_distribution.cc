#include "granq/observe/radial_distribution.h"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numbers>

#include "granq/coulomb/isa.h"
#include "granq/error.h"

namespace granq {
namespace {

// Cells of side >= r_max / 2: the 5^3 cells around a particle's cover 3.7 times the volume of
// its sphere of radius r_max, against 6.4 times for 3^3 cells of side r_max.
constexpr double kSubdivisions = 2.0;
// Pairs in cells K apart are at least K sides apart; the margin covers the rounding of a
// coordinate into its cell, so that no pair below r_max is missed.
constexpr double kReachMargin = 1e-10;
constexpr double kMaxCellsPerSide = 1024.0;
// Index ranges one cell searches: the half shell, at most 2 runs (split where a row wraps) for
// each of the ((2K+1)^2 - 1) / 2 + 1 rows of cells (K <= 2); and the pairs within the cell.
constexpr int kMaxRuns = 2 * 13 + 1;
// Pairs beyond r_max are counted in spare bins after the last, in turn, so that the binning
// loop has no branch and no chain of increments of one counter.
constexpr int kSpareBins = 8;
// Distances computed at a time before their increments.
constexpr int kBlock = 256;
// Distances go by whole vectors of this many lanes: a range is read up to kLanes - 1 entries
// past its end (the coordinate arrays carry that padding), and those bins are not counted.
constexpr int kLanes = 8;

struct PairBinning {
  const double* x;
  const double* y;
  const double* z;
  PeriodicBox box;
  double r_max2;
  double inv_width;
  int bins;
};

// The binning of positions x, y, z (padded) into bins of bin_width up to r_max.
PairBinning Binning(const double* x, const double* y, const double* z, const PeriodicBox& box,
                    double r_max, double bin_width, int bins) {
  return {.x = x,
          .y = y,
          .z = z,
          .box = box,
          .r_max2 = r_max * r_max,
          .inv_width = 1.0 / bin_width,
          .bins = bins};
}

struct Range {
  int begin, end;
};

// Whether the loop of a sample should skip its remaining iterations: once one thread has seen
// the stop request, the others stop without asking the token again.
inline bool Stopping(const StopToken& stop, std::atomic<bool>& stopped) {
  if (stopped.load(std::memory_order_relaxed)) return true;
  if (!stop.requested()) return false;
  stopped.store(true, std::memory_order_relaxed);
  return true;
}

// Bins the pairs of (xa, ya, za) with the coordinates of `ranges`: minimum image, vectorised
// over a block, then the increments. The same IEEE operations at every instruction set (no FMA
// in the engine): the same bins as the scalar loop of the definition.
[[gnu::always_inline]] inline void BinPairsBody(const PairBinning& k, double xa, double ya,
                                                double za, const Range* ranges, int count,
                                                int64_t* hist) {
  const double* x = k.x;
  const double* y = k.y;
  const double* z = k.z;
  const double length = k.box.length, half = 0.5 * k.box.length;
  // PeriodicBox::MinimumImage as selects: the same values, bit for bit, in fewer vector ops.
  auto nearest = [length, half](double d) {
    d = d > half ? d - length : d;
    return d < -half ? d + length : d;
  };
  const double r_max2 = k.r_max2, inv_width = k.inv_width;
  const int last = k.bins - 1, spare = k.bins;
  int bin[kBlock];
  for (int r = 0; r < count; ++r) {
    for (int begin = ranges[r].begin; begin < ranges[r].end; begin += kBlock) {
      const int len = std::min(kBlock, ranges[r].end - begin);
      const int padded = (len + kLanes - 1) / kLanes * kLanes;
      for (int v = 0; v < padded; v += kLanes) {
#pragma omp simd
        for (int l = 0; l < kLanes; ++l) {
          const int t = v + l;
          const double dx = nearest(xa - x[begin + t]);
          const double dy = nearest(ya - y[begin + t]);
          const double dz = nearest(za - z[begin + t]);
          const double r2 = dx * dx + dy * dy + dz * dz;
          // Clamped so that the conversion stays in range; such pairs go to a spare bin.
          const int b =
              std::min(static_cast<int>(std::sqrt(std::min(r2, r_max2)) * inv_width), last);
          bin[t] = r2 < r_max2 ? b : spare + (t & (kSpareBins - 1));
        }
      }
      for (int t = 0; t < len; ++t) ++hist[bin[t]];
    }
  }
}

GRANQ_ISA_VARIANTS(void, BinPairs, BinPairsBody,
                   (const PairBinning& k, double xa, double ya, double za, const Range* ranges,
                    int count, int64_t* hist),
                   (k, xa, ya, za, ranges, count, hist))

}  // namespace

RadialDistribution::Cells RadialDistribution::ChooseCells(double box_length, double max_distance,
                                                          int64_t particles) {
  if (!(max_distance > 0.0) || !(box_length > 0.0) || !std::isfinite(box_length) ||
      std::floor(box_length / max_distance) < 3.0) {
    return {};
  }
  const double reach = max_distance * (1.0 + kReachMargin);
  // More cells than particles only add empty cells to visit.
  const double m =
      std::min({std::floor(kSubdivisions * box_length / reach),
                std::ceil(std::cbrt(static_cast<double>(particles))), kMaxCellsPerSide});
  if (m < 3.0) return {};
  // At most kSubdivisions cells out, since m <= kSubdivisions L / reach; the ceiling of a ratio
  // that is 2 exactly can round to 3, which the neighbour ranges (kMaxRuns) are not sized for.
  const int k = std::min(static_cast<int>(kSubdivisions),
                         static_cast<int>(std::ceil(reach / (box_length / m))));
  // Neighbour ranges cx - K .. cx + K must not wrap onto each other (a pair counted twice).
  if (2 * k + 1 > static_cast<int>(m)) return {};
  return {static_cast<int>(m), k};
}

bool RadialDistribution::UsesCells(double box_length, double max_distance, int64_t particles) {
  return ChooseCells(box_length, max_distance, particles).per_side > 0;
}

RadialDistribution::RadialDistribution(Eigen::Index particles, const PeriodicBox& box, int bins,
                                       int window, double max_distance, int threads)
    : particles_(particles),
      box_(box),
      bins_(std::max(1, bins)),
      window_(std::max(0, window)),
      max_distance_(max_distance > 0.0 ? std::min(max_distance, 0.5 * box.length)
                                       : 0.5 * box.length),
      bin_width_(max_distance_ / bins_) {
  const Cells cells = ChooseCells(box.length, max_distance_, particles);
  cells_per_side_ = cells.per_side;
  reach_ = cells.reach;
  acc_.total.assign(bins_, 0);
  acc_.ring.assign(static_cast<size_t>(window_) * bins_, 0);
  if (threads > 0) Reserve(threads);
}

void RadialDistribution::Reserve(int threads) {
  const size_t hist = static_cast<size_t>(threads) * (bins_ + kSpareBins);
  if (scratch_.size() < hist) scratch_.resize(hist);
  if (cells_per_side_ > 0 && cell_start_.empty()) {
    const size_t m = static_cast<size_t>(cells_per_side_);
    cell_start_.resize(m * m * m + 1);
  }
  ReserveRows(particles_);
}

void RadialDistribution::ReserveRows(Eigen::Index rows) {
  if (rows <= 0) return;
  const size_t n = static_cast<size_t>(rows);
  if (sx_.size() < n + kLanes) {
    for (auto* v : {&sx_, &sy_, &sz_}) v->resize(n + kLanes, 0.0);
  }
  if (cells_per_side_ > 0 && cell_of_.size() < n) cell_of_.resize(n);
}

void RadialDistribution::Accumulate(const Eigen::ArrayX3d& position, int threads,
                                    const StopToken& stop) {
  const int num_threads = std::max(1, threads);
  Reserve(num_threads);
  ReserveRows(position.rows());  // no-op unless more rows than the constructor was told
  stop.ThrowIfRequested();
  const size_t stride = bins_ + kSpareBins;
  std::fill_n(scratch_.begin(), num_threads * stride, 0);
  bool complete;
  if (cells_per_side_ > 0) {
    SortIntoCells(position);
    complete = CountCellPairs(num_threads, stop);
  } else {
    complete = CountAllPairs(position, num_threads, stop);
  }
  // The sample counts only when whole: an interrupted one leaves the accumulator alone.
  if (!complete) throw Interrupted();
  int64_t* slot = window_ > 0 ? acc_.ring.data() + (acc_.samples_taken % window_) * bins_ : nullptr;
  for (int b = 0; b < bins_; ++b) {
    int64_t count = 0;
    for (int t = 0; t < num_threads; ++t) count += scratch_[t * stride + b];
    if (slot != nullptr) {
      acc_.total[b] += count - slot[b];  // the oldest sample leaves the window
      slot[b] = count;
    } else {
      acc_.total[b] += count;
    }
  }
  ++acc_.samples_taken;
}

bool RadialDistribution::CountAllPairs(const Eigen::ArrayX3d& position, int num_threads,
                                       const StopToken& stop) {
  const int n = static_cast<int>(position.rows());
  // A copy with the padding that the binning reads past a range's end.
  std::copy_n(position.col(0).data(), n, sx_.begin());
  std::copy_n(position.col(1).data(), n, sy_.begin());
  std::copy_n(position.col(2).data(), n, sz_.begin());
  const PairBinning k =
      Binning(sx_.data(), sy_.data(), sz_.data(), box_, max_distance_, bin_width_, bins_);
  const IsaLevel isa = CpuIsaLevel();
  std::atomic<bool> stopped{false};
#pragma omp parallel num_threads(num_threads)
  {
    int64_t* hist =
        scratch_.data() + static_cast<size_t>(omp_get_thread_num()) * (bins_ + kSpareBins);
#pragma omp for schedule(dynamic, 16)
    for (int i = 0; i < n; ++i) {
      if (Stopping(stop, stopped)) continue;
      const Range pairs{i + 1, n};
      BinPairs(k, k.x[i], k.y[i], k.z[i], &pairs, 1, hist, isa);
    }
  }
  return !stopped.load();
}

void RadialDistribution::SortIntoCells(const Eigen::ArrayX3d& position) {
  const int n = static_cast<int>(position.rows());
  const int m = cells_per_side_;
  const double inv_side = m / box_.length;
  auto index = [m, inv_side](double u) {
    const int c = static_cast<int>(u * inv_side);
    return c < 0 ? 0 : (c >= m ? m - 1 : c);  // positions are in [0, L): rounding only
  };
  const double* x = position.col(0).data();
  const double* y = position.col(1).data();
  const double* z = position.col(2).data();
  std::fill(cell_start_.begin(), cell_start_.end(), 0);
  for (int i = 0; i < n; ++i) {
    cell_of_[i] = (index(z[i]) * m + index(y[i])) * m + index(x[i]);
    ++cell_start_[cell_of_[i] + 1];
  }
  for (size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  // Counting sort with cell_start_ as the write cursors, which leaves each entry at the start
  // of the next cell; shifted back afterwards.
  for (int i = 0; i < n; ++i) {
    const int slot = cell_start_[cell_of_[i]]++;
    sx_[slot] = x[i];
    sy_[slot] = y[i];
    sz_[slot] = z[i];
  }
  for (size_t c = cell_start_.size() - 1; c > 0; --c) cell_start_[c] = cell_start_[c - 1];
  cell_start_[0] = 0;
}

bool RadialDistribution::CountCellPairs(int num_threads, const StopToken& stop) {
  const int m = cells_per_side_, reach = reach_;
  const int* start = cell_start_.data();
  const PairBinning k =
      Binning(sx_.data(), sy_.data(), sz_.data(), box_, max_distance_, bin_width_, bins_);
  const IsaLevel isa = CpuIsaLevel();
  std::atomic<bool> stopped{false};
#pragma omp parallel num_threads(num_threads)
  {
    int64_t* hist =
        scratch_.data() + static_cast<size_t>(omp_get_thread_num()) * (bins_ + kSpareBins);
    // One row (cy, cz) of cells per iteration.
#pragma omp for schedule(dynamic, 1)
    for (int row = 0; row < m * m; ++row) {
      if (Stopping(stop, stopped)) continue;
      const int cy = row % m, cz = row / m;
      for (int cx = 0; cx < m; ++cx) {
        const int cell = row * m + cx;
        const int a_begin = start[cell], a_end = start[cell + 1];
        if (a_begin == a_end) continue;
        // ranges[0]: the rest of this cell; then the half shell, the cells after this one in
        // (dz, dy, dx) order within K, as index ranges of the sorted coordinates (the cells of a
        // row are contiguous). Minimum image on the coordinates themselves: the distances of
        // the all-pairs loop, bit for bit.
        Range ranges[kMaxRuns];
        int count = 1;
        auto add_row = [&](int ry, int rz, int x_lo, int x_hi) {
          const int base = (((rz + m) % m) * m + (ry + m) % m) * m;
          auto add = [&](int lo, int hi) {  // cells lo .. hi of the row, in range
            const int b = start[base + lo], e = start[base + hi + 1];
            if (b < e) ranges[count++] = {b, e};
          };
          if (x_lo < 0) {
            add(x_lo + m, m - 1);
            add(0, x_hi);
          } else if (x_hi >= m) {
            add(x_lo, m - 1);
            add(0, x_hi - m);
          } else {
            add(x_lo, x_hi);
          }
        };
        add_row(cy, cz, cx + 1, cx + reach);
        for (int dz = 0; dz <= reach; ++dz) {
          for (int dy = dz == 0 ? 1 : -reach; dy <= reach; ++dy) {
            add_row(cy + dy, cz + dz, cx - reach, cx + reach);
          }
        }
        for (int a = a_begin; a < a_end; ++a) {
          ranges[0] = {a + 1, a_end};
          BinPairs(k, k.x[a], k.y[a], k.z[a], ranges, count, hist, isa);
        }
      }
    }
  }
  return !stopped.load();
}

int RadialDistribution::samples_in_average() const {
  if (window_ == 0) return static_cast<int>(acc_.samples_taken);
  return static_cast<int>(std::min<int64_t>(acc_.samples_taken, window_));
}

RadialDistributionFrame RadialDistribution::Average(int64_t step, double time) const {
  RadialDistributionFrame frame;
  frame.step = step;
  frame.time = time;
  frame.samples = samples_in_average();
  frame.r.resize(bins_);
  frame.g.assign(bins_, 0.0);
  const double n = static_cast<double>(particles_);
  const double density = n / box_.Volume();
  for (int b = 0; b < bins_; ++b) {
    const double r = b * bin_width_;
    frame.r[b] = r + 0.5 * bin_width_;
    // Seed eq. (3.15).
    const double ideal = 0.5 * (n - 1.0) * (4.0 * std::numbers::pi / 3.0) * density *
                         (std::pow(r + bin_width_, 3) - std::pow(r, 3));
    if (frame.samples > 0 && ideal > 0.0) {
      frame.g[b] = static_cast<double>(acc_.total[b]) / frame.samples / ideal;
    }
  }
  return frame;
}

void RadialDistribution::Restore(Accumulator acc) {
  if (acc.total.size() != static_cast<size_t>(bins_) ||
      acc.ring.size() != static_cast<size_t>(window_) * bins_) {
    throw CheckpointError("g(r) accumulator does not match the run's bins and window");
  }
  acc_ = std::move(acc);
}

}  // namespace granq
