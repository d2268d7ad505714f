#include "granq/coulomb/ewald_real_space.h"

#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "granq/coulomb/parallel_loop.h"

namespace granq {
namespace {

using PairBuffer = EwaldRealSpace::PairBuffer;

constexpr int kLanes = 8;
// Packed pairs before the direct path runs them through the pair function (~40 KB, L1/L2).
constexpr int kCapacity = 1024;
// Entries of one cell's neighbour list (~230 KB with its accumulators, L2-resident); cells with
// more candidates take the direct path.
constexpr int kListCapacity = 4096;
// Every per-thread array: room for the largest of the two plus a full-width store.
constexpr int kBufferSize = std::max(kCapacity, kListCapacity) + kLanes;

// erfc(x) = exp(-x^2) t P(t), t = 1 / (1 + kErfcP x): P is the degree-18 Chebyshev interpolant
// of erfcx(x(t)) / t on [0, 1] (mpmath, 50 digits; max relative error 5e-14 in exact arithmetic),
// highest power first. erfcx(x) / t -> kErfcP / sqrt(pi) as x -> infinity, so one polynomial
// covers every x >= 0.
constexpr double kErfcP = 0.3275911;
constexpr int kErfcDegree = 18;
constexpr double kErfcPoly[kErfcDegree + 1] = {
    3.8411042627287913779e-3,  -3.2688914491204060499e-2, 1.2073144744538866016e-1,
    -2.501115859223309835e-1,  3.1526055307040686907e-1,  -2.5301004853020876229e-1,
    1.4385076489092416174e-1,  -6.113425660491618095e-2,  3.7544607133139720101e-3,
    -6.3503652452153814825e-3, 6.4608036641364693666e-3,  2.9682826596556012423e-2,
    5.953318674374422004e-2,   9.3639132425714348862e-2,  1.2691593440747070043e-1,
    1.5507175021617455504e-1,  1.7490623378758392772e-1,  1.8482348628680757241e-1,
    1.8482348628294601008e-1};

// What the pair loops need besides the per-thread buffers.
struct Context {
  const double* x;  // coordinates and charges by slot (cell order)
  const double* y;
  const double* z;
  const double* q;
  const int* cell_start;
  const int* slab_layer;  // first z-layer of each slab, S + 1 entries
  int m, reach, n;
  double length, cell_side, cutoff2, alpha, two_alpha_over_sqrt_pi;
  double margin, near2;  // box widening and (r_c + margin)^2 for the list pre-filter
  // Per slot: forces from pairs handled by the slot's own slab, forces from pairs handled by the
  // previous slab (Newton's third law across the slab boundary), pair energies counted at i.
  double* fx;
  double* fy;
  double* fz;
  double* gx;
  double* gy;
  double* gz;
  double* energy;
};

// Partial sums of one particle's pair terms, lane = packed-pair index mod kLanes.
struct Lanes {
  alignas(64) double fx[kLanes], fy[kLanes], fz[kLanes], e[kLanes];
};

// A run of consecutive slots (cells along x of one row) and the shift of its periodic image
// (added to the partner's coordinates).
struct Segment {
  int begin, end;
  double sx, sy, sz;
};
constexpr int kMaxReach = 3;
// Forward rows of the reach-3 stencil (reach (2 reach + 1) + reach + 1), each split at most once.
constexpr int kMaxSegments = 2 * (kMaxReach * (2 * kMaxReach + 1) + kMaxReach + 1);

// The forward half of the neighbour cells of cell c (Newton's third law: each pair once), as
// rows in a fixed order: z offset 1..reach with every y offset, z offset 0 with y offset
// 1..reach, each over x offsets -reach..reach, then the cells x + 1..x + reach of the cell's own
// row; rows are split where they wrap around the box. The cell itself (partners after the
// particle) is handled by the caller.
inline int ForwardSegments(const Context& k, int c, Segment* seg) {
  const int m = k.m, reach = k.reach;
  const double length = k.length;
  const int cx = c % m, cy = (c / m) % m, cz = c / (m * m);
  const int* start = k.cell_start;
  int n = 0;
  auto add = [&](int row, int first, int last, double sx, double sy, double sz) {
    const int begin = start[row + first], end = start[row + last + 1];
    if (begin < end) seg[n++] = {begin, end, sx, sy, sz};
  };
  auto add_row = [&](int oy, int oz, int lo, int hi) {
    const int rz = cz + oz;
    const int wz = rz >= m ? rz - m : rz;
    const double sz = rz >= m ? length : 0.0;
    const int ry = cy + oy;
    const int wy = ry < 0 ? ry + m : (ry >= m ? ry - m : ry);
    const double sy = ry < 0 ? -length : (ry >= m ? length : 0.0);
    const int row = (wz * m + wy) * m;
    if (lo < 0) {
      add(row, lo + m, m - 1, -length, sy, sz);
      add(row, 0, hi, 0.0, sy, sz);
    } else if (hi >= m) {
      if (lo < m) add(row, lo, m - 1, 0.0, sy, sz);
      add(row, std::max(lo - m, 0), hi - m, length, sy, sz);
    } else {
      add(row, lo, hi, 0.0, sy, sz);
    }
  };
  for (int oz = 1; oz <= reach; ++oz) {
    for (int oy = -reach; oy <= reach; ++oy) add_row(oy, oz, cx - reach, cx + reach);
  }
  for (int oy = 1; oy <= reach; ++oy) add_row(oy, 0, cx - reach, cx + reach);
  add_row(0, 0, cx + 1, cx + reach);
  return n;
}

}  // namespace

// The pair loops, once per instruction set (see ewald_real_space_kernel.inc).
namespace isa_v4 {
namespace {
#pragma GCC push_options
#pragma GCC target("arch=x86-64-v4")
#define GRANQ_RS_AVX512 1
#include "granq/coulomb/ewald_real_space_kernel.inc"
#undef GRANQ_RS_AVX512
#pragma GCC pop_options
}  // namespace
}  // namespace isa_v4

namespace isa_v3 {
namespace {
#pragma GCC push_options
#pragma GCC target("arch=x86-64-v3")
#define GRANQ_RS_AVX512 0
#include "granq/coulomb/ewald_real_space_kernel.inc"
#undef GRANQ_RS_AVX512
#pragma GCC pop_options
}  // namespace
}  // namespace isa_v3

namespace isa_default {
namespace {
#define GRANQ_RS_AVX512 0
#include "granq/coulomb/ewald_real_space_kernel.inc"
#undef GRANQ_RS_AVX512
}  // namespace
}  // namespace isa_default

namespace {

using WorkFn = void (*)(const Context&, int, PairBuffer&);

WorkFn SelectWork() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
      __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl")) {
    return isa_v4::Work;
  }
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
      __builtin_cpu_supports("bmi2")) {
    return isa_v3::Work;
  }
  return isa_default::Work;
}

}  // namespace

namespace ewald_detail {
double ExpNonPositive(double y) { return isa_default::ExpNeg(y); }
double Erfc(double x) { return isa_default::ErfcOf(x, isa_default::ExpNeg(-(x * x))); }
}  // namespace ewald_detail

double RealSpaceTailEnergy(double total_charge, double volume, double alpha, double cutoff) {
  const double a = alpha, rc = cutoff, pi = std::numbers::pi;
  return total_charge * total_charge / (2.0 * volume) * 4.0 * pi *
         ((1.0 / (4.0 * a * a) - 0.5 * rc * rc) * std::erfc(a * rc) +
          rc * std::exp(-a * a * rc * rc) / (2.0 * a * std::sqrt(pi)));
}

EwaldRealSpace::EwaldRealSpace(const PeriodicBox& box, Eigen::Index particles, double alpha,
                               double cutoff, int threads)
    : box_(box), alpha_(alpha), cutoff_(cutoff), threads_(std::max(1, threads)) {
  // Cells of side >= r_c / reach, at least 2 reach + 1 per side (a row of neighbour cells must
  // not reach itself around the box), else all pairs by minimum image. Smaller cells mean fewer
  // candidates per pair but more cells per particle, each with its own list: the largest reach
  // whose cells still hold ~5 particles won in BM_ErfcSum (reach 1 up to n r_c^3 ~ 30, 2 up to
  // ~130). More cells than particles would only cost empty visits.
  const double density = static_cast<double>(particles) / box.Volume();
  const int useful = static_cast<int>(std::ceil(std::cbrt(2.0 * static_cast<double>(particles))));
  reach_ = 0;
  m_ = 1;
  for (int r = 1; r <= kMaxReach; ++r) {
    const int cells = static_cast<int>(std::floor(r * box.length / cutoff));
    if (cells < 2 * r + 1) break;
    const double per_cell = density * std::pow(box.length / cells, 3);
    if (r > 1 && per_cell < 5.0) break;
    reach_ = r;
    m_ = std::max(2 * r + 1, std::min({cells, useful, 1024}));
  }
  // Slabs of >= reach z-layers, as many as fit: a slab's forward neighbours lie in it and the
  // next one, so slabs run in parallel with the next slab's share kept apart (g_). Their number
  // depends on the geometry only, never on the thread count.
  const int slabs = m_ == 1 ? 0 : m_ / reach_;
  slab_layer_.resize(slabs + 1);
  for (int s = 0; s <= slabs; ++s) slab_layer_[s] = s * m_ / std::max(slabs, 1);
  cell_start_.assign(static_cast<size_t>(m_) * m_ * m_ + 1, 0);
  const size_t n = static_cast<size_t>(particles);
  cell_of_.resize(n);
  sorted_.resize(n);
  slot_of_.resize(n);
  for (auto* v : {&sx_, &sy_, &sz_, &sq_, &fx_, &fy_, &fz_, &gx_, &gy_, &gz_, &energy_}) {
    v->resize(n);
  }
  cursor_.resize(static_cast<size_t>(m_) * m_ * m_);
  buffers_.resize(threads_);
  for (PairBuffer& b : buffers_) {
    for (auto* v : {&b.dx, &b.dy, &b.dz, &b.r2, &b.q, &b.px, &b.py, &b.pz, &b.lx, &b.ly, &b.lz,
                    &b.lq, &b.lfx, &b.lfy, &b.lfz}) {
      v->assign(kBufferSize, 0.0);
    }
    b.index.assign(kBufferSize, 0);
    b.lslot.assign(kBufferSize, 0);
    b.chunk_mask.assign(kBufferSize / kLanes + 1, 0);
  }
}

void EwaldRealSpace::Sort(const Eigen::ArrayX3d& position, const Eigen::ArrayXd& charge) {
  const int n = static_cast<int>(position.rows());
  const int m = m_;
  const double inv_cell = m / box_.length;
  // Bucket the particles (stable counting sort, x fastest) and copy their data in cell order.
  std::fill(cell_start_.begin(), cell_start_.end(), 0);
  auto index = [&](double u) { return std::min(static_cast<int>(u * inv_cell), m - 1); };
  for (int i = 0; i < n; ++i) {
    cell_of_[i] =
        m == 1 ? 0
               : (index(position(i, 2)) * m + index(position(i, 1))) * m + index(position(i, 0));
    ++cell_start_[cell_of_[i] + 1];
  }
  for (size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  std::copy(cell_start_.begin(), cell_start_.end() - 1, cursor_.begin());
  for (int i = 0; i < n; ++i) {
    const int slot = cursor_[cell_of_[i]]++;
    sorted_[slot] = i;
    slot_of_[i] = slot;
    sx_[slot] = position(i, 0);
    sy_[slot] = position(i, 1);
    sz_[slot] = position(i, 2);
    sq_[slot] = charge[i];
  }
}

double EwaldRealSpace::AddForces(const Eigen::ArrayX3d& position, const Eigen::ArrayXd& charge,
                                 Eigen::ArrayX3d& force, bool tasks) {
  const int n = static_cast<int>(position.rows());
  Sort(position, charge);
  static const WorkFn work = SelectWork();
  const Context k{.x = sx_.data(),
                  .y = sy_.data(),
                  .z = sz_.data(),
                  .q = sq_.data(),
                  .cell_start = cell_start_.data(),
                  .slab_layer = slab_layer_.data(),
                  .m = m_,
                  .reach = reach_,
                  .n = n,
                  .length = box_.length,
                  .cell_side = box_.length / m_,
                  .cutoff2 = cutoff_ * cutoff_,
                  .alpha = alpha_,
                  .two_alpha_over_sqrt_pi = 2.0 * alpha_ / std::sqrt(std::numbers::pi),
                  .margin = 1e-9 * box_.length,
                  .near2 = (cutoff_ + 1e-9 * box_.length) * (cutoff_ + 1e-9 * box_.length),
                  .fx = fx_.data(),
                  .fy = fy_.data(),
                  .fz = fz_.data(),
                  .gx = gx_.data(),
                  .gy = gy_.data(),
                  .gz = gz_.data(),
                  .energy = energy_.data()};
  const int items = m_ == 1 ? n : static_cast<int>(slab_layer_.size()) - 1;
  double* own[3] = {fx_.data(), fy_.data(), fz_.data()};
  double* next[3] = {gx_.data(), gy_.data(), gz_.data()};
  const int* slot_of = slot_of_.data();
  constexpr int kFewParticles = 16384;  // per task of the zeroing and the merge
  ParallelFor(
      tasks, threads_, n, Schedule::kStatic,
      [&](int a) {
        for (int d = 0; d < 3; ++d) own[d][a] = next[d][a] = 0.0;
      },
      kFewParticles);
  ParallelFor(tasks, threads_, items, Schedule::kDynamic,
              [&](int item) { work(k, item, buffers_[omp_get_thread_num()]); });
  // Back to particle order, each thread its own particles (slot_of: no shared cache lines).
  double* out[3] = {&force(0, 0), &force(0, 1), &force(0, 2)};
  ParallelFor(
      tasks, threads_, n, Schedule::kStatic,
      [&](int i) {
        const int a = slot_of[i];
        for (int d = 0; d < 3; ++d) out[d][i] += own[d][a] + next[d][a];
      },
      kFewParticles);
  double energy = 0.0;
  for (int a = 0; a < n; ++a) energy += energy_[a];
  // All pairs: every pair was counted from both ends; cells: once.
  return m_ == 1 ? 0.5 * energy : energy;
}

}  // namespace granq
