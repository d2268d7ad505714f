// PPPM / P3M Coulomb solver (Hockney & Eastwood 1988; Deserno & Holm, J. Chem. Phys. 109, 7678
// (1998), "DH" below) for point charges in the periodic cube, with the Ewald splitting
//   E = E_real + E_mesh + E_self + E_background
// of EwaldCoulomb (seed sec. 3.3): the erfc real-space part on linked cells (EwaldRealSpace), the
// smooth part on a mesh of M^3 points:
//   1. charge assignment with the cardinal B-spline W_p of order p = 1..7 (p points per axis):
//      Q(r_m) = sum_i q_i W_p(x_i - r_m) (weights sum to one);
//   2. Q^(k) = sum_m Q(r_m) exp(-i k.r_m) by a real-to-complex FFT;
//   3. the optimal influence function of ik-differentiation (DH eq. 31, Gaussian units),
//        G(k) = D(k).sum_m U^2(k_m) R*(k_m) / (|D(k)|^2 [sum_m U^2(k_m)]^2),
//      D(k) = i k, R(k) = -i k phi(k), phi(k) = 4 pi exp(-k^2 / 4 alpha^2) / k^2,
//      U(k) = prod_axes sinc^p(k_a h / 2), k_m = k + 2 pi m / h (aliases), h = L / M;
//   4. mesh field E_a(r_m) = (1/V) sum_k (-i k_a) G(k) Q^(k) exp(i k.r_m) by three
//      complex-to-real FFTs, and forces F_i = q_i sum_m W_p(x_i - r_m) E(r_m) (same weights);
//   5. E_mesh = (1 / 2V) sum_{k != 0} G(k) |Q^(k)|^2 (the same influence function);
// plus E_self = -(alpha / sqrt(pi)) sum q^2 and the neutralising background
// E_background = -pi Q_tot^2 / (2 V alpha^2) as for EwaldCoulomb, and two constants that change
// no force but make the energy converge with the force accuracy: the mean mesh self-energy is
// replaced by the exact one (Ballenegger, Cerda & Holm, JCTC 8, 936 (2012)), and the background
// term is restricted to r < r_c like the real-space sum it compensates (see Configure). The
// first vanishes as h -> 0, the second for neutral systems or as r_c -> inf.
//
// Tuning from a requested absolute RMS force error dF: real-space error by Kolafa & Perram
// (EwaldRealSpaceError), mesh error by DH's optimal-error functional evaluated numerically
// (PppmMeshError, via a table of its shape in alpha h). Cutoffs of 1.5..6 mean interparticle
// distances n^(-1/3) are tried with five splits of the error variance between the two parts,
// each with the alpha that meets its real-space share, and for each order 3..7 the smallest
// FFT-friendly meshes that meet the mesh share; the candidate with the lowest modelled cost
// (ModelCost in the .cc, fitted to kernel_benchmark timings) wins. The choice never depends on
// the thread count or on timings, so results are reproducible.
//
// Kernels: spreading and interpolation in 8-wide vector rows (rows carry ghost points), the 3D
// FFTs by RowFft / ColumnFft (column_fft.h; FFTW for odd meshes or other prime factors), the
// real space by EwaldRealSpace. With several threads, the real-space sum and the mesh phases run
// as OpenMP tasks of one parallel region (parallel_loop.h), so the two share the threads
// without a fixed split.
//
// Determinism: particles are sorted by the first mesh line (x, y) their stencil touches (stable
// counting sort); the charge mesh is filled in x-chunks >= p - 1 planes wide, the even chunks
// first, then the odd ones, so no two concurrent chunks touch one mesh point and every point adds
// its charges in the same order. Every FFT batch, plane and particle block is computed the same
// way whichever thread runs it; the k-space loops and the force interpolation are independent
// per batch / per particle, and the energy adds per-batch partial sums in batch order. So the
// forces and the energy are bit-identical for any number of threads. Not thread-safe: one
// instance per Simulation. All buffers are allocated in the constructor; ComputeForces
// allocates nothing itself (the OpenMP runtime keeps its own task records).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "granq/coulomb/column_fft.h"
#include "granq/coulomb/coulomb_solver.h"
#include "granq/coulomb/ewald_real_space.h"
#include "granq/coulomb/fftw_plan.h"

namespace granq {

struct PppmParameters {
  double alpha = 0.0;   // splitting parameter, 1 / length
  double cutoff = 0.0;  // real-space cutoff, <= L/2
  int mesh = 0;         // M mesh points per side, >= order
  int order = 5;        // charge-assignment order p, 1..7
};

inline constexpr int kPppmMaxOrder = 7;

// DH's RMS force error of the mesh part for N random charges with the optimal influence function
// (absolute, charge^2 / length^2):  dF = sum q^2 sqrt(Q / (N V)),
//   Q = (1/V) sum_{k in mesh} { sum_m |R(k_m)|^2
//                               - |D(k).sum_m U^2(k_m) R*(k_m)|^2 / (|D(k)|^2 [sum_m U^2]^2) },
// evaluated on the whole mesh (octant and axis-permutation symmetry, aliases up to the |m| where
// exp(-k_m^2 / 4 alpha^2) < e^-30). With no mesh force (second term 0) and the sum cut at
// |k| < 2 pi n_max / L, the same normalisation reproduces Kolafa & Perram's reciprocal-space
// error of EwaldCoulomb, a check of the prefactor.
double PppmMeshError(double sum_q2, Eigen::Index n, double length, double alpha, int mesh,
                     int order);

// Parameters whose estimated RMS force error (real and mesh parts in quadrature) is at most
// `absolute_error`, as described at the top. Throws ConfigError if no mesh up to 512^3 suffices.
PppmParameters TunePppm(double sum_q2, Eigen::Index n, double length, double absolute_error);

// Smallest even 2^a 3^b 5^c 7^d >= m that is not a multiple of 21 (sizes FFTW handles with its
// fastest codelets; 3 * 7 sizes were measured slow).
int FftFriendlyMesh(int m);

namespace pppm_detail {
// sum_{m in Z} sinc^{2p}(x + pi m) (sinc x = sin x / x) in closed form: a polynomial of degree
// p - 1 in sin^2 x, from sum_m (x + pi m)^-2 = 1 / sin^2 x differentiated twice per order.
// It is the per-axis factor of the denominator of G. Exposed for tests.
double AliasSum(int order, double x);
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
// DH's functional Q = (1/V) sum_k Q_k (units 1 / length) behind PppmMeshError.
double ErrorFunctionalOf(double length, int mesh, int order, double alpha);
}  // namespace pppm_detail

class PppmCoulomb final : public CoulombSolver {
 public:
  // Per-particle charges, tuned so that the estimated RMS force error is below `rms_force_error`
  // (absolute, charge^2 / length^2); `force_scale` is the RMS force the relative error is
  // reported against (Parameters().estimated_error).
  PppmCoulomb(const PeriodicBox& box, Eigen::ArrayXd charges, double rms_force_error,
              double force_scale, int threads);
  // Fixed parameters (tests, reference runs). Parameters().estimated_error is then 0, as for
  // EwaldCoulomb; estimated_absolute_error() still gives the estimate.
  PppmCoulomb(const PeriodicBox& box, Eigen::ArrayXd charges, const PppmParameters& parameters,
              int threads);
  ~PppmCoulomb() override;

  double ComputeForces(const Eigen::ArrayX3d& position, Eigen::ArrayX3d& force) override;
  CoulombParameters Parameters() const override;

  const PppmParameters& pppm_parameters() const { return parameters_; }
  // Kolafa-Perram real-space and DH mesh estimates in quadrature (charge^2 / length^2).
  double estimated_absolute_error() const { return estimated_absolute_error_; }

 private:
  void Configure(const PppmParameters& parameters);
  void ComputeInfluenceFunction();
  void AssignCharges(const Eigen::ArrayX3d& position);
  // The phases of ComputeForces after the real-space sum, in order.
  double ForwardTransform();           // charge mesh field_[0] -> G rho_k_ / V; returns E_mesh
  void FieldComponent(int component);  // -i k_a rho_k_ -> field_[component] (3 per step)
  void InterpolateForces();            // fields -> mesh_force_ (by slot)
  double MeshForces(const Eigen::ArrayX3d& position);  // the four phases; returns E_mesh
  void AddMeshForces(Eigen::ArrayX3d& force) const;    // force += mesh_force_ (by particle)
  // Runs the phases one by one for the kernel benchmarks (tests/benchmarks/kernel_benchmark.cc).
  friend struct PppmPhaseAccess;

  PeriodicBox box_;
  Eigen::ArrayXd charge_;
  int threads_;
  bool tasks_ = false;  // phases run as tasks of ComputeForces's parallel region
  double sum_q2_ = 0.0, total_charge_ = 0.0;
  PppmParameters parameters_;
  double estimated_absolute_error_ = 0.0;
  double estimated_error_ = 0.0;    // relative, reported
  double self_energy_shift_ = 0.0;  // exact minus mean mesh self-energy (constant)
  double background_tail_ = 0.0;    // background term restricted to r < r_c (constant)
  std::unique_ptr<EwaldRealSpace> real_space_;

  // Mesh: M x M x M real arrays, x slowest, and the r2c half spectrum M x M x (M/2 + 1), with
  // padded x-plane strides. Real rows have kGhosts extra points that repeat the first ones
  // (periodic images), so that a stencil row is always 8 consecutive doubles: charges are spread
  // into them and folded back, fields are copied out to them after the inverse transform.
  // field_[0] doubles as the charge mesh (the r2c input is not needed after the forward
  // transform).
  static constexpr int kGhosts = pppm_detail::kWeightLanes - 1;
  int m_ = 0, mz_ = 0;                        // M and M/2 + 1
  int row_stride_ = 0;                        // M + kGhosts, rounded up
  int complex_row_ = 0;                       // M/2 + 1 rounded up to whole column batches
  int real_stride_ = 0, complex_stride_ = 0;  // x-plane strides, >= M row_stride_, M complex_row_
  std::vector<int> spread_chunk_;             // first x-plane of each spreading chunk, then M
  fftw::RealBuffer field_[3];
  fftw::ComplexBuffer rho_k_, scratch_k_;
  // The 3D transforms as M independent 2D plane transforms (y, z) and M*mz / block independent
  // batches of 1D transforms along x, run in parallel: every plane and batch uses the same plan
  // whichever thread runs it, so the result does not depend on the thread count.
  fftw::Plan plane_forward_, plane_backward_, column_forward_, column_backward_;
  fftw::Plan column_forward_rest_, column_backward_rest_;  // for a shorter last batch
  static constexpr int kColumnBlock = 32;
  bool own_fft_ = false;  // y and x passes by ColumnFft (even M, factors 2, 3, 5, 7)
  fft::RowFft row_fft_;   // the z pass of own_fft_
  fft::ColumnFft fft_forward_, fft_backward_;
  std::vector<fftw::RealBuffer> fft_work_;  // per thread
  int column_block_ = 0;                    // columns (consecutive (y, z) indices) per batch
  int column_batches_ = 0;                  // batches, the last one possibly shorter
  std::vector<int> column_first_;           // first column of each batch
  std::vector<double> column_ky_, column_kz_, column_weight_;  // per column (y, z)
  std::vector<double> batch_energy_;                           // per-batch partial sums of E_mesh
  std::vector<double> influence_;                              // G(k) / V on the half spectrum
  std::vector<double> k_derivative_;  // k of the ik operator per mesh index, 0 at Nyquist

  // Per-particle stencils in slot order (particles sorted by their first mesh line, see
  // AssignCharges), reused by assignment and interpolation: first mesh index per axis (wrapped
  // into [0, M)), the fractional offset per axis the weights are computed from, and the charge.
  std::vector<int> first_;      // N x 3
  std::vector<double> offset_;  // N x 3
  std::vector<double> sorted_charge_;
  std::vector<int> line_of_;    // per particle: rank of its first line (x, y) (sort key)
  std::vector<int> line_rank_;  // M^2: order of the lines (x, y) in the sort
  std::vector<int> bucket_start_, bucket_cursor_;  // M^2 + 1 line offsets, write cursors
  std::vector<int> bucket_order_;                  // slot -> particle index
  std::vector<int> slot_of_;                       // particle index -> slot
  std::vector<double> mesh_force_[3];              // per slot, from InterpolateForces
};

}  // namespace granq
