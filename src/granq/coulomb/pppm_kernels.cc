// The B-spline weight tables and the spreading and interpolation kernels (pppm_kernels.h).
#include "granq/coulomb/pppm_kernels.h"

#include <array>
#include <cmath>
#include <cstddef>

#include "granq/coulomb/simd_vector.h"

namespace granq::pppm_detail {
namespace {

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

}  // namespace

const WeightTable& WeightTableOf(int order) {
  static const std::array<WeightTable, kPppmMaxOrder + 1> tables = [] {
    std::array<WeightTable, kPppmMaxOrder + 1> t{};
    for (int p = 1; p <= kPppmMaxOrder; ++p) t[p] = MakeWeightTable(p);
    return t;
  }();
  return tables[order];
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

namespace {

constexpr int kLanes = kWeightLanes;

// Eight lanes (a stencil row of 8 doubles) as 8 / W registers of the level (simd_vector.h).
template <int W>
using Lanes8 = simd::Octet<W>;
static_assert(kLanes == 8);

// EvaluateWeights with the order known at compile time (the same operations).
template <int P, int W>
[[gnu::always_inline]] inline void Weights(const WeightTable& t, double f, Lanes8<W>& w) {
  w = Lanes8<W>::Load(t.c[P - 1]);
  for (int d = P - 2; d >= 0; --d) w = w * f + Lanes8<W>::Load(t.c[d]);
}

// ((t0 + t1) + (t2 + t3)) + ((t4 + t5) + t6) and so on: a fixed pairwise order.
template <int P, int W>
[[gnu::always_inline]] inline void TreeSum(const Lanes8<W>* t, Lanes8<W>& sum) {
  if constexpr (P == 1) {
    sum = t[0];
  } else {
    constexpr int kHalf = (P + 1) / 2;
    Lanes8<W> left, right;
    TreeSum<kHalf, W>(t, left);
    TreeSum<P - kHalf, W>(t + kHalf, right);
    sum = left + right;
  }
}

template <int P, int W>
[[gnu::always_inline]] inline void SpreadRange(const SpreadArgs& a, int begin, int end) {
  const WeightTable& table = WeightTableOf(P);
  const int m = a.mesh;
  for (int s = begin; s < end; ++s) {
    Lanes8<W> wx, wy, wz;
    Weights<P, W>(table, a.offset[3 * s], wx);
    Weights<P, W>(table, a.offset[3 * s + 1], wy);
    Weights<P, W>(table, a.offset[3 * s + 2], wz);
    const int fx = a.first[3 * s], fy = a.first[3 * s + 1], fz = a.first[3 * s + 2];
    const double q = a.charge[s];
    for (int i = 0; i < P; ++i) {
      const int ix = fx + i < m ? fx + i : fx + i - m;
      double* plane = a.rho + static_cast<size_t>(ix) * a.plane_stride + fz;
      const double qx = q * wx[i];
      for (int j = 0; j < P; ++j) {
        const int iy = fy + j < m ? fy + j : fy + j - m;
        double* row = plane + static_cast<size_t>(iy) * a.row_stride;
        const double qxy = qx * wy[j];
        (Lanes8<W>::Load(row) + qxy * wz).Store(row);
      }
    }
  }
}

template <int P, int W>
[[gnu::always_inline]] inline void InterpolateRange(const InterpolateArgs& a, int begin, int end) {
  const WeightTable& table = WeightTableOf(P);
  const int m = a.mesh;
  for (int s = begin; s < end; ++s) {
    Lanes8<W> wx, wy, wz;
    Weights<P, W>(table, a.offset[3 * s], wx);
    Weights<P, W>(table, a.offset[3 * s + 1], wy);
    Weights<P, W>(table, a.offset[3 * s + 2], wz);
    const int fx = a.first[3 * s], fy = a.first[3 * s + 1], fz = a.first[3 * s + 2];
    // Per plane, the P row terms are summed as a pairwise tree, then the planes in order: short
    // dependency chains (a running sum over all P^2 rows was latency-bound).
    int iy[P];
    for (int j = 0; j < P; ++j) iy[j] = fy + j < m ? fy + j : fy + j - m;
    Lanes8<W> sx = {}, sy = {}, sz = {};
    for (int i = 0; i < P; ++i) {
      const int ix = fx + i < m ? fx + i : fx + i - m;
      const size_t plane = static_cast<size_t>(ix) * a.plane_stride + fz;
      Lanes8<W> tx[P], ty[P], tz[P];
      for (int j = 0; j < P; ++j) {
        const size_t row = plane + static_cast<size_t>(iy[j]) * a.row_stride;
        const Lanes8<W> w = (wx[i] * wy[j]) * wz;
        tx[j] = w * Lanes8<W>::Load(a.ex + row);
        ty[j] = w * Lanes8<W>::Load(a.ey + row);
        tz[j] = w * Lanes8<W>::Load(a.ez + row);
      }
      Lanes8<W> px, py, pz;
      TreeSum<P, W>(tx, px);
      TreeSum<P, W>(ty, py);
      TreeSum<P, W>(tz, pz);
      sx += px;
      sy += py;
      sz += pz;
    }
    const double q = a.charge[s];
    a.fx[s] = q * sx.PairwiseSum();
    a.fy[s] = q * sy.PairwiseSum();
    a.fz[s] = q * sz.PairwiseSum();
  }
}

template <int W>
[[gnu::always_inline]] inline void SpreadBody(const SpreadArgs& a, int begin, int end) {
  switch (a.order) {
    case 1:
      SpreadRange<1, W>(a, begin, end);
      break;
    case 2:
      SpreadRange<2, W>(a, begin, end);
      break;
    case 3:
      SpreadRange<3, W>(a, begin, end);
      break;
    case 4:
      SpreadRange<4, W>(a, begin, end);
      break;
    case 5:
      SpreadRange<5, W>(a, begin, end);
      break;
    case 6:
      SpreadRange<6, W>(a, begin, end);
      break;
    default:
      SpreadRange<7, W>(a, begin, end);
      break;
  }
}

template <int W>
[[gnu::always_inline]] inline void InterpolateBody(const InterpolateArgs& a, int begin, int end) {
  switch (a.order) {
    case 1:
      InterpolateRange<1, W>(a, begin, end);
      break;
    case 2:
      InterpolateRange<2, W>(a, begin, end);
      break;
    case 3:
      InterpolateRange<3, W>(a, begin, end);
      break;
    case 4:
      InterpolateRange<4, W>(a, begin, end);
      break;
    case 5:
      InterpolateRange<5, W>(a, begin, end);
      break;
    case 6:
      InterpolateRange<6, W>(a, begin, end);
      break;
    default:
      InterpolateRange<7, W>(a, begin, end);
      break;
  }
}

}  // namespace

// Each level with its register width (simd_vector.h).
GRANQ_ISA_WIDTH_VARIANTS(void, SpreadCharges, SpreadBody, (const SpreadArgs& a, int begin, int end),
                         (a, begin, end))
GRANQ_ISA_WIDTH_VARIANTS(void, InterpolateFields, InterpolateBody,
                         (const InterpolateArgs& a, int begin, int end), (a, begin, end))

}  // namespace granq::pppm_detail
