#include "granq/coulomb/column_fft.h"

#include <cmath>
#include <numbers>
#include <utility>

#include "granq/error.h"

namespace granq::fft {
namespace {

// Eight doubles: one per column (lane); in memory (array data and work) without alignment
// requirement beyond that of double.
typedef double Lanes __attribute__((vector_size(8 * sizeof(double))));
typedef double LanesU __attribute__((vector_size(8 * sizeof(double)), aligned(8)));
typedef long long Mask __attribute__((vector_size(8 * sizeof(long long))));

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
template <int R>
[[gnu::always_inline]] inline void Butterfly(int sign, const Lanes* ar, const Lanes* ai, Lanes* br,
                                             Lanes* bi) {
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
template <int R>
[[gnu::always_inline]] inline void Stage(int n_cur, int s, int sign, const double* twiddle,
                                         const LanesU* sre, const LanesU* sim, LanesU* dre,
                                         LanesU* dim) {
  const int m = n_cur / R;
  for (int p = 0; p < m; ++p) {
    const double* w = twiddle + 2 * (R - 1) * p;
    for (int q = 0; q < s; ++q) {
      Lanes ar[R], ai[R], br[R], bi[R];
      for (int t = 0; t < R; ++t) {
        ar[t] = sre[q + s * (p + t * m)];
        ai[t] = sim[q + s * (p + t * m)];
      }
      Butterfly<R>(sign, ar, ai, br, bi);
      const int out = q + s * R * p;
      dre[out] = br[0];
      dim[out] = bi[0];
      for (int u = 1; u < R; ++u) {
        const double c = w[2 * (u - 1)], sn = w[2 * (u - 1) + 1];
        dre[out + s * u] = br[u] * c - bi[u] * sn;
        dim[out + s * u] = br[u] * sn + bi[u] * c;
      }
    }
  }
}

// The stages on the deinterleaved input in work (a_re, a_im = work[0, n), work[n, 2n));
// *re, *im point to the result (a or b, by the parity of the number of stages).
[[gnu::always_inline]] inline void Core(const Plan& plan, double* work, LanesU** re, LanesU** im) {
  const int n = plan.n;
  LanesU* a_re = reinterpret_cast<LanesU*>(work);
  LanesU* a_im = a_re + n;
  LanesU* b_re = a_im + n;
  LanesU* b_im = b_re + n;
  LanesU *sre = a_re, *sim = a_im, *dre = b_re, *dim = b_im;
  int n_cur = n, s = 1;
  const double* twiddle = plan.twiddle;
  for (int stage = 0; stage < plan.stages; ++stage) {
    const int r = plan.radix[stage];
    switch (r) {
      case 2:
        Stage<2>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      case 3:
        Stage<3>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      case 4:
        Stage<4>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      case 5:
        Stage<5>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
        break;
      default:
        Stage<7>(n_cur, s, plan.sign, twiddle, sre, sim, dre, dim);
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

// 8 x 8 transpose: out[j][l] = in[l][j].
[[gnu::always_inline]] inline void Transpose(Lanes* v) {
  const Mask lo1 = {0, 8, 2, 10, 4, 12, 6, 14}, hi1 = {1, 9, 3, 11, 5, 13, 7, 15};
  const Mask lo2 = {0, 1, 8, 9, 4, 5, 12, 13}, hi2 = {2, 3, 10, 11, 6, 7, 14, 15};
  const Mask lo4 = {0, 1, 2, 3, 8, 9, 10, 11}, hi4 = {4, 5, 6, 7, 12, 13, 14, 15};
  Lanes a[8], b[8];
  for (int i = 0; i < 8; i += 2) {
    a[i] = __builtin_shuffle(v[i], v[i + 1], lo1);
    a[i + 1] = __builtin_shuffle(v[i], v[i + 1], hi1);
  }
  for (int i = 0; i < 8; i += 4) {
    for (int j = 0; j < 2; ++j) {
      b[i + j] = __builtin_shuffle(a[i + j], a[i + j + 2], lo2);
      b[i + j + 2] = __builtin_shuffle(a[i + j], a[i + j + 2], hi2);
    }
  }
  for (int j = 0; j < 4; ++j) {
    v[j] = __builtin_shuffle(b[j], b[j + 4], lo4);
    v[j + 4] = __builtin_shuffle(b[j], b[j + 4], hi4);
  }
}

[[gnu::always_inline]] inline double RunBody(const Plan& plan, const fftw_complex* in,
                                             fftw_complex* data, std::ptrdiff_t stride,
                                             double* work) {
  const int n = plan.n;
  LanesU* a_re = reinterpret_cast<LanesU*>(work);
  LanesU* a_im = a_re + n;
  const Mask even = {0, 2, 4, 6, 8, 10, 12, 14}, odd = {1, 3, 5, 7, 9, 11, 13, 15};
  const Lanes k_column =
      plan.k_column != nullptr ? *reinterpret_cast<const LanesU*>(plan.k_column) : Lanes{};
  for (int t = 0; t < n; ++t) {
    const double* p = reinterpret_cast<const double*>(in + t * stride);
    const Lanes lo = *reinterpret_cast<const LanesU*>(p);
    const Lanes hi = *reinterpret_cast<const LanesU*>(p + 8);
    const Lanes re = __builtin_shuffle(lo, hi, even), im = __builtin_shuffle(lo, hi, odd);
    if (plan.k_element != nullptr) {
      const double k = plan.k_element[t];  // (-i k)(re + i im) = k im - i k re
      a_re[t] = k * im;
      a_im[t] = -k * re;
    } else if (plan.k_column != nullptr) {
      a_re[t] = k_column * im;
      a_im[t] = -k_column * re;
    } else {
      a_re[t] = re;
      a_im[t] = im;
    }
  }
  LanesU *sre, *sim;
  Core(plan, work, &sre, &sim);
  const Mask lo_mask = {0, 8, 1, 9, 2, 10, 3, 11}, hi_mask = {4, 12, 5, 13, 6, 14, 7, 15};
  Lanes energy = {};
  const Lanes weight =
      plan.weight != nullptr ? *reinterpret_cast<const LanesU*>(plan.weight) : Lanes{};
  for (int t = 0; t < n; ++t) {
    Lanes re = sre[t], im = sim[t];
    if (plan.g != nullptr) {
      const Lanes g = *reinterpret_cast<const LanesU*>(plan.g + t * plan.g_stride);
      energy += weight * g * (re * re + im * im);
      re *= g;
      im *= g;
    }
    double* p = reinterpret_cast<double*>(data + t * stride);
    *reinterpret_cast<LanesU*>(p) = __builtin_shuffle(re, im, lo_mask);
    *reinterpret_cast<LanesU*>(p + 8) = __builtin_shuffle(re, im, hi_mask);
  }
  double sum = 0.0;
  for (int c = 0; c < 8; ++c) sum += energy[c];
  return sum;
}

// Real rows: the r2c of length M = 2N as a complex DFT of length N of z_n = x_2n + i x_2n+1,
//   X_k = (Z_k + Z*_{N-k}) / 2 - (i / 2) W^k (Z_k - Z*_{N-k}),  W = exp(-2 pi i / M), k = 0..N,
// and its inverse Z_k = (X_k + X*_{N-k}) + i W^{-k} (X_k - X*_{N-k}) (imaginary parts of X_0 and
// X_N ignored, as by FFTW's c2r), x_2n + i x_2n+1 = sum_k Z_k exp(2 pi i k n / N). Eight rows
// are the lanes, brought in and out by 8 x 8 transposes.
struct RowPlan {
  Plan core;        // length N
  const double* w;  // W^k, k = 0..N: cos, sin (forward sign)
};

[[gnu::always_inline]] inline void RowsForwardBody(const RowPlan& plan, const double* real,
                                                   std::ptrdiff_t real_stride, fftw_complex* out,
                                                   std::ptrdiff_t out_stride, double* work) {
  const int n = plan.core.n, m = 2 * n;
  LanesU* a_re = reinterpret_cast<LanesU*>(work);
  LanesU* a_im = a_re + n;
  for (int z = 0; z < m; z += 8) {  // rows hold >= 8 readable doubles past M
    Lanes v[8];
    for (int l = 0; l < 8; ++l) v[l] = *reinterpret_cast<const LanesU*>(real + l * real_stride + z);
    Transpose(v);
    for (int j = 0; j < 8 && z + j < m; j += 2) {
      a_re[(z + j) / 2] = v[j];
      a_im[(z + j) / 2] = v[j + 1];
    }
  }
  LanesU *zr, *zi;
  Core(plan.core, work, &zr, &zi);
  // X_k for k = 0..N in blocks of four complex, transposed back to the rows (complex rows hold
  // whole blocks).
  for (int k0 = 0; k0 <= n; k0 += 4) {
    Lanes v[8];
    for (int j = 0; j < 4; ++j) {
      const int k = k0 + j;
      if (k > n) {
        v[2 * j] = v[2 * j + 1] = Lanes{};
        continue;
      }
      const int kk = k == n ? 0 : k, nk = k == 0 ? 0 : n - k;           // Z_N = Z_0
      const Lanes ar = zr[kk], ai = zi[kk], br = zr[nk], bi = -zi[nk];  // Z_k, Z*_{N-k}
      const Lanes sr = ar + br, si = ai + bi, dr = ar - br, di = ai - bi;
      const double c = plan.w[2 * k], s = plan.w[2 * k + 1];
      // -(i/2) W^k d = (1/2) (c di + s dr) - (i/2) (c dr - s di)
      v[2 * j] = 0.5 * (sr + (c * di + s * dr));
      v[2 * j + 1] = 0.5 * (si - (c * dr - s * di));
    }
    Transpose(v);
    for (int l = 0; l < 8; ++l) {
      *reinterpret_cast<LanesU*>(reinterpret_cast<double*>(out + l * out_stride + k0)) = v[l];
    }
  }
}

[[gnu::always_inline]] inline void RowsBackwardBody(const RowPlan& plan, const fftw_complex* in,
                                                    std::ptrdiff_t in_stride, double* real,
                                                    std::ptrdiff_t real_stride, double* work) {
  const int n = plan.core.n, m = 2 * n;
  LanesU* a_re = reinterpret_cast<LanesU*>(work);
  LanesU* a_im = a_re + n;
  LanesU* x_re = a_im + 3 * n;  // after the core's two buffers
  LanesU* x_im = x_re + (n + 4);
  for (int k0 = 0; k0 <= n; k0 += 4) {
    Lanes v[8];
    for (int l = 0; l < 8; ++l) {
      v[l] = *reinterpret_cast<const LanesU*>(
          reinterpret_cast<const double*>(in + l * in_stride + k0));
    }
    Transpose(v);
    for (int j = 0; j < 4; ++j) {
      x_re[k0 + j] = v[2 * j];
      x_im[k0 + j] = v[2 * j + 1];
    }
  }
  x_im[0] = Lanes{};
  x_im[n] = Lanes{};
  for (int k = 0; k < n; ++k) {
    const Lanes ar = x_re[k], ai = x_im[k], br = x_re[n - k], bi = -x_im[n - k];
    const Lanes sr = ar + br, si = ai + bi, dr = ar - br, di = ai - bi;
    const double c = plan.w[2 * k], s = -plan.w[2 * k + 1];  // W^-k
    // i W^-k d = i (c + i s)(dr + i di) = -(s dr + c di) + i (c dr - s di)
    a_re[k] = sr - (s * dr + c * di);
    a_im[k] = si + (c * dr - s * di);
  }
  LanesU *zr, *zi;
  Core(plan.core, work, &zr, &zi);
  for (int z = 0; z < m; z += 8) {  // rows hold >= 8 writable doubles past M
    Lanes v[8];
    for (int j = 0; j < 8; j += 2) {
      const int t = (z + j) / 2;
      v[j] = t < n ? Lanes(zr[t]) : Lanes{};
      v[j + 1] = t < n ? Lanes(zi[t]) : Lanes{};
    }
    Transpose(v);
    for (int l = 0; l < 8; ++l) *reinterpret_cast<LanesU*>(real + l * real_stride + z) = v[l];
  }
}

// The three transforms per instruction set (isa.h).
GRANQ_ISA_VARIANTS(double, Run, RunBody,
                   (const Plan& plan, const fftw_complex* in, fftw_complex* data,
                    std::ptrdiff_t stride, double* work),
                   (plan, in, data, stride, work))
GRANQ_ISA_VARIANTS(void, RowsForward, RowsForwardBody,
                   (const RowPlan& plan, const double* real, std::ptrdiff_t real_stride,
                    fftw_complex* out, std::ptrdiff_t out_stride, double* work),
                   (plan, real, real_stride, out, out_stride, work))
GRANQ_ISA_VARIANTS(void, RowsBackward, RowsBackwardBody,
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
