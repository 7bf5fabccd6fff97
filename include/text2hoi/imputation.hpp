// text2hoi/imputation.hpp — known values in the diffusion sampler: some entries of the
// motion are given (an object path, keyframes, the first frames of a continuation) and
// the sampler generates the rest around them. Not in the release; no retraining: it
// works with any denoiser, every sampler option and guidance.
//
//   t2h::Imputation known;                               // motion layout (denoiser.hpp)
//   known.weight.assign(net.sizes().motion_size(), 0.f);
//   known.value.assign(net.sizes().motion_size(), 0.f);
//   known.weight[net.sizes().object_offset() + 30 * 9 + 1] = 1;   // frame 30's object y …
//   known.value[net.sizes().object_offset() + 30 * 9 + 1] = 0.25f; // … is 25 cm
//   t2h::SamplerOptions options;
//   options.imputation = known;
//   t2h::sample(net, schedule, condition, options, motion.data());
//
// The method (the replacement method of MDM's editing and RePaint, Lugmayr et al. 2022),
// with w the weight and v the value of an entry, on the schedule's steps k = K−1 … 0
// (timestep t = t_k, ᾱ_k and ᾱ'_k its ᾱ and ᾱ_prev, sampler.hpp), for passes u = 0 … r−1:
//   1. known entries of x_t take their forward-noised value q(x_t | v):
//        x ← w · (√ᾱ_k v + √(1 − ᾱ_k) η) + (1 − w) · x          (only where w > 0)
//   2. the sampler's step x_t → x_{t−1} (DDPM or DDIM, with its own noise ε on pass 0 and
//      noise of this header's stream on passes u ≥ 1);
//   3. on every pass but the last (RePaint's resampling, jump 1), back to x_t by the forward
//      process of that step:  x ← √(ᾱ_k/ᾱ'_k) x + √(1 − ᾱ_k/ᾱ'_k) ξ   (every valid entry).
// After the last step (x_0, the model's x̂0 there):
//   4. residuals r = v − x_0 where w = 1; then x_0 ← w · v + (1 − w) · x_0, so the result is
//      v exactly where w = 1;
//   5. the border blend: within border_frames B of a frame where the same channel is known
//      (w = 1), a free entry (w = 0) moves by the residuals of the nearest such frame before
//      (at distance d_b) and after (d_a), each faded linearly: with ω = 1 − d/(B + 1),
//        x ← x + (ω_b r_b + ω_a r_a) / max(1, ω_b + ω_a)
//      so the free motion meets the given values without a jump (B = 0: no blend). Entries
//      with 0 < w < 1 are not moved by the blend.
// r passes cost r denoiser calls per step (r× the sampler's time); 1 is plain replacement.
//
// Random numbers (rng.hpp, RngStream::imputation), with N = motion_size(), `offset` an
// entry's index in the motion layout and P = max_passes: η, ε (u ≥ 1) and ξ of step t,
// pass u are normal numbers ((t·P + u)·3 + kind)·N + offset with kind 0, 1 and 2. With no
// imputation the sampler draws exactly what it draws without this header.
//
// impose_known() is step 4 and 5 on any [frames, features] block, for callers that put the
// given values back after later stages (constraints.hpp).
// weights_tools/reference/diffusion.py replays all of it (Schedule.sample's `known`).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "denoiser.hpp"
#include "rng.hpp"
#include "status.hpp"
#include "tensor.hpp"

namespace t2h {

struct Imputation {
  static constexpr int max_passes = 32;
  std::vector<float> weight;  // [motion_size] in [0, 1]: 1 given, 0 free; empty = no imputation
  std::vector<float> value;   // [motion_size] the given x_0 (read where weight > 0)
  int passes = 1;             // r: 1 = replacement only, up to max_passes (RePaint's resampling)
  int64_t border_frames = 8;  // B of the border blend (0 … max_frames)
  bool empty() const { return weight.empty(); }
};

// Steps 4 and 5 above on `rows` [frames, features] (row-major), with weight and value of
// the same shape: rows become `value` where weight = 1 and meet it smoothly around.
inline void impose_known(float* rows, const float* weight, const float* value, int64_t frames, int64_t features, int64_t border_frames);

namespace detail {

// One sampling run's imputation: the known entries, checked against the motion's layout,
// and its buffers (allocated here, not in the step loop).
class ImputationRun {
 public:
  // An empty `known` gives an inactive run. `runs` are the motion's valid entries
  // (begin, count) of the present agents.
  static Result<ImputationRun> prepare(const Imputation& known, const DenoiserSizes& sizes, int64_t frames, bool left, bool right);

  bool active() const { return active_; }
  int passes() const { return passes_; }
  // The noise index of (step t, pass u, kind) for the entry at offset 0.
  uint64_t noise_index(int64_t t, int pass, int kind) const {
    return ((uint64_t(t) * uint64_t(Imputation::max_passes) + uint64_t(pass)) * 3 + uint64_t(kind)) * size_;
  }
  // Step 1.
  void replace_known(float* x, float alpha_bar, const Rng& rng, int64_t t, int pass);
  // Step 3 (keep = ᾱ_k/ᾱ'_k).
  void renoise(float* x, float keep, const Rng& rng, int64_t t, int pass);
  // Steps 4 and 5.
  void finish(float* x) const;

 private:
  struct Block {
    int64_t begin, features;
  };
  bool active_ = false;
  int passes_ = 1;
  uint64_t size_ = 0;
  int64_t frames_ = 0, border_ = 0;
  std::vector<Block> blocks_;              // the present agents' blocks of the layout
  std::vector<int64_t> known_;             // offsets with weight > 0, ascending
  std::vector<float> weight_, value_;      // at known_
  std::vector<float> full_weight_, full_value_;  // the whole layout (for the blend)
  FloatBuffer noise_;                      // [motion_size]
};

}  // namespace detail

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline void impose_known(float* rows, const float* weight, const float* value, int64_t frames, int64_t features, int64_t border_frames) {
  const int64_t L = frames, F = features, B = std::max<int64_t>(border_frames, 0);
  std::vector<float> residual(static_cast<size_t>(L));
  std::vector<int64_t> before(static_cast<size_t>(L)), after(static_cast<size_t>(L));
  for (int64_t c = 0; c < F; ++c) {
    auto at = [&](int64_t f) { return f * F + c; };
    bool any = false;
    for (int64_t f = 0; f < L; ++f) {
      const float w = weight[at(f)];
      if (w == 1.f) residual[size_t(f)] = value[at(f)] - rows[at(f)], any = true;
      if (w > 0.f) rows[at(f)] = w * value[at(f)] + (1.f - w) * rows[at(f)];
    }
    if (!any || B == 0) continue;
    // The nearest fully known frame at or before / at or after each frame (−1: none).
    int64_t last = -1;
    for (int64_t f = 0; f < L; ++f) before[size_t(f)] = last = weight[at(f)] == 1.f ? f : last;
    last = -1;
    for (int64_t f = L - 1; f >= 0; --f) after[size_t(f)] = last = weight[at(f)] == 1.f ? f : last;
    for (int64_t f = 0; f < L; ++f) {
      if (weight[at(f)] != 0.f) continue;
      float sum_w = 0.f, shift = 0.f;
      const int64_t near[2] = {before[size_t(f)], after[size_t(f)]};
      for (int64_t k : near) {
        if (k < 0) continue;
        const int64_t d = k < f ? f - k : k - f;
        if (d > B) continue;
        const float w = 1.f - float(d) / float(B + 1);
        sum_w += w;
        shift += w * residual[size_t(k)];
      }
      if (sum_w > 0.f) rows[at(f)] += shift / std::max(1.f, sum_w);
    }
  }
}

namespace detail {

inline Result<ImputationRun> ImputationRun::prepare(const Imputation& known, const DenoiserSizes& z, int64_t frames, bool left, bool right) {
  ImputationRun run;
  if (known.empty()) return run;
  const size_t size = static_cast<size_t>(z.motion_size());
  auto bad = [](const std::string& why) { return Status(StatusCode::invalid_argument, "imputation: " + why); };
  if (known.weight.size() != size || known.value.size() != size)
    return bad("weight and value must have the motion layout's " + std::to_string(size) + " entries each, not " +
               std::to_string(known.weight.size()) + " and " + std::to_string(known.value.size()));
  if (known.passes < 1 || known.passes > Imputation::max_passes)
    return bad(std::to_string(known.passes) + " passes per step; 1 … " + std::to_string(Imputation::max_passes) + " are allowed");
  if (known.border_frames < 0 || known.border_frames > z.max_frames)
    return bad("border of " + std::to_string(known.border_frames) + " frames; 0 … " + std::to_string(z.max_frames) + " are allowed");
  const char* agent_names[3] = {"left hand", "right hand", "object"};
  const int64_t begins[3] = {0, z.right_offset(), z.object_offset()};
  const int64_t widths[3] = {z.hand_features, z.hand_features, z.object_features};
  const bool present[3] = {left, right, true};
  for (int a = 0; a < 3; ++a) {
    for (int64_t f = 0; f < z.max_frames; ++f)
      for (int64_t c = 0; c < widths[a]; ++c) {
        const size_t i = static_cast<size_t>(begins[a] + f * widths[a] + c);
        const float w = known.weight[i];
        const std::string where = std::string(agent_names[a]) + " frame " + std::to_string(f) + " feature " + std::to_string(c);
        if (!(w >= 0.f && w <= 1.f)) return bad("weight " + std::to_string(w) + " at " + where + " is not in [0, 1]");
        if (w == 0.f) continue;
        if (!present[a]) return bad(where + " is given, but the motion has no " + agent_names[a]);
        if (f >= frames) return bad(where + " is given, but the motion has " + std::to_string(frames) + " frames");
        if (!std::isfinite(known.value[i])) return bad("the value at " + where + " is not a finite number");
        run.known_.push_back(static_cast<int64_t>(i));
        run.weight_.push_back(w);
        run.value_.push_back(known.value[i]);
      }
    if (present[a]) run.blocks_.push_back({begins[a], widths[a]});
  }
  run.active_ = true;
  run.passes_ = known.passes;
  run.size_ = size;
  run.frames_ = frames;
  run.border_ = known.border_frames;
  run.full_weight_ = known.weight;
  run.full_value_ = known.value;
  run.noise_.assign(size, 0.f);
  return run;
}

inline void ImputationRun::replace_known(float* x, float alpha_bar, const Rng& rng, int64_t t, int pass) {
  const float signal = std::sqrt(alpha_bar), spread = std::sqrt(1.f - alpha_bar);
  const uint64_t first = noise_index(t, pass, 0);
  for (size_t k = 0; k < known_.size(); ++k) {
    const int64_t i = known_[k];
    float eta;
    rng.normal(RngStream::imputation, first + uint64_t(i), &eta, 1);
    const float w = weight_[k];
    x[i] = w * (signal * value_[k] + spread * eta) + (1.f - w) * x[i];
  }
}

inline void ImputationRun::renoise(float* x, float keep, const Rng& rng, int64_t t, int pass) {
  const float signal = std::sqrt(keep), spread = std::sqrt(1.f - keep);
  const uint64_t first = noise_index(t, pass, 2);
  for (const Block& b : blocks_) {
    const int64_t count = frames_ * b.features;
    float* e = noise_.data() + b.begin;
    rng.normal(RngStream::imputation, first + uint64_t(b.begin), e, uint64_t(count));
    for (int64_t i = 0; i < count; ++i) x[b.begin + i] = signal * x[b.begin + i] + spread * e[i];
  }
}

inline void ImputationRun::finish(float* x) const {
  for (const Block& b : blocks_)
    impose_known(x + b.begin, full_weight_.data() + b.begin, full_value_.data() + b.begin, frames_, b.features, border_);
}

}  // namespace detail
}  // namespace t2h
