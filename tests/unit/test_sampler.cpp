// The diffusion schedule and DDPM sampler (sampler.hpp) against the PyTorch reference
// (weights_tools/reference/diffusion.py), which replays the sampler's noise from
// weights_tools/reference/rng.py (weights_tools/tests/parity_texthom.py writes the cases).
//
// Tolerances: schedule arrays and step coefficients within 1e-7 relative per element;
// a whole sampling run (all steps, respaced DDPM, DDIM) within 1e-3 * (1 + max |PyTorch|). The test suite "slow" (the
// paper-size 1000-step run, fixture from parity_texthom.py --slow) is not run by default.
#include <doctest/doctest.h>

#include <text2hoi/sampler.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "parity.hpp"

namespace {

t2h::Result<t2h::WeightFile> open_fixture(const std::string& file_name) {
  return t2h::WeightFile::open(std::string(T2H_FIXTURE_DIR) + "/" + file_name);
}

const t2h::WeightFile& fixture() { return t2h_test::fixture_file("texthom.t2h.gguf"); }

t2h::TensorView part(const t2h::WeightFile& file, const std::string& name) { return t2h_test::tensor_of(file, name); }

const t2h::Denoiser& small_model() {
  static t2h::Result<t2h::Denoiser> m = t2h::Denoiser::load(fixture(), "texthom_small");
  REQUIRE_MESSAGE(m, m.status().message());
  return *m;
}

t2h::Schedule load_schedule(const t2h::WeightFile& file, const std::string& prefix) {
  t2h::Result<t2h::Schedule> s = t2h::Schedule::load(file, prefix);
  REQUIRE_MESSAGE(s, s.status().message());
  return *s;
}

// Runs case "case.sample.<name>" and checks it against the reference run.
void check_sampling(const t2h::WeightFile& file, const t2h::Denoiser& net, const t2h::Schedule& schedule, const std::string& name) {
  const std::string c = "case.sample." + name;
  auto p = file.int_tensor(c + ".params", {4});
  REQUIRE_MESSAGE(p, p.status().message());
  const t2h::TensorView expected = part(file, c + ".expected");
  REQUIRE(expected.numel() == net.sizes().motion_size());
  t2h::SamplerOptions options;
  options.seed = static_cast<uint64_t>((*p)[3]);
  const t2h::TensorView how = part(file, c + ".sampler");  // [steps (0 = all), ddim?, eta, guidance]
  REQUIRE(how.numel() == 4);
  options.steps = static_cast<int64_t>(how.data[0]);
  options.method = how.data[1] != 0 ? t2h::SamplerMethod::ddim : t2h::SamplerMethod::ddpm;
  options.ddim_eta = how.data[2];
  const int64_t steps = options.steps == 0 ? schedule.steps() : options.steps;
  if (file.find_tensor(c + ".weight")) {  // known values (imputation.hpp)
    const t2h::TensorView w = part(file, c + ".weight"), v = part(file, c + ".value");
    auto how_known = file.int_tensor(c + ".imputation", {2});
    REQUIRE(how_known);
    options.imputation.weight.assign(w.data, w.data + w.numel());
    options.imputation.value.assign(v.data, v.data + v.numel());
    options.imputation.passes = static_cast<int>((*how_known)[0]);
    options.imputation.border_frames = (*how_known)[1];
  }
  int64_t calls = 0;
  options.progress = [&](int64_t done, int64_t total) {
    CHECK(done == ++calls);
    CHECK(total == steps);
    return true;
  };
  std::vector<float> motion(size_t(expected.numel()), -1.f);
  const auto start = std::chrono::steady_clock::now();
  const t2h::DenoiserCondition condition{part(file, c + ".text").data, part(file, c + ".object").data, (*p)[0], (*p)[1] != 0,
                                         (*p)[2] != 0, how.data[3]};
  const t2h::Status s = t2h::sample(net, schedule, condition, options, motion.data());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  REQUIRE_MESSAGE(s, s.message());
  CHECK(calls == steps);
  double err = 0, ref = 0;
  for (size_t i = 0; i < motion.size(); ++i) {
    err = std::max(err, std::fabs(double(motion[i]) - expected.data[i]));
    ref = std::max(ref, std::fabs(double(expected.data[i])));
  }
  const double tol = 1e-3 * (1 + ref);
  std::printf("  sample.%-18s T %4lld steps %4lld  max|err| %.3g  (max|ref| %.3g, tolerance %.3g)  %.2f s\n", name.c_str(),
              static_cast<long long>(schedule.steps()), static_cast<long long>(steps), err, ref, tol, seconds);
  CHECK_MESSAGE(err <= tol, name << ": max error " << err);
  // Where a value is given with weight 1, the result is that value exactly.
  const t2h::Imputation& known = options.imputation;
  for (size_t i = 0; i < known.weight.size(); ++i)
    if (known.weight[i] == 1.f) REQUIRE(motion[i] == known.value[i]);
}

}  // namespace

TEST_CASE("schedule: the release's cosine schedule to 1e-7 relative") {
  const t2h::Schedule s = load_schedule(fixture(), "diffusion");
  REQUIRE(s.steps() == 1000);
  // The reference's step coefficients [T, 3], split into columns.
  const t2h::TensorView steps = part(fixture(), "case.schedule.steps");
  REQUIRE(steps.numel() == 3 * s.steps());
  std::vector<float> ref_columns[3], columns[3];
  for (int64_t t = 0; t < s.steps(); ++t) {
    const t2h::Schedule::Step k = s.step(t);
    const float got[3] = {k.coef_x0, k.coef_xt, k.sigma};
    for (int c = 0; c < 3; ++c) {
      columns[c].push_back(got[c]);
      ref_columns[c].push_back(steps.data[3 * t + c]);
    }
  }
  auto reference = [&](const std::string& name) {
    const t2h::TensorView v = part(fixture(), "case.schedule." + name);
    return std::vector<float>(v.data, v.data + v.numel());
  };
  // sigma = exp(log σ² / 2) may differ by one float ulp (2^-23 relative): PyTorch's CPU exp
  // (SLEEF, 1 ulp) and libm's expf round differently (and the release ran it on CUDA).
  struct Array {
    const char* name;
    std::vector<float> got, ref;
    double tolerance;
  };
  const Array arrays[] = {
      {"betas", s.betas(), reference("betas"), 1e-7},
      {"alphas", s.alphas(), reference("alphas"), 1e-7},
      {"alpha_bars", s.alpha_bars(), reference("alpha_bars"), 1e-7},
      {"alpha_bars_prev", s.alpha_bars_prev(), reference("alpha_bars_prev"), 1e-7},
      {"posterior_variance", s.posterior_variance(), reference("posterior_variance"), 1e-7},
      {"posterior_log_variance_clipped", s.posterior_log_variance_clipped(), reference("posterior_log_variance_clipped"), 1e-7},
      {"coef_x0", columns[0], ref_columns[0], 1e-7},
      {"coef_xt", columns[1], ref_columns[1], 1e-7},
      {"sigma", columns[2], ref_columns[2], 0x1p-23},
  };
  for (const Array& a : arrays) {
    REQUIRE(a.got.size() == a.ref.size());
    double worst = 0;
    int64_t differ = 0;
    for (size_t i = 0; i < a.got.size(); ++i) {
      const double e = std::fabs(double(a.got[i]) - a.ref[i]);
      differ += e != 0;
      worst = std::max(worst, a.ref[i] == 0 ? (e == 0 ? 0 : HUGE_VAL) : e / std::fabs(double(a.ref[i])));
    }
    std::printf("  %-31s max relative error %.3g  (%lld of %zu values not bit-identical)\n", a.name, worst,
                static_cast<long long>(differ), a.got.size());
    CHECK_MESSAGE(worst <= a.tolerance, a.name << ": relative error " << worst);
  }
  CHECK(s.betas().back() == doctest::Approx(0.999f));  // the cap
}

TEST_CASE("schedule: construction errors") {
  CHECK(t2h::Schedule::cosine(1).status().code() == t2h::StatusCode::invalid_argument);
  CHECK(t2h::Schedule::cosine(10, -0.1).status().code() == t2h::StatusCode::invalid_argument);
  CHECK(t2h::Schedule::cosine(10, 0.008, 0.0).status().code() == t2h::StatusCode::invalid_argument);
  CHECK(t2h::Schedule::cosine(10, 0.008, 1.5).status().code() == t2h::StatusCode::invalid_argument);
  CHECK(t2h::Schedule::cosine(100000000).status().message().find("float32") != std::string::npos);
  t2h::Result<t2h::Schedule> linear = t2h::Schedule::load(fixture(), "diffusion_linear");
  CHECK(linear.status().code() == t2h::StatusCode::unsupported);
  CHECK(linear.status().message().find("'linear'") != std::string::npos);
  CHECK(t2h::Schedule::load(fixture(), "absent").status().message().find("text2hoi.absent.steps") != std::string::npos);
}

TEST_CASE("sampler: full loops of a small model vs PyTorch with the same noise") {
  check_sampling(fixture(), small_model(), load_schedule(fixture(), "diffusion"), "small_1000");
  check_sampling(fixture(), small_model(), load_schedule(fixture(), "diffusion_short"), "small_short_right");
}

TEST_CASE("sampler: fewer steps (respaced DDPM, DDIM) vs PyTorch with the same noise") {
  const t2h::Schedule full = load_schedule(fixture(), "diffusion");
  for (const char* name : {"small_ddpm_25", "small_ddim_10", "small_ddim_eta"}) check_sampling(fixture(), small_model(), full, name);
}

TEST_CASE("sampler: classifier-free guidance vs PyTorch") {
  const t2h::Schedule full = load_schedule(fixture(), "diffusion");
  for (const char* name : {"small_guided", "small_guided_zero"}) check_sampling(fixture(), small_model(), full, name);
}

TEST_CASE("sampler: known values (imputation) vs PyTorch: object keyframes, hand frames, resampling, DDPM and DDIM") {
  const t2h::Schedule full = load_schedule(fixture(), "diffusion");
  for (const char* name : {"known_object_ddpm", "known_hands_ddim", "known_resample", "known_resample_ddim"})
    check_sampling(fixture(), small_model(), full, name);
}

TEST_CASE("sampler: no known values give the plain sampler's bits; bad known values are refused before any step") {
  const t2h::Denoiser& net = small_model();
  const t2h::Schedule full = load_schedule(fixture(), "diffusion");
  const std::string c = "case.sample.small_ddim_10";
  const t2h::DenoiserCondition cond{part(fixture(), c + ".text").data, part(fixture(), c + ".object").data, 6, false, true};
  const t2h::DenoiserSizes& z = net.sizes();
  const size_t size = static_cast<size_t>(z.motion_size());
  t2h::SamplerOptions plain;
  plain.steps = 10;
  plain.method = t2h::SamplerMethod::ddim;
  std::vector<float> a(size), b(size);
  REQUIRE(t2h::sample(net, full, cond, plain, a.data()));
  // All-zero weights: imputation runs but changes nothing (same noise streams for the rest).
  t2h::SamplerOptions zero = plain;
  zero.imputation.weight.assign(size, 0.f);
  zero.imputation.value.assign(size, 0.f);
  REQUIRE(t2h::sample(net, full, cond, zero, b.data()));
  CHECK(a == b);

  int64_t steps_run = 0;
  auto refused = [&](t2h::SamplerOptions o, const std::string& words) {
    o.progress = [&](int64_t, int64_t) { return ++steps_run, true; };
    std::vector<float> m(size, 7.f);
    const t2h::Status s = t2h::sample(net, full, cond, o, m.data());
    CHECK(s.code() == t2h::StatusCode::invalid_argument);
    CHECK_MESSAGE(s.message().find(words) != std::string::npos, s.message());
    CHECK(std::all_of(m.begin(), m.end(), [](float v) { return v == 7.f; }));
  };
  t2h::SamplerOptions o = zero;
  o.imputation.weight.pop_back();
  refused(o, "motion layout's");
  o = zero;
  o.imputation.weight[size_t(z.object_offset() + 6 * z.object_features)] = 1.f;  // frame 6 of 6
  refused(o, "object frame 6 feature 0 is given, but the motion has 6 frames");
  o = zero;
  o.imputation.weight[3] = 1.f;  // the left hand, absent
  refused(o, "left hand frame 0 feature 3 is given, but the motion has no left hand");
  o = zero;
  o.imputation.weight[size_t(z.object_offset())] = 1.5f;
  refused(o, "not in [0, 1]");
  o = zero;
  o.imputation.weight[size_t(z.object_offset())] = NAN;
  refused(o, "not in [0, 1]");
  o = zero;
  o.imputation.weight[size_t(z.object_offset() + 1)] = 1.f;
  o.imputation.value[size_t(z.object_offset() + 1)] = INFINITY;
  refused(o, "object frame 0 feature 1 is not a finite number");
  o = zero;
  o.imputation.passes = 0;
  refused(o, "passes");
  o.imputation.passes = t2h::Imputation::max_passes + 1;
  refused(o, "passes");
  o = zero;
  o.imputation.border_frames = -1;
  refused(o, "border");
  CHECK(steps_run == 0);
}

TEST_CASE("imputation: impose_known sets the given values and blends the border") {
  // One channel, 9 frames, known 1.0 at frame 4 over a motion of 0: a tent of width B.
  std::vector<float> rows(9, 0.f), weight(9, 0.f), value(9, 0.f);
  weight[4] = 1.f, value[4] = 1.f;
  t2h::impose_known(rows.data(), weight.data(), value.data(), 9, 1, 2);
  const std::vector<float> tent{0, 0, 1.f / 3, 2.f / 3, 1, 2.f / 3, 1.f / 3, 0, 0};
  for (size_t f = 0; f < 9; ++f) CHECK(rows[f] == doctest::Approx(tent[f]));
  // Two known frames close together: the shift between them never overshoots the residuals.
  rows.assign(9, 0.f), weight.assign(9, 0.f), value.assign(9, 0.f);
  weight[3] = weight[5] = 1.f, value[3] = value[5] = 1.f;
  t2h::impose_known(rows.data(), weight.data(), value.data(), 9, 1, 8);
  CHECK(rows[4] == doctest::Approx(1.f));
  for (float v : rows) CHECK(v <= 1.f + 1e-6f);
  // A soft weight is blended and moves nothing around it; B = 0 moves nothing.
  rows.assign(9, 2.f), weight.assign(9, 0.f), value.assign(9, 0.f);
  weight[2] = 0.25f;
  t2h::impose_known(rows.data(), weight.data(), value.data(), 9, 1, 3);
  CHECK(rows[2] == doctest::Approx(1.5f));
  CHECK(rows[1] == 2.f);
  weight[2] = 1.f;
  t2h::impose_known(rows.data(), weight.data(), value.data(), 9, 1, 0);
  CHECK(rows[2] == 0.f);
  CHECK(rows[3] == 2.f);
}

TEST_CASE("schedule: respacing") {
  const t2h::Schedule full = load_schedule(fixture(), "diffusion");
  t2h::Result<t2h::Schedule> r = full.respaced(10);
  REQUIRE_MESSAGE(r, r.status().message());
  REQUIRE(r->steps() == 10);
  CHECK(r->timestep(0) == 0);
  CHECK(r->timestep(9) == 999);
  CHECK(r->timestep(1) == 111);  // round(999 / 9)
  for (int64_t k = 0; k < 10; ++k) CHECK(r->alpha_bars()[size_t(k)] == full.alpha_bars()[size_t(r->timestep(k))]);
  CHECK(r->alpha_bars_prev()[0] == 1.f);
  // All steps: the schedule itself, bit for bit.
  t2h::Result<t2h::Schedule> same = full.respaced(full.steps());
  REQUIRE(same);
  CHECK(same->betas() == full.betas());
  CHECK(same->timestep(500) == 500);
  for (int64_t bad : {int64_t(0), int64_t(1), int64_t(1001), int64_t(-5)}) {
    t2h::Result<t2h::Schedule> b = full.respaced(bad);
    CHECK(b.status().code() == t2h::StatusCode::invalid_argument);
    CHECK(b.status().message().find("2 to 1000") != std::string::npos);
  }
  CHECK(r->respaced(5).status().code() == t2h::StatusCode::invalid_argument);
}

TEST_CASE("sampler: cancel, bad arguments") {
  const t2h::Denoiser& net = small_model();
  const t2h::Schedule schedule = load_schedule(fixture(), "diffusion_short");
  const std::string c = "case.sample.small_short_right";
  const t2h::DenoiserCondition cond{part(fixture(), c + ".text").data, part(fixture(), c + ".object").data, 4, true, false};
  std::vector<float> motion(size_t(net.sizes().motion_size()), 7.f);

  t2h::SamplerOptions options;
  int64_t calls = 0;
  options.progress = [&](int64_t, int64_t) { return ++calls < 3; };
  t2h::Status s = t2h::sample(net, schedule, cond, options, motion.data());
  CHECK(s.code() == t2h::StatusCode::cancelled);
  CHECK(calls == 3);
  CHECK(std::all_of(motion.begin(), motion.end(), [](float v) { return v == 7.f; }));  // left unchanged

  t2h::Result<t2h::Schedule> too_long = t2h::Schedule::cosine(net.sizes().pe_rows + 1);
  REQUIRE(too_long);
  s = t2h::sample(net, *too_long, cond, {}, motion.data());
  CHECK(s.code() == t2h::StatusCode::invalid_argument);
  CHECK(s.message().find("timestep table") != std::string::npos);

  t2h::DenoiserCondition bad = cond;
  bad.frames = net.sizes().max_frames + 1;
  CHECK(t2h::sample(net, schedule, bad, {}, motion.data()).code() == t2h::StatusCode::invalid_argument);
  for (float guidance : {-0.5f, t2h::Denoiser::max_guidance + 1, NAN}) {
    bad = cond;
    bad.guidance = guidance;
    s = t2h::sample(net, schedule, bad, {}, motion.data());
    CHECK(s.code() == t2h::StatusCode::invalid_argument);
    CHECK(s.message().find("guidance") != std::string::npos);
  }

  for (int64_t steps : {int64_t(-1), int64_t(1), int64_t(51)}) {
    t2h::SamplerOptions o;
    o.steps = steps;
    s = t2h::sample(net, schedule, cond, o, motion.data());
    CHECK(s.code() == t2h::StatusCode::invalid_argument);
  }
  for (float eta : {-0.1f, 1.5f, NAN}) {
    t2h::SamplerOptions o;
    o.method = t2h::SamplerMethod::ddim;
    o.ddim_eta = eta;
    s = t2h::sample(net, schedule, cond, o, motion.data());
    CHECK(s.code() == t2h::StatusCode::invalid_argument);
    CHECK(s.message().find("eta") != std::string::npos);
  }
  t2h::SamplerOptions unknown;
  unknown.method = t2h::SamplerMethod(5);  // a C++ caller's cast, not a silent DDIM
  CHECK(t2h::sample(net, schedule, cond, unknown, motion.data()).message() == "sampler: method 5 is neither ddpm nor ddim");
  CHECK(std::all_of(motion.begin(), motion.end(), [](float v) { return v == 7.f; }));  // still unchanged
}

TEST_CASE("sampler: paper size, 1000 steps" * doctest::test_suite("slow")) {
  const t2h::Result<t2h::WeightFile> file = open_fixture("texthom_slow.t2h.gguf");
  REQUIRE_MESSAGE(file, file.status().message());
  t2h::Result<t2h::Denoiser> net = t2h::Denoiser::load(*file);
  REQUIRE_MESSAGE(net, net.status().message());
  check_sampling(*file, *net, load_schedule(*file, "diffusion"), "paper");
}
