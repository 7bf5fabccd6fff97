// text2hoi/denoiser.hpp — the motion diffusion transformer of Text2HOI (texthom.pth):
// x̂0 = f(x_t, t, c_text, F) for one sample.
//
//   t2h::Result<t2h::Denoiser> net = t2h::Denoiser::load(file);       // prefix "texthom"
//   t2h::DenoiserCondition c{text_feature, object_condition, l_hat, /*left*/ true, /*right*/ true};
//   t2h::DenoiserWorkspace ws;
//   if (t2h::Status s = net->prepare(c, ws); !s) return s;            // once per generation
//   std::vector<float> x0(net->sizes().motion_size());
//   t2h::Status s = net->denoise(x_t.data(), t, ws, x0.data());       // every step
//
// Motion layout (x_t and x̂0, motion_size() floats each): the release's three tensors
// one after the other, each row-major over all max_frames frames:
//   [ left hand: max_frames × hand_features | right hand: the same | object: max_frames × object_features ]
// Valid positions are frames 0 … frames-1 of each present hand and of the object (the
// release's valid masks). denoise() never reads invalid positions of x_t and writes 0 to
// the invalid positions of x̂0 (with frames = 0 nothing is valid and x̂0 is all 0).
//
// The computation (release lib/networks/texthom.py:89-132):
//   condition token  e = MLP_t(PE[t]) + embed_text(c_text) + embed_obj(F) + PE[0]
//   agent token      init_fc_<agent>(x_agent,l) + PE[l] + A_agent        (frame l = 1 … frames)
// where PE = sequence_pos_encoder.pe, MLP_t = Linear → SiLU → Linear, and the agent
// codes A are rows 1, R/3, 2R/3 of sequence_hand_encoder.pe (R = pe_rows, integer
// division); then the post-LN encoder (torch.nn.TransformerEncoder, no final norm) and
// the heads out_fc_<hand>([h_hand,l | h_obj,l]) and out_fc_obj(h_obj,l).
// The release runs all 1 + 3·max_frames tokens and masks the keys of padded frames and
// absent hands. Masked keys never influence other tokens, so the outputs at valid
// positions do not depend on those tokens at all: this header drops them instead of
// masking (exact up to float rounding, and faster for short motions or one hand). The
// sequence is [e | left tokens | right tokens | object tokens], present agents only.
// prepare() computes once per generation every term that does not depend on t or x_t.
// Classifier-free guidance (DenoiserCondition::guidance ≠ 1) appends the unconditional
// sequence (condition token from zero text and object features) to the batch.
//
// Metadata (text2hoi.<prefix>.*, u32): d_model, layers, heads, ffn, hand_features,
// object_features, text_features, object_condition, max_frames, pe_rows.
// Tensors (<prefix>.*, the release's state_dict names; D = d_model):
//   init_fc_lhand.fc.{weight [D, hand], bias [D]}, init_fc_rhand.fc.*, init_fc_obj.fc.{weight [D, object], bias}
//   sequence_pos_encoder.pe [pe_rows, 1, D], sequence_hand_encoder.pe [pe_rows, 1, D]
//   seqTransEncoder.layers.<i>.* (see transformer.hpp, post-LN)
//   embed_timestep.time_embed.{0,2}.{weight [D, D], bias [D]}
//   embed_text.{weight [D, text], bias}, embed_obj.{weight [D, object_condition], bias}
//   out_fc_lhand.fc.{weight [hand, 2D], bias}, out_fc_rhand.fc.*, out_fc_obj.fc.{weight [object, D], bias}
// The release's third copy of the table, embed_timestep.sequence_pos_encoder.pe, is the
// same buffer as sequence_pos_encoder.pe; it is not read (the exporter leaves it out).
//
// Precision::bf16 (DenoiserCondition::precision, bf16.hpp; CPUs with AVX512-BF16): the
// encoder layers' four products (QKV, output projection, both FFN layers) in bfloat16 on
// weights converted once, at the first such prepare(); the attention scores, the input
// projections and heads, LayerNorm, softmax and the sampler stay float32. Not the
// release's numbers: x̂0 moves about 0.8 % (relative RMS) from float32's.
//
// Thread safety: a Denoiser is immutable after load (the bf16 weights are made once under
// a std::once_flag); each thread uses its own workspace.
#pragma once

#include <algorithm>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "layers.hpp"
#include "ops.hpp"
#include "status.hpp"
#include "tensor.hpp"
#include "transformer.hpp"
#include "weights.hpp"

namespace t2h {

// The hyper-parameters of a loaded denoiser (the metadata above).
struct DenoiserSizes {
  int64_t d_model = 0, layers = 0, heads = 0, ffn = 0;
  int64_t hand_features = 0, object_features = 0, text_features = 0, object_condition = 0;
  int64_t max_frames = 0, pe_rows = 0;

  // Offsets of the three blocks of the motion layout, and its total size.
  int64_t right_offset() const { return max_frames * hand_features; }
  int64_t object_offset() const { return 2 * max_frames * hand_features; }
  int64_t motion_size() const { return max_frames * (2 * hand_features + object_features); }
};

// The inputs of one generation that stay fixed over the diffusion steps. The pointers
// are read by prepare() only.
struct DenoiserCondition {
  const float* text = nullptr;    // c_text [text_features], CLIP's feature as is (not normalised)
  const float* object = nullptr;  // F [object_condition] = [g | contact map | s_obj | centroid]
  int64_t frames = 0;             // L_hat, 0 … max_frames
  bool left_hand = true;
  bool right_hand = true;
  // Classifier-free guidance scale s, 0 … max_guidance: x̂0 = x̂0(∅) + s · (x̂0(c) − x̂0(∅)),
  // where ∅ is the release's dropped condition (text and object features all zero, as in
  // training with condition dropout). 1 = the conditional pass alone (the release); any
  // other value runs both passes as one batch of two sequences.
  float guidance = 1.f;
  // bf16: the encoder layers' products in bfloat16 (bf16.hpp; needs bf16_supported()).
  // The layers' weights are converted once, at the first such prepare().
  Precision precision = Precision::fp32;
};

// Per-generation state and buffers of one denoise() caller; reused across steps so that
// the step loop does not allocate.
class DenoiserWorkspace {
 public:
  int64_t tokens() const { return tokens_; }  // sequence length; 0 until prepared

 private:
  friend class Denoiser;
  int64_t width_ = 0, frames_ = 0, tokens_ = 0;
  bool left_ = false, right_ = false;
  Tensor codes_;       // [tokens, D]: every term of the tokens except W_in x_t and MLP_t(PE[t])
  Tensor sequence_;    // [tokens, D]
  Tensor time_in_, time_out_;  // [1, D] each
  Tensor head_input_;  // [frames, 2D]: [h_hand,l | h_obj,l]
  EncoderScratch encoder_;
  // Guidance: the second sequence of the batch is the unconditional one.
  float guidance_ = 1.f;
  int64_t sequences_ = 1;
  Tensor unconditional_row_;  // [1, D]: its condition token without the time term
  Tensor unconditional_x0_;   // [motion_size]
  const EncoderBf16* bf16_ = nullptr;  // the encoder's bf16 weights, or null: float32
};

class Denoiser {
 public:
  static constexpr float max_guidance = 20.f;

  static Result<Denoiser> load(const WeightFile& file, const std::string& prefix = "texthom");

  const DenoiserSizes& sizes() const { return sizes_; }

  // Checks the condition and precomputes everything that does not depend on t or x_t.
  Status prepare(const DenoiserCondition& condition, DenoiserWorkspace& ws) const;

  // x0[motion_size] = x̂0 for x_t[motion_size] at diffusion step t (0 ≤ t < pe_rows),
  // for the generation `ws` was prepared for. x0 must not alias x_t.
  Status denoise(const float* x_t, int64_t t, DenoiserWorkspace& ws, float* x0) const;

 private:
  const float* pe_row(int64_t row) const { return frame_table_.data + row * sizes_.d_model; }

  DenoiserSizes sizes_;
  Linear in_left_, in_right_, in_object_;
  TensorView frame_table_, agent_table_;  // [pe_rows, 1, D]
  TransformerEncoder encoder_;
  // The encoder's bf16 weights, made at the first bf16 prepare() (shared by copies).
  struct LazyBf16 {
    std::once_flag once;
    EncoderBf16 weights;
  };
  std::shared_ptr<LazyBf16> bf16_ = std::make_shared<LazyBf16>();
  Linear time_first_, time_second_, embed_text_, embed_object_;
  Linear out_left_, out_right_, out_object_;
};

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline Result<Denoiser> Denoiser::load(const WeightFile& file, const std::string& prefix) {
  StageLoader in(file, prefix);
  const std::string key = "text2hoi." + prefix + ".";
  Denoiser n;
  DenoiserSizes& s = n.sizes_;
  s.d_model = in.positive_int(key + "d_model");
  s.layers = in.positive_int(key + "layers");
  s.heads = in.positive_int(key + "heads");
  s.ffn = in.positive_int(key + "ffn");
  s.hand_features = in.positive_int(key + "hand_features");
  s.object_features = in.positive_int(key + "object_features");
  s.text_features = in.positive_int(key + "text_features");
  s.object_condition = in.positive_int(key + "object_condition");
  s.max_frames = in.positive_int(key + "max_frames");
  s.pe_rows = in.positive_int(key + "pe_rows");
  // Frames use rows 1 … max_frames of the table.
  if (in.ok() && s.pe_rows <= s.max_frames)
    in.fail(Status(StatusCode::format_error, "metadata '" + key + "pe_rows' is " + std::to_string(s.pe_rows) +
                                                 ", it must exceed max_frames (" + std::to_string(s.max_frames) + ")"));
  const int64_t d = s.d_model;
  n.in_left_ = Linear::load(in, "init_fc_lhand.fc", d, s.hand_features);
  n.in_right_ = Linear::load(in, "init_fc_rhand.fc", d, s.hand_features);
  n.in_object_ = Linear::load(in, "init_fc_obj.fc", d, s.object_features);
  n.frame_table_ = in.tensor("sequence_pos_encoder.pe", {s.pe_rows, 1, d});
  n.agent_table_ = in.tensor("sequence_hand_encoder.pe", {s.pe_rows, 1, d});
  n.encoder_ = TransformerEncoder::load(in, EncoderStyle::torch_post_norm, "seqTransEncoder.layers", s.layers, d, s.heads, s.ffn);
  n.time_first_ = Linear::load(in, "embed_timestep.time_embed.0", d, d);
  n.time_second_ = Linear::load(in, "embed_timestep.time_embed.2", d, d);
  n.embed_text_ = Linear::load(in, "embed_text", d, s.text_features);
  n.embed_object_ = Linear::load(in, "embed_obj", d, s.object_condition);
  n.out_left_ = Linear::load(in, "out_fc_lhand.fc", s.hand_features, 2 * d);
  n.out_right_ = Linear::load(in, "out_fc_rhand.fc", s.hand_features, 2 * d);
  n.out_object_ = Linear::load(in, "out_fc_obj.fc", s.object_features, d);
  if (!in.ok()) return in.status();
  return n;
}

inline Status Denoiser::prepare(const DenoiserCondition& c, DenoiserWorkspace& ws) const {
  const DenoiserSizes& s = sizes_;
  if (!c.text || !c.object) return Status(StatusCode::invalid_argument, "denoiser: the text feature and the object condition must be given");
  if (c.frames < 0 || c.frames > s.max_frames)
    return Status(StatusCode::invalid_argument, "denoiser: motion length " + std::to_string(c.frames) + " is outside [0, " +
                                                    std::to_string(s.max_frames) + "]");
  if (!(c.guidance >= 0.f && c.guidance <= max_guidance))
    return Status(StatusCode::invalid_argument, "denoiser: guidance scale " + std::to_string(c.guidance) + " is outside [0, " +
                                                    std::to_string(max_guidance) + "]");
  if (c.precision == Precision::bf16 && !bf16_supported())
    return Status(StatusCode::invalid_argument, std::string("denoiser: bf16 was asked for, but ") + bf16_missing());
  ws.bf16_ = nullptr;
  if (c.precision == Precision::bf16) {
    std::call_once(bf16_->once, [this] { bf16_->weights = encoder_.pack_bf16(); });
    ws.bf16_ = &bf16_->weights;
  }
  const int64_t d = s.d_model, frames = c.frames;
  ws.width_ = d;
  ws.guidance_ = c.guidance;
  ws.sequences_ = c.guidance == 1.f ? 1 : 2;
  ws.frames_ = frames;
  ws.left_ = c.left_hand;
  ws.right_ = c.right_hand;
  ws.tokens_ = 1 + frames * (1 + int64_t(c.left_hand) + int64_t(c.right_hand));
  ws.codes_.resize({ws.tokens_, d});
  ws.sequence_.resize({ws.sequences_ * ws.tokens_, d});
  ws.time_in_.resize({1, d});
  ws.time_out_.resize({1, d});
  ws.head_input_.resize({frames, 2 * d});
  encoder_.reserve(ws.encoder_, ws.tokens_, ws.sequences_);
  if (ws.sequences_ == 2) {  // embed_text(0) + embed_obj(0) + PE[0]: the biases
    ws.unconditional_row_.resize({1, d});
    ws.unconditional_x0_.resize({s.motion_size()});
    for (int64_t j = 0; j < d; ++j)
      ws.unconditional_row_.data()[j] = embed_text_.bias.data[j] + embed_object_.bias.data[j] + pe_row(0)[j];
  }

  // Condition token without its time term: embed_text(c) + embed_obj(F) + PE[0].
  float* row = ws.codes_.row(0);
  embed_text_(c.text, 1, row);
  embed_object_(c.object, 1, ws.time_in_.data());
  const float* pe0 = pe_row(0);
  for (int64_t j = 0; j < d; ++j) row[j] += ws.time_in_.data()[j] + pe0[j];

  // Agent tokens without W_in x_t: bias + frame code PE[l] + agent code.
  int64_t r = 1;
  auto add_agent = [&](const Linear& in, int64_t agent_row) {
    const float* agent = agent_table_.data + agent_row * d;
    for (int64_t l = 1; l <= frames; ++l, ++r) {
      float* out = ws.codes_.row(r);
      const float* frame = pe_row(l);
      for (int64_t j = 0; j < d; ++j) out[j] = in.bias.data[j] + frame[j] + agent[j];
    }
  };
  if (c.left_hand) add_agent(in_left_, 1);
  if (c.right_hand) add_agent(in_right_, s.pe_rows / 3);
  add_agent(in_object_, 2 * s.pe_rows / 3);
  return ok_status();
}

inline Status Denoiser::denoise(const float* x_t, int64_t t, DenoiserWorkspace& ws, float* x0) const {
  const DenoiserSizes& s = sizes_;
  if (ws.tokens_ == 0 || ws.width_ != s.d_model)
    return Status(StatusCode::invalid_argument, "denoiser: the workspace was not prepared for this model (call prepare first)");
  if (t < 0 || t >= s.pe_rows)
    return Status(StatusCode::invalid_argument, "denoiser: diffusion step " + std::to_string(t) + " is outside the timestep table [0, " +
                                                    std::to_string(s.pe_rows) + ")");
  std::fill(x0, x0 + s.motion_size(), 0.f);
  const int64_t d = s.d_model, frames = ws.frames_;
  if (frames == 0) return ok_status();  // no valid position

  float* seq = ws.sequence_.data();
  std::copy(ws.codes_.data(), ws.codes_.data() + ws.tokens_ * d, seq);
  time_first_(pe_row(t), 1, ws.time_in_.data());
  silu(ws.time_in_.data(), d);
  time_second_(ws.time_in_.data(), 1, ws.time_out_.data());
  for (int64_t j = 0; j < d; ++j) seq[j] += ws.time_out_.data()[j];

  // Agent blocks are contiguous in both x_t and the sequence: one GEMM each.
  const float* x_left = x_t;
  const float* x_right = x_t + s.right_offset();
  const float* x_object = x_t + s.object_offset();
  float* h_left = ws.left_ ? seq + d : nullptr;
  float* h_right = ws.right_ ? seq + (1 + frames * int64_t(ws.left_)) * d : nullptr;
  float* h_object = seq + (ws.tokens_ - frames) * d;
  if (h_left) gemm_nt(x_left, in_left_.weight.data, h_left, frames, d, s.hand_features, true);
  if (h_right) gemm_nt(x_right, in_right_.weight.data, h_right, frames, d, s.hand_features, true);
  gemm_nt(x_object, in_object_.weight.data, h_object, frames, d, s.object_features, true);

  if (ws.sequences_ == 2) {  // the unconditional sequence: the same but its first row
    float* second = seq + ws.tokens_ * d;
    std::copy(seq, seq + ws.tokens_ * d, second);
    for (int64_t j = 0; j < d; ++j) second[j] = ws.unconditional_row_.data()[j] + ws.time_out_.data()[j];
  }

  encoder_.forward(seq, ws.tokens_, {}, ws.encoder_, ws.sequences_, ws.bf16_);

  // The heads of sequence b write the motion layout at `out`.
  auto heads = [&](int64_t b, float* out) {
    const int64_t shift = b * ws.tokens_ * d;
    const float* object = h_object + shift;
    auto hand_head = [&](const Linear& head, const float* h_hand, float* hand_out) {
      float* cat = ws.head_input_.data();
      for (int64_t l = 0; l < frames; ++l) {
        std::copy(h_hand + l * d, h_hand + (l + 1) * d, cat + l * 2 * d);
        std::copy(object + l * d, object + (l + 1) * d, cat + l * 2 * d + d);
      }
      head(cat, frames, hand_out);
    };
    if (h_left) hand_head(out_left_, h_left + shift, out);
    if (h_right) hand_head(out_right_, h_right + shift, out + s.right_offset());
    out_object_(object, frames, out + s.object_offset());
  };
  heads(0, x0);
  if (ws.sequences_ == 2) {
    float* u = ws.unconditional_x0_.data();
    heads(1, u);
    const float scale = ws.guidance_;
    auto guide = [&](int64_t begin, int64_t count) {
      for (int64_t i = begin; i < begin + count; ++i) x0[i] = u[i] + scale * (x0[i] - u[i]);
    };
    if (h_left) guide(0, frames * s.hand_features);
    if (h_right) guide(s.right_offset(), frames * s.hand_features);
    guide(s.object_offset(), frames * s.object_features);
  }
  return ok_status();
}

}  // namespace t2h
