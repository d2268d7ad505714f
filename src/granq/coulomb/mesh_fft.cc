// The mesh layout and the choice between the two MeshFft implementations (mesh_fft.h).
#include "granq/coulomb/mesh_fft.h"

#include "granq/coulomb/column_fft.h"
#include "granq/coulomb/fftw_mesh_fft.h"
#include "granq/coulomb/own_mesh_fft.h"

namespace granq {

MeshLayout MeshLayout::Of(int mesh) {
  MeshLayout l;
  l.m = mesh;
  l.mz = mesh / 2 + 1;
  // x-planes are padded so that their stride is an odd multiple of 64 bytes: with a stride that
  // is a multiple of 4 KiB (M = 128, 256 for the spectrum) the x-columns of the FFT and the p
  // planes of a stencil all fall into one cache set, which made M = 256 ten times slower.
  l.row_stride = l.m + kGhosts + 1;  // one spare point: rows of M + 8 doubles
  const int plane_points = l.m * l.row_stride;
  l.real_stride = plane_points + (8 - plane_points % 16 + 16) % 16;  // = 8 mod 16 doubles
  // Complex rows padded to whole batches of ColumnFft columns (the padding holds zeros).
  constexpr int kBatch = fft::ColumnFft::kColumns;
  l.complex_row = (l.mz + kBatch - 1) / kBatch * kBatch;
  l.complex_stride = l.m * l.complex_row + 4;  // = 4 mod 8 complex
  return l;
}

std::unique_ptr<MeshFft> MakeMeshFft(const MeshLayout& layout, double* real, int threads,
                                     IsaLevel isa) {
  if (OwnMeshFft::Supports(layout.m)) return std::make_unique<OwnMeshFft>(layout, threads, isa);
  return std::make_unique<FftwMeshFft>(layout, real, threads);
}

}  // namespace granq
