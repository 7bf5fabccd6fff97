// placement.hpp: a user's mesh brought into the model's frame (up axis, units, on the support).
#include <doctest/doctest.h>
#include <text2hoi/placement.hpp>

#include <cmath>
#include <string>
#include <vector>

namespace {

// A box of half sizes (hx, hy, hz) centred at c, as read from `format`.
t2h::TriangleMesh box(double hx, double hy, double hz, std::array<double, 3> c = {0, 0, 0}, t2h::MeshFormat format = t2h::MeshFormat::obj) {
  t2h::TriangleMesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices.push_back(float(c[0] + (i & 1 ? hx : -hx)));
    m.vertices.push_back(float(c[1] + (i & 2 ? hy : -hy)));
    m.vertices.push_back(float(c[2] + (i & 4 ? hz : -hz)));
  }
  m.triangles = {0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5};
  m.format = format;
  return m;
}

t2h::SceneFrame our_frame() {  // the embedded default's: z up, meshes on their base
  t2h::SceneFrame f;
  f.up = t2h::Axis::pos_z;
  f.objects_on_base = true;
  f.support_height = 0.0;
  return f;
}

struct Bounds {
  std::array<double, 3> lo{HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
};
Bounds bounds(const t2h::TriangleMesh& m) {
  Bounds b;
  for (size_t v = 0; v < m.vertex_count(); ++v)
    for (int d = 0; d < 3; ++d) b.lo[d] = std::min<double>(b.lo[d], m.vertices[3 * v + d]), b.hi[d] = std::max<double>(b.hi[d], m.vertices[3 * v + d]);
  return b;
}

double det(const std::array<double, 9>& r) {
  return r[0] * (r[4] * r[8] - r[5] * r[7]) - r[1] * (r[3] * r[8] - r[5] * r[6]) + r[2] * (r[3] * r[7] - r[4] * r[6]);
}

}  // namespace

TEST_CASE("every up axis is turned onto the model's up by a proper rotation") {
  const char* names[] = {"x", "-x", "y", "-y", "z", "-z"};
  for (const char* name : names) {
    t2h::Result<t2h::Axis> up = t2h::parse_axis(name);
    REQUIRE(up);
    // A box tall along `up` (20 cm), 4 × 6 cm across.
    const int axis = static_cast<int>(*up) / 2;
    std::array<double, 3> half{0.02, 0.03, 0.02};
    half[axis] = 0.10;
    half[(axis + 1) % 3] = 0.03, half[(axis + 2) % 3] = 0.02;
    t2h::PlacementOptions options;
    options.up = *up;
    t2h::Result<t2h::Placement> p = t2h::plan_placement(box(half[0], half[1], half[2]), our_frame(), options);
    REQUIRE(p);
    CHECK(det(p->rotation) == doctest::Approx(1));
    // The rotation maps `up` onto +z.
    const int sign = static_cast<int>(*up) % 2 ? -1 : 1;
    CHECK(p->rotation[3 * 2 + axis] * sign == 1);
    const Bounds b = bounds(p->applied(box(half[0], half[1], half[2])));
    CAPTURE(name);
    CHECK(b.hi[2] - b.lo[2] == doctest::Approx(0.20));
    CHECK(b.lo[2] == doctest::Approx(0).epsilon(1e-6));
    CHECK(b.lo[0] + b.hi[0] == doctest::Approx(0).epsilon(1e-6));
    CHECK(b.lo[1] + b.hi[1] == doctest::Approx(0).epsilon(1e-6));
  }
  CHECK_FALSE(t2h::parse_axis("w"));
  CHECK(t2h::parse_axis("+Y").value() == t2h::Axis::pos_y);
}

TEST_CASE("a y-up GLB lands as the z-up OBJ of the same mesh does") {
  // The same 6 × 6 × 12 cm bottle-like box, tall along glTF's +y and, as an OBJ, along +z.
  const t2h::TriangleMesh glb = box(0.03, 0.06, 0.03, {0.5, 1.0, -0.2}, t2h::MeshFormat::glb);
  const t2h::TriangleMesh obj = box(0.03, 0.03, 0.06, {0.5, 0.2, 1.0}, t2h::MeshFormat::obj);
  t2h::PlacementOptions z_up;
  z_up.up = t2h::Axis::pos_z;
  const Bounds a = bounds(t2h::plan_placement(glb, our_frame(), {}).value().applied(glb));
  const Bounds b = bounds(t2h::plan_placement(obj, our_frame(), z_up).value().applied(obj));
  for (int d = 0; d < 3; ++d) {
    CHECK(a.lo[d] == doctest::Approx(b.lo[d]).epsilon(1e-6));
    CHECK(a.hi[d] == doctest::Approx(b.hi[d]).epsilon(1e-6));
  }
  CHECK(a.hi[2] == doctest::Approx(0.12));
  // glTF's +y up is the inverse of the GLB export's (x, y, z) → (x, z, −y).
  const t2h::Placement p = t2h::plan_placement(glb, our_frame(), {}).value();
  CHECK(p.rotation == std::array<double, 9>{1, 0, 0, 0, 0, -1, 0, 1, 0});
  CHECK(p.notice.find("glTF's convention") != std::string::npos);
}

TEST_CASE("units: given, fitted or guessed when the size is not graspable") {
  auto longest = [](const t2h::TriangleMesh& m, const t2h::PlacementOptions& o) {
    const t2h::Placement p = t2h::plan_placement(m, our_frame(), o).value();
    const Bounds b = bounds(p.applied(m));
    return std::max({b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], b.hi[2] - b.lo[2]});
  };
  t2h::PlacementOptions z;
  z.up = t2h::Axis::pos_z;
  // A teapot 6.4 units across: read as centimetres, with the notice the CLI prints.
  const t2h::TriangleMesh teapot = box(3.2, 2.0, 1.6);
  CHECK(longest(teapot, z) == doctest::Approx(0.064));
  const t2h::Placement p = t2h::plan_placement(teapot, our_frame(), z).value();
  CHECK(p.scale == 0.01);
  CHECK(p.notice.find("read as centimetres (6.4 m across in metres is not a graspable size): scaled ×0.01 to 6.4 cm; pass --units m "
                      "to keep metres") != std::string::npos);
  // 200 units (millimetres), 0.12 (metres), 1.8 (a normalised mesh: fitted to 15 cm), 1000 (fitted).
  CHECK(longest(box(100, 40, 40), z) == doctest::Approx(0.2));
  CHECK(longest(box(0.06, 0.02, 0.02), z) == doctest::Approx(0.12));
  CHECK(t2h::plan_placement(box(0.06, 0.02, 0.02), our_frame(), z).value().scale == 1);
  CHECK(longest(box(0.9, 0.5, 0.5), z) == doctest::Approx(t2h::default_size));
  CHECK(longest(box(500, 10, 10), z) == doctest::Approx(t2h::default_size));
  // Each unit as given, and a fit size.
  for (auto [unit, metres] : {std::pair{t2h::LengthUnit::m, 1.0}, {t2h::LengthUnit::cm, 0.01}, {t2h::LengthUnit::mm, 0.001},
                              {t2h::LengthUnit::in, 0.0254}}) {
    t2h::PlacementOptions o = z;
    o.units = unit;
    CHECK(longest(box(5, 1, 1), o) == doctest::Approx(10 * metres));
    CHECK(t2h::parse_length_unit(t2h::unit_name(unit)).value() == unit);
  }
  t2h::PlacementOptions fit = z;
  fit.fit = 0.25;
  CHECK(longest(teapot, fit) == doctest::Approx(0.25));
  // Bad combinations are errors naming the options.
  t2h::PlacementOptions bad = fit;
  bad.units = t2h::LengthUnit::cm;
  CHECK(t2h::plan_placement(teapot, our_frame(), bad).status().message().find("units or a fit size, not both") != std::string::npos);
  bad = {};
  bad.keep = true;
  bad.up = t2h::Axis::pos_z;
  CHECK_FALSE(t2h::plan_placement(teapot, our_frame(), bad));
  bad = {};
  bad.fit = 5;
  CHECK(t2h::plan_placement(teapot, our_frame(), bad).status().message().find("a fit size is 0.005 … 2 m") != std::string::npos);
  CHECK_FALSE(t2h::parse_length_unit("ft"));
}

TEST_CASE("keeping the placement, a catalogue-like mesh and a dataset-frame model leave the numbers as they are") {
  const t2h::TriangleMesh teapot = box(3.2, 2.0, 1.6, {10, 20, 30});
  t2h::PlacementOptions keep;
  keep.keep = true;
  const t2h::Placement kept = t2h::plan_placement(teapot, our_frame(), keep).value();
  CHECK(kept.identity());
  CHECK(kept.notice.empty());
  CHECK(kept.applied(teapot).vertices == teapot.vertices);
  // Already upright, graspable, on its base and centred (a mesh built in memory): nothing to do.
  t2h::TriangleMesh placed = box(0.03, 0.03, 0.05, {0, 0, 0.05}, t2h::MeshFormat::memory);
  const t2h::Placement none = t2h::plan_placement(placed, our_frame(), {}).value();
  CHECK(none.identity());
  CHECK(none.notice.empty());
  // A release model's dataset frame: an OBJ keeps its numbers unless asked; a GLB turns.
  t2h::SceneFrame release;
  release.up = t2h::Axis::pos_z;
  CHECK(t2h::plan_placement(teapot, release, {}).value().identity());
  t2h::PlacementOptions cm;
  cm.units = t2h::LengthUnit::cm;
  const t2h::Placement asked = t2h::plan_placement(teapot, release, cm).value();
  CHECK(asked.scale == 0.01);
  CHECK(asked.translation == std::array<double, 3>{0, 0, 0});
  t2h::TriangleMesh glb = teapot;
  glb.format = t2h::MeshFormat::glb;
  CHECK_FALSE(t2h::plan_placement(glb, release, {}).value().identity());
}
