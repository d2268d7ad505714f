// The PPPM tuner and the error functional behind it (pppm_tuning.h).
#include "granq/coulomb/pppm_tuning.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "granq/error.h"
#include "granq/interrupt.h"

namespace granq {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr int kMaxTunedMesh = 512;

// Coefficients c_l of the alias sum S_p(x) = sum_m sinc^{2p}(x + pi m) = sum_{l<p} c_l y^l,
// y = sin^2 x. S_p = sin^{2p}(x) f_p(x) with f_p(x) = sum_m (x + pi m)^{-2p}; f_1 = 1 / sin^2 x
// = 1 / y (the partial-fraction expansion of csc^2), and f_{p+1} = f_p'' / (2p (2p + 1)) term by
// term. For powers of y, d^2/dx^2 y^n = 2n(2n - 1) y^(n-1) - 4 n^2 y^n (from y' = sin 2x,
// y'^2 = 4y(1 - y), y'' = 2(1 - 2y)), so f_p = sum_{j=1..p} a_j y^-j stays a finite sum.
std::array<double, kPppmMaxOrder> AliasPolynomial(int p) {
  std::array<double, kPppmMaxOrder + 2> a{};  // a[j]: coefficient of y^-j
  a[1] = 1.0;
  for (int q = 1; q < p; ++q) {
    std::array<double, kPppmMaxOrder + 2> b{};
    for (int j = 1; j <= q; ++j) {
      const double n = -j;
      b[j + 1] += a[j] * 2.0 * n * (2.0 * n - 1.0);
      b[j] -= a[j] * 4.0 * n * n;
    }
    for (double& v : b) v /= 2.0 * q * (2.0 * q + 1.0);
    a = b;
  }
  std::array<double, kPppmMaxOrder> c{};
  for (int l = 0; l < p; ++l) c[l] = a[p - l];  // y^p * y^-j = y^(p - j)
  return c;
}

double Sinc(double x) { return x == 0.0 ? 1.0 : std::sin(x) / x; }

}  // namespace

namespace pppm_detail {

int AliasRange(double alpha, double h, double exponent, int minimum) {
  const double need = (2.0 * alpha * h * std::sqrt(exponent) / kPi - 1.0) / 2.0;
  return std::clamp(static_cast<int>(std::ceil(need)), minimum, 20);
}

AliasTables::AliasTables(double length, int mesh, int order, double alpha, int range)
    : mm(range), width(2 * range + 1), half(mesh / 2) {
  const auto poly = AliasPolynomial(order);
  k.resize(static_cast<size_t>(half + 1) * width);
  u2.resize(k.size());
  e.resize(k.size());
  s.resize(half + 1);
  for (int n = 0; n <= half; ++n) {
    for (int m = -mm; m <= mm; ++m) {
      const size_t i = static_cast<size_t>(n) * width + (m + mm);
      const double nm = n + static_cast<double>(m) * mesh;
      k[i] = 2.0 * kPi * nm / length;
      u2[i] = std::pow(Sinc(kPi * nm / mesh), 2 * order);
      e[i] = std::exp(-k[i] * k[i] / (4.0 * alpha * alpha));
    }
    const double y = std::pow(std::sin(kPi * n / mesh), 2);
    double v = 0.0;
    for (int l = order - 1; l >= 0; --l) v = v * y + poly[l];
    s[n] = v;
  }
}

}  // namespace pppm_detail

namespace {

using pppm_detail::AliasRange;
using pppm_detail::AliasTables;
using pppm_detail::PermutationMultiplicity;
using pppm_detail::SignMultiplicity;

// DH's Q_k for one mesh vector: sum_m |R(k_m)|^2 - (sum_m U_m^2 (k^.k_m) phi_m)^2 / S^2, with
// S = sum_m U_m^2. The m = 0 terms nearly cancel, so it is evaluated as
//   Q_k = A' + (c0 beta - r)(c0 (1 + a0) + r),
// c0 = |k| phi(k), a0 = U_0^2 / S, beta = 1 - a0 = (S - U_0^2) / S (telescoped per axis, so no
// difference of nearly equal numbers), r = sum_{m!=0} U_m^2 (k^.k_m) phi_m / S and
// A' = sum_{m!=0} k_m^2 phi_m^2.
double ErrorTerm(const AliasTables& t, int a, int b, int c) {
  const int mm = t.mm;
  const double kx = t.k[t.At(a, 0)], ky = t.k[t.At(b, 0)], kz = t.k[t.At(c, 0)];
  const double k2 = kx * kx + ky * ky + kz * kz;
  const double norm = k2 > 0.0 ? 1.0 / std::sqrt(k2) : 0.0;
  double a_prime = 0.0, r_num = 0.0;
  for (int mx = -mm; mx <= mm; ++mx) {
    const size_t ix = t.At(a, mx);
    const double kmx = t.k[ix], ux = t.u2[ix], ex = t.e[ix];
    for (int my = -mm; my <= mm; ++my) {
      const size_t iy = t.At(b, my);
      const double kmy = t.k[iy];
      const double uxy = ux * t.u2[iy], exy = ex * t.e[iy];
      const double dot_xy = kx * kmx + ky * kmy, kxy2 = kmx * kmx + kmy * kmy;
      for (int mz = -mm; mz <= mm; ++mz) {
        if (mx == 0 && my == 0 && mz == 0) continue;
        const size_t iz = t.At(c, mz);
        const double kmz = t.k[iz];
        const double km2 = kxy2 + kmz * kmz;
        const double phi = 4.0 * kPi * exy * t.e[iz] / km2;
        a_prime += km2 * phi * phi;
        r_num += uxy * t.u2[iz] * (dot_xy + kz * kmz) * norm * phi;
      }
    }
  }
  if (k2 == 0.0) return a_prime;  // D(0) = 0: no mesh force at k = 0, every alias is error
  const size_t ia = t.At(a, 0), ib = t.At(b, 0), ic = t.At(c, 0);
  const double ua = t.u2[ia], ub = t.u2[ib], uc = t.u2[ic];
  const double sa = t.s[a], sb = t.s[b], sc = t.s[c];
  const double s = sa * sb * sc;
  const double s_minus_u0 = std::max(sa - ua, 0.0) * sb * sc + ua * std::max(sb - ub, 0.0) * sc +
                            ua * ub * std::max(sc - uc, 0.0);
  const double beta = s_minus_u0 / s, a0 = ua * ub * uc / s;
  const double c0 = std::sqrt(k2) * 4.0 * kPi * t.e[ia] * t.e[ib] * t.e[ic] / k2;
  const double r = r_num / s;
  return a_prime + (c0 * beta - r) * (c0 * (1.0 + a0) + r);
}

// Even sizes 2^a 3^b 5^c 7^d in [lo, hi], ascending.
std::vector<int> FriendlySizes(int lo, int hi) {
  std::vector<int> sizes;
  for (int v = FftFriendlyMesh(lo); v <= hi; v = FftFriendlyMesh(v + 1)) sizes.push_back(v);
  return sizes;
}

// Modelled time of one evaluation in ns, single thread, from kernel_benchmark on the development
// machine (2-core AMD EPYC Zen 5 VM, shared: minima of repeated runs, N = 8000 and 64000 at number
// density 0.1). Only ratios matter, and the model does not look at the thread count, so the
// tuned parameters never depend on it.
//  - Real space (EwaldRealSpace, BM_ErfcSum) per particle against x = n r_c^3, interpolated in
//    a table (cell overhead dominates below x ~ 10, ~17.5 ns per unit of x above); all pairs by
//    minimum image below 3 cells per side.
//  - Spreading and interpolation (BM_SpreadInterpolate) per particle by order, ~1.3x more once
//    the three fields outgrow the L2 cache, plus ~0.9 ns per mesh point (zeroing, ghost rows).
//  - One forward and three inverse FFTs with the k-space passes (BM_MeshFfts; RowFft and
//    ColumnFft): ~10 ns per point up to M = 64, +3 ns per doubling of M beyond (the fields
//    outgrow the caches; +-20 % between sizes).
// One model per instruction-set level the kernels run at (isa.h): the AVX-512 figures above, and
// for AVX2 (and baseline x86-64, which has no model of its own) the same tables times the ratio
// AVX2 / AVX-512 measured for each kernel in one run on the AVX-512 machine (GRANQ_BENCH_KERNELS
// =portable against the default): real space 1.42, 1.42, 1.42, 1.45, 1.40, 1.64, 1.59, 1.63 at
// the table's x (the first extrapolated), the stencils 1.0 (p = 3), 1.07, 1.18, 1.18 and 1.12
// (p = 7), the FFTs 1.35; all pairs (r_c = L/2, one cell) 4.3, where AVX-512 has a kernel of its
// own (BM_ErfcSum at N = 1000: 1.06 ms against 4.53). So a CPU of each kind tunes the same
// way every time (results stay reproducible), and an AVX2 one shifts work from the real space to
// the mesh.
// x = n r_c^3 of the real-space tables (BM_ErfcSum's cutoffs of 1.5 .. 5 mean spacings).
constexpr double kRealX[8] = {0.0, 3.375, 8.0, 15.6, 27.0, 42.9, 64.0, 125.0};

struct CostModel {
  double real_ns[8];  // at kRealX
  double real_slope;
  double stencil_ns[kPppmMaxOrder + 1];
  double fft_ns_per_point;           // up to M = 64
  double fft_ns_per_point_doubling;  // added per doubling of M beyond
  double all_pairs_scale;            // of the all-pairs costs below (AVX-512: 1)
};

constexpr CostModel kAvx512Model{
    .real_ns = {200.0, 220.0, 305.0, 500.0, 830.0, 1000.0, 1320.0, 2350.0},
    .real_slope = 17.5,
    .stencil_ns = {0.0, 30.0, 38.0, 48.0, 63.0, 79.0, 110.0, 147.0},
    .fft_ns_per_point = 10.0,
    .fft_ns_per_point_doubling = 3.0,
    .all_pairs_scale = 1.0};

constexpr CostModel kAvx2Model{
    .real_ns = {284.0, 312.0, 433.0, 725.0, 1162.0, 1640.0, 2100.0, 3830.0},
    .real_slope = 28.5,
    .stencil_ns = {0.0, 30.0, 38.0, 48.0, 67.0, 93.0, 130.0, 165.0},
    .fft_ns_per_point = 13.5,
    .fft_ns_per_point_doubling = 4.0,
    .all_pairs_scale = 4.3};

const CostModel& CostModelOf(IsaLevel isa) {
  return isa == IsaLevel::kV4 ? kAvx512Model : kAvx2Model;
}

struct Cost {
  double real, mesh;
  double total() const { return real + mesh; }
};

Cost ModelCost(const CostModel& model, Eigen::Index n, double length, double cutoff, int mesh,
               int order) {
  const double particles = static_cast<double>(n);
  const double volume = length * length * length;
  const double x = particles / volume * cutoff * cutoff * cutoff;
  double real;
  if (std::floor(length / cutoff) < 3) {
    // All pairs: ~1.5 ns per candidate, ~8 ns per pair inside r_c with AVX-512.
    real = model.all_pairs_scale * particles * (1.5 * particles + 8.0 * x * 4.0 * kPi / 3.0);
  } else if (x >= kRealX[7]) {
    real = particles * (model.real_ns[7] + model.real_slope * (x - kRealX[7]));
  } else {
    int i = 0;
    while (x > kRealX[i + 1]) ++i;
    const double f = (x - kRealX[i]) / (kRealX[i + 1] - kRealX[i]);
    real = particles * (model.real_ns[i] + f * (model.real_ns[i + 1] - model.real_ns[i]));
  }
  const double points = std::pow(static_cast<double>(mesh), 3);
  const double field_bytes = 24.0 * points;  // three fields
  const double cache = 1.0 + 0.3 * std::clamp(std::log2(field_bytes / 1048576.0) / 3.0, 0.0, 1.0);
  const double stencil = particles * model.stencil_ns[order] * cache + 0.9 * points;
  const double per_point = model.fft_ns_per_point +
                           model.fft_ns_per_point_doubling * std::max(0.0, std::log2(mesh / 64.0));
  return {.real = real, .mesh = stencil + per_point * points};
}

// DH's functional Q (units 1 / length) of a mesh M in a box L, summed over the whole mesh with
// octant and axis-permutation symmetry.
double ErrorFunctional(double length, int mesh, int order, double alpha) {
  const double h = length / mesh;
  const AliasTables t(length, mesh, order, alpha, AliasRange(alpha, h, 30.0, 1));
  const int half = mesh / 2;
  double q = 0.0;
  for (int a = 0; a <= half; ++a) {
    CheckStop();
    for (int b = a; b <= half; ++b) {
      for (int c = b; c <= half; ++c) {
        const int multiplicity = SignMultiplicity(a, mesh) * SignMultiplicity(b, mesh) *
                                 SignMultiplicity(c, mesh) * PermutationMultiplicity(a, b, c);
        q += multiplicity * ErrorTerm(t, a, b, c);
      }
    }
  }
  return std::max(q, 0.0) / (length * length * length);
}

// Mesh used by the tuner in place of M: Q = (1/V) sum_k Q_k is a Riemann sum, with k-spacing
// 2 pi / L, of a smooth integral over the Brillouin zone that depends on h, alpha and p only, so
// a mesh of M' = min(M, 40) points in a box of side M' h gives nearly the same Q at (40/M)^3 of
// the cost (pppm_test compares the two). The final choice is checked with the exact sum.
constexpr int kProxyMesh = 40;

// Q scales as 1 / length (lengths times lambda: Q / lambda), so Q(h, alpha, p) = alpha q_p(alpha
// h): one function of a = alpha h per order. The tuner reads it from a table of q_p on the proxy
// mesh, log-log interpolated at kShapePoints values of a from kShapeMin to kShapeMax, made once
// per process (~0.1 s); the final choice is checked with the exact sum.
constexpr int kShapePoints = 48;
constexpr double kShapeMin = 0.05, kShapeMax = 2.0;

double ShapeA(int i) {
  return kShapeMin * std::pow(kShapeMax / kShapeMin, i / (kShapePoints - 1.0));
}

// log q_p at ShapeA(i), for p = 1..7 ([p][i]).
const std::array<std::array<double, kShapePoints>, kPppmMaxOrder + 1>& ShapeTable() {
  static const auto table = [] {
    std::array<std::array<double, kShapePoints>, kPppmMaxOrder + 1> t{};
    for (int p = 1; p <= kPppmMaxOrder; ++p) {
      for (int i = 0; i < kShapePoints; ++i) {
        const double a = ShapeA(i);  // alpha = 1, h = a
        t[p][i] = std::log(std::max(ErrorFunctional(kProxyMesh * a, kProxyMesh, p, 1.0), 1e-300));
      }
    }
    return t;
  }();
  return table;
}

// The largest a = alpha h with alpha q_p(a) <= q_max (0 if none in the table).
double LargestAlphaH(int order, double q_max_over_alpha) {
  const auto& t = ShapeTable()[order];
  const double target = std::log(q_max_over_alpha);
  if (t[0] > target) return 0.0;
  int i = 0;
  while (i + 1 < kShapePoints && t[i + 1] <= target) ++i;
  if (i + 1 == kShapePoints) return kShapeMax;
  const double f = (target - t[i]) / (t[i + 1] - t[i]);
  return ShapeA(i) * std::pow(ShapeA(i + 1) / ShapeA(i), f);
}

}  // namespace

namespace pppm_detail {

double ErrorFunctionalOf(double length, int mesh, int order, double alpha) {
  return ErrorFunctional(length, mesh, order, alpha);
}

double AliasSum(int order, double x) {
  const auto poly = AliasPolynomial(order);
  const double y = std::pow(std::sin(x), 2);
  double v = 0.0;
  for (int l = order - 1; l >= 0; --l) v = v * y + poly[l];
  return v;
}

}  // namespace pppm_detail

int FftFriendlyMesh(int m) {
  for (int v = std::max(m, 2);; ++v) {
    // Multiples of 21 (126, 168, 210, ...) ran at 1.5-2.5x the per-point cost of their
    // neighbours with FFTW_ESTIMATE plans on the development machine.
    if (v % 2 != 0 || v % 21 == 0) continue;
    int r = v;
    for (int f : {2, 3, 5, 7})
      while (r % f == 0) r /= f;
    if (r == 1) return v;
  }
}

double PppmMeshError(double sum_q2, Eigen::Index n, double length, double alpha, int mesh,
                     int order) {
  if (n <= 0 || sum_q2 == 0.0) return 0.0;
  const double q = ErrorFunctional(length, mesh, order, alpha);
  return sum_q2 * std::sqrt(q / (static_cast<double>(n) * length * length * length));
}

PppmParameters TunePppm(double sum_q2, Eigen::Index n, double length, double absolute_error,
                        IsaLevel isa) {
  const CostModel& model = CostModelOf(isa);
  if (!(absolute_error > 0.0) || n <= 0 || !(length > 0.0)) {
    throw ConfigError("PPPM tuning needs particles, a box and a positive force error");
  }
  const double volume = length * length * length;
  const double particles = static_cast<double>(n);
  const double spacing = std::cbrt(volume / particles);
  auto mesh_error = [&](double alpha, int mesh, int order) {
    if (sum_q2 == 0.0) return 0.0;
    const double q = ErrorFunctional(length, mesh, order, alpha);
    return sum_q2 * std::sqrt(q / (particles * volume));
  };
  const std::vector<int> sizes = FriendlySizes(2, kMaxTunedMesh);
  PppmParameters best;
  double best_cost = std::numeric_limits<double>::infinity(), best_mesh_target = 0.0;
  // Real and mesh errors are independent, so they add in quadrature: a share of the variance
  // each. Cutoffs of 1.5 to 6 mean spacings keep the real-space work per particle fixed by the
  // density, so the whole step stays O(N log N) (mesh M^3 ~ N).
  for (const double real_share : {0.25, 0.35, 0.5, 0.65, 0.75}) {
    CheckStop();
    const double real_target = absolute_error * std::sqrt(real_share);
    const double mesh_target = absolute_error * std::sqrt(1.0 - real_share);
    double previous_cutoff = -1.0;
    for (int step = 0; step <= 45; ++step) {
      const double cutoff = std::min((1.5 + 0.1 * step) * spacing, 0.5 * length);
      if (cutoff == previous_cutoff) continue;
      previous_cutoff = cutoff;
      // Kolafa-Perram: dF_real = 2 sum q^2 / sqrt(N r_c V) exp(-alpha^2 r_c^2) = real_target.
      const double arg = 2.0 * sum_q2 / (real_target * std::sqrt(particles * cutoff * volume));
      const double alpha = std::sqrt(std::max(std::log(arg), 1.0)) / cutoff;
      // Mesh error sum q^2 sqrt(alpha q_p(alpha h) / (N V)) <= mesh_target.
      const double q_max =
          sum_q2 == 0.0 ? 1e300 : std::pow(mesh_target / sum_q2, 2) * particles * volume / alpha;
      for (int order = 3; order <= kPppmMaxOrder; ++order) {
        const double a_max = LargestAlphaH(order, q_max);
        if (a_max <= 0.0) continue;
        const double needed = std::max<double>(2 * order, length * alpha / a_max);
        if (needed > kMaxTunedMesh) continue;
        // The smallest friendly size that is fine enough, or a slightly larger one if the model
        // prefers it.
        const auto first = std::lower_bound(sizes.begin(), sizes.end(), std::ceil(needed));
        for (auto it = first; it != sizes.end() && *it <= 1.3 * *first; ++it) {
          // Work on one thread plus the time of real space and mesh side by side on two: the
          // choice must not depend on the thread count, and this one is good for both.
          const Cost parts = ModelCost(model, n, length, cutoff, *it, order);
          const double cost = parts.total() + std::max(parts.real, parts.mesh);
          if (cost < best_cost) {
            best_cost = cost;
            best_mesh_target = mesh_target;
            best = {.alpha = alpha, .cutoff = cutoff, .mesh = *it, .order = order};
          }
        }
      }
    }
  }
  if (best.mesh == 0) {
    throw ConfigError("PPPM: the requested accuracy needs a mesh above 512^3");
  }
  // The table is of the proxy sum: confirm with the exact one, refining the mesh if needed.
  while (mesh_error(best.alpha, best.mesh, best.order) > best_mesh_target) {
    if (best.mesh >= kMaxTunedMesh) {
      throw ConfigError("PPPM: the requested accuracy needs a mesh above 512^3");
    }
    best.mesh = FftFriendlyMesh(best.mesh + 1);
  }
  return best;
}

}  // namespace granq
