// Linked cells for short-range pair searches (contacts, placement): a cube of m^3 cells of
// side >= the search range, particles bucketed by a counting sort so that the traversal order,
// and hence every result built from it, is deterministic. Coordinates are copied in cell order
// for locality, and each neighbour cell comes with its periodic image shift, so the pair loop
// needs no minimum-image arithmetic. Neighbours are computed on the fly (no per-cell table, so
// memory stays O(N)). Buffers are reused between builds.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "granq/periodic_box.h"

namespace granq {

class CellGrid {
 public:
  // Cells of side >= range. With fewer than 3 cells per side the grid degenerates to one cell
  // and searches fall back to all pairs by minimum image (neighbour shells would repeat pairs).
  CellGrid(const PeriodicBox& box, double range, int64_t particles);

  void Build(const Eigen::ArrayX3d& position);

  // Calls f(i, j, dx, dy, dz, r2) once for every pair closer than the range, with (dx, dy, dz)
  // the minimum-image displacement r_i - r_j. Pairs come in a fixed, deterministic order.
  template <typename F>
  void ForEachPairWithin(F&& f) const;

  int cells_per_side() const { return m_; }
  // Cell index of a point in [0, L)^3.
  int CellOf(double x, double y, double z) const;

 private:
  PeriodicBox box_;
  double range2_;
  int m_;                             // cells per side (1 = all pairs)
  double inv_cell_;                   // m / L
  std::vector<int> cell_start_;       // m^3 + 1 offsets into the sorted arrays
  std::vector<int> sorted_;           // particle indices grouped by cell
  std::vector<double> sx_, sy_, sz_;  // their coordinates, same order
  std::vector<int> cell_of_;          // per particle
  std::vector<int> cursor_;           // counting-sort write positions
};

template <typename F>
void CellGrid::ForEachPairWithin(F&& f) const {
  const double* x = sx_.data();
  const double* y = sy_.data();
  const double* z = sz_.data();
  if (m_ < 3) {
    const int n = static_cast<int>(sorted_.size());
    for (int a = 0; a < n; ++a) {
      for (int b = a + 1; b < n; ++b) {
        const double dx = box_.MinimumImage(x[a] - x[b]);
        const double dy = box_.MinimumImage(y[a] - y[b]);
        const double dz = box_.MinimumImage(z[a] - z[b]);
        const double r2 = dx * dx + dy * dy + dz * dz;
        if (r2 < range2_) f(sorted_[a], sorted_[b], dx, dy, dz, r2);
      }
    }
    return;
  }
  // The half shell, the 13 neighbours (dx, dy, dz) > (0, 0, 0) of a cell, as runs of cells that are
  // contiguous in the sorted arrays: the next cell in x, and four rows (dy, dz) = (1, 0), (-1, 1),
  // (0, 1), (1, 1) of the three cells cx - 1 .. cx + 1. A row is split where it wraps in x. Fewer,
  // longer loops than 13 single cells, since a cell of a dilute gas holds about one particle.
  const double length = box_.length;
  static constexpr int kRows[4][2] = {{1, 0}, {-1, 1}, {0, 1}, {1, 1}};
  const int m = m_;
  auto wrap = [m](int raw) { return raw < 0 ? raw + m : (raw >= m ? raw - m : raw); };
  auto image = [m, length](int raw) { return raw < 0 ? -length : (raw >= m ? length : 0.0); };
  struct Run {
    int begin, end;
    double sx, sy, sz;
  };
  int c = 0;
  for (int cz = 0; cz < m; ++cz) {
    for (int cy = 0; cy < m; ++cy) {
      for (int cx = 0; cx < m; ++cx, ++c) {
        const int begin = cell_start_[c], end = cell_start_[c + 1];
        if (begin == end) continue;
        Run runs[9];
        int count = 0;
        auto add_cells = [&](int row, int first, int last, double sx, double sy, double sz) {
          // Cells first .. last (inclusive) of a row whose first cell index is `row`.
          const int b = cell_start_[row + first], e = cell_start_[row + last + 1];
          if (b < e) runs[count++] = {b, e, sx, sy, sz};
        };
        {
          const int row = (cz * m + cy) * m;
          add_cells(row, wrap(cx + 1), wrap(cx + 1), image(cx + 1), 0.0, 0.0);
        }
        for (const auto& d : kRows) {
          const int ry = cy + d[0], rz = cz + d[1];
          const int row = (wrap(rz) * m + wrap(ry)) * m;
          const double sy = image(ry), sz = image(rz);
          if (cx == 0) {
            add_cells(row, m - 1, m - 1, -length, sy, sz);
            add_cells(row, 0, 1, 0.0, sy, sz);
          } else if (cx == m - 1) {
            add_cells(row, m - 2, m - 1, 0.0, sy, sz);
            add_cells(row, 0, 0, length, sy, sz);
          } else {
            add_cells(row, cx - 1, cx + 1, 0.0, sy, sz);
          }
        }
        for (int a = begin; a < end; ++a) {
          const double xa = x[a], ya = y[a], za = z[a];
          for (int b = a + 1; b < end; ++b) {
            const double dx = xa - x[b], dy = ya - y[b], dz = za - z[b];
            const double r2 = dx * dx + dy * dy + dz * dz;
            if (r2 < range2_) f(sorted_[a], sorted_[b], dx, dy, dz, r2);
          }
          for (int k = 0; k < count; ++k) {
            // The neighbour's image sits at its coordinates + shift: d = r_a - (r_b + shift).
            const Run& run = runs[k];
            const double xs = xa - run.sx, ys = ya - run.sy, zs = za - run.sz;
            for (int b = run.begin; b < run.end; ++b) {
              const double dx = xs - x[b], dy = ys - y[b], dz = zs - z[b];
              const double r2 = dx * dx + dy * dy + dz * dz;
              if (r2 < range2_) f(sorted_[a], sorted_[b], dx, dy, dz, r2);
            }
          }
        }
      }
    }
  }
}

}  // namespace granq
