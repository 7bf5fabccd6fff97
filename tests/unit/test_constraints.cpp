// Constrained generation (constraints.hpp, imputation.hpp) on the embedded default model:
// object keyframes and a whole path kept exactly through holding and settling, a
// continuation that starts where the earlier generation ended, and the bad constraints
// refused before the diffusion runs. Tolerances: 1e-5 m (float rounding of the stages'
// double arithmetic) where the result must equal a given value.
#include <doctest/doctest.h>

#include <text2hoi/pipeline.hpp>
#include <text2hoi/sequence.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace {

const t2h::Model& model() {
  static t2h::Result<t2h::Model> m = t2h::Model::open(std::string(T2H_SOURCE_DIR) + "/models/text2hoi-default.t2h.gguf");
  REQUIRE_MESSAGE(m, m.status().message());
  return *m;
}

t2h::GenerateOptions quick(const std::string& text, uint64_t seed = 3) {
  t2h::GenerateOptions o;
  o.text = text;
  o.object.name = "mug";
  o.seed = seed;
  o.steps = 20;
  o.sampler = t2h::SamplerMethod::ddim;
  o.frames = 60;
  o.threads = 1;
  return o;
}

t2h::Mat3 turn_about_up(float angle) {  // the default's up is +z (its text2hoi.dataset.up_axis)
  const float c = std::cos(angle), s = std::sin(angle);
  return {c, -s, 0, s, c, 0, 0, 0, 1};
}

t2h::Generation run(const t2h::GenerateOptions& o) {
  t2h::Result<t2h::Generation> g = model().generate(o);
  REQUIRE_MESSAGE(g, g.status().message());
  return std::move(*g);
}

// max |a − b| over `count` floats.
double max_diff(const float* a, const float* b, size_t count) {
  double worst = 0;
  for (size_t i = 0; i < count; ++i) worst = std::max(worst, std::fabs(double(a[i]) - b[i]));
  return worst;
}

}  // namespace

TEST_CASE("object keyframes: the final object is at each keyframe, with holding and settling and without") {
  t2h::GenerateOptions o = quick("Lift the mug with your right hand.");
  const float lifted[3] = {0.02f, -0.05f, 0.22f};
  for (int64_t f : {int64_t(0), int64_t(30), int64_t(59)}) {
    t2h::ObjectKeyframe k;
    k.frame = f;
    k.position = {f == 30 ? lifted[0] : 0.f, f == 30 ? lifted[1] : 0.f, f == 30 ? lifted[2] : 0.f};
    if (f == 30) k.rotation = turn_about_up(0.6f), k.angle = 0.f;
    o.constraints.object.push_back(k);
  }
  for (bool settle : {true, false}) {
    CAPTURE(settle);
    o.settle = settle;
    const t2h::Generation g = run(o);
    REQUIRE(g.frames == 60);
    for (const t2h::ObjectKeyframe& k : o.constraints.object) {
      const float* x = g.object_params.row(k.frame);
      CHECK(max_diff(x, k.position.data(), 3) <= 1e-5);
      if (k.rotation) {
        const t2h::Mat3 r = t2h::rot6d_to_matrix(x + 3);  // the default's convention is "direct"
        if (k.angle) CHECK(std::fabs(x[9] - *k.angle) <= 1e-5);
        CHECK(max_diff(r.data(), k.rotation->data(), 9) <= 1e-5);
      }
    }
    if (settle) {  // lifted 22 cm: some hand holds it there
      const bool held = (g.right.present && g.right.holds[30]) || (g.left.present && g.left.holds[30]);
      CHECK(held);
    }
  }
}

TEST_CASE("a whole object path is followed exactly; the same seed gives the same bits") {
  t2h::GenerateOptions o = quick("Move the mug to the left.", 5);
  for (int64_t f = 0; f < o.frames; ++f) {
    t2h::ObjectKeyframe k;
    k.frame = f;
    const float s = float(f) / float(o.frames - 1);
    k.position = {-0.15f * s, 0.f, 0.1f * std::sin(3.14159f * s)};
    k.rotation = turn_about_up(0.5f * s);
    o.constraints.object.push_back(k);
  }
  const t2h::Generation a = run(o);
  for (const t2h::ObjectKeyframe& k : o.constraints.object) CHECK(max_diff(a.object_params.row(k.frame), k.position.data(), 3) <= 1e-5);
  o.threads = 2;
  const t2h::Generation b = run(o);
  CHECK(std::equal(a.object_params.data(), a.object_params.data() + a.object_params.numel(), b.object_params.data()));
  const t2h::HandMotion& ha = a.right.present ? a.right : a.left;
  const t2h::HandMotion& hb = b.right.present ? b.right : b.left;
  CHECK(std::equal(ha.params.data(), ha.params.data() + ha.params.numel(), hb.params.data()));
}

TEST_CASE("a continuation starts where the earlier generation ended, hands and object") {
  const t2h::GenerateOptions first = quick("Pick up the mug with your right hand.", 11);
  const t2h::Generation a = run(first);
  const int64_t overlap = 10;
  t2h::Result<t2h::MotionConstraints> c = model().pipeline().continuation_of(a, overlap);
  REQUIRE_MESSAGE(c, c.status().message());
  t2h::GenerateOptions next = quick("Pour from the mug.", 12);
  next.hand = a.hand_type;
  next.constraints = *c;
  const t2h::Generation b = run(next);
  const int64_t O = a.object_params.cols(), H = 99;
  for (int64_t k = 0; k < overlap; ++k) {
    CAPTURE(k);
    CHECK(max_diff(b.object_params.row(k), a.object_params.row(a.frames - overlap + k), 3) <= 1e-5);
    CHECK(max_diff(b.object_params.row(k) + 3, a.object_params.row(a.frames - overlap + k) + 3, size_t(O - 3)) <= 1e-5);
    for (const auto& [ha, hb] : {std::pair{&a.left, &b.left}, std::pair{&a.right, &b.right}})
      if (ha->present) CHECK(max_diff(hb->params.row(k), ha->params.row(a.frames - overlap + k), size_t(H)) <= 1e-5);
  }
  // The new motion does not stand still: its last frame is elsewhere.
  CHECK(max_diff(b.object_params.row(b.frames - 1), b.object_params.row(overlap - 1), 3) + max_diff(
            (b.right.present ? b.right : b.left).params.row(b.frames - 1), (b.right.present ? b.right : b.left).params.row(overlap - 1), 3) > 1e-3);
  CHECK(model().pipeline().continuation_of(a, 0).status().code() == t2h::StatusCode::invalid_argument);
  CHECK(model().pipeline().continuation_of(a, a.frames + 1).status().message().find("1 … 60") != std::string::npos);
}

TEST_CASE("an automatic length grows to the last keyframe, with a notice") {
  t2h::GenerateOptions o = quick("Lift the mug.");
  o.frames = 0;
  t2h::ObjectKeyframe k;
  k.frame = 140;
  k.position = {0.f, 0.f, 0.2f};
  o.constraints.object.push_back(k);
  const t2h::Generation g = run(o);
  CHECK(g.frames == 141);
  CHECK(std::any_of(g.notices.begin(), g.notices.end(), [](const std::string& n) { return n.find("name frame 140") != std::string::npos; }));
  CHECK(max_diff(g.object_params.row(140), k.position.data(), 3) <= 1e-5);
}

TEST_CASE("bad constraints are refused before the diffusion, naming what is wrong") {
  int64_t steps = 0;
  auto refused = [&](t2h::GenerateOptions o, const std::string& words) {
    o.progress = [&](int64_t, int64_t) { return ++steps, true; };
    t2h::Result<t2h::Generation> g = model().generate(o);
    REQUIRE(!g);
    CHECK(g.status().code() == t2h::StatusCode::invalid_argument);
    CHECK_MESSAGE(g.status().message().find(words) != std::string::npos, g.status().message());
  };
  const t2h::GenerateOptions base = quick("Lift the mug with your right hand.");
  t2h::ObjectKeyframe k;
  k.frame = 10;
  t2h::GenerateOptions o = base;
  o.constraints.object = {k, k};
  refused(o, "object keyframe at frame 10: that frame is given twice");
  k.frame = 60;
  o.constraints.object = {k};
  refused(o, "an object keyframe names frame 60, but the motion has frames 0 … 59");
  k.frame = -1;
  o.constraints.object = {k};
  refused(o, "names frame -1");
  k.frame = 5;
  k.position = {0.f, NAN, 0.f};
  o.constraints.object = {k};
  refused(o, "object keyframe at frame 5 has a number that is not finite");
  k.position = {0.f, 0.f, 0.f};
  k.rotation = t2h::Mat3{1, 0, 0, 0, 1, 0, 0, 0, -1};  // a reflection
  o.constraints.object = {k};
  refused(o, "not a proper rotation");
  k.rotation = t2h::Mat3{2, 0, 0, 0, 1, 0, 0, 0, 1};
  o.constraints.object = {k};
  refused(o, "not a proper rotation");
  o = base;
  o.hand = t2h::HandType::right;
  o.constraints.hands = {{3, false, std::vector<float>(3, 0.f)}};
  refused(o, "left-hand keyframe at frame 3: the generation has no left hand (its hand type is right)");
  o.constraints.hands = {{3, true, std::vector<float>(7, 0.f)}};
  refused(o, "right-hand keyframe at frame 3 has 7 numbers; 3 (translation), 9 (and global orientation) or 99");
  o = base;
  o.constraints.passes = 0;
  o.constraints.object = {t2h::ObjectKeyframe{}};
  refused(o, "resampling passes");
  o.constraints.passes = 1;
  o.constraints.border_frames = -2;
  refused(o, "border");
  o = base;
  o.frames = 0;
  k = t2h::ObjectKeyframe{};
  k.frame = model().pipeline().max_frames();
  o.constraints.object = {k};
  refused(o, "names frame 150, but the motion has frames 0 …");
  CHECK(steps == 0);
}

TEST_CASE("imputation_of: a lid angle on a rigid model's object is refused; values land in the motion layout") {
  t2h::DenoiserSizes z;
  z.hand_features = 99, z.object_features = 9, z.max_frames = 20;
  t2h::ObjectConvention rigid;
  rigid.rotation = t2h::ObjectRotation::transpose;
  rigid.articulated = false;
  t2h::MotionConstraints c;
  t2h::ObjectKeyframe k;
  k.frame = 4;
  k.position = {1.f, 2.f, 3.f};
  k.rotation = turn_about_up(0.3f);
  c.object.push_back(k);
  c.hands.push_back({7, true, std::vector<float>{0.1f, 0.2f, 0.3f}});
  t2h::Result<t2h::Imputation> known = t2h::imputation_of(c, z, rigid, 10, false, true);
  REQUIRE_MESSAGE(known, known.status().message());
  const int64_t row = z.object_offset() + 4 * 9;
  CHECK(known->value[size_t(row + 2)] == 3.f);
  // "transpose": the vector stores Rᵀ's first two columns.
  const t2h::Mat3 stored = t2h::transpose(*k.rotation);
  CHECK(known->value[size_t(row + 3)] == doctest::Approx(stored[0]));
  CHECK(known->value[size_t(row + 4)] == doctest::Approx(stored[1]));
  CHECK(known->value[size_t(row + 8)] == doctest::Approx(stored[7]));
  CHECK(known->weight[size_t(row + 8)] == 1.f);
  CHECK(std::count(known->weight.begin(), known->weight.end(), 1.f) == 9 + 3);
  CHECK(known->value[size_t(z.right_offset() + 7 * 99 + 1)] == 0.2f);
  c.object[0].angle = 0.5f;
  CHECK(t2h::imputation_of(c, z, rigid, 10, false, true).status().message().find("gives a lid angle, but the model's objects are rigid") !=
        std::string::npos);
}

namespace {

// The largest frame-to-frame move of the translation of `rows` [frames, width] over frames [a, b).
double largest_step(const t2h::Tensor& rows, int64_t a, int64_t b) {
  double worst = 0;
  for (int64_t f = std::max<int64_t>(a, 1); f < b; ++f) worst = std::max(worst, max_diff(rows.row(f), rows.row(f - 1), 3));
  return worst;
}

}  // namespace

TEST_CASE("a sequence of prompts: one motion through every seam, its segments recorded") {
  t2h::SequenceOptions s;
  s.options = quick("Pick up the mug with your right hand.", 7);
  s.options.frames = 45;
  s.then = {"Shake the mug.", "Put the mug down."};
  s.overlap = 8;
  int64_t calls = 0, last_total = 0;
  s.options.progress = [&](int64_t done, int64_t total) {
    CHECK(done == ++calls);
    last_total = total;
    return true;
  };
  t2h::Result<t2h::Generation> g = t2h::generate_sequence(model().pipeline(), s);
  REQUIRE_MESSAGE(g, g.status().message());
  CHECK(calls == 3 * 20);
  CHECK(last_total == 3 * 20);
  CHECK(g->frames == 45 + 2 * (45 - 8));
  REQUIRE(g->segments.size() == 3);
  CHECK(g->segments[1].first_frame == 37);
  CHECK(g->segments[2].first_frame == 74);
  CHECK(g->segments[1].seed == 8);
  CHECK(g->segments[1].verb == t2h::Verb::shake);
  CHECK(g->hand_type == t2h::HandType::right);  // the later prompts name no hands: the first's
  CHECK(g->right.params.rows() == g->frames);
  CHECK(g->right.vertices.shape()[0] == g->frames);
  CHECK(g->object_params.rows() == g->frames);
  const auto& vertices = g->right.vertices.values();
  CHECK(std::all_of(vertices.begin(), vertices.end(), [](float v) { return std::isfinite(v); }));
  // No jump at a seam larger than the largest step inside the segments.
  const int64_t seams[2] = {g->segments[1].first_frame + 8, g->segments[2].first_frame + 8};
  double inside = 0;
  for (int64_t i = 0; i < 3; ++i) {
    const t2h::Generation::Segment& seg = g->segments[size_t(i)];
    inside = std::max(inside, largest_step(g->object_params, seg.first_frame + 1, seg.first_frame + seg.frames));
  }
  for (int64_t seam : seams) CHECK(largest_step(g->object_params, seam - 1, seam + 1) <= inside + 1e-6);
  // The same sequence again: the same bits.
  s.options.progress = nullptr;
  t2h::Result<t2h::Generation> again = t2h::generate_sequence(model().pipeline(), s);
  REQUIRE(again);
  CHECK(std::equal(g->right.params.data(), g->right.params.data() + g->right.params.numel(), again->right.params.data()));
}

TEST_CASE("a motion longer than the model's frames: overlapping windows of one prompt") {
  t2h::SequenceOptions s;
  s.options = quick("Shake the bottle with your left hand.", 2);
  s.options.object.name = "bottle";
  s.options.frames = 0;
  s.total_frames = 400;
  t2h::Result<t2h::Generation> g = t2h::generate_sequence(model().pipeline(), s);
  REQUIRE_MESSAGE(g, g.status().message());
  CHECK(g->frames == 400);
  REQUIRE(g->segments.size() == 3);  // 150, then 140 and 110 new frames
  CHECK(g->segments[0].frames == 150);
  CHECK(g->segments[1].first_frame == 140);
  CHECK(g->segments[2].frames == 120);
  CHECK(g->left.present);
  CHECK(!g->right.present);
  CHECK(g->object_name == "bottle");

  t2h::SequenceOptions bad = s;
  bad.then = {"Put it down."};
  CHECK(t2h::generate_sequence(model().pipeline(), bad).status().message().find("a total length is for one prompt") != std::string::npos);
  bad = s;
  bad.overlap = 150;
  CHECK(t2h::generate_sequence(model().pipeline(), bad).status().message().find("overlap of 150 frames; 1 … 149") != std::string::npos);
  bad = s;
  bad.total_frames = 0;
  bad.options.frames = 8;
  bad.then = {"Put it down."};
  CHECK(t2h::generate_sequence(model().pipeline(), bad).status().message().find("no more than the overlap") != std::string::npos);
  bad.options.frames = 30;
  bad.then = {"   "};
  CHECK(t2h::generate_sequence(model().pipeline(), bad).status().message().find("prompt 2 is empty") != std::string::npos);
}

TEST_CASE("a later prompt that names another object: the sequence keeps its one object and says so") {
  CHECK(t2h::detail::catalogue_name_in("Then pour from the Bottle.", {"mug", "bottle"}) == "bottle");
  CHECK(t2h::detail::catalogue_name_in("Lift the mugs.", {"mug"}).empty());
  CHECK(t2h::detail::catalogue_name_in("Open the lidded box.", {"lidded_box"}) == "lidded_box");
  t2h::SequenceOptions s;
  s.options = quick("Pick up the mug.", 4);
  s.options.frames = 24;
  s.then = {"Pour from the bottle."};
  s.overlap = 6;
  t2h::Result<t2h::Generation> g = t2h::generate_sequence(model().pipeline(), s);
  REQUIRE_MESSAGE(g, g.status().message());
  CHECK(g->object_name == "mug");
  CHECK(std::find(g->notices.begin(), g->notices.end(), "segment 2 names the bottle, but a sequence has one object: it keeps the mug") !=
        g->notices.end());
}
