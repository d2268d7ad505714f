#include "granq/coulomb/fftw_plan.h"

#include <cstring>
#include <mutex>
#include <new>

#include "granq/error.h"

namespace granq::fftw {
namespace {

// Serialises every call into FFTW's planner (plan creation and destruction), see the header.
std::mutex& PlannerMutex() {
  static std::mutex mutex;
  return mutex;
}

}  // namespace

namespace detail {

void* AllocateOrThrow(std::size_t bytes) {
  if (bytes == 0) return nullptr;
  void* p = fftw_malloc(bytes);
  if (p == nullptr) throw std::bad_alloc();
  std::memset(p, 0, bytes);
  return p;
}

}  // namespace detail

Plan::~Plan() {
  if (plan_ == nullptr) return;
  std::lock_guard<std::mutex> lock(PlannerMutex());
  fftw_destroy_plan(plan_);
}

Plan Plan::RealToComplex3d(int n0, int n1, int n2, double* in, fftw_complex* out, unsigned flags) {
  std::lock_guard<std::mutex> lock(PlannerMutex());
  fftw_plan p = fftw_plan_dft_r2c_3d(n0, n1, n2, in, out, flags);
  if (p == nullptr) throw Error("FFTW could not plan a 3D r2c transform");
  return Plan(p);
}

Plan Plan::ComplexToReal3d(int n0, int n1, int n2, fftw_complex* in, double* out, unsigned flags) {
  std::lock_guard<std::mutex> lock(PlannerMutex());
  fftw_plan p = fftw_plan_dft_c2r_3d(n0, n1, n2, in, out, flags);
  if (p == nullptr) throw Error("FFTW could not plan a 3D c2r transform");
  return Plan(p);
}

Plan Plan::RealToComplex2d(int n0, int n1, int row_stride, int complex_row_stride, double* in,
                           fftw_complex* out, unsigned flags) {
  const int n[2] = {n0, n1}, in_embed[2] = {n0, row_stride},
            out_embed[2] = {n0, complex_row_stride};
  std::lock_guard<std::mutex> lock(PlannerMutex());
  fftw_plan p = fftw_plan_many_dft_r2c(2, n, 1, in, in_embed, 1, 0, out, out_embed, 1, 0, flags);
  if (p == nullptr) throw Error("FFTW could not plan a 2D r2c transform");
  return Plan(p);
}

Plan Plan::ComplexToReal2d(int n0, int n1, int row_stride, int complex_row_stride, fftw_complex* in,
                           double* out, unsigned flags) {
  const int n[2] = {n0, n1}, in_embed[2] = {n0, complex_row_stride},
            out_embed[2] = {n0, row_stride};
  std::lock_guard<std::mutex> lock(PlannerMutex());
  fftw_plan p = fftw_plan_many_dft_c2r(2, n, 1, in, in_embed, 1, 0, out, out_embed, 1, 0, flags);
  if (p == nullptr) throw Error("FFTW could not plan a 2D c2r transform");
  return Plan(p);
}

Plan Plan::ManyComplex1d(int n, int howmany, int stride, int distance, fftw_complex* data, int sign,
                         unsigned flags) {
  std::lock_guard<std::mutex> lock(PlannerMutex());
  fftw_plan p = fftw_plan_many_dft(1, &n, howmany, data, nullptr, stride, distance, data, nullptr,
                                   stride, distance, sign, flags);
  if (p == nullptr) throw Error("FFTW could not plan 1D complex transforms");
  return Plan(p);
}

}  // namespace granq::fftw
