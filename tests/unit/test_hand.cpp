// The MANO hand layer (hand.hpp) against the PyTorch reference (weights_tools/reference/mano.py),
// on MANO-shaped models converted from MANO-style pickles by weights_tools/tests/parity_hand.py
// (run by ctest as the fixture step): both hands, flat and mean hand, axis-angle with betas
// and translation, the release's rot6d vectors with and without betas, 37 frames.
// Tolerance: max |C++ - PyTorch| <= 1e-4 * (1 + max |PyTorch|).
#include <doctest/doctest.h>

#include <text2hoi/hand.hpp>

#include "edited_file.hpp"
#include "parity.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace {

const t2h::WeightFile& fixture(bool flat) {
  static t2h::Result<t2h::WeightFile> files[2] = {
      t2h::WeightFile::open(std::string(T2H_FIXTURE_DIR) + "/hand_mean.t2h.gguf"),
      t2h::WeightFile::open(std::string(T2H_FIXTURE_DIR) + "/hand_flat.t2h.gguf")};
  const t2h::Result<t2h::WeightFile>& file = files[flat ? 1 : 0];
  REQUIRE_MESSAGE(file, file.status().message());
  return *file;
}

t2h::TensorView reference(const t2h::WeightFile& file, const std::string& name) { return t2h_test::tensor_of(file, name); }

using t2h_test::expect_close;

struct Output {
  std::vector<float> vertices, joints;
};

Output run(const t2h::HandLayer& layer, const t2h::HandInput& in) {
  Output out{std::vector<float>(size_t(in.frames * layer.num_vertices() * 3)),
             std::vector<float>(size_t(in.frames * layer.num_output_joints() * 3))};
  const t2h::Status s = layer.forward(in, out.vertices.data(), out.joints.data());
  REQUIRE_MESSAGE(s.ok(), s.message());
  return out;
}

t2h::HandLayer load(const t2h::WeightFile& file, const std::string& prefix) {
  t2h::Result<t2h::HandLayer> layer = t2h::HandLayer::load(file, prefix);
  REQUIRE_MESSAGE(layer, layer.status().message());
  return *layer;
}

std::string load_error(const t2h::WeightFile& file) {
  t2h::Result<t2h::HandLayer> layer = t2h::HandLayer::load(file, "hand.right");
  REQUIRE_FALSE(layer.ok());
  return layer.status().message();
}

std::string edited_error(const t2h_test::FileEdit& edit) {
  return t2h_test::load_edited(fixture(true), edit, [](const t2h::WeightFile& f) { return t2h::HandLayer::load(f, "hand.right"); })
      .message();
}

// edited_file.hpp copies tensors as they are; this replaces one I32 tensor of the fixture.
std::string replaced_ints_error(const std::string& name, const std::vector<int32_t>& values) {
  const t2h::WeightFile& src = fixture(true);
  t2h::WeightWriter out("test", "edited hand");
  for (const t2h::MetaEntry& m : src.metadata())
    if (m.key.rfind("text2hoi.hand.", 0) == 0) REQUIRE(out.set(m.key, m.value).ok());
  for (const t2h::TensorInfo& t : src.tensors())
    if (t.name != name) REQUIRE(out.add_tensor_raw(t.name, t.dtype, t.shape, t.data, size_t(t.nbytes)).ok());
  REQUIRE(out.add_tensor_raw(name, t2h::DType::i32, {int64_t(values.size())}, values.data(), values.size() * 4).ok());
  const std::vector<uint8_t> bytes = out.to_bytes();
  t2h::Result<t2h::WeightFile> file = t2h::WeightFile::from_bytes(bytes.data(), bytes.size());
  REQUIRE_MESSAGE(file, file.status().message());
  return load_error(*file);
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace

TEST_CASE("hand layer matches the PyTorch reference") {
  for (bool flat : {true, false}) {
    const t2h::WeightFile& file = fixture(flat);
    for (const char* side : {"right", "left"}) {
      const t2h::HandLayer layer = load(file, std::string("hand.") + side);
      CHECK(layer.flat_hand_mean() == flat);
      const std::string c = std::string("case.") + side + ".";
      const std::string tag = std::string(side) + (flat ? " flat " : " mean ");

      const t2h::TensorView pose = reference(file, c + "axis_angle.pose");
      t2h::HandInput in;
      in.pose = pose.data;
      in.format = t2h::PoseFormat::axis_angle;
      in.translation = reference(file, c + "axis_angle.translation").data;
      in.betas = reference(file, c + "axis_angle.betas").data;
      in.frames = pose.shape[0];
      Output out = run(layer, in);
      expect_close(tag + "axis-angle vertices", out.vertices, reference(file, c + "axis_angle.vertices"));
      expect_close(tag + "axis-angle joints", out.joints, reference(file, c + "axis_angle.joints"));

      const t2h::TensorView x = reference(file, c + "rot6d.x");
      REQUIRE(x.shape[1] == layer.network_features());
      out = run(layer, layer.network_input(x.data, x.shape[0]));
      expect_close(tag + "rot6d vertices", out.vertices, reference(file, c + "rot6d.vertices"));
      expect_close(tag + "rot6d joints", out.joints, reference(file, c + "rot6d.joints"));

      in = layer.network_input(x.data, x.shape[0]);
      in.betas = reference(file, c + "rot6d_betas.betas").data;
      out = run(layer, in);
      expect_close(tag + "rot6d + betas vertices", out.vertices, reference(file, c + "rot6d_betas.vertices"));
      expect_close(tag + "rot6d + betas joints", out.joints, reference(file, c + "rot6d_betas.joints"));
    }
  }
}

TEST_CASE("21 joints: 16 regressed, then the tips index, middle, pinky, ring, thumb") {
  const t2h::WeightFile& file = fixture(false);
  const t2h::HandLayer layer = load(file, "hand.left");
  CHECK(layer.num_vertices() == 778);
  CHECK(layer.num_faces() == 1538);
  CHECK(layer.num_joints() == 16);
  CHECK(layer.num_output_joints() == 21);
  CHECK(layer.num_betas() == 10);
  CHECK(layer.network_features() == 99);
  CHECK(layer.tip_vertices() == std::vector<int64_t>{317, 445, 673, 556, 745});
  CHECK(layer.parents() == std::vector<int64_t>{-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14});

  const t2h::TensorView x = reference(file, "case.left.rot6d.x");
  const Output out = run(layer, layer.network_input(x.data, x.shape[0]));
  for (int64_t f = 0; f < x.shape[0]; ++f)
    for (int k = 0; k < 5; ++k)
      for (int a = 0; a < 3; ++a)
        CHECK(out.joints[size_t((f * 21 + 16 + k) * 3 + a)] == out.vertices[size_t((f * 778 + layer.tip_vertices()[k]) * 3 + a)]);

  // Frames are independent: one at a time gives the batch's result.
  for (int64_t f = 0; f < x.shape[0]; f += 9) {
    const Output one = run(layer, layer.network_input(x.row(f), 1));
    for (size_t i = 0; i < one.vertices.size(); ++i)
      REQUIRE(std::fabs(one.vertices[i] - out.vertices[size_t(f * 778 * 3) + i]) <= 1e-6f);
  }
}

TEST_CASE("a vertex subset: forward's vertices for those vertices, with betas and translation") {
  const t2h::WeightFile& file = fixture(false);
  const t2h::HandLayer layer = load(file, "hand.right");
  const std::string c = "case.right.";
  const t2h::TensorView x = reference(file, c + "rot6d.x");
  t2h::HandInput in = layer.network_input(x.data, x.shape[0]);
  in.betas = reference(file, c + "rot6d_betas.betas").data;
  const Output all = run(layer, in);
  const std::vector<int64_t> vertices = {745, 0, 317, 777, 400, 401, 12};  // any order, the tips among them
  const t2h::HandLayer::VertexSubset subset = layer.vertex_subset(vertices);
  std::vector<float> some(size_t(in.frames) * vertices.size() * 3, -1.f);
  REQUIRE(layer.forward(in, subset, some.data()));
  double worst = 0;
  for (int64_t f = 0; f < in.frames; ++f)
    for (size_t i = 0; i < vertices.size(); ++i)
      for (int a = 0; a < 3; ++a)
        worst = std::max(worst, double(std::fabs(some[(size_t(f) * vertices.size() + i) * 3 + a] - all.vertices[size_t((f * 778 + vertices[i]) * 3 + a)])));
  CHECK(worst <= 1e-6);  // metres: the blend-shape GEMM over 21 rows instead of 2334
  in.pose = nullptr;
  CHECK(layer.forward(in, subset, some.data()).code() == t2h::StatusCode::invalid_argument);
}

TEST_CASE("hand layer: bad weight files give a Status naming the problem") {
  const t2h::WeightFile& file = fixture(true);
  t2h::Result<t2h::HandLayer> wrong_prefix = t2h::HandLayer::load(file, "hand.middle");
  REQUIRE_FALSE(wrong_prefix.ok());
  CHECK(wrong_prefix.status().code() == t2h::StatusCode::not_found);
  CHECK(contains(wrong_prefix.status().message(), "hand.middle.v_template"));

  auto meta = [](const char* key, t2h::MetaValue v) { return t2h_test::FileEdit{"", {}, {t2h::MetaEntry{key, std::move(v)}}}; };
  CHECK(contains(edited_error({"hand.right.posedirs", {}, {}}), "'hand.right.posedirs' is missing"));
  CHECK(contains(edited_error(meta("text2hoi.hand.num_joints", t2h::MetaValue::u32(15))),
                 "hand.right.posedirs' has shape [2334, 135], expected [2334, 126]"));
  CHECK(contains(edited_error(meta("text2hoi.hand.num_joints", t2h::MetaValue::u32(1))), "num_joints' is 1, expected at least 2"));
  CHECK(contains(edited_error(meta("text2hoi.hand.num_betas", t2h::MetaValue::u32(0))), "num_betas' is 0, expected a positive size"));
  CHECK(contains(edited_error({"", {"text2hoi.hand.flat_hand_mean"}, {}}), "'text2hoi.hand.flat_hand_mean' is missing"));
  CHECK(contains(edited_error(meta("text2hoi.hand.flat_hand_mean", t2h::MetaValue::u32(1))), "flat_hand_mean' is u32, expected a bool"));

  std::vector<int32_t> parents = {-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14};
  parents[3] = 5;
  CHECK(contains(replaced_ints_error("hand.right.kintree_parents", parents),
                 "kintree_parents' gives joint 3 the parent 5, expected a joint in [0, 3)"));
  parents[3] = 2;
  parents[0] = 0;
  CHECK(contains(replaced_ints_error("hand.right.kintree_parents", parents), "gives joint 0 the parent 0, expected -1 (the root)"));
  CHECK(contains(replaced_ints_error("hand.right.tip_vertices", {317, 445, 778, 556, 745}),
                 "tip_vertices' element 2 is 778, expected a vertex index in [0, 778)"));
  CHECK(contains(replaced_ints_error("hand.right.tip_vertices", {317, 445, 673, 556}), "tip_vertices' has shape [4], expected [5]"));
}

TEST_CASE("hand layer: bad arguments give invalid_argument and write nothing") {
  const t2h::WeightFile& file = fixture(true);
  const t2h::HandLayer layer = load(file, "hand.right");
  const t2h::TensorView x = reference(file, "case.right.rot6d.x");
  std::vector<float> verts(778 * 3 * 2, -7.f), joints(21 * 3 * 2, -7.f);
  auto attempt = [&](t2h::HandInput in, float* v, float* j) {
    const t2h::Status s = layer.forward(in, v, j);
    CHECK(s.code() == t2h::StatusCode::invalid_argument);
    return s.message();
  };
  t2h::HandInput in = layer.network_input(x.data, 2);
  in.frames = -1;
  CHECK(contains(attempt(in, verts.data(), joints.data()), "frames is -1"));
  in = layer.network_input(nullptr, 2);
  CHECK(contains(attempt(in, verts.data(), joints.data()), "pose pointer is null"));
  in = layer.network_input(x.data, 2);
  CHECK(contains(attempt(in, verts.data(), nullptr), "output pointer is null"));
  in.pose_stride = 95;
  CHECK(contains(attempt(in, verts.data(), joints.data()), "pose_stride 95 is shorter than one frame's pose (96 floats for 16 joints)"));
  in = layer.network_input(x.data, 2);
  in.translation_stride = 2;
  CHECK(contains(attempt(in, verts.data(), joints.data()), "translation_stride 2 is shorter than 3"));
  in.format = t2h::PoseFormat::axis_angle;
  in.pose_stride = 47;
  in.translation = nullptr;
  CHECK(contains(attempt(in, verts.data(), joints.data()), "(48 floats for 16 joints)"));
  CHECK(std::all_of(verts.begin(), verts.end(), [](float v) { return v == -7.f; }));
  CHECK(std::all_of(joints.begin(), joints.end(), [](float v) { return v == -7.f; }));

  in = layer.network_input(x.data, 0);
  CHECK(layer.forward(in, nullptr, nullptr).ok());  // no frames, nothing to do
}
