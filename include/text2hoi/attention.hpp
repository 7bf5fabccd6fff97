// text2hoi/attention.hpp — multi-head self-attention as torch.nn.MultiheadAttention
// computes it, with a causal mask (CLIP) and/or a key-padding mask (the motion
// transformers).
//
//   t2h::AttentionWeights w{in_proj_weight, in_proj_bias, out_proj_weight, out_proj_bias, heads};
//   t2h::AttentionMask mask;            // everything visible
//   mask.key_valid = valid.data();      // 0 = padded key, ignored by every query
//   t2h::self_attention(w, x, n, out, mask);
//
// The weights are the module's own tensors: in_proj_weight [3D, D] stacks the Q, K and
// V projections, out_proj is [D, D]. A query row whose keys are all masked gets a zero
// output (PyTorch would give NaN); the stages never produce such rows for valid tokens.
// A loop (e.g. a sampler's steps) passes an AttentionScratch so that calls reuse buffers.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "bf16.hpp"
#include "ops.hpp"
#include "parallel.hpp"

namespace t2h {

struct AttentionWeights {
  TensorView in_proj_weight;   // [3D, D]
  TensorView in_proj_bias;     // [3D]
  TensorView out_proj_weight;  // [D, D]
  TensorView out_proj_bias;    // [D]
  int heads = 1;
  // bf16 copies of the two projections (bf16.hpp), used instead of them when set.
  const PackedBf16* in_proj_bf16 = nullptr;
  const PackedBf16* out_proj_bf16 = nullptr;

  int64_t width() const { return out_proj_weight.shape[0]; }
};

struct AttentionMask {
  bool causal = false;                // query i sees keys j <= i only
  const uint8_t* key_valid = nullptr;  // per key: 1 = attend, 0 = padding; null = all valid
};

// Buffers of self_attention, kept by the caller and reused across calls.
struct AttentionScratch {
  FloatBuffer qkv, keys, scores, context;
  std::vector<int64_t> key_index;

  // Sizes the buffers for `sequences` sequences of n tokens of width d in `heads` heads
  // (self_attention does it too).
  void reserve(int64_t n, int64_t d, int64_t heads, int64_t sequences = 1) {
    qkv.resize(static_cast<size_t>(sequences * n * 3 * d));
    keys.resize(static_cast<size_t>(sequences * n * 2 * d));
    scores.resize(static_cast<size_t>(sequences * heads * n * n));
    context.resize(static_cast<size_t>(sequences * n * d));
    key_index.reserve(static_cast<size_t>(n));
  }
};

// out[B·n, D] = MultiheadAttention(x, x, x) for B = `sequences` sequences of n tokens one
// after the other in x[B·n, D] (a batch: the projections run on all B·n rows at once, the
// attention within each sequence; the mask applies to every sequence). out must not
// alias x. Padded keys are left out of every product, so whatever a padded token holds
// (even NaN) never reaches another token.
inline void self_attention(const AttentionWeights& w, const float* x, int64_t n, float* out, const AttentionMask& mask,
                           AttentionScratch& scratch, int64_t sequences = 1) {
  const int64_t d = w.width();
  const int64_t hd = d / w.heads;
  T2H_ASSERT(hd * w.heads == d && w.in_proj_weight.shape[0] == 3 * d && sequences >= 1);
  scratch.reserve(n, d, w.heads, sequences);
  linear(x, sequences * n, w.in_proj_weight, w.in_proj_bias.data, w.in_proj_bf16, scratch.qkv.data());

  // The keys and values: columns [D, 3D) of the projection, or with a padding mask
  // the valid rows of them gathered into `keys` (m per sequence).
  const float* kv = scratch.qkv.data() + d;
  int64_t kv_stride = 3 * d, m = n;
  scratch.key_index.clear();
  if (mask.key_valid) {
    for (int64_t j = 0; j < n; ++j)
      if (mask.key_valid[j]) scratch.key_index.push_back(j);
    m = static_cast<int64_t>(scratch.key_index.size());
    for (int64_t b = 0; b < sequences; ++b)
      for (int64_t k = 0; k < m; ++k) {
        const float* row = scratch.qkv.data() + (b * n + scratch.key_index[size_t(k)]) * 3 * d + d;
        std::copy(row, row + 2 * d, scratch.keys.data() + (b * m + k) * 2 * d);
      }
    kv = scratch.keys.data();
    kv_stride = 2 * d;
  }
  if (m == 0) {  // no key at all: every output row is the out_proj bias
    std::fill(scratch.context.begin(), scratch.context.begin() + sequences * n * d, 0.f);
    linear(scratch.context.data(), sequences * n, w.out_proj_weight, w.out_proj_bias.data, w.out_proj_bf16, out);
    return;
  }

  // Per sequence and head, Q, K and V are column blocks: strided maps, so both products
  // are GEMMs. The (sequence, head) pairs are independent: they run on the thread pool
  // (parallel.hpp), each with its own block of scores.
  using Block = detail::StridedMap;
  const float scale = 1.f / std::sqrt(static_cast<float>(hd));
  detail::GemmScratch& gemm = detail::GemmScratch::of_this_thread();
  gemm.reserve(n, m, hd);  // Q Kᵀ
  gemm.reserve(n, hd, m);  // scores V
  detail::parallel_for_slots(sequences * w.heads, [&](int64_t piece, int slot) {
    const int64_t b = piece / w.heads, h = piece % w.heads;
    float* head_scores = scratch.scores.data() + piece * n * m;
    const float* keys = kv + b * m * kv_stride;
    const Block Q(scratch.qkv.data() + b * n * 3 * d + h * hd, n, hd, Eigen::OuterStride<>(3 * d));
    const Block K(keys + h * hd, m, hd, Eigen::OuterStride<>(kv_stride)), V(keys + d + h * hd, m, hd, Eigen::OuterStride<>(kv_stride));
    detail::product_nt(detail::StridedOut(head_scores, n, m, Eigen::OuterStride<>(m)), Q, K, false, gemm.slot(slot));
    int64_t visible = m;  // keys query i sees: all, or with the causal mask those j <= i
    if (mask.causal) visible = 0;
    for (int64_t i = 0; i < n; ++i) {
      float* s = head_scores + i * m;
      if (mask.causal)  // the kept keys are in order, so the visible ones are a prefix
        while (visible < m && (mask.key_valid ? scratch.key_index[size_t(visible)] : visible) <= i) ++visible;
      std::fill(s + visible, s + m, 0.f);
      if (visible == 0) continue;  // no visible key: a zero row of weights gives a zero output
      detail::ArrayMap(s, visible) *= scale;
      softmax(s, visible);
    }
    detail::product_nn(detail::StridedOut(scratch.context.data() + b * n * d + h * hd, n, hd, Eigen::OuterStride<>(d)),
                       Block(head_scores, n, m, Eigen::OuterStride<>(m)), V, false, gemm.slot(slot));
  });
  linear(scratch.context.data(), sequences * n, w.out_proj_weight, w.out_proj_bias.data, w.out_proj_bf16, out);
}

// The same with buffers of its own, for one-off calls.
inline void self_attention(const AttentionWeights& w, const float* x, int64_t n, float* out, const AttentionMask& mask = {}) {
  AttentionScratch scratch;
  self_attention(w, x, n, out, mask, scratch);
}

}  // namespace t2h
