// hold.hpp and verb.hpp on the embedded default's hand layers and catalogue meshes, on
// motions made here: an object lifted with a hand near it or far from it, let go in the
// air or on the table; the verbs' words and motions.
#include <doctest/doctest.h>

#include <text2hoi/hold.hpp>
#include <text2hoi/verb.hpp>

#include <cmath>
#include <string>
#include <vector>

namespace {

struct Default {
  t2h::WeightFile file;
  t2h::HandLayer left, right;
  t2h::TriangleMesh box;
};

const Default& model() {
  static const Default* d = [] {
    auto file = t2h::WeightFile::open(std::string(T2H_SOURCE_DIR) + "/models/text2hoi-default.t2h.gguf");
    REQUIRE_MESSAGE(file, file.status().message());
    auto left = t2h::HandLayer::load(*file, "hand.left");
    auto right = t2h::HandLayer::load(*file, "hand.right");
    REQUIRE(left);
    REQUIRE(right);
    t2h::TriangleMesh box;
    const t2h::TensorView v = file->tensor("objects.box.vertices", file->find_tensor("objects.box.vertices")->shape).value();
    box.vertices.assign(v.data, v.data + v.numel());
    const std::vector<int64_t> triangles = file->int_tensor("objects.box.triangles", file->find_tensor("objects.box.triangles")->shape).value();
    for (int64_t i : triangles) box.triangles.push_back(static_cast<uint32_t>(i));
    return new Default{std::move(*file), std::move(*left), std::move(*right), std::move(box)};
  }();
  return *d;
}

t2h::ObjectSurface surface_of(const t2h::TriangleMesh& mesh) {
  t2h::Result<t2h::ObjectSurface> s = t2h::ObjectSurface::build(mesh, nullptr);
  REQUIRE_MESSAGE(s, s.status().message());
  return std::move(*s);
}

// A scene of `frames` frames around the catalogue's box (z up, on the table z = 0).
struct Scene {
  t2h::ObjectConvention convention;
  t2h::SceneFrame frame;
  t2h::ObjectSurface surface;
  t2h::HoldScene hold;
  explicit Scene(int64_t frames) : surface(surface_of(model().box)) {
    frame.up = t2h::Axis::pos_z;
    frame.support_height = 0.0;
    const t2h::TriangleMesh& box = model().box;
    hold = {&convention, &frame, &surface, box.vertices.data(), static_cast<int64_t>(box.vertex_count()), nullptr, &box, 30.0, frames,
            {&model().left, &model().right}};
  }
};

// The object's vectors: on the table, rising by `lift` over frames [rise, rise + 25), then still.
std::vector<float> lifted_object(int64_t frames, int64_t rise, double lift, double sink = 0) {
  std::vector<float> x(static_cast<size_t>(frames * 9), 0.f);
  for (int64_t f = 0; f < frames; ++f) {
    float* p = &x[static_cast<size_t>(9 * f)];
    p[3] = p[6] = 1.f;  // rot6d of the identity
    p[2] = static_cast<float>(lift * std::clamp(double(f - rise) / 25.0, 0.0, 1.0) - sink);
  }
  return x;
}

// A right hand in its rest orientation (palm towards −y) beside the box's +y face, `gap` m
// off it, following the object's translation on frames `follow` and beyond.
std::vector<float> hand_beside(const std::vector<float>& object, int64_t frames, double gap, int64_t follow = 0) {
  const t2h::HandLayer& layer = model().right;
  const int64_t width = layer.network_features();
  std::vector<float> rest(static_cast<size_t>(width), 0.f);
  for (int64_t j = 0; j < 16; ++j) rest[static_cast<size_t>(3 + 6 * j)] = rest[static_cast<size_t>(6 + 6 * j)] = 1.f;
  std::vector<float> v(static_cast<size_t>(layer.num_vertices() * 3)), joints(static_cast<size_t>(layer.num_output_joints() * 3));
  REQUIRE(layer.forward(layer.network_input(rest.data(), 1), v.data(), joints.data()));
  double lo[3] = {1e9, 1e9, 1e9}, hi[3] = {-1e9, -1e9, -1e9}, box_mid[3] = {0, 0, 0};
  for (size_t i = 0; i < v.size(); ++i) lo[i % 3] = std::min<double>(lo[i % 3], v[i]), hi[i % 3] = std::max<double>(hi[i % 3], v[i]);
  const t2h::TriangleMesh& box = model().box;
  double blo[3] = {1e9, 1e9, 1e9}, bhi[3] = {-1e9, -1e9, -1e9};
  for (size_t i = 0; i < box.vertices.size(); ++i)
    blo[i % 3] = std::min<double>(blo[i % 3], box.vertices[i]), bhi[i % 3] = std::max<double>(bhi[i % 3], box.vertices[i]);
  const double box_hi_y = bhi[1];
  for (int d = 0; d < 3; ++d) box_mid[d] = (blo[d] + bhi[d]) / 2;
  std::vector<float> x(static_cast<size_t>(frames * width));
  for (int64_t f = 0; f < frames; ++f) {
    float* h = &x[static_cast<size_t>(f * width)];
    std::copy(rest.begin(), rest.end(), h);
    const float* o = &object[static_cast<size_t>(9 * (f < follow ? 0 : f))];
    h[0] = static_cast<float>(box_mid[0] - (lo[0] + hi[0]) / 2 + o[0]);
    h[1] = static_cast<float>(box_hi_y + gap - lo[1] + o[1]);
    h[2] = static_cast<float>(box_mid[2] - (lo[2] + hi[2]) / 2 + o[2]);
  }
  return x;
}

struct Run {
  t2h::HoldPlan plan;
  t2h::ObjectPath path;
  std::vector<float> hand;
};

Run hold(Scene& s, const std::vector<float>& object, std::vector<float> hand, const t2h::SpanShape& shape = {}) {
  const t2h::ObjectPath sampled = t2h::object_path(s.convention, object.data(), s.hold.frames);
  t2h::Result<t2h::HoldPlan> plan = t2h::plan_holds(s.hold, sampled, {nullptr, hand.data()});
  REQUIRE_MESSAGE(plan, plan.status().message());
  t2h::ObjectPath path = t2h::held_path(s.hold, *plan, sampled, shape);
  REQUIRE(t2h::attach_hands(s.hold, *plan, sampled, path, {nullptr, hand.data()}));
  return {std::move(*plan), std::move(path), std::move(hand)};
}

// The hand's pose relative to the object on frame f.
t2h::RigidPose relative(const Run& r, int64_t f) {
  const t2h::HandLayer& layer = model().right;
  const t2h::Vec3d j0 = t2h::detail::rest_root(layer);
  const t2h::RigidPose hand = t2h::detail::hand_pose(&r.hand[static_cast<size_t>(f * layer.network_features())], j0);
  return t2h::compose(t2h::inverse(r.path.pose[static_cast<size_t>(f)]), hand);
}

double lowest(const t2h::RigidPose& p) { return t2h::LowestPoint(model().box, {0, 0, 1})(p); }

}  // namespace

TEST_CASE("a lifted object is held by the hand beside it, which carries it rigidly") {
  const int64_t L = 60;
  Scene s(L);
  const std::vector<float> object = lifted_object(L, 15, 0.15);
  const Run r = hold(s, object, hand_beside(object, L, 0.02));
  const auto& held = r.plan.hold[1];
  CHECK_FALSE(held[5]);  // on the table, still: nobody needs to hold it
  for (int64_t f = 17; f < L; ++f) CHECK(held[static_cast<size_t>(f)]);
  // On the table before, carried after: the hand's pose relative to the object is one pose.
  for (int64_t f = 0; f < 10; ++f) CHECK(lowest(r.path.pose[static_cast<size_t>(f)]) == doctest::Approx(0).epsilon(1e-9));
  const t2h::RigidPose grip = relative(r, 20);
  for (int64_t f = 21; f < L; ++f) {
    const t2h::RigidPose p = relative(r, f);
    for (int k = 0; k < 9; ++k) CHECK(p.r[k] == doctest::Approx(grip.r[k]).epsilon(1e-5));
    for (int k = 0; k < 3; ++k) CHECK(p.t[k] == doctest::Approx(grip.t[k]).epsilon(1e-5));
  }
  CHECK(lowest(r.path.pose[L - 1]) == doctest::Approx(0.15).epsilon(0.02));
  // The grip is on the surface: the hand's nearest vertex grip_depth in.
  const t2h::HandLayer& layer = model().right;
  std::vector<float> v;
  REQUIRE(t2h::detail::forward_hand(layer, &r.hand[static_cast<size_t>(30 * layer.network_features())], 1, v));
  double nearest = 1;
  for (size_t i = 0; i < v.size(); i += 3) {
    const t2h::Vec3d w{v[i], v[i + 1], v[i + 2]};
    nearest = std::min(nearest, s.surface.distance(t2h::pose_point(t2h::inverse(r.path.pose[30]), w), 0, 1, nullptr));
  }
  CHECK(nearest == doctest::Approx(-0.0015).epsilon(0.3));
  // The reach before the hold is smooth: no jump of the wrist over 2 cm between frames.
  for (int64_t f = 1; f < L; ++f) {
    double step = 0;
    for (int d = 0; d < 3; ++d) step += std::pow(r.hand[static_cast<size_t>(f * 99 + d)] - r.hand[static_cast<size_t>((f - 1) * 99 + d)], 2);
    CHECK(std::sqrt(step) < 0.02);
  }
}

TEST_CASE("an object lifted with no hand near is held by the nearest one, which reaches for it") {
  const int64_t L = 60;
  Scene s(L);
  const std::vector<float> object = lifted_object(L, 20, 0.15);
  const Run r = hold(s, object, hand_beside(object, L, 0.25, L));  // 25 cm away, never following
  for (int64_t f = 22; f < L; ++f) CHECK(r.plan.hold[1][static_cast<size_t>(f)]);
  const t2h::RigidPose a = relative(r, 30), b = relative(r, 50);
  for (int k = 0; k < 3; ++k) CHECK(a.t[k] == doctest::Approx(b.t[k]).epsilon(1e-5));
  CHECK(t2h::detail::dot(a.t, a.t) < 0.2 * 0.2);  // the wrist came to the object
}

TEST_CASE("the object never sinks, rests where it was put down, and is held to the end when let go in the air") {
  const int64_t L = 70;
  Scene s(L);
  // Sunk 2 cm; lifted 15 cm at frames 15-40 and lowered back at 40-65.
  std::vector<float> object = lifted_object(L, 15, 0.15, 0.02);
  for (int64_t f = 40; f < L; ++f) object[static_cast<size_t>(9 * f + 2)] = static_cast<float>(0.13 * (1 - std::min(1.0, (f - 40) / 25.0)) - 0.02);
  const Run down = hold(s, object, hand_beside(object, L, 0.02));
  for (int64_t f = 0; f < L; ++f) CHECK(lowest(down.path.pose[static_cast<size_t>(f)]) >= -1e-9);
  CHECK(lowest(down.path.pose[L - 1]) == doctest::Approx(0).epsilon(1e-9));
  CHECK_FALSE(down.plan.hold[1][L - 1]);

  // Lifted and left up in the air while the hand goes away: the hand keeps holding it.
  const std::vector<float> up = lifted_object(L, 15, 0.15);
  std::vector<float> hand = hand_beside(up, L, 0.02);
  for (int64_t f = 40; f < L; ++f) hand[static_cast<size_t>(f * 99 + 1)] += static_cast<float>(0.01 * (f - 40));
  const Run air = hold(s, up, hand);
  for (int64_t f = 20; f < L; ++f) CHECK(air.plan.hold[1][static_cast<size_t>(f)]);
}

TEST_CASE("the verbs' words") {
  const std::pair<const char*, t2h::Verb> cases[] = {
      {"Give the ball from your left hand to your right hand.", t2h::Verb::pass},
      {"Hand the mug from the right hand over to the left hand.", t2h::Verb::pass},
      {"Swap the bottle from one hand into the other.", t2h::Verb::pass},
      {"Tip the bottle over with the left hand as if pouring water out.", t2h::Verb::pour},
      {"Bring the mug to your mouth and take a sip.", t2h::Verb::drink},
      {"Hold the box in both hands and shake it hard.", t2h::Verb::shake},
      {"Lift the lid off the lidded box using the left hand.", t2h::Verb::open},
      {"Turn the mug around in your right hand to look at it.", t2h::Verb::inspect},
      {"Set the bottle back down on the table with your right hand.", t2h::Verb::put_down},
      {"Offer the ball to a friend with the left hand.", t2h::Verb::hand_over},
      {"Hold the mug out to give it to someone.", t2h::Verb::hand_over},
      {"Grab hold of the mug in your right hand and lift it off the table.", t2h::Verb::pick_up},
      {"Bring the box held in both hands back down onto the table.", t2h::Verb::put_down},
      {"Tilt the mug in your right hand until the coffee runs out.", t2h::Verb::pour},
      {"Wave the cylinder up and down quickly in your left hand.", t2h::Verb::shake},
      {"", t2h::Verb::none},
      {"🫖 ☕", t2h::Verb::none},
  };
  for (const auto& [text, verb] : cases) {
    const std::string prompt = text, got = t2h::verb_name(t2h::verb_of(text));
    CAPTURE(prompt);
    CHECK(got == t2h::verb_name(verb));
  }
}

TEST_CASE("the hands the words name") {
  const std::pair<const char*, std::optional<t2h::HandType>> cases[] = {
      {"Give the ball from your left hand to your right hand.", t2h::HandType::both},
      {"Study the knife from every angle while holding it in your left hand.", t2h::HandType::left},
      {"Offer the mug to the person across the table with your right hand.", t2h::HandType::right},
      {"Hold the box in both hands and shake it hard.", t2h::HandType::both},
      {"Lift the pan with two hands.", t2h::HandType::both},
      {"Pass the bottle.", t2h::HandType::both},
      {"Turn right and pick up the mug.", std::nullopt},
      {"Pick up the mug.", std::nullopt},
  };
  for (const auto& [text, hand] : cases) {
    const std::string prompt = text;
    CAPTURE(prompt);
    CHECK(t2h::hand_type_of(text) == hand);
  }
}

TEST_CASE("a verb's motion shows in the held span, differs by seed and is put back before a release") {
  const int64_t L = 120;
  Scene s(L);
  const std::vector<float> object = lifted_object(L, 10, 0.15);
  const t2h::LowestPoint low(model().box, {0, 0, 1});
  auto run = [&](t2h::Verb verb, uint64_t seed) {
    const t2h::Rng rng(seed);
    t2h::VerbScene vs;
    vs.verb = verb, vs.lowest = &low, vs.rng = &rng, vs.top = {0, 0, 0.1}, vs.centre = {0, 0, 0.05};
    vs.wrists[1] = t2h::Vec3d{0.2, -0.3, 0.1};
    return hold(s, object, hand_beside(object, L, 0.02), t2h::verb_shape(vs));
  };
  auto tilt = [](const t2h::RigidPose& p) { return std::acos(std::clamp(p.r[8], -1.0, 1.0)); };
  const Run pour = run(t2h::Verb::pour, 1);
  double most = 0;
  for (const t2h::RigidPose& p : pour.path.pose) most = std::max(most, tilt(p));
  CHECK(most > 60 * M_PI / 180);
  CHECK(tilt(pour.path.pose[L - 1]) < 0.2);  // the span runs to the end: back upright by then
  const Run other = run(t2h::Verb::pour, 2);
  double most_other = 0;
  for (const t2h::RigidPose& p : other.path.pose) most_other = std::max(most_other, tilt(p));
  CHECK(std::fabs(most - most_other) > 1e-3);
  // The shake's centre reverses along some axis at least three times, fast.
  const Run shake = run(t2h::Verb::shake, 3);
  int most_reversals = 0;
  for (int d = 0; d < 3; ++d) {
    int reversals = 0, sign = 0;
    for (int64_t f = 1; f < L; ++f) {
      const double v = (shake.path.pose[static_cast<size_t>(f)].t[d] - shake.path.pose[static_cast<size_t>(f - 1)].t[d]) * 30;
      if (std::fabs(v) < 0.2) continue;
      if (sign && (v > 0 ? 1 : -1) != sign) ++reversals;
      sign = v > 0 ? 1 : -1;
    }
    most_reversals = std::max(most_reversals, reversals);
  }
  CHECK(most_reversals >= 3);
  // Pick up: the network lifts 15 cm already: nothing is added.
  const Run pick = run(t2h::Verb::pick_up, 4);
  CHECK(lowest(pick.path.pose[L - 1]) == doctest::Approx(0.15).epsilon(0.02));
}
