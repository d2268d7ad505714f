#include "granq/coulomb/pppm_coulomb.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "granq/coulomb/column_fft.h"
#include "granq/coulomb/ewald_coulomb.h"
#include "granq/coulomb/parallel_loop.h"
#include "granq/error.h"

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

// Smallest alias range mm >= minimum such that the first neglected alias, |k_m| >= (2mm + 1)
// pi / h anywhere in the Brillouin zone, has exp(-k_m^2 / 4 alpha^2) below exp(-exponent).
int AliasRange(double alpha, double h, double exponent, int minimum) {
  const double need = (2.0 * alpha * h * std::sqrt(exponent) / kPi - 1.0) / 2.0;
  return std::clamp(static_cast<int>(std::ceil(need)), minimum, 20);
}

// Per-axis factors of the aliasing sums for mesh index n = 0..M/2 (everything depends on |n|
// only) and alias m = -mm..mm: k_m = 2 pi (n + m M) / L, U^2 = sinc^{2p}(k_m h / 2),
// exp(-k_m^2 / 4 alpha^2), and the closed-form sum over all m of U^2.
struct AliasTables {
  AliasTables(double length, int mesh, int order, double alpha, int range)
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
  size_t At(int n, int m) const { return static_cast<size_t>(n) * width + (m + mm); }

  int mm, width, half;
  std::vector<double> k, u2, e, s;
};

// sign multiplicity of |n| on the mesh: +-n are distinct unless n = 0 or n = M/2 (M even).
int SignMultiplicity(int n, int mesh) { return (n == 0 || 2 * n == mesh) ? 1 : 2; }

// Distinct permutations of a sorted triple a <= b <= c.
int PermutationMultiplicity(int a, int b, int c) {
  if (a == b && b == c) return 1;
  if (a == b || b == c) return 3;
  return 6;
}

// DH eq. 31 with D = ik, R = -ik phi, for the mesh vector with index magnitudes (a, b, c):
//   G = sum_m U^2(k_m) (k.k_m) phi(k_m) / (k^2 [sum_m U^2(k_m)]^2).
// Also returns, in *self_difference, G(k) sum_m U^2(k_m) - sum_m phi(k_m): the mean mesh
// self-interaction of a charge at k minus the exact one (see ComputeInfluenceFunction).
double InfluenceFunction(const AliasTables& t, int a, int b, int c, double* self_difference) {
  const int mm = t.mm;
  const double kx = t.k[t.At(a, 0)], ky = t.k[t.At(b, 0)], kz = t.k[t.At(c, 0)];
  const double k2 = kx * kx + ky * ky + kz * kz;
  double numerator = 0.0, phi_sum = 0.0;
  for (int mx = -mm; mx <= mm; ++mx) {
    const size_t ix = t.At(a, mx);
    const double kmx = t.k[ix], ux = t.u2[ix], ex = t.e[ix];
    for (int my = -mm; my <= mm; ++my) {
      const size_t iy = t.At(b, my);
      const double kmy = t.k[iy];
      const double uxy = ux * t.u2[iy], exy = ex * t.e[iy];
      const double dot_xy = kx * kmx + ky * kmy, kxy2 = kmx * kmx + kmy * kmy;
      for (int mz = -mm; mz <= mm; ++mz) {
        const size_t iz = t.At(c, mz);
        const double kmz = t.k[iz];
        const double km2 = kxy2 + kmz * kmz;
        if (km2 == 0.0) continue;  // k = 0 itself: no term (tin-foil, background handled apart)
        const double e_over_k2 = exy * t.e[iz] / km2;
        numerator += uxy * t.u2[iz] * (dot_xy + kz * kmz) * e_over_k2;
        phi_sum += e_over_k2;
      }
    }
  }
  const double s = t.s[a] * t.s[b] * t.s[c];
  const double g = k2 == 0.0 ? 0.0 : 4.0 * kPi * numerator / (k2 * s * s);
  *self_difference = g * s - 4.0 * kPi * phi_sum;
  return g;
}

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
struct Cost {
  double real, mesh;
  double total() const { return real + mesh; }
};

Cost ModelCost(Eigen::Index n, double length, double cutoff, int mesh, int order) {
  constexpr double kRealX[] = {0.0, 3.375, 8.0, 15.6, 27.0, 42.9, 64.0, 125.0};
  constexpr double kRealNs[] = {200.0, 220.0, 305.0, 500.0, 830.0, 1000.0, 1320.0, 2350.0};
  constexpr double kRealSlope = 17.5;
  constexpr double kStencilNs[kPppmMaxOrder + 1] = {0.0,  30.0, 38.0,  48.0,
                                                    63.0, 79.0, 110.0, 147.0};
  const double particles = static_cast<double>(n);
  const double volume = length * length * length;
  const double x = particles / volume * cutoff * cutoff * cutoff;
  double real;
  if (std::floor(length / cutoff) < 3) {
    // All pairs: ~1.5 ns per candidate, ~8 ns per pair inside r_c.
    real = particles * (1.5 * particles + 8.0 * x * 4.0 * kPi / 3.0);
  } else if (x >= kRealX[7]) {
    real = particles * (kRealNs[7] + kRealSlope * (x - kRealX[7]));
  } else {
    int i = 0;
    while (x > kRealX[i + 1]) ++i;
    const double f = (x - kRealX[i]) / (kRealX[i + 1] - kRealX[i]);
    real = particles * (kRealNs[i] + f * (kRealNs[i + 1] - kRealNs[i]));
  }
  const double points = std::pow(static_cast<double>(mesh), 3);
  const double field_bytes = 24.0 * points;  // three fields
  const double cache = 1.0 + 0.3 * std::clamp(std::log2(field_bytes / 1048576.0) / 3.0, 0.0, 1.0);
  const double stencil = particles * kStencilNs[order] * cache + 0.9 * points;
  const double per_point = 10.0 + 3.0 * std::max(0.0, std::log2(mesh / 64.0));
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

// The pieces of M_p as polynomials in f, by the recursion M_1 = 1 on [0, 1),
//   M_n(x) = [x M_{n-1}(x) + (n - x) M_{n-1}(x - 1)] / (n - 1)   (de Boor):
// on the unit interval j (x = j + f), M_n = [(j + f) P_{n-1,j} + (n - j - f) P_{n-1,j-1}] / (n-1).
// Lane k holds the weight of mesh point first + k, the piece j = p - 1 - k; lanes >= p are 0.
WeightTable MakeWeightTable(int order) {
  std::array<std::array<double, kPppmMaxOrder + 1>, kPppmMaxOrder + 1> piece{}, next{};
  piece[0][0] = 1.0;  // [j][d]
  for (int n = 2; n <= order; ++n) {
    for (auto& row : next) row.fill(0.0);
    for (int j = 0; j < n; ++j) {
      for (int d = 0; d < n; ++d) {
        const double a = j < n - 1 ? piece[j][d] : 0.0;  // P_{n-1,j}, zero outside [0, n-1)
        const double a1 = j < n - 1 && d > 0 ? piece[j][d - 1] : 0.0;
        const double b = j > 0 ? piece[j - 1][d] : 0.0;  // P_{n-1,j-1}
        const double b1 = j > 0 && d > 0 ? piece[j - 1][d - 1] : 0.0;
        next[j][d] = (j * a + a1 + (n - j) * b - b1) / (n - 1);
      }
    }
    piece = next;
  }
  WeightTable table{};
  for (int k = 0; k < order; ++k) {
    for (int d = 0; d < order; ++d) table.c[d][k] = piece[order - 1 - k][d];
  }
  return table;
}

const WeightTable& WeightTableOf(int order) {
  static const std::array<WeightTable, kPppmMaxOrder + 1> tables = [] {
    std::array<WeightTable, kPppmMaxOrder + 1> t{};
    for (int p = 1; p <= kPppmMaxOrder; ++p) t[p] = MakeWeightTable(p);
    return t;
  }();
  return tables[order];
}

}  // namespace pppm_detail

namespace {

// Charge spreading and force interpolation, per range of slots. A stencil row is always 8
// consecutive doubles (weights beyond the order are zero; rows carry kGhosts extra points), so
// the z loop is one 8-wide vector operation. Compiled for AVX-512, AVX2 and baseline x86-64
// (target_clones), with the same arithmetic in every clone (no FMA contraction in the engine).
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

constexpr int kLanes = pppm_detail::kWeightLanes;

// Eight doubles as one value (GCC vector extension: one zmm, two ymm or four xmm registers, the
// same lane-wise operations in each), loaded and stored unaligned.
typedef double Lanes8 __attribute__((vector_size(8 * sizeof(double)), aligned(8)));
static_assert(kLanes == 8);

// pppm_detail::EvaluateWeights with the order known at compile time (the same operations).
template <int P>
[[gnu::always_inline]] inline void Weights(const pppm_detail::WeightTable& t, double f, Lanes8& w) {
  w = *reinterpret_cast<const Lanes8*>(t.c[P - 1]);
  for (int d = P - 2; d >= 0; --d) w = w * f + *reinterpret_cast<const Lanes8*>(t.c[d]);
}

// ((t0 + t1) + (t2 + t3)) + ((t4 + t5) + t6) and so on: a fixed pairwise order.
template <int P>
[[gnu::always_inline]] inline void TreeSum(const Lanes8* t, Lanes8& sum) {
  if constexpr (P == 1) {
    sum = t[0];
  } else {
    constexpr int kHalf = (P + 1) / 2;
    Lanes8 left, right;
    TreeSum<kHalf>(t, left);
    TreeSum<P - kHalf>(t + kHalf, right);
    sum = left + right;
  }
}

template <int P>
[[gnu::always_inline]] inline void SpreadRange(const SpreadArgs& a, int begin, int end) {
  const pppm_detail::WeightTable& table = pppm_detail::WeightTableOf(P);
  const int m = a.mesh;
  for (int s = begin; s < end; ++s) {
    Lanes8 wx, wy, wz;
    Weights<P>(table, a.offset[3 * s], wx);
    Weights<P>(table, a.offset[3 * s + 1], wy);
    Weights<P>(table, a.offset[3 * s + 2], wz);
    const int fx = a.first[3 * s], fy = a.first[3 * s + 1], fz = a.first[3 * s + 2];
    const double q = a.charge[s];
    for (int i = 0; i < P; ++i) {
      const int ix = fx + i < m ? fx + i : fx + i - m;
      double* plane = a.rho + static_cast<size_t>(ix) * a.plane_stride + fz;
      const double qx = q * wx[i];
      for (int j = 0; j < P; ++j) {
        const int iy = fy + j < m ? fy + j : fy + j - m;
        Lanes8* row = reinterpret_cast<Lanes8*>(plane + static_cast<size_t>(iy) * a.row_stride);
        const double qxy = qx * wy[j];
        *row = *row + qxy * wz;
      }
    }
  }
}

template <int P>
[[gnu::always_inline]] inline void InterpolateRange(const InterpolateArgs& a, int begin, int end) {
  const pppm_detail::WeightTable& table = pppm_detail::WeightTableOf(P);
  const int m = a.mesh;
  for (int s = begin; s < end; ++s) {
    Lanes8 wx, wy, wz;
    Weights<P>(table, a.offset[3 * s], wx);
    Weights<P>(table, a.offset[3 * s + 1], wy);
    Weights<P>(table, a.offset[3 * s + 2], wz);
    const int fx = a.first[3 * s], fy = a.first[3 * s + 1], fz = a.first[3 * s + 2];
    // Per plane, the P row terms are summed as a pairwise tree, then the planes in order: short
    // dependency chains (a running sum over all P^2 rows was latency-bound).
    int iy[P];
    for (int j = 0; j < P; ++j) iy[j] = fy + j < m ? fy + j : fy + j - m;
    Lanes8 sx = {}, sy = {}, sz = {};
    for (int i = 0; i < P; ++i) {
      const int ix = fx + i < m ? fx + i : fx + i - m;
      const size_t plane = static_cast<size_t>(ix) * a.plane_stride + fz;
      Lanes8 tx[P], ty[P], tz[P];
      for (int j = 0; j < P; ++j) {
        const size_t row = plane + static_cast<size_t>(iy[j]) * a.row_stride;
        const Lanes8 w = (wx[i] * wy[j]) * wz;
        tx[j] = w * *reinterpret_cast<const Lanes8*>(a.ex + row);
        ty[j] = w * *reinterpret_cast<const Lanes8*>(a.ey + row);
        tz[j] = w * *reinterpret_cast<const Lanes8*>(a.ez + row);
      }
      Lanes8 px, py, pz;
      TreeSum<P>(tx, px);
      TreeSum<P>(ty, py);
      TreeSum<P>(tz, pz);
      sx += px;
      sy += py;
      sz += pz;
    }
    auto sum = [](const Lanes8& v) {
      return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
    };
    const double q = a.charge[s];
    a.fx[s] = q * sum(sx);
    a.fy[s] = q * sum(sy);
    a.fz[s] = q * sum(sz);
  }
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void SpreadCharges(
    const SpreadArgs& a, int begin, int end) {
  switch (a.order) {
    case 1:
      SpreadRange<1>(a, begin, end);
      break;
    case 2:
      SpreadRange<2>(a, begin, end);
      break;
    case 3:
      SpreadRange<3>(a, begin, end);
      break;
    case 4:
      SpreadRange<4>(a, begin, end);
      break;
    case 5:
      SpreadRange<5>(a, begin, end);
      break;
    case 6:
      SpreadRange<6>(a, begin, end);
      break;
    default:
      SpreadRange<7>(a, begin, end);
      break;
  }
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void
InterpolateFields(const InterpolateArgs& a, int begin, int end) {
  switch (a.order) {
    case 1:
      InterpolateRange<1>(a, begin, end);
      break;
    case 2:
      InterpolateRange<2>(a, begin, end);
      break;
    case 3:
      InterpolateRange<3>(a, begin, end);
      break;
    case 4:
      InterpolateRange<4>(a, begin, end);
      break;
    case 5:
      InterpolateRange<5>(a, begin, end);
      break;
    case 6:
      InterpolateRange<6>(a, begin, end);
      break;
    default:
      InterpolateRange<7>(a, begin, end);
      break;
  }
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

// First mesh point of the stencil of a particle at mesh coordinate u (see AssignmentWeights).
inline int FirstPoint(int order, double u) {
  return static_cast<int>(std::floor(u - 0.5 * order)) + 1;
}

// Centred cardinal B-spline W_p (support p h): the particle at u touches the mesh points j with
// |u - j| < p/2. With t = u - p/2, f = t - floor t, the first such point is floor t + 1 and the
// weight of point first + k is M_p(f + p - 1 - k), M_p the B-spline on [0, p] (Essmann et al.,
// J. Chem. Phys. 103, 8577 (1995) eq. 4.1), a polynomial of degree p - 1 in f (WeightTable). Its
// Fourier transform is h sinc^p(k h / 2), the U(k) of the influence function.
int AssignmentWeights(int order, double u, double* w) {
  const double t = u - 0.5 * order;
  const double floor_t = std::floor(t);
  double lanes[kWeightLanes];
  EvaluateWeights(WeightTableOf(order), order, t - floor_t, lanes);
  for (int k = 0; k < order; ++k) w[k] = lanes[k];
  return static_cast<int>(floor_t) + 1;  // = FirstPoint(order, u): the same expression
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

PppmParameters TunePppm(double sum_q2, Eigen::Index n, double length, double absolute_error) {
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
          const Cost parts = ModelCost(n, length, cutoff, *it, order);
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

PppmCoulomb::PppmCoulomb(const PeriodicBox& box, Eigen::ArrayXd charges, double rms_force_error,
                         double force_scale, int threads)
    : box_(box), charge_(std::move(charges)), threads_(std::max(1, threads)) {
  sum_q2_ = charge_.square().sum();
  total_charge_ = charge_.sum();
  Configure(TunePppm(sum_q2_, charge_.size(), box_.length, rms_force_error));
  estimated_error_ = estimated_absolute_error_ / force_scale;
}

PppmCoulomb::PppmCoulomb(const PeriodicBox& box, Eigen::ArrayXd charges,
                         const PppmParameters& parameters, int threads)
    : box_(box), charge_(std::move(charges)), threads_(std::max(1, threads)) {
  sum_q2_ = charge_.square().sum();
  total_charge_ = charge_.sum();
  Configure(parameters);
}

PppmCoulomb::~PppmCoulomb() = default;

void PppmCoulomb::Configure(const PppmParameters& parameters) {
  if (!(parameters.cutoff > 0.0) || parameters.cutoff > 0.5 * box_.length * (1 + 1e-12) ||
      !(parameters.alpha > 0.0) || parameters.order < 1 || parameters.order > kPppmMaxOrder ||
      parameters.mesh < std::max(2, parameters.order) || parameters.mesh > 2048) {
    throw ConfigError("PPPM parameters out of range");
  }
  parameters_ = parameters;
  const Eigen::Index n = charge_.size();
  const int p = parameters.order;
  m_ = parameters.mesh;
  mz_ = m_ / 2 + 1;
  estimated_absolute_error_ = std::hypot(
      EwaldRealSpaceError(sum_q2_, n, box_.Volume(), parameters.alpha, parameters.cutoff),
      PppmMeshError(sum_q2_, n, box_.length, parameters.alpha, m_, p));

  // Without the tail the tuned energy of the 1000-particle equal-charge gas was off by 1e-3
  // relative at a requested force accuracy of 1e-3, with it by 3e-6 (pppm_test).
  background_tail_ =
      RealSpaceTailEnergy(total_charge_, box_.Volume(), parameters.alpha, parameters.cutoff);
  real_space_ =
      std::make_unique<EwaldRealSpace>(box_, n, parameters.alpha, parameters.cutoff, threads_);
  // x-planes are padded so that their stride is an odd multiple of 64 bytes: with a stride that
  // is a multiple of 4 KiB (M = 128, 256 for the spectrum) the x-columns of the FFT and the p
  // planes of a stencil all fall into one cache set, which made M = 256 ten times slower.
  row_stride_ = m_ + kGhosts + 1;  // one spare point: rows of M + 8 doubles
  const int plane_points = m_ * row_stride_;
  real_stride_ = plane_points + (8 - plane_points % 16 + 16) % 16;  // = 8 mod 16 doubles
  // Complex rows padded to whole batches of ColumnFft columns (the padding holds zeros).
  constexpr int kBatch = fft::ColumnFft::kColumns;
  complex_row_ = (mz_ + kBatch - 1) / kBatch * kBatch;
  complex_stride_ = m_ * complex_row_ + 4;  // = 4 mod 8 complex
  // Charge spreading in chunks of consecutive x-planes (by the first plane of the stencil), an
  // even number of them, each >= p - 1 planes wide: a chunk's stencils reach into the next chunk
  // only, so the even chunks run in parallel, then the odd ones, and every mesh point adds its
  // charges in the same order whatever the thread count. Below two such chunks, one.
  {
    const int width = std::max(p - 1, 1);
    int chunks = 2 * (m_ / (2 * width));
    if (chunks < 2) chunks = 1;
    spread_chunk_.resize(chunks + 1);
    for (int c = 0; c <= chunks; ++c) spread_chunk_[c] = c * m_ / chunks;
  }
  const size_t real_size = static_cast<size_t>(m_) * real_stride_;
  const size_t complex_size = static_cast<size_t>(m_) * complex_stride_;
  for (auto& f : field_) f = fftw::RealBuffer(real_size);
  rho_k_ = fftw::ComplexBuffer(complex_size);
  scratch_k_ = fftw::ComplexBuffer(complex_size);
  // A 3D DFT is 1D DFTs along z of every row (r2c/c2r, FFTW), then along y and along x of every
  // column, in batches of eight adjacent columns (ColumnFft, or FFTW for mesh sizes that are odd
  // or have other prime factors). Every plane, row batch and column batch uses the same plan
  // whichever thread runs it, so the result does not depend on the thread count.
  const int plane_real = real_stride_, plane_complex = complex_stride_;
  const int columns = m_ * complex_row_;
  own_fft_ = m_ % 2 == 0 && m_ >= kBatch && fft::ColumnFft::Supported(m_);
  auto same_alignment = [](auto* base, int count, int step) {
    const int a = fftw_alignment_of(reinterpret_cast<double*>(base));
    for (int i = 1; i < count; ++i) {
      if (fftw_alignment_of(reinterpret_cast<double*>(base + static_cast<size_t>(i) * step)) != a)
        return false;
    }
    return true;
  };
  const bool planes_aligned = same_alignment(field_[0].data(), m_, plane_real) &&
                              same_alignment(rho_k_.data(), m_, plane_complex) &&
                              same_alignment(scratch_k_.data(), m_, plane_complex);
  const unsigned plane_flags = FFTW_ESTIMATE | (planes_aligned ? 0u : FFTW_UNALIGNED);
  if (own_fft_) {
    // Batches of the x pass: (row y, eight columns z) with z < M/2 + 1.
    const int row_batches = (mz_ + kBatch - 1) / kBatch;
    column_block_ = kBatch;
    column_batches_ = m_ * row_batches;
    column_first_.resize(column_batches_);
    for (int b = 0; b < column_batches_; ++b) {
      column_first_[b] = (b / row_batches) * complex_row_ + (b % row_batches) * kBatch;
    }
    row_fft_ = fft::RowFft(m_);
    fft_forward_ = fft::ColumnFft(m_, FFTW_FORWARD);
    fft_backward_ = fft::ColumnFft(m_, FFTW_BACKWARD);
    fft_work_.clear();
    const size_t work = std::max(row_fft_.work_doubles(), fft_forward_.work_doubles());
    for (int t = 0; t < threads_; ++t) fft_work_.emplace_back(work);
  } else {
    // Columns go in batches of kColumnBlock consecutive (y, z) indices (the last batch holds
    // the rest): batches then start 512 bytes apart, at the plane's SIMD alignment, which
    // FFTW's new-array execute needs (FFTW_UNALIGNED made the column pass 2-3x slower).
    column_block_ = std::min(kColumnBlock, columns);
    column_batches_ = (columns + column_block_ - 1) / column_block_;
    column_first_.resize(column_batches_);
    for (int b = 0; b < column_batches_; ++b) column_first_[b] = b * column_block_;
    const int rest = columns - (column_batches_ - 1) * column_block_;
    const bool columns_aligned = same_alignment(rho_k_.data(), column_batches_, column_block_) &&
                                 same_alignment(scratch_k_.data(), column_batches_, column_block_);
    const unsigned column_flags = FFTW_ESTIMATE | (columns_aligned ? 0u : FFTW_UNALIGNED);
    plane_forward_ = fftw::Plan::RealToComplex2d(m_, m_, row_stride_, complex_row_,
                                                 field_[0].data(), rho_k_.data(), plane_flags);
    // FFTW_DESTROY_INPUT is the default for c2r; the scratch spectrum is rebuilt every time.
    plane_backward_ = fftw::Plan::ComplexToReal2d(m_, m_, row_stride_, complex_row_,
                                                  scratch_k_.data(), field_[0].data(), plane_flags);
    column_forward_ = fftw::Plan::ManyComplex1d(m_, column_block_, plane_complex, 1, rho_k_.data(),
                                                FFTW_FORWARD, column_flags);
    column_backward_ = fftw::Plan::ManyComplex1d(m_, column_block_, plane_complex, 1,
                                                 scratch_k_.data(), FFTW_BACKWARD, column_flags);
    if (rest != column_block_) {
      column_forward_rest_ = fftw::Plan::ManyComplex1d(m_, rest, plane_complex, 1, rho_k_.data(),
                                                       FFTW_FORWARD, column_flags);
      column_backward_rest_ = fftw::Plan::ManyComplex1d(
          m_, rest, plane_complex, 1, scratch_k_.data(), FFTW_BACKWARD, column_flags);
    }
  }
  // ik operator: k = 2 pi n / L with n in (-M/2, M/2]; the Nyquist mode n = M/2 is its own
  // conjugate partner, so an odd derivative there must vanish for the transform to be real.
  k_derivative_.resize(m_);
  for (int i = 0; i < m_; ++i) {
    const int s = i <= m_ / 2 ? i : i - m_;
    k_derivative_[i] = (2 * i == m_) ? 0.0 : 2.0 * kPi * s / box_.length;
  }
  ComputeInfluenceFunction();
  // Per column (y, z): the y and z derivative factors and the weight of the mode in E_mesh (the
  // half spectrum stores n_z >= 0: interior n_z count twice, n_z = 0 and Nyquist once).
  column_ky_.resize(columns);
  column_kz_.resize(columns);
  column_weight_.resize(columns);
  for (int col = 0; col < columns; ++col) {
    const int iy = col / complex_row_, iz = col % complex_row_;
    const bool mode = iz < mz_;  // not padding
    column_ky_[col] = mode ? k_derivative_[iy] : 0.0;
    column_kz_[col] = mode ? k_derivative_[iz] : 0.0;
    column_weight_[col] = !mode ? 0.0 : (iz == 0 || 2 * iz == m_) ? 1.0 : 2.0;
  }
  batch_energy_.assign(column_batches_, 0.0);
  first_.assign(static_cast<size_t>(n) * 3, 0);
  offset_.assign(static_cast<size_t>(n) * 3, 0.0);
  bucket_start_.assign(static_cast<size_t>(m_) * m_ + 1, 0);
  bucket_cursor_.assign(static_cast<size_t>(m_) * m_, 0);
  bucket_order_.assign(n, 0);
  slot_of_.assign(n, 0);
  for (auto& f : mesh_force_) f.assign(n, 0.0);
  line_of_.assign(n, 0);
  // Lines (x, y) in the order chunk, y tile of kTile rows, x, y: a chunk's lines stay
  // consecutive (rank of (x, 0) is x M for the first x of a chunk), and consecutive particles
  // touch ~(chunk + p) x (kTile + p) rows of the mesh, which stay in the L2 cache.
  constexpr int kTile = 8;
  line_rank_.resize(static_cast<size_t>(m_) * m_);
  {
    int rank = 0;
    for (size_t c = 0; c + 1 < spread_chunk_.size(); ++c) {
      for (int y0 = 0; y0 < m_; y0 += kTile) {
        for (int x = spread_chunk_[c]; x < spread_chunk_[c + 1]; ++x) {
          for (int y = y0; y < std::min(m_, y0 + kTile); ++y) line_rank_[x * m_ + y] = rank++;
        }
      }
    }
  }
  sorted_charge_.assign(n, 0.0);
}

void PppmCoulomb::ComputeInfluenceFunction() {
  const int half = m_ / 2;
  const double h = box_.length / m_;
  // Aliases until the first neglected one has exp(-k_m^2 / 4 alpha^2) < e^-40 ~ 4e-18 anywhere
  // in the zone (its U^2 is smaller still): |m| <= 1 for alpha h <= 0.74, |m| <= 2 up to 1.24,
  // which covers every tuned setting (alpha h ~ 0.3-0.6); the denominator sum_m U^2 is exact.
  const AliasTables t(box_.length, m_, parameters_.order, parameters_.alpha,
                      AliasRange(parameters_.alpha, h, 40.0, 1));
  // G depends on |n_x|, |n_y|, |n_z| and is symmetric under their permutation: compute each
  // sorted triple once (fixed arithmetic per entry, so the thread count does not matter).
  const size_t side = half + 1;
  std::vector<double> table(side * side * side);
  std::vector<double> self_partial(side, 0.0);
  auto at = [&](int a, int b, int c) { return (static_cast<size_t>(a) * side + b) * side + c; };
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads_)
  for (int a = 0; a <= half; ++a) {
    double self = 0.0;
    for (int b = a; b <= half; ++b) {
      for (int c = b; c <= half; ++c) {
        double self_difference;
        const double g = InfluenceFunction(t, a, b, c, &self_difference);
        self += SignMultiplicity(a, m_) * SignMultiplicity(b, m_) * SignMultiplicity(c, m_) *
                PermutationMultiplicity(a, b, c) * self_difference;
        for (const auto& [i, j, k] :
             {std::array{a, b, c}, std::array{a, c, b}, std::array{b, a, c}, std::array{b, c, a},
              std::array{c, a, b}, std::array{c, b, a}})
          table[at(i, j, k)] = g;
      }
    }
    self_partial[a] = self;
  }
  // The mesh energy contains each charge's interaction with itself, on average (over its
  // position in a cell, <|sum_r W(x - r) e^{-ik.r}|^2> = sum_m U^2(k_m))
  //   (q^2 / 2V) sum_{k != 0} G(k) sum_m U^2(k_m),
  // where the Ewald sum has (q^2 / 2V) sum_{k' != 0} phi(k') over all reciprocal vectors, which
  // the self term -alpha q^2 / sqrt(pi) is built to cancel. The optimal G for forces does not
  // make the two equal (Ballenegger, Cerda & Holm, J. Chem. Theory Comput. 8, 936 (2012),
  // sec. 4), so the difference is removed as a constant: it changes no force.
  double self_sum = 0.0;
  for (double v : self_partial) self_sum += v;
  self_energy_shift_ = -sum_q2_ * self_sum / (2.0 * box_.Volume());

  const double inv_volume = 1.0 / box_.Volume();
  influence_.assign(static_cast<size_t>(m_) * m_ * complex_row_, 0.0);
  auto magnitude = [&](int i) { return i <= half ? i : m_ - i; };
  for (int ix = 0; ix < m_; ++ix) {
    for (int iy = 0; iy < m_; ++iy) {
      for (int iz = 0; iz < mz_; ++iz) {
        influence_[(static_cast<size_t>(ix) * m_ + iy) * complex_row_ + iz] =
            table[at(magnitude(ix), magnitude(iy), iz)] * inv_volume;
      }
    }
  }
}

double PppmCoulomb::ComputeForces(const Eigen::ArrayX3d& position, Eigen::ArrayX3d& force) {
  const Eigen::Index n = position.rows();
  if (n != charge_.size()) throw Error("PPPM solver built for another particle count");
  force.setZero(n, 3);
  double real_energy = 0.0, mesh_energy = 0.0;
  if (threads_ > 1) {
    // Real space and mesh as tasks of one parallel region (parallel_loop.h): one thread walks
    // the mesh phases while the real-space task and the loops of both run on whichever thread
    // is free. Every loop iteration computes the same thing on any thread, so the result is the
    // same as on one.
#pragma omp parallel num_threads(threads_) shared(real_energy, mesh_energy)
#pragma omp single
    {
      tasks_ = true;
#pragma omp task shared(real_energy)
      real_energy = real_space_->AddForces(position, charge_, force, true);
      mesh_energy = MeshForces(position);
#pragma omp taskwait
      tasks_ = false;
    }
  } else {
    real_energy = real_space_->AddForces(position, charge_, force);
    mesh_energy = MeshForces(position);
  }
  AddMeshForces(force);
  const double alpha = parameters_.alpha;
  const double self_energy = -alpha / std::sqrt(kPi) * sum_q2_;
  const double background =
      -kPi * total_charge_ * total_charge_ / (2.0 * box_.Volume() * alpha * alpha);
  return real_energy + mesh_energy + self_energy + background + background_tail_ +
         self_energy_shift_;
}

void PppmCoulomb::AssignCharges(const Eigen::ArrayX3d& position) {
  const int n = static_cast<int>(position.rows());
  const int p = parameters_.order, m = m_;
  const double scale = m / box_.length;
  auto wrap = [m](int f) {
    f %= m;
    return f < 0 ? f + m : f;
  };
  // Stable counting sort by the first (x, y) mesh line of each stencil, lines in line_rank_
  // order: the particles of a spreading chunk are contiguous, and consecutive particles write and
  // read neighbouring mesh rows. Stencils, offsets and charges are then stored in this order
  // (slot s), so that spreading and interpolation stream through them.
  std::fill(bucket_start_.begin(), bucket_start_.end(), 0);
  for (int i = 0; i < n; ++i) {
    const int fx = wrap(pppm_detail::FirstPoint(p, position(i, 0) * scale));
    const int fy = wrap(pppm_detail::FirstPoint(p, position(i, 1) * scale));
    line_of_[i] = line_rank_[fx * m + fy];
    ++bucket_start_[line_of_[i] + 1];
  }
  const int lines = m * m;
  for (int b = 0; b < lines; ++b) bucket_start_[b + 1] += bucket_start_[b];
  std::copy(bucket_start_.begin(), bucket_start_.end() - 1, bucket_cursor_.begin());
  for (int i = 0; i < n; ++i) {
    const int slot = bucket_cursor_[line_of_[i]]++;
    bucket_order_[slot] = i;
    slot_of_[i] = slot;
  }

  int* first = first_.data();
  double* offset = offset_.data();
  const int* order = bucket_order_.data();
  const double half_order = 0.5 * p;
  double* rho = field_[0].data();
  const size_t plane_stride = real_stride_;
  const int chunks = static_cast<int>(spread_chunk_.size()) - 1;
  const SpreadArgs args{.mesh = m,
                        .order = p,
                        .row_stride = row_stride_,
                        .plane_stride = real_stride_,
                        .first = first,
                        .offset = offset,
                        .charge = sorted_charge_.data(),
                        .rho = rho};
  constexpr int kBlock = 512;
  // Offsets and the zeroed mesh in one loop (independent work: fewer tasks).
  const int blocks = (n + kBlock - 1) / kBlock;
  ParallelFor(
      tasks_, threads_, blocks + m, Schedule::kStatic,
      [&](int item) {
        if (item >= blocks) {
          const int ix = item - blocks;
          std::fill(rho + ix * plane_stride, rho + (ix + 1) * plane_stride, 0.0);
          return;
        }
        for (int s = item * kBlock; s < std::min(n, (item + 1) * kBlock); ++s) {
          const int i = order[s];
          for (int d = 0; d < 3; ++d) {
            const double t = position(i, d) * scale - half_order;  // as in FirstPoint
            const double floor_t = std::floor(t);
            first[3 * s + d] = wrap(static_cast<int>(floor_t) + 1);
            offset[3 * s + d] = t - floor_t;
          }
          sorted_charge_[s] = charge_[i];
        }
      },
      8);
  // Even chunks, then odd ones (see spread_chunk_); each chunk's particles in slot order.
  for (int parity = 0; parity < 2; ++parity) {
    ParallelFor(tasks_, threads_, (chunks - parity + 1) / 2, Schedule::kDynamic, [&](int j) {
      const int c = parity + 2 * j;
      SpreadCharges(args, bucket_start_[spread_chunk_[c] * m],
                    bucket_start_[spread_chunk_[c + 1] * m]);  // rank of (x, 0) = x M
    });
  }
  // The ghost points of every row back onto the points they repeat.
  ParallelFor(
      tasks_, threads_, m, Schedule::kStatic,
      [&](int ix) {
        double* plane = rho + ix * plane_stride;
        for (int iy = 0; iy < m; ++iy) {
          double* row = plane + static_cast<size_t>(iy) * row_stride_;
          for (int g = 0; g < kGhosts; ++g) row[g % m] += row[m + g];
        }
      },
      32);
}

double PppmCoulomb::ForwardTransform() {
  constexpr int kBatch = fft::ColumnFft::kColumns;
  const int m = m_, plane_real = real_stride_, plane_complex = complex_stride_;
  const int batches = column_batches_;
  const size_t plane_modes = static_cast<size_t>(m_) * complex_row_;
  const int columns = m_ * complex_row_;
  double* in = field_[0].data();
  fftw_complex* out = rho_k_.data();
  const double* g = influence_.data();
  const double* weight = column_weight_.data();
  auto work_buffer = [&] { return own_fft_ ? fft_work_[omp_get_thread_num()].data() : nullptr; };
  ParallelFor(tasks_, threads_, m, Schedule::kStatic, [&](int ix) {
    double* work = work_buffer();
    fftw_complex* plane = out + static_cast<size_t>(ix) * plane_complex;
    double* rows = in + static_cast<size_t>(ix) * plane_real;
    if (own_fft_) {
      // Groups of eight rows (the last one overlapping the previous when 8 does not divide
      // M: those rows are computed twice, identically).
      for (int y = 0; y < m; y += kBatch) {
        const int y0 = std::min(y, m - kBatch);
        row_fft_.Forward(rows + static_cast<size_t>(y0) * row_stride_, row_stride_,
                         plane + static_cast<size_t>(y0) * complex_row_, complex_row_, work);
      }
      for (int z = 0; z < mz_; z += kBatch) fft_forward_.Execute(plane + z, complex_row_, work);
    } else {
      plane_forward_.ExecuteR2c(rows, plane);
    }
  });
  // Each batch of columns: the x transforms, then, while it is in cache, the influence function,
  // E_mesh = (1 / 2V) sum_k G |Q^|^2 over the full spectrum, and Q^ *= G / V (once for the three
  // field components).
  ParallelFor(tasks_, threads_, batches, Schedule::kStatic, [&](int b) {
    double* work = work_buffer();
    const int first = column_first_[b], count = std::min(column_block_, columns - first);
    fftw_complex* column = out + first;
    if (own_fft_) {
      batch_energy_[b] = fft_forward_.ExecuteInfluence(column, plane_complex, g + first,
                                                       plane_modes, weight + first, work);
      return;
    }
    (count == column_block_ ? column_forward_ : column_forward_rest_).ExecuteDft(column, column);
    double e = 0.0;
    for (int ix = 0; ix < m; ++ix) {
      fftw_complex* c = out + static_cast<size_t>(ix) * plane_complex + first;
      const double* gk = g + ix * plane_modes + first;
      const double* w = weight + first;
      for (int j = 0; j < count; ++j) {
        e += w[j] * gk[j] * (c[j][0] * c[j][0] + c[j][1] * c[j][1]);
        c[j][0] *= gk[j];
        c[j][1] *= gk[j];
      }
    }
    batch_energy_[b] = e;
  });
  double energy = 0.0;
  for (int b = 0; b < batches; ++b) energy += batch_energy_[b];
  return 0.5 * energy;
}

// E_a = c2r[(-i k_a) G Q^ / V]: one of three backward transforms (ik differentiation). Each
// batch of columns gets its derivative and x transforms in one go, then the planes.
void PppmCoulomb::FieldComponent(int d) {
  constexpr int kBatch = fft::ColumnFft::kColumns;
  const int m = m_, plane_real = real_stride_, plane_complex = complex_stride_;
  const int batches = column_batches_;
  const int columns = m_ * complex_row_;
  const fftw_complex* rho_k = rho_k_.data();
  fftw_complex* scratch = scratch_k_.data();
  double* field = field_[d].data();
  const double* kd = k_derivative_.data();
  const double* kcol = d == 1 ? column_ky_.data() : column_kz_.data();
  auto work_buffer = [&] { return own_fft_ ? fft_work_[omp_get_thread_num()].data() : nullptr; };
  ParallelFor(tasks_, threads_, batches, Schedule::kStatic, [&](int b) {
    double* work = work_buffer();
    const int first = column_first_[b], count = std::min(column_block_, columns - first);
    if (own_fft_) {
      fft_backward_.ExecuteDerivative(rho_k + first, scratch + first, plane_complex,
                                      d == 0 ? kd : nullptr, kcol + first, work);
      return;
    }
    for (int ix = 0; ix < m; ++ix) {
      const size_t offset = static_cast<size_t>(ix) * plane_complex + first;
      const fftw_complex* c = rho_k + offset;
      fftw_complex* o = scratch + offset;
      if (d == 0) {
        const double k = kd[ix];
        for (int j = 0; j < count; ++j) {
          o[j][0] = k * c[j][1];  // (-i k)(re + i im) = k im - i k re
          o[j][1] = -k * c[j][0];
        }
      } else {
        const double* k = kcol + first;
        for (int j = 0; j < count; ++j) {
          o[j][0] = k[j] * c[j][1];
          o[j][1] = -k[j] * c[j][0];
        }
      }
    }
    fftw_complex* column = scratch + first;
    (count == column_block_ ? column_backward_ : column_backward_rest_).ExecuteDft(column, column);
  });
  ParallelFor(tasks_, threads_, m, Schedule::kStatic, [&](int ix) {
    double* work = work_buffer();
    double* plane = field + static_cast<size_t>(ix) * plane_real;
    fftw_complex* spectrum = scratch + static_cast<size_t>(ix) * plane_complex;
    if (own_fft_) {
      for (int z = 0; z < mz_; z += kBatch) {
        fft_backward_.Execute(spectrum + z, complex_row_, work);
      }
      for (int y = 0; y < m; y += kBatch) {
        const int y0 = std::min(y, m - kBatch);
        row_fft_.Backward(spectrum + static_cast<size_t>(y0) * complex_row_, complex_row_,
                          plane + static_cast<size_t>(y0) * row_stride_, row_stride_, work);
      }
    } else {
      plane_backward_.ExecuteC2r(spectrum, plane);
    }
    // Ghost points: the periodic images the interpolation stencils read past the row end.
    for (int iy = 0; iy < m; ++iy) {
      double* row = plane + static_cast<size_t>(iy) * row_stride_;
      for (int g = 0; g < kGhosts; ++g) row[m + g] = row[g % m];
    }
  });
}

void PppmCoulomb::InterpolateForces() {
  const int n = static_cast<int>(charge_.size());
  const InterpolateArgs args{.mesh = m_,
                             .order = parameters_.order,
                             .row_stride = row_stride_,
                             .plane_stride = real_stride_,
                             .first = first_.data(),
                             .offset = offset_.data(),
                             .charge = sorted_charge_.data(),
                             .ex = field_[0].data(),
                             .ey = field_[1].data(),
                             .ez = field_[2].data(),
                             .fx = mesh_force_[0].data(),
                             .fy = mesh_force_[1].data(),
                             .fz = mesh_force_[2].data()};
  // In slot order (see AssignCharges): consecutive particles read the same few mesh rows of the
  // three fields, which stay in cache. Each particle's force is its own, kept by slot and then
  // added by particle index (so that no two threads write to one cache line): any split is fine.
  constexpr int kBlock = 256;
  const int blocks = (n + kBlock - 1) / kBlock;
  ParallelFor(tasks_, threads_, blocks, Schedule::kStatic,
              [&](int b) { InterpolateFields(args, b * kBlock, std::min(n, (b + 1) * kBlock)); });
}

double PppmCoulomb::MeshForces(const Eigen::ArrayX3d& position) {
  AssignCharges(position);
  const double energy = ForwardTransform();
  for (int d = 0; d < 3; ++d) FieldComponent(d);
  InterpolateForces();
  return energy;
}

void PppmCoulomb::AddMeshForces(Eigen::ArrayX3d& force) const {
  const int n = static_cast<int>(force.rows());
  const int* slot_of = slot_of_.data();
  double* out[3] = {&force(0, 0), &force(0, 1), &force(0, 2)};
  const double* f[3] = {mesh_force_[0].data(), mesh_force_[1].data(), mesh_force_[2].data()};
  constexpr int kBlock = 4096;
  ParallelFor(false, threads_, (n + kBlock - 1) / kBlock, Schedule::kStatic, [&](int b) {
    for (int i = b * kBlock; i < std::min(n, (b + 1) * kBlock); ++i) {
      for (int d = 0; d < 3; ++d) out[d][i] += f[d][slot_of[i]];
    }
  });
}

CoulombParameters PppmCoulomb::Parameters() const {
  return {.method = "pppm",
          .splitting = parameters_.alpha,
          .real_cutoff = parameters_.cutoff,
          .mesh = parameters_.mesh,
          .assignment_order = parameters_.order,
          .estimated_error = estimated_error_};
}

}  // namespace granq
