// OwnMeshFft: the batch decomposition and the three passes of each transform (own_mesh_fft.h).
#include "granq/coulomb/own_mesh_fft.h"

#include <omp.h>

#include <algorithm>
#include <cstddef>

#include "granq/coulomb/parallel_loop.h"

namespace granq {

namespace {
constexpr int kBatch = fft::ColumnFft::kColumns;
}  // namespace

bool OwnMeshFft::Supports(int mesh) {
  return mesh % 2 == 0 && mesh >= kBatch && fft::ColumnFft::Supported(mesh);
}

OwnMeshFft::OwnMeshFft(const MeshLayout& layout, int threads, IsaLevel isa)
    : layout_(layout),
      threads_(threads),
      rho_k_(layout.complex_size()),
      scratch_k_(layout.complex_size()) {
  const int m = layout_.m;
  const int row_batches = (layout_.mz + kBatch - 1) / kBatch;
  const int batches = m * row_batches;
  column_first_.resize(batches);
  for (int b = 0; b < batches; ++b) {
    column_first_[b] = (b / row_batches) * layout_.complex_row + (b % row_batches) * kBatch;
  }
  row_fft_ = fft::RowFft(m, isa);
  forward_ = fft::ColumnFft(m, FFTW_FORWARD, isa);
  backward_ = fft::ColumnFft(m, FFTW_BACKWARD, isa);
  const size_t work = std::max(row_fft_.work_doubles(), forward_.work_doubles());
  for (int t = 0; t < threads_; ++t) work_.emplace_back(work);
  batch_energy_.assign(batches, 0.0);
}

double OwnMeshFft::Forward(double* charge, const double* g, const double* weight, bool tasks) {
  const int m = layout_.m, mz = layout_.mz, row_stride = layout_.row_stride;
  const int complex_row = layout_.complex_row;
  const int plane_real = layout_.real_stride, plane_complex = layout_.complex_stride;
  const int batches = static_cast<int>(column_first_.size());
  const size_t plane_modes = static_cast<size_t>(m) * complex_row;
  fftw_complex* out = rho_k_.data();
  ParallelFor(tasks, threads_, m, Schedule::kStatic, [&](int ix) {
    double* work = work_[omp_get_thread_num()].data();
    fftw_complex* plane = out + static_cast<size_t>(ix) * plane_complex;
    double* rows = charge + static_cast<size_t>(ix) * plane_real;
    // Groups of eight rows (the last one overlapping the previous when 8 does not divide
    // M: those rows are computed twice, identically).
    for (int y = 0; y < m; y += kBatch) {
      const int y0 = std::min(y, m - kBatch);
      row_fft_.Forward(rows + static_cast<size_t>(y0) * row_stride, row_stride,
                       plane + static_cast<size_t>(y0) * complex_row, complex_row, work);
    }
    for (int z = 0; z < mz; z += kBatch) forward_.Execute(plane + z, complex_row, work);
  });
  // Each batch of columns: the x transforms, then, while it is in cache, the influence function
  // and the energy sum.
  ParallelFor(tasks, threads_, batches, Schedule::kStatic, [&](int b) {
    double* work = work_[omp_get_thread_num()].data();
    const int first = column_first_[b];
    batch_energy_[b] = forward_.ExecuteInfluence(out + first, plane_complex, g + first, plane_modes,
                                                 weight + first, work);
  });
  double energy = 0.0;
  for (int b = 0; b < batches; ++b) energy += batch_energy_[b];
  return energy;
}

// Each batch of columns gets its derivative and x transforms in one go, then the planes.
void OwnMeshFft::Backward(const double* k_x, const double* k_column, double* field, bool tasks) {
  const int m = layout_.m, mz = layout_.mz, row_stride = layout_.row_stride;
  const int complex_row = layout_.complex_row;
  const int plane_real = layout_.real_stride, plane_complex = layout_.complex_stride;
  const int batches = static_cast<int>(column_first_.size());
  const fftw_complex* rho_k = rho_k_.data();
  fftw_complex* scratch = scratch_k_.data();
  ParallelFor(tasks, threads_, batches, Schedule::kStatic, [&](int b) {
    double* work = work_[omp_get_thread_num()].data();
    const int first = column_first_[b];
    backward_.ExecuteDerivative(rho_k + first, scratch + first, plane_complex, k_x,
                                k_column == nullptr ? nullptr : k_column + first, work);
  });
  ParallelFor(tasks, threads_, m, Schedule::kStatic, [&](int ix) {
    double* work = work_[omp_get_thread_num()].data();
    double* plane = field + static_cast<size_t>(ix) * plane_real;
    fftw_complex* spectrum = scratch + static_cast<size_t>(ix) * plane_complex;
    for (int z = 0; z < mz; z += kBatch) backward_.Execute(spectrum + z, complex_row, work);
    for (int y = 0; y < m; y += kBatch) {
      const int y0 = std::min(y, m - kBatch);
      row_fft_.Backward(spectrum + static_cast<size_t>(y0) * complex_row, complex_row,
                        plane + static_cast<size_t>(y0) * row_stride, row_stride, work);
    }
    FillGhostPoints(layout_, plane);
  });
}

}  // namespace granq
