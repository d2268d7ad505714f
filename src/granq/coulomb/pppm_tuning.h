// How PPPM (pppm_coulomb.h) chooses its parameters: Deserno & Holm's optimal-error functional of
// the mesh part ("DH": J. Chem. Phys. 109, 7678 (1998)) with the alias sums behind it (shared
// with the solver's influence function), the shape tables that make it cheap, the cost model,
// the FFT-friendly mesh sizes and TunePppm. Apart from the solver because none of it runs during
// a force evaluation.
//
// Tuning from a requested absolute RMS force error dF: real-space error by Kolafa & Perram
// (EwaldRealSpaceError), mesh error by DH's optimal-error functional evaluated numerically
// (PppmMeshError, via a table of its shape in alpha h). Cutoffs of 1.5..6 mean interparticle
// distances n^(-1/3) are tried with five splits of the error variance between the two parts,
// each with the alpha that meets its real-space share, and for each order 3..7 the smallest
// FFT-friendly meshes that meet the mesh share; the candidate with the lowest modelled cost
// (ModelCost in the .cc, fitted to kernel_benchmark timings, one model per instruction-set level
// of the kernels) wins. The choice never depends on the thread count or on timings, only on the
// kind of CPU (isa), so results are reproducible on every machine of a kind.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "granq/coulomb/isa.h"
#include "granq/coulomb/pppm_parameters.h"

namespace granq {

// DH's RMS force error of the mesh part for N random charges with the optimal influence function
// (absolute, charge^2 / length^2):  dF = sum q^2 sqrt(Q / (N V)),
//   Q = (1/V) sum_{k in mesh} { sum_m |R(k_m)|^2
//                               - |D(k).sum_m U^2(k_m) R*(k_m)|^2 / (|D(k)|^2 [sum_m U^2]^2) },
// evaluated on the whole mesh (octant and axis-permutation symmetry, aliases up to the |m| where
// exp(-k_m^2 / 4 alpha^2) < e^-30). With no mesh force (second term 0) and the sum cut at
// |k| < 2 pi n_max / L, the same normalisation reproduces Kolafa & Perram's reciprocal-space
// error of EwaldCoulomb, a check of the prefactor. (D, R, U as in pppm_coulomb.h.)
double PppmMeshError(double sum_q2, Eigen::Index n, double length, double alpha, int mesh,
                     int order);

// Parameters whose estimated RMS force error (real and mesh parts in quadrature) is at most
// `absolute_error`, as described at the top, for kernels running at `isa`. Throws ConfigError if
// no mesh up to 512^3 suffices.
PppmParameters TunePppm(double sum_q2, Eigen::Index n, double length, double absolute_error,
                        IsaLevel isa = CpuIsaLevel());

// Smallest even 2^a 3^b 5^c 7^d >= m that is not a multiple of 21 (sizes FFTW handles with its
// fastest codelets; 3 * 7 sizes were measured slow).
int FftFriendlyMesh(int m);

namespace pppm_detail {
// sum_{m in Z} sinc^{2p}(x + pi m) (sinc x = sin x / x) in closed form: a polynomial of degree
// p - 1 in sin^2 x, from sum_m (x + pi m)^-2 = 1 / sin^2 x differentiated twice per order.
// It is the per-axis factor of the denominator of G. Exposed for tests.
double AliasSum(int order, double x);
// DH's functional Q = (1/V) sum_k Q_k (units 1 / length) behind PppmMeshError.
double ErrorFunctionalOf(double length, int mesh, int order, double alpha);

// Smallest alias range mm >= minimum such that the first neglected alias, |k_m| >= (2mm + 1)
// pi / h anywhere in the Brillouin zone, has exp(-k_m^2 / 4 alpha^2) below exp(-exponent).
int AliasRange(double alpha, double h, double exponent, int minimum);

// Per-axis factors of the aliasing sums for mesh index n = 0..M/2 (everything depends on |n|
// only) and alias m = -mm..mm: k_m = 2 pi (n + m M) / L, U^2 = sinc^{2p}(k_m h / 2),
// exp(-k_m^2 / 4 alpha^2), and the closed-form sum over all m of U^2. The error functional
// (here) and the solver's influence function (pppm_coulomb.cc) both sum over them.
struct AliasTables {
  AliasTables(double length, int mesh, int order, double alpha, int range);
  size_t At(int n, int m) const { return static_cast<size_t>(n) * width + (m + mm); }

  int mm, width, half;
  std::vector<double> k, u2, e, s;
};

// sign multiplicity of |n| on the mesh: +-n are distinct unless n = 0 or n = M/2 (M even).
inline int SignMultiplicity(int n, int mesh) { return (n == 0 || 2 * n == mesh) ? 1 : 2; }

// Distinct permutations of a sorted triple a <= b <= c.
inline int PermutationMultiplicity(int a, int b, int c) {
  if (a == b && b == c) return 1;
  if (a == b || b == c) return 3;
  return 6;
}
}  // namespace pppm_detail

}  // namespace granq
