// The particle-mesh kernels of PPPM (pppm_coulomb.h): the cardinal B-spline charge-assignment
// weights (as per-order polynomial tables, evaluated eight lanes at a time), charge spreading
// onto the mesh and force interpolation from the three field meshes. They are the solver's
// per-particle hot loops, in GCC vector extensions and compiled for several instruction sets
// with identical arithmetic; the solver decides which particles and mesh rows they see.
#pragma once

#include <cmath>

#include "granq/coulomb/isa.h"
#include "granq/coulomb/pppm_parameters.h"

namespace granq::pppm_detail {

// B-spline weights of a particle at mesh coordinate u (in units of h): fills w[0..p-1] for the
// mesh points first, first + 1, ..., first + p - 1 and returns first (not wrapped).
int AssignmentWeights(int order, double u, double* w);
// The weights as polynomials of degree p - 1 in the fractional offset f = t - floor t,
// t = u - p/2: lane k of c[d] is the coefficient of f^d in the weight of point first + k (lanes
// p..7 zero), so that all weights of an axis come from one 8-wide Horner evaluation.
inline constexpr int kWeightLanes = 8;
struct WeightTable {
  alignas(64) double c[kPppmMaxOrder][kWeightLanes];
};
const WeightTable& WeightTableOf(int order);
inline void EvaluateWeights(const WeightTable& t, int order, double f, double* w) {
  for (int l = 0; l < kWeightLanes; ++l) w[l] = t.c[order - 1][l];
  for (int d = order - 2; d >= 0; --d) {
    for (int l = 0; l < kWeightLanes; ++l) w[l] = w[l] * f + t.c[d][l];
  }
}

// First mesh point of the stencil of a particle at mesh coordinate u (see AssignmentWeights).
inline int FirstPoint(int order, double u) {
  return static_cast<int>(std::floor(u - 0.5 * order)) + 1;
}

// Charge spreading and force interpolation, per range of slots (particles in the solver's sorted
// order: stencil first points wrapped into [0, M), offsets f per axis, charges). A stencil row is
// always 8 consecutive doubles (weights beyond the order are zero; rows carry
// MeshLayout::kGhosts extra points, mesh_fft.h), so the z loop is one 8-wide vector operation.
// Compiled for AVX-512, AVX2 and baseline x86-64 (isa.h), with the same arithmetic at every
// level (no FMA contraction in the engine); `isa` picks one.
struct SpreadArgs {
  int mesh, order, row_stride, plane_stride;
  const int* first;
  const double* offset;
  const double* charge;
  double* rho;
};

struct InterpolateArgs {
  int mesh, order, row_stride, plane_stride;
  const int* first;
  const double* offset;
  const double* charge;
  const double* ex;
  const double* ey;
  const double* ez;
  double* fx;
  double* fy;
  double* fz;
};

// rho += q W_p for the slots [begin, end), in slot order.
void SpreadCharges(const SpreadArgs& a, int begin, int end, IsaLevel isa);
// f = q sum_m W_p(x - r_m) E(r_m) for the slots [begin, end), each written once.
void InterpolateFields(const InterpolateArgs& a, int begin, int end, IsaLevel isa);

}  // namespace granq::pppm_detail
