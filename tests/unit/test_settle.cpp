// settle.hpp against weights_tools/reference/settle.py (fixture written by
// weights_tools/tests/parity_settle.py), the signed distance against a box's exact one,
// thread-count independence and bad input.
#include <doctest/doctest.h>

#include <text2hoi/settle.hpp>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "parity.hpp"

namespace {

const t2h::WeightFile& references() { return t2h_test::fixture_file("settle.t2h.gguf"); }

struct Case {
  t2h::TriangleMesh mesh;
  std::vector<uint8_t> top;
  t2h::TensorView object;
  std::vector<float> hands[2];  // left, right; empty = absent
  int64_t frames = 0;
};

Case load_case(const std::string& name) {
  const std::string k = "case." + name + ".";
  Case c;
  const t2h::TensorView v = t2h_test::tensor_of(references(), k + "vertices");
  c.mesh.vertices.assign(v.data, v.data + v.numel());
  for (int64_t i : t2h_test::ints_of(references(), k + "triangles")) c.mesh.triangles.push_back(static_cast<uint32_t>(i));
  for (int64_t i : t2h_test::ints_of(references(), k + "top")) c.top.push_back(static_cast<uint8_t>(i != 0));
  c.object = t2h_test::tensor_of(references(), k + "object");
  c.frames = c.object.rows();
  const char* sides[2] = {"left", "right"};
  for (int s = 0; s < 2; ++s)
    if (references().find_tensor(k + sides[s])) {
      const t2h::TensorView t = t2h_test::tensor_of(references(), k + sides[s]);
      c.hands[s].assign(t.data, t.data + t.numel());
    }
  return c;
}

struct Layers {
  t2h::HandLayer left, right;
};
const Layers& layers() {
  static const Layers l{*t2h::HandLayer::load(references(), "hand.left"), *t2h::HandLayer::load(references(), "hand.right")};
  return l;
}

t2h::Status settle(Case& c, const t2h::ObjectConvention& convention) {
  t2h::Result<t2h::ObjectSurface> surface = t2h::ObjectSurface::build(c.mesh, c.top.data());
  REQUIRE_MESSAGE(surface, surface.status().message());
  const t2h::SettleInput in{&convention, c.object.data, c.frames, c.mesh.vertices.data(), static_cast<int64_t>(c.mesh.vertex_count()),
                            c.top.data(), 30.0};
  return t2h::settle_hands(*surface, in, {&layers().left, &layers().right},
                           {c.hands[0].empty() ? nullptr : c.hands[0].data(), c.hands[1].empty() ? nullptr : c.hands[1].data()});
}

// A closed box [lo, hi], each face split in n × n squares (two triangles each), wound outwards.
t2h::TriangleMesh box_mesh(const float lo[3], const float hi[3], int n) {
  t2h::TriangleMesh m;
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, w = (axis + 2) % 3;
    for (int side = 0; side < 2; ++side) {
      const uint32_t base = static_cast<uint32_t>(m.vertex_count());
      for (int i = 0; i <= n; ++i)
        for (int j = 0; j <= n; ++j) {
          float p[3];
          p[axis] = side ? hi[axis] : lo[axis];
          p[u] = lo[u] + (hi[u] - lo[u]) * float(i) / float(n);
          p[w] = lo[w] + (hi[w] - lo[w]) * float(j) / float(n);
          m.vertices.insert(m.vertices.end(), p, p + 3);
        }
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          const uint32_t a = base + uint32_t(i * (n + 1) + j), b = a + uint32_t(n + 1), c = b + 1, d = a + 1;
          const uint32_t tris[2][3] = {{a, b, c}, {a, c, d}};
          for (const auto& t : tris) {
            if (side)
              m.triangles.insert(m.triangles.end(), {t[0], t[1], t[2]});
            else
              m.triangles.insert(m.triangles.end(), {t[0], t[2], t[1]});
          }
        }
    }
  }
  return m;
}

}  // namespace

TEST_CASE("settling matches the numpy reference") {
  t2h::Result<t2h::ObjectConvention> convention = t2h::ObjectConvention::load(references());
  REQUIRE(convention);
  for (const char* name : {"cylinder", "lidbox"}) {
    Case c = load_case(name);
    const Case input = c;
    REQUIRE(settle(c, *convention));
    const char* sides[2] = {"left", "right"};
    for (int s = 0; s < 2; ++s) {
      if (c.hands[s].empty()) continue;
      const std::string label = std::string(name) + " " + sides[s];
      // Translations (m) and rot6d entries (about 1) within 2e-5: the float32 hand layers
      // round in another order (6e-8 measured); another grid choice would differ by 1e-3
      // or more.
      t2h_test::expect_close(label, c.hands[s], t2h_test::tensor_of(references(), "case." + std::string(name) + "." + sides[s] + "_settled"),
                             1e-5);
      double moved = 0;
      for (size_t i = 0; i < c.hands[s].size(); ++i) moved = std::max(moved, double(std::fabs(c.hands[s][i] - input.hands[s][i])));
      CHECK_MESSAGE(moved > 1e-3, label << ": settling changed nothing");
    }
  }
}

TEST_CASE("the surface's signed distance is a box's exact one") {
  const float lo[3] = {-0.03f, -0.02f, -0.05f}, hi[3] = {0.04f, 0.02f, 0.01f};
  const t2h::TriangleMesh mesh = box_mesh(lo, hi, 3);
  t2h::Result<t2h::ObjectSurface> surface = t2h::ObjectSurface::build(mesh, nullptr);
  REQUIRE(surface);
  std::mt19937 rng(3);
  std::vector<double> u(3 * 2000);
  for (double& x : u) x = double(rng()) / 4294967296.0;
  double worst = 0, worst_direction = 0;
  for (size_t k = 0; k < 2000; ++k) {
    t2h::Vec3d p, q;
    for (int d = 0; d < 3; ++d) {
      p[d] = lo[d] - 0.03 + (hi[d] - lo[d] + 0.06) * u[3 * k + d];
      q[d] = std::fabs(p[d] - 0.5 * (double(lo[d]) + hi[d])) - 0.5 * (double(hi[d]) - lo[d]);
    }
    const double outside = std::sqrt(std::pow(std::max(q[0], 0.0), 2) + std::pow(std::max(q[1], 0.0), 2) + std::pow(std::max(q[2], 0.0), 2));
    const double exact = outside + std::min(std::max({q[0], q[1], q[2]}), 0.0);
    t2h::Vec3d away{};
    const double d = surface->distance(p, 0, 1.0, &away);
    worst = std::max(worst, std::fabs(d - exact));
    // The direction moves p along the gradient: a small step changes the distance by as much.
    t2h::Vec3d step;
    for (int i = 0; i < 3; ++i) step[i] = p[i] + 1e-5 * away[i];
    if (std::fabs(exact) > 1e-3) worst_direction = std::max(worst_direction, std::fabs(surface->distance(step, 0, 1.0, nullptr) - d - 1e-5));
  }
  std::printf("  box: max |distance - exact| %.3g m, direction error %.3g m per 10 um\n", worst, worst_direction);
  CHECK(worst < 1e-7);
  CHECK(worst_direction < 1e-8);
  // Beyond the cutoff: the cutoff, no direction.
  t2h::Vec3d away{7, 7, 7};
  CHECK(surface->distance({1, 1, 1}, 0, 0.1, &away) == 0.1);
  CHECK(away[0] == 7);
  CHECK(surface->box_distance({0, 0, 0}, 0) == 0);
  CHECK(surface->box_distance({0.14, 0, 0}, 0) == doctest::Approx(0.1));
}

TEST_CASE("settling gives the same bits on any number of threads") {
  t2h::Result<t2h::ObjectConvention> convention = t2h::ObjectConvention::load(references());
  REQUIRE(convention);
  Case one = load_case("cylinder"), four = one;
  REQUIRE(settle(one, *convention));
  t2h::ThreadPool pool(4);
  {
    t2h::ParallelScope use(&pool);
    REQUIRE(settle(four, *convention));
  }
  CHECK(one.hands[0] == four.hands[0]);
  CHECK(one.hands[1] == four.hands[1]);
}

TEST_CASE("settling refuses bad input with a message") {
  t2h::Result<t2h::ObjectConvention> convention = t2h::ObjectConvention::load(references());
  REQUIRE(convention);
  Case c = load_case("cylinder");
  t2h::Result<t2h::ObjectSurface> surface = t2h::ObjectSurface::build(c.mesh, nullptr);
  REQUIRE(surface);
  const int64_t n = static_cast<int64_t>(c.mesh.vertex_count());
  float* right = c.hands[1].data();
  auto message = [&](t2h::SettleInput in, std::array<const t2h::HandLayer*, 2> l, const t2h::SettleOptions& o = {}) {
    const std::vector<float> before = c.hands[1];
    const t2h::Status s = t2h::settle_hands(*surface, in, l, {nullptr, right}, o);
    CHECK(c.hands[1] == before);  // nothing written on failure
    CHECK(s.code() == t2h::StatusCode::invalid_argument);
    return s.message();
  };
  const std::array<const t2h::HandLayer*, 2> both{&layers().left, &layers().right};
  const t2h::SettleInput good{&*convention, c.object.data, c.frames, c.mesh.vertices.data(), n, nullptr, 30.0};
  t2h::SettleInput in = good;
  in.object_params = nullptr;
  CHECK(message(in, both).find("null input pointer") != std::string::npos);
  in = good;
  in.frames = 0;
  CHECK(message(in, both).find("frames and points must be at least 1") != std::string::npos);
  in = good;
  in.fps = 0;
  CHECK(message(in, both).find("fps must be positive") != std::string::npos);
  CHECK(message(good, {&layers().left, nullptr}).find("a hand without its layer") != std::string::npos);
  t2h::SettleOptions o;
  o.curl_levels = 1;
  CHECK(message(good, both, o).find("options out of range") != std::string::npos);

  CHECK_FALSE(t2h::ObjectSurface::build(t2h::TriangleMesh{}, nullptr));
  // No hand present: nothing to do.
  CHECK(t2h::settle_hands(*surface, good, both, {nullptr, nullptr}));
}
