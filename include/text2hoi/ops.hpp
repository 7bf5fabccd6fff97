// text2hoi/ops.hpp — the numeric building blocks of every stage.
//
//   t2h::linear(x, n, weight, bias, y);      // y[n,out] = x[n,in] · weight[out,in]ᵀ + bias
//   t2h::layer_norm(y, y, n, d, gamma, beta, 1e-5f);
//   t2h::gelu(y, n * d);
//
// All matrices are row-major float32; weights are [out, in] exactly as PyTorch stores
// them, so views of a WeightFile are used as they are. Each op matches the PyTorch
// function named beside it (tests/unit/test_ops.cpp checks them against values PyTorch
// computed). Outputs may alias inputs where a comment says so. Shapes are the caller's
// contract (the stages validate them against the weight file once, at load time), so
// they are checked with T2H_ASSERT only.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "parallel.hpp"
#include "tensor.hpp"

namespace t2h {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixMap = Eigen::Map<RowMatrix>;
using ConstMatrixMap = Eigen::Map<const RowMatrix>;

namespace detail {
using ArrayMap = Eigen::Map<Eigen::ArrayXf>;
using StridedMap = Eigen::Map<const RowMatrix, 0, Eigen::OuterStride<>>;
using StridedOut = Eigen::Map<RowMatrix, 0, Eigen::OuterStride<>>;

// Products of at least this many multiply-adds are cut into blocks of output columns
// (128, or 256 from 1024 columns on: each block packs A again, so wide products take
// wider blocks), which run on the thread pool. The cut depends on the sizes only, so
// the result is the same whatever the number of threads (parallel.hpp).
constexpr int64_t parallel_gemm_macs = int64_t(1) << 21;
inline int64_t gemm_column_block(int64_t n) { return n >= 1024 ? 256 : 128; }

// Eigen's GEMM packs its operands into buffers it allocates on every call (on the heap
// beyond 128 KB), so a step loop would allocate and free on each product: with glibc's
// default thresholds each one is an mmap and its page faults (the per-stage API ran at
// half speed). Here the same kernels run on buffers made ready before the pieces run
// and only ever grown, with the block sizes Eigen's own gemm_blocking_space computes:
// the same blocking, so the same bits, and no allocation once a stage has run each of
// its product shapes once.

// Eigen's blocking of C [rows, cols] (row-major) = A [rows, depth] · B on one thread. A
// row-major C is computed as the column-major Cᵀ = Bᵀ Aᵀ, hence the swap.
struct GemmBlockSizes {
  Eigen::Index kc, mc, nc;
  GemmBlockSizes(Eigen::Index rows, Eigen::Index cols, Eigen::Index depth) : kc(depth), mc(cols), nc(rows) {
    Eigen::internal::computeProductBlockingSizes<float, float, 1>(kc, mc, nc, Eigen::Index(1));
  }
};

// The packing buffers of one thread's products.
struct PackingBuffers {
  using Buffer = std::vector<float, Eigen::aligned_allocator<float>>;
  Buffer a, b;
  void fit(const GemmBlockSizes& s) {
#ifndef EIGEN_USE_BLAS  // else Eigen hands float GEMMs to sgemm_ (the WebAssembly build's), which packs on its own
    grow(a, s.mc * s.kc);
    grow(b, s.kc * s.nc);
#else
    (void)s;
#endif
  }
  static void grow(Buffer& buffer, Eigen::Index size) {
    if (buffer.size() < static_cast<size_t>(size)) buffer = Buffer(static_cast<size_t>(size));
  }
};

class GemmBlocking : public Eigen::internal::level3_blocking<float, float> {
 public:
  GemmBlocking(const GemmBlockSizes& sizes, PackingBuffers& buffers) {
    buffers.fit(sizes);
    m_kc = sizes.kc;
    m_mc = sizes.mc;
    m_nc = sizes.nc;
    m_blockA = buffers.a.data();
    m_blockB = buffers.b.data();
  }
};

// The packing buffers of the products one thread starts: a set per slot of its pool
// (parallel_for_slots), so the pieces of a product, on whichever threads they run, use
// buffers this thread made ready before they started.
class GemmScratch {
 public:
  static GemmScratch& of_this_thread() {
    thread_local GemmScratch scratch;
    return scratch;
  }
  // Every slot of this thread's pool made ready for a product of this shape.
  void reserve(Eigen::Index rows, Eigen::Index cols, Eigen::Index depth) {
    slots_.resize(std::max(slots_.size(), static_cast<size_t>(parallel_slots())));
    const GemmBlockSizes sizes(rows, cols, depth);
    for (PackingBuffers& buffers : slots_) buffers.fit(sizes);
  }
  PackingBuffers& slot(int slot) { return slots_[static_cast<size_t>(slot)]; }

 private:
  std::vector<PackingBuffers> slots_;
};

// C (+)= A · B for strided row-major maps C [m,n], A [m,k] and B [k,n], where B is a
// row-major map or the transpose of one (b_order says which storage B has), exactly as
// `C.noalias() (+)= A * B` computes it: Eigen's choice between a coefficient-wise
// product (tiny sizes) and GEMV (a vector result) is kept, neither of which allocates;
// the GEMMs pack into `buffers`.
template <int b_order, class B>
void product(StridedOut C, const StridedMap& A, const B& b, bool accumulate, PackingBuffers& buffers) {
  const Eigen::Index rows = C.rows(), cols = C.cols(), depth = A.cols();
  const bool coefficient_wise = rows + cols + depth < EIGEN_GEMM_TO_COEFFBASED_THRESHOLD && depth > 0;
  if (coefficient_wise || rows == 1 || cols == 1 || depth == 0) {
    if (accumulate)
      C.noalias() += A * b;
    else
      C.noalias() = A * b;
    return;
  }
  if (!accumulate) C.setZero();
  GemmBlocking blocking(GemmBlockSizes(rows, cols, depth), buffers);
  Eigen::internal::general_matrix_matrix_product<Eigen::Index, float, Eigen::RowMajor, false, float, b_order, false,
                                                 Eigen::RowMajor, 1>::run(rows, cols, depth, A.data(), A.outerStride(), b.data(),
                                                                          b.outerStride(), C.data(), 1, C.outerStride(), 1.f, blocking);
}

// C (+)= A · Bᵀ and C (+)= A · B on strided maps.
inline void product_nt(StridedOut C, const StridedMap& A, const StridedMap& B, bool accumulate, PackingBuffers& buffers) {
  product<Eigen::ColMajor>(C, A, B.transpose(), accumulate, buffers);
}
inline void product_nn(StridedOut C, const StridedMap& A, const StridedMap& B, bool accumulate, PackingBuffers& buffers) {
  product<Eigen::RowMajor>(C, A, B, accumulate, buffers);
}
}  // namespace detail

// C[m,n] = A[m,k] · B[n,k]ᵀ (+ C when accumulate). B is a PyTorch-layout weight.
inline void gemm_nt(const float* a, const float* b, float* c, int64_t m, int64_t n, int64_t k, bool accumulate = false) {
  using detail::StridedMap;
  const int64_t width = detail::gemm_column_block(n);
  const int64_t blocks = m * n * k >= detail::parallel_gemm_macs ? (n + width - 1) / width : 1;
  const StridedMap A(a, m, k, Eigen::OuterStride<>(k));
  detail::GemmScratch& scratch = detail::GemmScratch::of_this_thread();
  scratch.reserve(m, blocks == 1 ? n : width, k);
  if (blocks > 1 && n % width != 0) scratch.reserve(m, n % width, k);  // the last, narrower piece
  detail::parallel_for_slots(blocks, [&](int64_t block, int slot) {
    const int64_t first = block * width, cols = blocks == 1 ? n : std::min(width, n - first);
    detail::product_nt(detail::StridedOut(c + first, m, cols, Eigen::OuterStride<>(n)), A,
                       StridedMap(b + first * k, cols, k, Eigen::OuterStride<>(k)), accumulate, scratch.slot(slot));
  });
}

// C[m,n] = A[m,k] · B[k,n] (+ C when accumulate).
inline void gemm_nn(const float* a, const float* b, float* c, int64_t m, int64_t n, int64_t k, bool accumulate = false) {
  using detail::StridedMap;
  detail::GemmScratch& scratch = detail::GemmScratch::of_this_thread();
  scratch.reserve(m, n, k);
  detail::product_nn(detail::StridedOut(c, m, n, Eigen::OuterStride<>(n)), StridedMap(a, m, k, Eigen::OuterStride<>(k)),
                     StridedMap(b, k, n, Eigen::OuterStride<>(n)), accumulate, scratch.slot(0));
}

// torch.nn.functional.linear: y[n,out] = x[n,in] · weight[out,in]ᵀ + bias[out]
// (bias may be null). y must not alias x.
inline void linear(const float* x, int64_t n, const TensorView& weight, const float* bias, float* y) {
  T2H_ASSERT(weight.shape.rank() == 2);
  const int64_t out = weight.shape[0], in = weight.shape[1];
  gemm_nt(x, weight.data, y, n, out, in);
  if (bias)
    MatrixMap(y, n, out).rowwise() += Eigen::Map<const Eigen::RowVectorXf>(bias, out);
}

namespace detail {
// Σ f(x[i]) over 16 lanes in a fixed order, so that the sum is the same bits wherever
// x lies in memory (Eigen's reductions start where the data is aligned) and still
// vectorises.
template <class F>
float lane_sum(const float* x, int64_t n, F&& f) {
  float lanes[16] = {};
  int64_t i = 0;
  for (; i + 16 <= n; i += 16)
    for (int l = 0; l < 16; ++l) lanes[l] += f(x[i + l]);
  for (int64_t l = 0; l < 16 && i + l < n; ++l) lanes[l] += f(x[i + l]);
  float sum = 0.f;
  for (float v : lanes) sum += v;
  return sum;
}
}  // namespace detail

// torch.nn.functional.layer_norm over the last dimension d (biased variance), rows in
// blocks of 32 on the thread pool. y may alias x.
inline void layer_norm(const float* x, float* y, int64_t n, int64_t d, const float* gamma, const float* beta, float eps) {
  constexpr int64_t rows_per_block = 32;
  detail::parallel_for((n + rows_per_block - 1) / rows_per_block, [&](int64_t block) {
    for (int64_t r = block * rows_per_block; r < std::min(n, (block + 1) * rows_per_block); ++r) {
      const float* xr = x + r * d;
      float* yr = y + r * d;
      const float mean = detail::lane_sum(xr, d, [](float v) { return v; }) / static_cast<float>(d);
      const float var = detail::lane_sum(xr, d, [mean](float v) { return (v - mean) * (v - mean); }) / static_cast<float>(d);
      const float inv = 1.f / std::sqrt(var + eps);
      for (int64_t j = 0; j < d; ++j) yr[j] = (xr[j] - mean) * inv * gamma[j] + beta[j];
    }
  });
}

// torch.nn.BatchNorm1d in eval mode on channels-last data x[n, c]: running statistics.
// y may alias x.
inline void batch_norm_eval(const float* x, float* y, int64_t n, int64_t c, const float* running_mean,
                            const float* running_var, const float* gamma, const float* beta, float eps) {
  std::vector<float> scale(static_cast<size_t>(c)), shift(static_cast<size_t>(c));
  for (int64_t j = 0; j < c; ++j) {
    scale[j] = gamma[j] / std::sqrt(running_var[j] + eps);
    shift[j] = beta[j] - running_mean[j] * scale[j];
  }
  for (int64_t r = 0; r < n; ++r)
    for (int64_t j = 0; j < c; ++j) y[r * c + j] = x[r * c + j] * scale[j] + shift[j];
}

namespace detail {
// erfc for float (Numerical Recipes' erfcc: t = 1/(1 + |z|/2), erfc = t·exp(−z² + P(t)),
// relative error below 1.2e-7 everywhere, so GELU's 1 + erf(z) = erfc(−z) stays accurate
// in its negative tail too). Branch-free, so Eigen vectorises it.
template <class Array>
auto erfc_approx(const Array& z) {
  const auto a = z.abs().eval();
  const auto t = (1.f / (1.f + 0.5f * a)).eval();
  auto p = (t * 0.17087277f + -0.82215223f).eval();
  for (float c : {1.48851587f, -1.13520398f, 0.27886807f, -0.18628806f, 0.09678418f, 0.37409196f, 1.00002368f, -1.26551223f})
    p = t * p + c;
  const auto tail = (t * (p - a * a).exp()).eval();
  return (z >= 0.f).select(tail, 2.f - tail).eval();
}

// Applies f to x[0, n) in fixed-size chunks (the last one zero-padded), so the
// temporaries of an Eigen expression live on the stack and stay in L1.
template <class F>
void in_chunks(float* x, int64_t n, F&& f) {
  constexpr int64_t chunk = 256;
  using Chunk = Eigen::Array<float, chunk, 1>;
  for (int64_t i = 0; i < n; i += chunk) {
    const int64_t count = std::min(chunk, n - i);
    Chunk v = Chunk::Zero();
    std::copy(x + i, x + i + count, v.data());
    v = f(v);
    std::copy(v.data(), v.data() + count, x + i);
  }
}
}  // namespace detail

// Softmax of x[0, count) in place (Eigen's vectorised exp on aligned chunks, a fixed-order
// sum: the same bits wherever x lies); the max is subtracted first.
inline void softmax(float* x, int64_t count) {
  float best = x[0];
  for (int64_t i = 1; i < count; ++i) best = std::max(best, x[i]);
  detail::in_chunks(x, count, [best](const auto& v) { return (v - best).exp().eval(); });
  const float inv = 1.f / detail::lane_sum(x, count, [](float v) { return v; });
  for (int64_t i = 0; i < count; ++i) x[i] *= inv;
}

// torch.softmax over the last dimension, in place.
inline void softmax_rows(float* x, int64_t n, int64_t d) {
  for (int64_t r = 0; r < n; ++r) softmax(x + r * d, d);
}

// Element-wise activations, in place over n values.
inline float sigmoid(float v) { return 1.f / (1.f + std::exp(-v)); }

// torch.nn.GELU() (approximate='none'): x · Φ(x) = x/2 · erfc(−x/√2), erfc as above.
inline void gelu(float* x, int64_t n) {
  detail::in_chunks(x, n, [](const auto& v) { return (0.5f * v * detail::erfc_approx((v * -0.70710678118654752440f).eval())).eval(); });
}
// CLIP's QuickGELU: x · sigmoid(1.702 x).
inline void quick_gelu(float* x, int64_t n) {
  detail::in_chunks(x, n, [](const auto& v) { return (v / (1.f + (-1.702f * v).exp())).eval(); });
}
// torch.nn.SiLU: x · sigmoid(x).
inline void silu(float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] * sigmoid(x[i]);
}
inline void relu(float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] > 0.f ? x[i] : 0.f;
}
// torch.nn.LeakyReLU(negative_slope).
inline void leaky_relu(float* x, int64_t n, float negative_slope) {
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] >= 0.f ? x[i] : x[i] * negative_slope;
}
inline void sigmoid(float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) x[i] = sigmoid(x[i]);
}

// The sinusoidal table of "Attention is all you need" as PyTorch code builds it in
// float32: pe[p, 2i] = sin(p · exp(2i · −ln(10000)/d)), pe[p, 2i+1] = cos(…).
// The product is rounded to float32 before sin/cos, as PyTorch does, which matters
// at large p (an ulp of 3333 is 2.4e-4). d must be even.
inline Tensor sinusoidal_table(int64_t rows, int64_t d) {
  T2H_ASSERT(d % 2 == 0);
  Tensor pe(Shape{rows, d});
  const float step = static_cast<float>(-std::log(10000.0) / double(d));
  for (int64_t i = 0; i < d / 2; ++i) {
    const float freq = std::exp(static_cast<float>(2 * i) * step);
    for (int64_t p = 0; p < rows; ++p) {
      const float angle = static_cast<float>(p) * freq;
      pe.at(p, 2 * i) = std::sin(angle);
      pe.at(p, 2 * i + 1) = std::cos(angle);
    }
  }
  return pe;
}

}  // namespace t2h
