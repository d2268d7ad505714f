// The 3D FFTs of PPPM (pppm_coulomb.h) behind one interface, MeshFft: the forward real-to-complex
// transform of the charge mesh, with the influence function and the mesh energy computed on the
// way, and the backward complex-to-real transform of each field component, with the ik
// derivative applied on the way. Two implementations: the own batched transforms (own_mesh_fft.h,
// RowFft and ColumnFft of column_fft.h) for even meshes whose only prime factors are 2, 3, 5 and
// 7, and FFTW plans (fftw_mesh_fft.h) for the others. MakeMeshFft picks one once, when the solver
// is configured; a force evaluation then makes one virtual call per transform of a whole mesh.
//
// A 3D DFT is 1D DFTs along z of every row (r2c / c2r), then along y and along x of every column.
// Both implementations transform the M x-planes (z and y) and batches of x-columns in parallel
// (parallel_loop.h); every plane, row batch and column batch uses the same plan whichever thread
// runs it, so the result does not depend on the thread count.
#pragma once

#include <cstddef>
#include <memory>

#include "granq/coulomb/isa.h"

namespace granq {

// The meshes: M x M x M real arrays, x slowest, and the r2c half spectrum M x M x (M/2 + 1), with
// padded x-plane strides. Real rows have kGhosts extra points that repeat the first ones
// (periodic images), so that a stencil row is always 8 consecutive doubles (pppm_kernels.h):
// charges are spread into them and folded back, fields are copied out to them after the inverse
// transform.
struct MeshLayout {
  static constexpr int kGhosts = 7;  // pppm_detail::kWeightLanes - 1

  // The layout of a mesh of M^3 points (the padding is explained in the .cc).
  static MeshLayout Of(int mesh);

  int m = 0, mz = 0;                        // M and M/2 + 1
  int row_stride = 0;                       // M + kGhosts, rounded up
  int complex_row = 0;                      // M/2 + 1 rounded up to whole column batches
  int real_stride = 0, complex_stride = 0;  // x-plane strides, >= M row_stride, M complex_row

  std::size_t real_size() const { return static_cast<std::size_t>(m) * real_stride; }
  std::size_t complex_size() const { return static_cast<std::size_t>(m) * complex_stride; }
  // Columns (y, z) of an x-plane of the spectrum, padding included: column y complex_row + z.
  int columns() const { return m * complex_row; }
};

// Ghost points of one x-plane of a real mesh: the periodic images the interpolation stencils read
// past the row end.
inline void FillGhostPoints(const MeshLayout& layout, double* plane) {
  const int m = layout.m;
  for (int iy = 0; iy < m; ++iy) {
    double* row = plane + static_cast<std::size_t>(iy) * layout.row_stride;
    for (int g = 0; g < MeshLayout::kGhosts; ++g) row[m + g] = row[g % m];
  }
}

// Transforms between real meshes of one layout and a half spectrum Q^ the implementation keeps.
// `tasks`: the loops run as OpenMP tasks of an enclosing parallel region (the caller is one
// thread of it, parallel_loop.h) instead of by a team of their own. Not thread-safe.
class MeshFft {
 public:
  virtual ~MeshFft() = default;

  // Q^ = the unnormalised forward DFT of the M^3 points of `charge` (ghost points aside), then,
  // per mode, Q^ *= g. Returns sum_k weight g |Q^|^2 over the half spectrum (before the
  // multiplication), summed per batch of columns and then over the batches in order. `g` has one
  // value per mode: x-plane ix from ix columns() on (no plane padding), mode (y, z) of a plane at
  // y complex_row + z; `weight` one per column (y, z).
  virtual double Forward(double* charge, const double* g, const double* weight, bool tasks) = 0;
  // `field` = the unnormalised backward (c2r) DFT of (-i k) Q^, Q^ as Forward left it, with
  // k = k_x[ix] (the derivative along x) if k_x is given, else k = k_column[column] (along y or
  // z); then its ghost points (FillGhostPoints). Q^ itself is kept for the next component.
  virtual void Backward(const double* k_x, const double* k_column, double* field, bool tasks) = 0;
};

// The own transforms for even M >= 8 whose only prime factors are 2, 3, 5 and 7, FFTW otherwise:
// one fixed rule for every CPU kind, never a timing at run time, so the bits are reproducible.
// On the AVX-512 machine the own transforms beat FFTW at the tuner's sizes compiled for AVX-512
// and for AVX2 alike (kernel_benchmark BM_MeshFftBackends; README, Coulomb).
// `real`: a real mesh of the layout from fftw_malloc, for the FFTW plans, which then run on every
// mesh passed to Forward and Backward: those must share its alignment (any fftw::RealBuffer of
// layout.real_size() does). `threads`: the team size, also of an enclosing region for `tasks`.
// `isa`: the instruction set of the own transforms (isa.h; FFTW picks its own codelets).
std::unique_ptr<MeshFft> MakeMeshFft(const MeshLayout& layout, double* real, int threads,
                                     IsaLevel isa = CpuIsaLevel());

}  // namespace granq
