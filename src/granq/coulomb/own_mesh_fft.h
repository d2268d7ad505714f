// MeshFft (mesh_fft.h) by the own batched transforms of column_fft.h: the z pass by RowFft, eight
// rows at a time, the y and x passes by ColumnFft on eight adjacent columns, with the influence
// function and the ik derivative fused into the x pass. For even meshes M >= 8 whose only prime
// factors are 2, 3, 5 and 7, where FFTW_ESTIMATE's strided plans were 2-5x slower than
// FFTW_MEASURE's and MEASURE is not reproducible between processes (column_fft.h).
#pragma once

#include <vector>

#include "granq/coulomb/column_fft.h"
#include "granq/coulomb/fftw_plan.h"
#include "granq/coulomb/mesh_fft.h"

namespace granq {

class OwnMeshFft final : public MeshFft {
 public:
  // Whether RowFft and ColumnFft handle a mesh of M points per side.
  static bool Supports(int mesh);

  // `isa`: the instruction set of the transforms (isa.h).
  OwnMeshFft(const MeshLayout& layout, int threads, IsaLevel isa);

  double Forward(double* charge, const double* g, const double* weight, bool tasks) override;
  void Backward(const double* k_x, const double* k_column, double* field, bool tasks) override;

 private:
  MeshLayout layout_;
  int threads_;
  fftw::ComplexBuffer rho_k_, scratch_k_;  // Q^ (G Q^ / V after Forward); (-i k_a) that
  fft::RowFft row_fft_;                    // the z pass
  fft::ColumnFft forward_, backward_;      // the y and x passes
  std::vector<fftw::RealBuffer> work_;     // per thread
  // Batches of the x pass: (row y, eight columns z) with z < M/2 + 1.
  std::vector<int> column_first_;     // first column of each batch
  std::vector<double> batch_energy_;  // per-batch partial sums of Forward's energy
};

}  // namespace granq
