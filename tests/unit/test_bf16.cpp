// The bf16 path (text2hoi/bf16.hpp): rounding as vcvtne2ps2bf16, the kernel against a
// double-precision sum of the same bf16 values, its error against float32, the same bits
// on any thread count, and the denoiser and the pipeline with Precision::bf16. The
// kernel cases skip, saying why, on a CPU without AVX512-BF16.
#include <text2hoi.hpp>

#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

namespace {

const std::string model_path = std::string(T2H_SOURCE_DIR) + "/models/text2hoi-default.t2h.gguf";

float bits_to_float(uint32_t bits) {
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

std::vector<float> normal(size_t count, uint32_t seed, float scale) {
  std::mt19937 g(seed);
  std::normal_distribution<float> d(0.f, scale);
  std::vector<float> v(count);
  for (float& x : v) x = d(g);
  return v;
}

bool skip_without_bf16() {
  if (t2h::bf16_supported()) return false;
  MESSAGE("skipped: ", t2h::bf16_missing());
  return true;
}

// y = linear_bf16(x, W, b) for random x [n, in], W [out, in] and b [out].
struct Case {
  int64_t n, out, in;
  std::vector<float> x, w, b;
  Case(int64_t n_, int64_t out_, int64_t in_) : n(n_), out(out_), in(in_) {
    x = normal(size_t(n * in), 1, 1.f);
    w = normal(size_t(out * in), 2, 0.1f);
    b = normal(size_t(out), 3, 1.f);
  }
  std::vector<float> bf16(const t2h::PackedBf16& packed) const {
    std::vector<float> y(size_t(n * out), -1.f);
    t2h::linear_bf16(x.data(), n, packed, b.data(), y.data());
    return y;
  }
};

}  // namespace

TEST_CASE("bf16 rounding is round-to-nearest-even, subnormals to zero") {
  CHECK(t2h::to_bf16(1.f) == 0x3f80);
  CHECK(t2h::to_bf16(-2.f) == 0xc000);
  CHECK(t2h::to_bf16(1.f + 1.f / 256) == 0x3f80);      // halfway: down to the even 1.0
  CHECK(t2h::to_bf16(1.f + 3.f / 256) == 0x3f82);      // halfway: up to the even neighbour
  CHECK(t2h::to_bf16(1.f + 1.5f / 256) == 0x3f81);     // above halfway: up
  CHECK(t2h::to_bf16(bits_to_float(0x00400000u)) == 0x0000);  // subnormal
  CHECK(t2h::to_bf16(bits_to_float(0x80400000u)) == 0x8000);
  CHECK(t2h::to_bf16(INFINITY) == 0x7f80);
  CHECK(std::isnan(t2h::from_bf16(t2h::to_bf16(NAN))));
  CHECK(t2h::to_bf16(bits_to_float(0x7f7fffffu)) == 0x7f80);  // the largest float rounds to infinity
  CHECK(t2h::from_bf16(0x3f81) == 1.f + 1.f / 128);
}

TEST_CASE("linear_bf16 is the float32 sum of the bf16 products") {
  if (skip_without_bf16()) return;
  // Odd depths, widths off the 48-column panels, row counts off the 8-row tiles.
  for (const std::array<int64_t, 3>& shape : {std::array<int64_t, 3>{1, 1, 1}, {13, 50, 37}, {8, 48, 64}, {9, 97, 33}, {64, 200, 512}}) {
    const int64_t n = shape[0], out = shape[1], in = shape[2];
    INFO(n, "x", out, "x", in);
    Case c(n, out, in);
    const t2h::PackedBf16 packed = t2h::pack_bf16(t2h::TensorView{c.w.data(), t2h::Shape{out, in}});
    const std::vector<float> y = c.bf16(packed);
    double worst = 0;
    for (int64_t r = 0; r < n; ++r)
      for (int64_t o = 0; o < out; ++o) {
        double sum = 0, scale = 0;
        for (int64_t k = 0; k < in; ++k) {
          const double p = double(t2h::from_bf16(t2h::to_bf16(c.x[size_t(r * in + k)]))) *
                           double(t2h::from_bf16(t2h::to_bf16(c.w[size_t(o * in + k)])));
          sum += p;
          scale += std::abs(p);
        }
        worst = std::max(worst, std::abs(y[size_t(r * out + o)] - (sum + c.b[size_t(o)])) / (scale + std::abs(c.b[size_t(o)])));
      }
    CHECK(worst < 1e-6);  // float32 accumulation of exact bf16 products
  }
}

TEST_CASE("linear_bf16 against float32, and the same bits on any thread count") {
  if (skip_without_bf16()) return;
  Case c(451, 1536, 512);  // the paper-size denoiser's QKV projection
  const t2h::TensorView w{c.w.data(), t2h::Shape{c.out, c.in}};
  const t2h::PackedBf16 packed = t2h::pack_bf16(w);
  std::vector<float> reference(size_t(c.n * c.out));
  t2h::linear(c.x.data(), c.n, w, c.b.data(), reference.data());
  const std::vector<float> one = c.bf16(packed);
  double error = 0, norm = 0;
  for (size_t i = 0; i < one.size(); ++i) {
    const double signal = reference[i] - c.b[i % size_t(c.out)];
    error += (one[i] - reference[i]) * (one[i] - reference[i]);
    norm += signal * signal;
  }
  const double relative = std::sqrt(error / norm);
  MESSAGE("relative RMS error of bf16 against float32: ", relative);
  CHECK(relative > 1e-4);  // it did round
  CHECK(relative < 6e-3);  // about 2^-9 per factor
  for (int threads : {2, 3}) {
    t2h::ThreadPool pool(threads);
    t2h::ParallelScope use(pool);
    CHECK(c.bf16(packed) == one);
  }
}

TEST_CASE("the denoiser and the pipeline in bf16") {
  auto file = t2h::WeightFile::open(model_path);
  REQUIRE_MESSAGE(file, file.status().message());
  auto denoiser = t2h::Denoiser::load(*file);
  REQUIRE_MESSAGE(denoiser, denoiser.status().message());
  const t2h::DenoiserSizes& s = denoiser->sizes();
  const std::vector<float> text = normal(size_t(s.text_features), 4, 0.3f), object = normal(size_t(s.object_condition), 5, 0.3f),
                           x_t = normal(size_t(s.motion_size()), 6, 1.f);
  t2h::DenoiserCondition condition{text.data(), object.data(), 60, true, true};
  condition.precision = t2h::Precision::bf16;
  t2h::DenoiserWorkspace ws;
  const t2h::Status prepared = denoiser->prepare(condition, ws);
  if (!t2h::bf16_supported()) {
    CHECK(prepared.code() == t2h::StatusCode::invalid_argument);
    CHECK(prepared.message().find(t2h::bf16_missing()) != std::string::npos);
  } else {
    REQUIRE_MESSAGE(prepared, prepared.message());
    std::vector<float> bf16(size_t(s.motion_size())), fp32(bf16.size());
    REQUIRE(denoiser->denoise(x_t.data(), 500, ws, bf16.data()));
    condition.precision = t2h::Precision::fp32;
    REQUIRE(denoiser->prepare(condition, ws));
    REQUIRE(denoiser->denoise(x_t.data(), 500, ws, fp32.data()));
    double error = 0, norm = 0;
    for (size_t i = 0; i < fp32.size(); ++i) {
      error += (bf16[i] - fp32[i]) * (bf16[i] - fp32[i]);
      norm += fp32[i] * fp32[i];
    }
    const double relative = std::sqrt(error / norm);
    MESSAGE("denoiser x0, bf16 against float32: relative RMS ", relative);
    CHECK(relative > 1e-5);
    CHECK(relative < 2e-2);
  }

  auto pipeline = t2h::Pipeline::load(*file);
  REQUIRE_MESSAGE(pipeline, pipeline.status().message());
  t2h::GenerateOptions options;
  options.text = "Pick up the mug with your right hand.";
  options.steps = 4;
  options.frames = 20;
  options.precision = t2h::Precision::bf16;
  auto g = pipeline->generate(options);
  REQUIRE_MESSAGE(g, g.status().message());
  bool noticed = false;
  for (const std::string& n : g->notices) noticed |= n.find("bf16 was asked for") != std::string::npos;
  if (t2h::bf16_supported()) {
    CHECK(g->precision == t2h::Precision::bf16);
    CHECK(!noticed);
  } else {
    CHECK(g->precision == t2h::Precision::fp32);
    CHECK(noticed);
  }
}
