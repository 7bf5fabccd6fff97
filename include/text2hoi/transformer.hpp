// text2hoi/transformer.hpp — transformer encoder stacks, as the two PyTorch codebases
// we load write them:
//
//  * post-LN, torch.nn.TransformerEncoderLayer (norm_first=False): the motion denoiser
//    and the refiner. Per layer "<prefix>.<i>.self_attn.{in_proj_weight,in_proj_bias,
//    out_proj.weight,out_proj.bias}", "linear1", "linear2", "norm1", "norm2";
//      x = norm1(x + attn(x));  x = norm2(x + linear2(act(linear1(x))))
//  * pre-LN, CLIP's ResidualAttentionBlock: the text encoder. Per layer
//    "<prefix>.<i>.attn.*", "ln_1", "mlp.c_fc", "mlp.c_proj", "ln_2";
//      x = x + attn(ln_1(x));  x = x + c_proj(act(c_fc(ln_2(x))))
//
//   t2h::StageLoader in(file, "texthom");
//   auto enc = t2h::TransformerEncoder::load(in, t2h::EncoderStyle::torch_post_norm,
//                                            "seqTransEncoder.layers", layers, width, heads, ffn);
//   enc.forward(x, n, mask);   // in place over x[n, width]
//   enc.forward(x, n, mask, scratch);   // the same, reusing an EncoderScratch (loops)
//   enc.forward(x, n, mask, scratch, 2);   // a batch of 2 sequences of n tokens in x[2n, width]
//
// Dropout is absent (inference). Sizes come from the caller, who reads them from the
// weight file's metadata; every tensor shape is checked at load.
#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include "attention.hpp"
#include "layers.hpp"

namespace t2h {

enum class EncoderStyle {
  torch_post_norm,  // nn.TransformerEncoderLayer, exact (erf) GELU
  clip_pre_norm,    // CLIP ResidualAttentionBlock, QuickGELU
};

// Buffers of TransformerEncoder::forward, kept by the caller and reused across calls.
struct EncoderScratch {
  AttentionScratch attention;
  FloatBuffer a, h, b;
};

struct EncoderLayer {
  AttentionWeights attention;
  LayerNorm norm_attention, norm_ffn;  // norm1/ln_1, norm2/ln_2
  Linear ffn_in, ffn_out;              // linear1/c_fc, linear2/c_proj
};

// bf16 copies of every layer's four products (bf16.hpp), for forward(…, bf16).
struct EncoderBf16 {
  struct Layer {
    PackedBf16 in_proj, out_proj, ffn_in, ffn_out;
  };
  std::vector<Layer> layers;
};

class TransformerEncoder {
 public:
  static TransformerEncoder load(StageLoader& in, EncoderStyle style, const std::string& prefix, int64_t layers,
                                 int64_t width, int64_t heads, int64_t ffn) {
    TransformerEncoder enc;
    enc.style_ = style;
    enc.width_ = width;
    if (in.ok() && (heads < 1 || width % heads != 0))
      in.fail(Status(StatusCode::format_error, "width " + std::to_string(width) + " is not divisible by " + std::to_string(heads) + " heads"));
    const bool torch = style == EncoderStyle::torch_post_norm;
    for (int64_t i = 0; i < layers && in.ok(); ++i) {
      const std::string p = prefix + "." + std::to_string(i) + ".";
      const std::string attn = p + (torch ? "self_attn." : "attn.");
      EncoderLayer l;
      l.attention = AttentionWeights{in.tensor(attn + "in_proj_weight", {3 * width, width}), in.tensor(attn + "in_proj_bias", {3 * width}),
                                     in.tensor(attn + "out_proj.weight", {width, width}), in.tensor(attn + "out_proj.bias", {width}),
                                     static_cast<int>(heads)};
      l.norm_attention = LayerNorm::load(in, p + (torch ? "norm1" : "ln_1"), width);
      l.norm_ffn = LayerNorm::load(in, p + (torch ? "norm2" : "ln_2"), width);
      l.ffn_in = Linear::load(in, p + (torch ? "linear1" : "mlp.c_fc"), ffn, width);
      l.ffn_out = Linear::load(in, p + (torch ? "linear2" : "mlp.c_proj"), width, ffn);
      enc.layers_.push_back(l);
    }
    return enc;
  }

  int64_t width() const { return width_; }
  size_t layers() const { return layers_.size(); }

  EncoderBf16 pack_bf16() const {
    EncoderBf16 packed;
    for (const EncoderLayer& l : layers_)
      packed.layers.push_back({t2h::pack_bf16(l.attention.in_proj_weight), t2h::pack_bf16(l.attention.out_proj_weight),
                               t2h::pack_bf16(l.ffn_in.weight), t2h::pack_bf16(l.ffn_out.weight)});
    return packed;
  }

  // Sizes `scratch` for `sequences` sequences of n tokens (forward does it too; doing it
  // first keeps allocation out of a loop of forward calls).
  void reserve(EncoderScratch& scratch, int64_t n, int64_t sequences = 1) const {
    const int64_t d = width_, rows = sequences * n;
    const int64_t ffn = layers_.empty() ? 0 : layers_[0].ffn_in.out_features();
    scratch.attention.reserve(n, d, layers_.empty() ? 1 : layers_[0].attention.heads, sequences);
    scratch.a.resize(static_cast<size_t>(rows * d));
    scratch.h.resize(static_cast<size_t>(rows * ffn));
    scratch.b.resize(static_cast<size_t>(rows * d));
  }

  // Runs every layer in place over x[n, width].
  void forward(float* x, int64_t n, const AttentionMask& mask = {}) const {
    EncoderScratch scratch;
    forward(x, n, mask, scratch);
  }
  // The same over a batch: `sequences` sequences of n tokens one after the other in
  // x[sequences · n, width], each attending within itself only; with `bf16` (this
  // encoder's pack_bf16()), the layers' four products in bf16.
  void forward(float* x, int64_t n, const AttentionMask& mask, EncoderScratch& scratch, int64_t sequences = 1,
               const EncoderBf16* bf16 = nullptr) const {
    const int64_t d = width_, rows = sequences * n;
    const int64_t ffn = layers_.empty() ? 0 : layers_[0].ffn_in.out_features();
    reserve(scratch, n, sequences);
    FloatBuffer& a = scratch.a;
    FloatBuffer& h = scratch.h;
    FloatBuffer& b = scratch.b;
    for (size_t i = 0; i < layers_.size(); ++i) {
      const EncoderLayer& l = layers_[i];
      AttentionWeights attention = l.attention;
      const PackedBf16 *ffn_in = nullptr, *ffn_out = nullptr;
      if (bf16) {
        const EncoderBf16::Layer& p = bf16->layers[i];
        attention.in_proj_bf16 = &p.in_proj;
        attention.out_proj_bf16 = &p.out_proj;
        ffn_in = &p.ffn_in;
        ffn_out = &p.ffn_out;
      }
      if (style_ == EncoderStyle::torch_post_norm) {
        self_attention(attention, x, n, a.data(), mask, scratch.attention, sequences);
        add(x, a.data(), rows * d);
        l.norm_attention(x, rows);
        linear(x, rows, l.ffn_in.weight, l.ffn_in.bias.data, ffn_in, h.data());
        gelu(h.data(), rows * ffn);
        linear(h.data(), rows, l.ffn_out.weight, l.ffn_out.bias.data, ffn_out, a.data());
        add(x, a.data(), rows * d);
        l.norm_ffn(x, rows);
      } else {
        std::copy(x, x + rows * d, b.begin());
        l.norm_attention(b.data(), rows);
        self_attention(attention, b.data(), n, a.data(), mask, scratch.attention, sequences);
        add(x, a.data(), rows * d);
        std::copy(x, x + rows * d, b.begin());
        l.norm_ffn(b.data(), rows);
        linear(b.data(), rows, l.ffn_in.weight, l.ffn_in.bias.data, ffn_in, h.data());
        quick_gelu(h.data(), rows * ffn);
        linear(h.data(), rows, l.ffn_out.weight, l.ffn_out.bias.data, ffn_out, a.data());
        add(x, a.data(), rows * d);
      }
    }
  }

 private:
  static void add(float* x, const float* y, int64_t count) {
    for (int64_t i = 0; i < count; ++i) x[i] += y[i];
  }

  EncoderStyle style_ = EncoderStyle::torch_post_norm;
  int64_t width_ = 0;
  std::vector<EncoderLayer> layers_;
};

}  // namespace t2h
