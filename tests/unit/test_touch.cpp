// touch.hpp: how near the hands came to each object point, against a brute-force
// nearest-vertex search over every frame with the points posed by geometry.hpp.
#include <doctest/doctest.h>

#include <text2hoi/touch.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace {

// The touch of each point by brute force: every frame, every hand vertex, the points posed
// into the world with pose_object_points (its articulation included).
std::vector<float> brute_force(const t2h::ObjectConvention& convention, const std::vector<float>& params, int64_t frames,
                               const std::vector<float>& hand, int64_t hand_vertices, const std::vector<float>& points,
                               const uint8_t* top, const t2h::TouchScale& scale = {}) {
  const int64_t n = static_cast<int64_t>(points.size() / 3);
  std::vector<double> nearest(static_cast<size_t>(n), HUGE_VAL);
  std::vector<float> posed(points.size());
  for (int64_t f = 0; f < frames; ++f) {
    t2h::pose_object_points(convention, params.data() + f * convention.pose_size(), points.data(), n, top, posed.data());
    for (int64_t i = 0; i < n; ++i)
      for (int64_t v = 0; v < hand_vertices; ++v) {
        const float* h = hand.data() + (f * hand_vertices + v) * 3;
        nearest[size_t(i)] = std::min(nearest[size_t(i)], std::hypot(double(h[0]) - posed[3 * i], double(h[1]) - posed[3 * i + 1],
                                                                      double(h[2]) - posed[3 * i + 2]));
      }
  }
  std::vector<float> out;
  for (double d : nearest) out.push_back(float(std::clamp((scale.none - d) / (scale.none - scale.touching), 0.0, 1.0)));
  return out;
}

}  // namespace

TEST_CASE("one hand vertex at known distances: 1 touching, 0 beyond 2 cm, linear between, the nearest frame counts") {
  t2h::ObjectConvention convention;  // direct, rigid
  const std::vector<float> points = {0, 0, 0, 0.1f, 0, 0, 0.2f, 0, 0};
  // Frame 0: the vertex 1.2 cm above point 0; frame 1: 3 mm above point 1 and the object moved by (0, 0, 0.5) (the
  // vertex moved with it); point 2 is never within 2 cm.
  const std::vector<float> params = {0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 0.5f, 1, 0, 0, 1, 0, 0};
  const std::vector<float> hand = {0, 0, 0.012f, 0.1f, 0, 0.503f};
  const std::vector<float> touch = t2h::hand_touch(convention, params.data(), 2, {{nullptr, hand.data()}, 1}, points.data(), 3, nullptr);
  REQUIRE(touch.size() == 3);
  CHECK(touch[0] == doctest::Approx(0.5).epsilon(1e-5));  // (2 − 1.2) / (2 − 0.4)
  CHECK(touch[1] == 1.f);
  CHECK(touch[2] == 0.f);
  CHECK(t2h::hand_touch(convention, params.data(), 2, {{nullptr, nullptr}, 1}, points.data(), 3, nullptr) == std::vector<float>(3, 0.f));
}

TEST_CASE("random motion, both conventions, an articulated top part: the brute-force touch") {
  std::mt19937 gen(7);
  std::uniform_real_distribution<float> u(-1, 1);
  for (const bool articulated : {false, true})
    for (const auto rotation : {t2h::ObjectRotation::direct, t2h::ObjectRotation::transpose}) {
      CAPTURE(articulated);
      t2h::ObjectConvention convention;
      convention.rotation = rotation, convention.articulated = articulated;
      const int64_t frames = 6, hand_vertices = 12, n = 400;
      std::vector<float> points, params, hand;
      std::vector<uint8_t> top;
      for (int64_t i = 0; i < n; ++i) {
        points.insert(points.end(), {0.05f * u(gen), 0.05f * u(gen), 0.05f * u(gen)});
        top.push_back(points.back() > 0.02f);
      }
      for (int64_t f = 0; f < frames; ++f) {
        const float axis[3] = {u(gen), u(gen), u(gen)};
        float r6[6];
        t2h::matrix_to_rot6d(t2h::axis_angle_to_matrix(axis), r6);
        params.insert(params.end(), {0.02f * u(gen), 0.02f * u(gen), 0.02f * u(gen)});
        params.insert(params.end(), r6, r6 + 6);
        if (articulated) params.push_back(1.5f * u(gen));
        for (int64_t v = 0; v < hand_vertices; ++v) hand.insert(hand.end(), {0.1f * u(gen), 0.1f * u(gen), 0.1f * u(gen)});
      }
      const std::vector<float> got =
          t2h::hand_touch(convention, params.data(), frames, {{hand.data(), nullptr}, hand_vertices}, points.data(), n, top.data());
      const std::vector<float> want = brute_force(convention, params, frames, hand, hand_vertices, points, top.data());
      double worst = 0;
      int touched = 0;
      for (int64_t i = 0; i < n; ++i) worst = std::max(worst, std::abs(double(got[size_t(i)]) - want[size_t(i)])), touched += want[size_t(i)] > 0;
      CHECK(worst < 1e-4);  // float posing against the double transform into the object frame
      CHECK(touched > n / 10);
      CHECK(touched < n);  // the data reach both ends of the scale
    }
}
