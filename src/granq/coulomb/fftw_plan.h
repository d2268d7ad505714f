// RAII for FFTW 3 (double precision): SIMD-aligned buffers from fftw_malloc and 3D real-to-complex
// / complex-to-real plans that are destroyed with their owner.
//
// FFTW's planner keeps global state and is not thread-safe (FFTW manual sec. 5.4, "Thread safety":
// only fftw_execute* may be called from several threads at once), and the service builds solvers
// of concurrent runs on different threads, so plan creation and destruction go through one
// process-wide mutex. Plans are made with FFTW_ESTIMATE by default: its choice of algorithm is a
// deterministic function of the problem, whereas FFTW_MEASURE times candidates and may pick a
// different (differently rounding) algorithm in another process, which would break bit-for-bit
// reproducibility of a run resumed elsewhere.
#pragma once

#include <fftw3.h>

#include <cstddef>
#include <utility>

namespace granq::fftw {

// Owns `size` elements of T (double or fftw_complex) from fftw_malloc, zero-filled. Move-only.
template <typename T>
class Buffer {
 public:
  Buffer() = default;
  explicit Buffer(std::size_t size);
  ~Buffer() { fftw_free(data_); }
  Buffer(Buffer&& other) noexcept
      : data_(std::exchange(other.data_, nullptr)), size_(std::exchange(other.size_, 0)) {}
  Buffer& operator=(Buffer&& other) noexcept {
    std::swap(data_, other.data_);
    std::swap(size_, other.size_);
    return *this;
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  T* data() { return data_; }
  const T* data() const { return data_; }
  std::size_t size() const { return size_; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }

 private:
  T* data_ = nullptr;
  std::size_t size_ = 0;
};

using RealBuffer = Buffer<double>;
using ComplexBuffer = Buffer<fftw_complex>;

// An fftw_plan bound to the arrays it was made for. Move-only; Execute() is thread-safe.
class Plan {
 public:
  Plan() = default;
  ~Plan();
  Plan(Plan&& other) noexcept : plan_(std::exchange(other.plan_, nullptr)) {}
  Plan& operator=(Plan&& other) noexcept {
    std::swap(plan_, other.plan_);
    return *this;
  }
  Plan(const Plan&) = delete;
  Plan& operator=(const Plan&) = delete;

  // Row-major n0 x n1 x n2 real array -> n0 x n1 x (n2 / 2 + 1) complex array (out of place).
  // Unnormalised forward transform: out(k) = sum_r in(r) exp(-2 pi i k.r / n).
  static Plan RealToComplex3d(int n0, int n1, int n2, double* in, fftw_complex* out,
                              unsigned flags = FFTW_ESTIMATE);
  // The inverse layout; unnormalised backward transform out(r) = sum_k in(k) exp(+2 pi i k.r / n)
  // over the Hermitian-completed spectrum. Destroys `in` (FFTW has no input-preserving
  // multi-dimensional c2r).
  static Plan ComplexToReal3d(int n0, int n1, int n2, fftw_complex* in, double* out,
                              unsigned flags = FFTW_ESTIMATE);

  // One x-plane of the 3D transforms: n0 x n1 real <-> n0 x (n1 / 2 + 1) complex, out of place,
  // the real rows `row_stride` >= n1 and the complex rows `complex_row_stride` >= n1 / 2 + 1
  // apart (the points beyond are neither read nor written).
  static Plan RealToComplex2d(int n0, int n1, int row_stride, int complex_row_stride, double* in,
                              fftw_complex* out, unsigned flags = FFTW_ESTIMATE);
  static Plan ComplexToReal2d(int n0, int n1, int row_stride, int complex_row_stride,
                              fftw_complex* in, double* out, unsigned flags = FFTW_ESTIMATE);
  // `howmany` in-place complex DFTs of length n, element stride `stride`, the transforms
  // `distance` apart; sign FFTW_FORWARD (-1) or FFTW_BACKWARD (+1), unnormalised.
  static Plan ManyComplex1d(int n, int howmany, int stride, int distance, fftw_complex* data,
                            int sign, unsigned flags = FFTW_ESTIMATE);

  void Execute() const { fftw_execute(plan_); }
  // FFTW's new-array execute: the same transform on other arrays, which must have the alignment
  // (fftw_alignment_of) and in-place-ness of the planned ones unless planned FFTW_UNALIGNED.
  // Thread-safe, so several threads may run one plan on disjoint data.
  void ExecuteR2c(double* in, fftw_complex* out) const { fftw_execute_dft_r2c(plan_, in, out); }
  void ExecuteC2r(fftw_complex* in, double* out) const { fftw_execute_dft_c2r(plan_, in, out); }
  void ExecuteDft(fftw_complex* in, fftw_complex* out) const { fftw_execute_dft(plan_, in, out); }
  bool valid() const { return plan_ != nullptr; }

 private:
  explicit Plan(fftw_plan plan) : plan_(plan) {}
  fftw_plan plan_ = nullptr;
};

namespace detail {
void* AllocateOrThrow(std::size_t bytes);
}  // namespace detail

template <typename T>
Buffer<T>::Buffer(std::size_t size)
    : data_(static_cast<T*>(detail::AllocateOrThrow(sizeof(T) * size))), size_(size) {}

}  // namespace granq::fftw
