// text2hoi/bf16.hpp — bfloat16 products for CPUs with AVX512-BF16, opt-in.
//
//   if (t2h::bf16_supported()) {
//     t2h::PackedBf16 w = t2h::pack_bf16(weight);          // once: [out, in] float → bf16 pairs
//     t2h::linear_bf16(x, n, w, bias, y);                  // y[n,out] = bf16(x) · bf16(W)ᵀ + bias
//   }
//
// The weight is rounded to bfloat16 once, the activations x at every product (round to
// nearest even, as vcvtne2ps2bf16); the products run on vdpbf16ps, which multiplies
// pairs of bf16 exactly and accumulates in float32 — twice the multiply-adds of a float32
// FMA per instruction, and half the bytes of weight to read. The bias, and everything
// around the products (LayerNorm, softmax, the sampler), stay float32. Relative error of
// a product against float32: about 2⁻⁹ per factor, ≈ 3e-3 on a dot product of random
// values (tests/unit/test_bf16.cpp measures it).
//
// Each output element is one dot product over the whole depth in a fixed order, and the
// work is cut into blocks of 48 output columns by the sizes alone: the same bits on any
// thread count (parallel.hpp), as the float32 path.
//
// bf16_supported() asks the CPU at run time (CPUID: AVX512-BF16 and the AVX-512 it
// needs, and the OS saving the AVX-512 registers), so a binary built once runs
// everywhere; the kernels are compiled for that target whatever the build's flags. Not
// available in WebAssembly or on other architectures: bf16_supported() is false there.
#pragma once

#include <cstdint>
#include <cstring>
#include <vector>

#include "ops.hpp"
#include "parallel.hpp"
#include "tensor.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(__EMSCRIPTEN__)
#define T2H_HAVE_BF16_KERNELS 1
#include <cpuid.h>
#include <immintrin.h>
#endif

namespace t2h {

// The arithmetic of the denoiser's transformer layers (GenerateOptions::precision).
enum class Precision {
  fp32,  // float32 throughout: the release's numbers (the default)
  bf16,  // the encoder layers' products in bf16 (this header); needs bf16_supported()
};

// Whether this CPU (and OS) run the bf16 kernels, and if not, why not (a phrase).
bool bf16_supported();
inline const char* bf16_missing() {
#ifdef __EMSCRIPTEN__
  return "WebAssembly has no bf16 products";
#else
  return "this CPU lacks AVX512-BF16";
#endif
}

// A weight [out, in] as bf16 pairs laid out for the kernel: panels of 48 output columns
// (the last one zero-padded), each [ceil(in / 2)][48] pairs (an odd depth padded with 0).
struct PackedBf16 {
  int64_t out = 0, in = 0;
  std::vector<uint32_t> pairs;
  static constexpr int64_t panel = 48;
  int64_t depth_pairs() const { return (in + 1) / 2; }
  int64_t panels() const { return (out + panel - 1) / panel; }
};

// Float to bfloat16 as vcvtne2ps2bf16 rounds: to nearest even, subnormals to a zero of
// their sign, NaN stays NaN.
inline uint16_t to_bf16(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, 4);
  if ((bits & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((bits >> 16) | 0x40u);
  if ((bits & 0x7f800000u) == 0) return static_cast<uint16_t>((bits >> 16) & 0x8000u);
  bits += 0x7fffu + ((bits >> 16) & 1u);
  return static_cast<uint16_t>(bits >> 16);
}
inline float from_bf16(uint16_t value) {
  const uint32_t bits = uint32_t(value) << 16;
  float out;
  std::memcpy(&out, &bits, 4);
  return out;
}

PackedBf16 pack_bf16(const TensorView& weight);

// torch.nn.functional.linear in bf16 (see the top): y[n,out] = x[n,in] · Wᵀ + bias (bias
// may be null). Needs bf16_supported(). y must not alias x.
void linear_bf16(const float* x, int64_t n, const PackedBf16& weight, const float* bias, float* y);

// linear_bf16 on `packed` when it is given, else the float32 linear (ops.hpp) on `weight`.
inline void linear(const float* x, int64_t n, const TensorView& weight, const float* bias, const PackedBf16* packed, float* y) {
  if (packed)
    linear_bf16(x, n, *packed, bias, y);
  else
    linear(x, n, weight, bias, y);
}

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

#ifdef T2H_HAVE_BF16_KERNELS
// One row of in floats as bf16 pairs (a pair is two consecutive values, the first in the
// low half: the row's bf16 values in order), an odd depth padded with 0.
__attribute__((target("avx512f,avx512bf16"))) inline void bf16_row(const float* x, int64_t in, uint32_t* pairs) {
  int64_t i = 0;
  for (; i + 32 <= in; i += 32) {
    const __m512bh v = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(x + i + 16), _mm512_loadu_ps(x + i));
    _mm512_storeu_si512(pairs + i / 2, (__m512i)v);
  }
  for (; i < in; i += 2) pairs[i / 2] = uint32_t(to_bf16(x[i])) | uint32_t(i + 1 < in ? to_bf16(x[i + 1]) : uint16_t(0)) << 16;
}

// x [n, in] as bf16 pairs [n][depth_pairs], in blocks of 32 rows on the thread pool, into
// a buffer the calling thread reuses.
inline const uint32_t* bf16_rows(const float* x, int64_t n, int64_t in) {
  thread_local std::vector<uint32_t> rows;
  const int64_t pairs = (in + 1) / 2, block = 32;
  if (rows.size() < static_cast<size_t>(n * pairs)) rows.resize(static_cast<size_t>(n * pairs));
  uint32_t* out = rows.data();
  parallel_for((n + block - 1) / block, [&](int64_t b) {
    for (int64_t r = b * block; r < std::min(n, (b + 1) * block); ++r) bf16_row(x + r * in, in, out + r * pairs);
  });
  return out;
}

// y[rows, 48-column panel] = x[rows] · panel, for up to 8 rows: 24 float accumulators,
// three 16-column vectors of weight pairs and one broadcast pair per step of depth.
template <int rows>
__attribute__((target("avx512f,avx512bf16"))) void bf16_tile(const uint32_t* x, int64_t depth_pairs, const uint32_t* panel,
                                                             const float* bias, float* y, int64_t y_stride, int64_t columns) {
  __m512 acc[rows][3];
  for (int r = 0; r < rows; ++r) acc[r][0] = acc[r][1] = acc[r][2] = _mm512_setzero_ps();
  for (int64_t p = 0; p < depth_pairs; ++p) {
    const uint32_t* w = panel + p * PackedBf16::panel;
    const __m512bh w0 = (__m512bh)_mm512_loadu_si512(w), w1 = (__m512bh)_mm512_loadu_si512(w + 16),
                   w2 = (__m512bh)_mm512_loadu_si512(w + 32);
    for (int r = 0; r < rows; ++r) {
      const __m512bh xr = (__m512bh)_mm512_set1_epi32(static_cast<int>(x[r * depth_pairs + p]));
      acc[r][0] = _mm512_dpbf16_ps(acc[r][0], xr, w0);
      acc[r][1] = _mm512_dpbf16_ps(acc[r][1], xr, w1);
      acc[r][2] = _mm512_dpbf16_ps(acc[r][2], xr, w2);
    }
  }
  for (int c = 0; c < 3; ++c) {
    const int64_t first = 16 * c;
    if (first >= columns) break;
    const __mmask16 mask = columns - first >= 16 ? __mmask16(0xffff) : __mmask16((1u << (columns - first)) - 1);
    const __m512 b = bias ? _mm512_maskz_loadu_ps(mask, bias + first) : _mm512_setzero_ps();
    for (int r = 0; r < rows; ++r) _mm512_mask_storeu_ps(y + r * y_stride + first, mask, _mm512_add_ps(acc[r][c], b));
  }
}

__attribute__((target("avx512f,avx512bf16"))) inline void bf16_panel(const uint32_t* x, int64_t n, int64_t depth_pairs,
                                                                     const uint32_t* panel, const float* bias, float* y,
                                                                     int64_t y_stride, int64_t columns) {
  int64_t r = 0;
  for (; r + 8 <= n; r += 8) bf16_tile<8>(x + r * depth_pairs, depth_pairs, panel, bias, y + r * y_stride, y_stride, columns);
  const auto rest = [&](auto tile) { tile(x + r * depth_pairs, depth_pairs, panel, bias, y + r * y_stride, y_stride, columns); };
  switch (n - r) {
    case 7: rest(bf16_tile<7>); break;
    case 6: rest(bf16_tile<6>); break;
    case 5: rest(bf16_tile<5>); break;
    case 4: rest(bf16_tile<4>); break;
    case 3: rest(bf16_tile<3>); break;
    case 2: rest(bf16_tile<2>); break;
    case 1: rest(bf16_tile<1>); break;
    default: break;
  }
}
#endif
}  // namespace detail

inline bool bf16_supported() {
#ifdef T2H_HAVE_BF16_KERNELS
  static const bool supported = [] {
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & bit_OSXSAVE)) return false;
    // XCR0: the OS saves the SSE, AVX and the three AVX-512 register states.
    uint32_t xcr0_low, xcr0_high;
    __asm__("xgetbv" : "=a"(xcr0_low), "=d"(xcr0_high) : "c"(0));
    if ((xcr0_low & 0xe6) != 0xe6) return false;
    if (!__get_cpuid_count(7, 0, &a, &b, &c, &d) || !(b & bit_AVX512F)) return false;
    return __get_cpuid_count(7, 1, &a, &b, &c, &d) && (a & (1u << 5));  // leaf 7.1 EAX[5]: AVX512_BF16
  }();
  return supported;
#else
  return false;
#endif
}

inline PackedBf16 pack_bf16(const TensorView& weight) {
  PackedBf16 w;
  w.out = weight.shape[0];
  w.in = weight.shape[1];
  const int64_t pairs = w.depth_pairs(), width = PackedBf16::panel;
  w.pairs.assign(static_cast<size_t>(w.panels() * pairs * width), 0u);
  for (int64_t o = 0; o < w.out; ++o)
    for (int64_t p = 0; p < pairs; ++p) {
      const float* v = weight.data + o * w.in + 2 * p;
      const uint16_t lo = to_bf16(v[0]), hi = 2 * p + 1 < w.in ? to_bf16(v[1]) : uint16_t(0);
      w.pairs[size_t(((o / width) * pairs + p) * width + o % width)] = uint32_t(lo) | uint32_t(hi) << 16;
    }
  return w;
}

inline void linear_bf16(const float* x, int64_t n, const PackedBf16& weight, const float* bias, float* y) {
#ifdef T2H_HAVE_BF16_KERNELS
  const uint32_t* rows = detail::bf16_rows(x, n, weight.in);
  const int64_t pairs = weight.depth_pairs(), width = PackedBf16::panel;
  detail::parallel_for(weight.panels(), [&](int64_t panel) {
    const int64_t first = panel * width;
    detail::bf16_panel(rows, n, pairs, weight.pairs.data() + panel * pairs * width, bias ? bias + first : nullptr, y + first,
                       weight.out, std::min(width, weight.out - first));
  });
#else
  (void)x, (void)n, (void)weight, (void)bias, (void)y;
  T2H_ASSERT(false && "linear_bf16 without bf16 kernels");
#endif
}

}  // namespace t2h
