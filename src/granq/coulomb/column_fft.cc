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

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) double Run(
    const Plan& plan, const fftw_complex* in, fftw_complex* data, std::ptrdiff_t stride,
    double* work) {
  const int n = plan.n;
  LanesU* a_re = reinterpret_cast<LanesU*>(work);
  LanesU* a_im = a_re + n;
  LanesU* b_re = a_im + n;
  LanesU* b_im = b_re + n;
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

}  // namespace

bool ColumnFft::Supported(int n) {
  if (n < 1) return false;
  for (int f : {2, 3, 5, 7}) {
    while (n % f == 0) n /= f;
  }
  return n == 1;
}

ColumnFft::ColumnFft(int n, int sign) : n_(n), sign_(sign < 0 ? -1 : 1) {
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
  const Plan plan{.n = n_,
                  .sign = sign_,
                  .stages = static_cast<int>(radix_.size()),
                  .radix = radix_.data(),
                  .twiddle = twiddle_.data()};
  Run(plan, data, data, stride, work);
}

void ColumnFft::ExecuteDerivative(const fftw_complex* in, fftw_complex* out, std::ptrdiff_t stride,
                                  const double* k_element, const double* k_column,
                                  double* work) const {
  const Plan plan{.n = n_,
                  .sign = sign_,
                  .stages = static_cast<int>(radix_.size()),
                  .radix = radix_.data(),
                  .twiddle = twiddle_.data(),
                  .k_element = k_element,
                  .k_column = k_element != nullptr ? nullptr : k_column};
  Run(plan, in, out, stride, work);
}

double ColumnFft::ExecuteInfluence(fftw_complex* data, std::ptrdiff_t stride, const double* g,
                                   std::ptrdiff_t g_stride, const double* weight,
                                   double* work) const {
  const Plan plan{.n = n_,
                  .sign = sign_,
                  .stages = static_cast<int>(radix_.size()),
                  .radix = radix_.data(),
                  .twiddle = twiddle_.data(),
                  .g = g,
                  .g_stride = g_stride,
                  .weight = weight};
  return Run(plan, data, data, stride, work);
}

}  // namespace granq::fft
