#include "granq/coulomb/column_fft.h"

#include <cmath>
#include <cstddef>
#include <numbers>
#include <utility>

#include "granq/coulomb/simd_vector.h"
#include "granq/error.h"

// The vector helpers below are always inlined into code of their own level, so the ABI of
// passing vectors wider than the baseline's registers never applies.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace granq::fft {
namespace {

// W doubles of adjacent columns (lanes) in one register of the level (simd_vector.h). The
// kColumns = 8 columns of a transform are 8 / W groups, transformed one after another with the
// same lane-wise operations: the same bits at every width.
using simd::Load;
using simd::Store;
using simd::Vec;
constexpr int kColumns = ColumnFft::kColumns;

// Lanes 0, 2, 4, ... (Even) or 1, 3, 5, ... (Odd) of the concatenation a|b: the real and the
// imaginary parts of W interleaved complex numbers.
template <int W, std::size_t... I>
[[gnu::always_inline]] inline Vec<W> EvenLanes(Vec<W> a, Vec<W> b, std::index_sequence<I...>) {
  return __builtin_shufflevector(a, b, (2 * I)...);
}
template <int W, std::size_t... I>
[[gnu::always_inline]] inline Vec<W> OddLanes(Vec<W> a, Vec<W> b, std::index_sequence<I...>) {
  return __builtin_shufflevector(a, b, (2 * I + 1)...);
}
// Interleaves re and im: the first (Low) or the second (High) W / 2 complex numbers.
constexpr int InterleaveIndex(int w, int k, int half) {
  return (k % 2 == 0 ? 0 : w) + k / 2 + half * w / 2;
}
template <int W, std::size_t... I>
[[gnu::always_inline]] inline Vec<W> InterleaveLow(Vec<W> re, Vec<W> im,
                                                   std::index_sequence<I...>) {
  return __builtin_shufflevector(re, im, InterleaveIndex(W, I, 0)...);
}
template <int W, std::size_t... I>
[[gnu::always_inline]] inline Vec<W> InterleaveHigh(Vec<W> re, Vec<W> im,
                                                    std::index_sequence<I...>) {
  return __builtin_shufflevector(re, im, InterleaveIndex(W, I, 1)...);
}

// One level of a W x W transpose: lanes of v[i] and v[i + B] (i with bit B clear) exchanged in
// blocks of B.
constexpr int TransposeIndex(int w, int b, int k, bool high) {
  return (k & b) != 0 ? (high ? k + w : k - b + w) : (high ? k + b : k);
}
template <int W, int B, std::size_t... I>
[[gnu::always_inline]] inline void TransposeLevel(Vec<W>* v, std::index_sequence<I...>) {
  Vec<W> a[W];
  for (int i = 0; i < W; ++i) {
    if ((i & B) != 0) continue;
    a[i] = __builtin_shufflevector(v[i], v[i + B], TransposeIndex(W, B, I, false)...);
    a[i + B] = __builtin_shufflevector(v[i], v[i + B], TransposeIndex(W, B, I, true)...);
  }
  for (int i = 0; i < W; ++i) v[i] = a[i];
}
// W x W transpose: out[j][l] = in[l][j].
template <int W>
[[gnu::always_inline]] inline void Transpose(Vec<W>* v) {
  constexpr auto lanes = std::make_index_sequence<W>{};
  TransposeLevel<W, 1>(v, lanes);
  if constexpr (W > 2) TransposeLevel<W, 2>(v, lanes);
  if constexpr (W > 4) TransposeLevel<W, 4>(v, lanes);
}

struct Plan {
  int n, sign, stages;
  const int* radix;
  const double* twiddle;
  // Optional: input scaling by -i k (k per element or per column), output scaling by g with the
  // energy sum.
  const double* k_element = nullptr;
  const double* k_column = nullptr;
  const double* g = nullptr;
  std::ptrdiff_t g_stride = 0;
  const double* weight = nullptr;
};

// The transform itself (no scalings) of a ColumnFft's stages.
Plan StagesPlan(int n, int sign, const std::vector<int>& radix,
                const std::vector<double>& twiddle) {
  return {.n = n,
          .sign = sign,
          .stages = static_cast<int>(radix.size()),
          .radix = radix.data(),
          .twiddle = twiddle.data()};
}

// DFT of R points, b_u = sum_t a_t exp(sign 2 pi i t u / R), per lane.
template <int R, int W>
[[gnu::always_inline]] inline void Butterfly(int sign, const Vec<W>* ar, const Vec<W>* ai,
                                             Vec<W>* br, Vec<W>* bi) {
  using Lanes = Vec<W>;
  if constexpr (R == 2) {
    br[0] = ar[0] + ar[1];
    bi[0] = ai[0] + ai[1];
    br[1] = ar[0] - ar[1];
    bi[1] = ai[0] - ai[1];
  } else if constexpr (R == 4) {
    const Lanes t0r = ar[0] + ar[2], t0i = ai[0] + ai[2];
    const Lanes t1r = ar[0] - ar[2], t1i = ai[0] - ai[2];
    const Lanes t2r = ar[1] + ar[3], t2i = ai[1] + ai[3];
    const Lanes t3r = ar[1] - ar[3], t3i = ai[1] - ai[3];
    br[0] = t0r + t2r;
    bi[0] = t0i + t2i;
    br[2] = t0r - t2r;
    bi[2] = t0i - t2i;
    // sign i t3 = sign (-t3i + i t3r)
    const double s = sign;
    br[1] = t1r - s * t3i;
    bi[1] = t1i + s * t3r;
    br[3] = t1r + s * t3i;
    bi[3] = t1i - s * t3r;
  } else {
    // Odd R: pairs t, R - t; cos and sin of 2 pi k / R (k = 1..R-1) from the tables below.
    constexpr int kHalf = (R - 1) / 2;
    constexpr double kCos3[] = {1.0, -0.5, -0.5};
    constexpr double kSin3[] = {0.0, 0.86602540378443864676, -0.86602540378443864676};
    constexpr double kCos5[] = {1.0, 0.30901699437494742410, -0.80901699437494742410,
                                -0.80901699437494742410, 0.30901699437494742410};
    constexpr double kSin5[] = {0.0, 0.95105651629515357212, 0.58778525229247312917,
                                -0.58778525229247312917, -0.95105651629515357212};
    constexpr double kCos7[] = {1.0,
                                0.62348980185873353053,
                                -0.22252093395631440429,
                                -0.90096886790241912624,
                                -0.90096886790241912624,
                                -0.22252093395631440429,
                                0.62348980185873353053};
    constexpr double kSin7[] = {0.0,
                                0.78183148246802980871,
                                0.97492791218182360702,
                                0.43388373911755812048,
                                -0.43388373911755812048,
                                -0.97492791218182360702,
                                -0.78183148246802980871};
    const double* cos_k = R == 3 ? kCos3 : (R == 5 ? kCos5 : kCos7);
    const double* sin_k = R == 3 ? kSin3 : (R == 5 ? kSin5 : kSin7);
    Lanes sr[kHalf + 1], si[kHalf + 1], dr[kHalf + 1], di[kHalf + 1];
    br[0] = ar[0];
    bi[0] = ai[0];
    for (int t = 1; t <= kHalf; ++t) {
      sr[t] = ar[t] + ar[R - t];
      si[t] = ai[t] + ai[R - t];
      dr[t] = ar[t] - ar[R - t];
      di[t] = ai[t] - ai[R - t];
      br[0] += sr[t];
      bi[0] += si[t];
    }
    const double s = sign;
    for (int u = 1; u <= kHalf; ++u) {
      Lanes cr = ar[0], ci = ai[0], rr = {}, ri = {};
      for (int t = 1; t <= kHalf; ++t) {
        const int k = (t * u) % R;
        cr += cos_k[k] * sr[t];
        ci += cos_k[k] * si[t];
        rr += sin_k[k] * dr[t];
        ri += sin_k[k] * di[t];
      }
      // b_u = c + sign i r, b_{R-u} = c - sign i r;  i r = -ri + i rr.
      br[u] = cr - s * ri;
      bi[u] = ci + s * rr;
      br[R - u] = cr + s * ri;
      bi[R - u] = ci - s * rr;
    }
  }
}

// One Stockham stage of radix R on a transform of the current length n_cur = R m, stride s:
// dst[q + s (R p + u)] = w^{p u} DFT_R(src[q + s (p + t m)])_u, w = exp(sign 2 pi i / n_cur).
// Element e of a buffer holds its kColumns lanes at 8 e; the pointers point to this group's.
template <int R, int W>
[[gnu::always_inline]] inline void Stage(int n_cur, int s, int sign, const double* twiddle,
                                         const double* sre, const double* sim, double* dre,
                                         double* dim) {
  using Lanes = Vec<W>;
  const int m = n_cur / R;
  for (int p = 0; p < m; ++p) {
    const double* w = twiddle + 2 * (R - 1) * p;
    for (int q = 0; q < s; ++q) {
      Lanes ar[R], ai[R], br[R], bi[R];
      for (int t = 0; t < R; ++t) {
        ar[t] = Load<W>(sre + kColumns * (q + s * (p + t * m)));
        ai[t] = Load<W>(sim + kColumns * (q + s * (p + t * m)));
      }
      Butterfly<R, W>(sign, ar, ai, br, bi);
      const int out = q + s * R * p;
      Store<W>(dre + kColumns * out, br[0]);
      Store<W>(dim + kColumns * out, bi[0]);
      for (int u = 1; u < R; ++u) {
        const double c = w[2 * (u - 1)], sn = w[2 * (u - 1) + 1];
        Store<W>(dre + kColumns * (out + s * u), br[u] * c - bi[u] * sn);
        Store<W>(dim + kColumns * (out + s * u), br[u] * sn + bi[u] * c);
      }
    }
  }
}

// The stages on one group's deinterleaved input in work (a_re, a_im = the group's lanes of
// elements [0, n) and [n, 2n) of work); *re, *im point to the result (a or b, by the parity of
// the number of stages).
template <int W>
[[gnu::always_inline]] inline void Core(const Plan& plan, double* work, double** re, double** im) {
  const int n = plan.n;
  double* a_re = work;
  double* a_im = a_re + kColumns * n;
  double* b_re = a_im + kColumns * n;
  double* b_im = b_re + kColumns * n;
  double *sre = a_re, *sim = a_im, *dre = b_re, *dim = b_im;
  int n_cur = n, s = 1;
  const double* twiddle = plan.twiddle;
  for (int stage = 0; stage < plan.stages; ++stage) {
    const int r = plan.radix[stage];
    switch (r) {
      case 2:
        Stage<2, W>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      case 3:
        Stage<3, W>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      case 4:
        Stage<4, W>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      case 5:
        Stage<5, W>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      default:
        Stage<7, W>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
    }
    twiddle += 2 * (r - 1) * (n_cur / r);
    std::swap(sre, dre);
    std::swap(sim, dim);
    n_cur /= r;
    s *= r;
  }
  *re = sre;
  *im = sim;
}

template <int W>
[[gnu::always_inline]] inline double RunBody(const Plan& plan, const fftw_complex* in,
                                             fftw_complex* data, std::ptrdiff_t stride,
                                             double* work) {
  using Lanes = Vec<W>;
  constexpr auto lanes = std::make_index_sequence<W>{};
  const int n = plan.n;
  double column_energy[kColumns];
  for (int group = 0; group < kColumns; group += W) {
    double* a_re = work + group;
    double* a_im = a_re + kColumns * n;
    const Lanes k_column = plan.k_column != nullptr ? Load<W>(plan.k_column + group) : Lanes{};
    for (int t = 0; t < n; ++t) {
      const double* p = reinterpret_cast<const double*>(in + t * stride) + 2 * group;
      const Lanes lo = Load<W>(p), hi = Load<W>(p + W);
      const Lanes re = EvenLanes<W>(lo, hi, lanes), im = OddLanes<W>(lo, hi, lanes);
      if (plan.k_element != nullptr) {
        const double k = plan.k_element[t];  // (-i k)(re + i im) = k im - i k re
        Store<W>(a_re + kColumns * t, k * im);
        Store<W>(a_im + kColumns * t, -k * re);
      } else if (plan.k_column != nullptr) {
        Store<W>(a_re + kColumns * t, k_column * im);
        Store<W>(a_im + kColumns * t, -k_column * re);
      } else {
        Store<W>(a_re + kColumns * t, re);
        Store<W>(a_im + kColumns * t, im);
      }
    }
    double *sre, *sim;
    Core<W>(plan, a_re, &sre, &sim);
    Lanes energy = {};
    const Lanes weight = plan.weight != nullptr ? Load<W>(plan.weight + group) : Lanes{};
    for (int t = 0; t < n; ++t) {
      Lanes re = Load<W>(sre + kColumns * t), im = Load<W>(sim + kColumns * t);
      if (plan.g != nullptr) {
        const Lanes g = Load<W>(plan.g + t * plan.g_stride + group);
        energy += weight * g * (re * re + im * im);
        re *= g;
        im *= g;
      }
      double* p = reinterpret_cast<double*>(data + t * stride) + 2 * group;
      Store<W>(p, InterleaveLow<W>(re, im, lanes));
      Store<W>(p + W, InterleaveHigh<W>(re, im, lanes));
    }
    for (int c = 0; c < W; ++c) column_energy[group + c] = energy[c];
  }
  double sum = 0.0;
  for (int c = 0; c < kColumns; ++c) sum += column_energy[c];
  return sum;
}

// Real rows: the r2c of length M = 2N as a complex DFT of length N of z_n = x_2n + i x_2n+1,
//   X_k = (Z_k + Z*_{N-k}) / 2 - (i / 2) W^k (Z_k - Z*_{N-k}),  W = exp(-2 pi i / M), k = 0..N,
// and its inverse Z_k = (X_k + X*_{N-k}) + i W^{-k} (X_k - X*_{N-k}) (imaginary parts of X_0 and
// X_N ignored, as by FFTW's c2r), x_2n + i x_2n+1 = sum_k Z_k exp(2 pi i k n / N). Eight rows
// are the lanes, in groups of W brought in and out by W x W transposes.
struct RowPlan {
  Plan core;        // length N
  const double* w;  // W^k, k = 0..N: cos, sin (forward sign)
};

template <int W>
[[gnu::always_inline]] inline void RowsForwardBody(const RowPlan& plan, const double* real,
                                                   std::ptrdiff_t real_stride, fftw_complex* out,
                                                   std::ptrdiff_t out_stride, double* work) {
  using Lanes = Vec<W>;
  const int n = plan.core.n, m = 2 * n;
  for (int group = 0; group < kColumns; group += W) {
    double* a_re = work + group;
    double* a_im = a_re + kColumns * n;
    const double* rows = real + group * real_stride;
    for (int z = 0; z < m; z += W) {  // rows hold >= 8 readable doubles past M
      Lanes v[W];
      for (int l = 0; l < W; ++l) v[l] = Load<W>(rows + l * real_stride + z);
      Transpose<W>(v);
      for (int j = 0; j < W && z + j < m; j += 2) {
        Store<W>(a_re + kColumns * ((z + j) / 2), v[j]);
        Store<W>(a_im + kColumns * ((z + j) / 2), v[j + 1]);
      }
    }
    double *zr, *zi;
    Core<W>(plan.core, a_re, &zr, &zi);
    // X_k for k = 0..N in blocks of W / 2 complex, transposed back to the rows (complex rows
    // hold whole blocks of four).
    for (int k0 = 0; k0 <= n; k0 += W / 2) {
      Lanes v[W];
      for (int j = 0; j < W / 2; ++j) {
        const int k = k0 + j;
        if (k > n) {
          v[2 * j] = v[2 * j + 1] = Lanes{};
          continue;
        }
        const int kk = k == n ? 0 : k, nk = k == 0 ? 0 : n - k;  // Z_N = Z_0
        const Lanes ar = Load<W>(zr + kColumns * kk), ai = Load<W>(zi + kColumns * kk);
        const Lanes br = Load<W>(zr + kColumns * nk), bi = -Load<W>(zi + kColumns * nk);
        const Lanes sr = ar + br, si = ai + bi, dr = ar - br, di = ai - bi;  // Z_k, Z*_{N-k}
        const double c = plan.w[2 * k], s = plan.w[2 * k + 1];
        // -(i/2) W^k d = (1/2) (c di + s dr) - (i/2) (c dr - s di)
        v[2 * j] = 0.5 * (sr + (c * di + s * dr));
        v[2 * j + 1] = 0.5 * (si - (c * dr - s * di));
      }
      Transpose<W>(v);
      for (int l = 0; l < W; ++l) {
        Store<W>(reinterpret_cast<double*>(out + (group + l) * out_stride + k0), v[l]);
      }
    }
  }
}

template <int W>
[[gnu::always_inline]] inline void RowsBackwardBody(const RowPlan& plan, const fftw_complex* in,
                                                    std::ptrdiff_t in_stride, double* real,
                                                    std::ptrdiff_t real_stride, double* work) {
  using Lanes = Vec<W>;
  const int n = plan.core.n, m = 2 * n;
  for (int group = 0; group < kColumns; group += W) {
    double* a_re = work + group;
    double* a_im = a_re + kColumns * n;
    double* x_re = a_im + kColumns * 3 * n;  // after the core's two buffers
    double* x_im = x_re + kColumns * (n + 4);
    for (int k0 = 0; k0 <= n; k0 += W / 2) {
      Lanes v[W];
      for (int l = 0; l < W; ++l) {
        v[l] = Load<W>(reinterpret_cast<const double*>(in + (group + l) * in_stride + k0));
      }
      Transpose<W>(v);
      for (int j = 0; j < W / 2; ++j) {
        Store<W>(x_re + kColumns * (k0 + j), v[2 * j]);
        Store<W>(x_im + kColumns * (k0 + j), v[2 * j + 1]);
      }
    }
    Store<W>(x_im, Lanes{});
    Store<W>(x_im + kColumns * n, Lanes{});
    for (int k = 0; k < n; ++k) {
      const Lanes ar = Load<W>(x_re + kColumns * k), ai = Load<W>(x_im + kColumns * k);
      const Lanes br = Load<W>(x_re + kColumns * (n - k)), bi = -Load<W>(x_im + kColumns * (n - k));
      const Lanes sr = ar + br, si = ai + bi, dr = ar - br, di = ai - bi;
      const double c = plan.w[2 * k], s = -plan.w[2 * k + 1];  // W^-k
      // i W^-k d = i (c + i s)(dr + i di) = -(s dr + c di) + i (c dr - s di)
      Store<W>(a_re + kColumns * k, sr - (s * dr + c * di));
      Store<W>(a_im + kColumns * k, si + (c * dr - s * di));
    }
    double *zr, *zi;
    Core<W>(plan.core, a_re, &zr, &zi);
    double* rows = real + group * real_stride;
    for (int z = 0; z < m; z += W) {  // rows hold >= 8 writable doubles past M
      Lanes v[W];
      for (int j = 0; j < W; j += 2) {
        const int t = (z + j) / 2;
        v[j] = t < n ? Load<W>(zr + kColumns * t) : Lanes{};
        v[j + 1] = t < n ? Load<W>(zi + kColumns * t) : Lanes{};
      }
      Transpose<W>(v);
      for (int l = 0; l < W; ++l) Store<W>(rows + l * real_stride + z, v[l]);
    }
  }
}

// The three transforms per instruction set (isa.h), each at its vector width.
GRANQ_ISA_WIDTH_VARIANTS(double, Run, RunBody,
                         (const Plan& plan, const fftw_complex* in, fftw_complex* data,
                          std::ptrdiff_t stride, double* work),
                         (plan, in, data, stride, work))
GRANQ_ISA_WIDTH_VARIANTS(void, RowsForward, RowsForwardBody,
                         (const RowPlan& plan, const double* real, std::ptrdiff_t real_stride,
                          fftw_complex* out, std::ptrdiff_t out_stride, double* work),
                         (plan, real, real_stride, out, out_stride, work))
GRANQ_ISA_WIDTH_VARIANTS(void, RowsBackward, RowsBackwardBody,
                         (const RowPlan& plan, const fftw_complex* in, std::ptrdiff_t in_stride,
                          double* real, std::ptrdiff_t real_stride, double* work),
                         (plan, in, in_stride, real, real_stride, work))

}  // namespace

bool ColumnFft::Supported(int n) {
  if (n < 1) return false;
  for (int f : {2, 3, 5, 7}) {
    while (n % f == 0) n /= f;
  }
  return n == 1;
}

ColumnFft::ColumnFft(int n, int sign, IsaLevel isa) : n_(n), sign_(sign < 0 ? -1 : 1), isa_(isa) {
  if (!Supported(n)) throw Error("ColumnFft: the length must be a product of 2, 3, 5 and 7");
  int rest = n;
  for (int f : {4, 2, 3, 5, 7}) {
    while (rest % f == 0) {
      radix_.push_back(f);
      rest /= f;
    }
  }
  int n_cur = n;
  for (int r : radix_) {
    const int m = n_cur / r;
    for (int p = 0; p < m; ++p) {
      for (int u = 1; u < r; ++u) {
        // exp(sign 2 pi i p u / n_cur), the angle reduced to [0, n_cur) steps first.
        const long k = static_cast<long>(p) * u % n_cur;
        const double angle = sign_ * 2.0 * std::numbers::pi * static_cast<double>(k) / n_cur;
        twiddle_.push_back(std::cos(angle));
        twiddle_.push_back(std::sin(angle));
      }
    }
    n_cur = m;
  }
}

void ColumnFft::Execute(fftw_complex* data, std::ptrdiff_t stride, double* work) const {
  Run(StagesPlan(n_, sign_, radix_, twiddle_), data, data, stride, work, isa_);
}

void ColumnFft::ExecuteDerivative(const fftw_complex* in, fftw_complex* out, std::ptrdiff_t stride,
                                  const double* k_element, const double* k_column,
                                  double* work) const {
  Plan plan = StagesPlan(n_, sign_, radix_, twiddle_);
  plan.k_element = k_element;
  plan.k_column = k_element != nullptr ? nullptr : k_column;
  Run(plan, in, out, stride, work, isa_);
}

double ColumnFft::ExecuteInfluence(fftw_complex* data, std::ptrdiff_t stride, const double* g,
                                   std::ptrdiff_t g_stride, const double* weight,
                                   double* work) const {
  Plan plan = StagesPlan(n_, sign_, radix_, twiddle_);
  plan.g = g;
  plan.g_stride = g_stride;
  plan.weight = weight;
  return Run(plan, data, data, stride, work, isa_);
}

}  // namespace granq::fft

namespace granq::fft {

RowFft::RowFft(int m, IsaLevel isa) : m_(m), isa_(isa) {
  if (m % 2 != 0 || !ColumnFft::Supported(m / 2)) {
    throw Error("RowFft: the length must be even, its half a product of 2, 3, 5 and 7");
  }
  forward_ = ColumnFft(m / 2, -1, isa);
  backward_ = ColumnFft(m / 2, +1, isa);
  for (int k = 0; k <= m / 2; ++k) {
    const double angle = -2.0 * std::numbers::pi * k / m;  // W^k, forward sign
    w_.push_back(std::cos(angle));
    w_.push_back(std::sin(angle));
  }
}

void RowFft::Forward(const double* real, std::ptrdiff_t real_stride, fftw_complex* out,
                     std::ptrdiff_t out_stride, double* work) const {
  const RowPlan plan{
      .core = StagesPlan(forward_.n_, forward_.sign_, forward_.radix_, forward_.twiddle_),
      .w = w_.data()};
  RowsForward(plan, real, real_stride, out, out_stride, work, isa_);
}

void RowFft::Backward(const fftw_complex* in, std::ptrdiff_t in_stride, double* real,
                      std::ptrdiff_t real_stride, double* work) const {
  const RowPlan plan{
      .core = StagesPlan(backward_.n_, backward_.sign_, backward_.radix_, backward_.twiddle_),
      .w = w_.data()};
  RowsBackward(plan, in, in_stride, real, real_stride, work, isa_);
}

}  // namespace granq::fft
