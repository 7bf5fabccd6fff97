// GLB export: container layout, bad input, a file for the Khronos validator, and the
// atomic writer of output files (the ctest step gltf_validator checks the GLB with npm's gltf-validator).
#include <doctest/doctest.h>

#include <text2hoi/detail/file_io.hpp>
#include <text2hoi/gltf.hpp>

#include <cmath>
#include <cstring>
#include <string>

namespace {

uint32_t u32_at(const std::vector<uint8_t>& b, size_t at) {
  return uint32_t(b[at]) | uint32_t(b[at + 1]) << 8 | uint32_t(b[at + 2]) << 16 | uint32_t(b[at + 3]) << 24;
}

t2h::GltfScene sample_scene(int frames) {
  t2h::GltfScene scene;
  scene.frames = frames;
  t2h::GltfBody& tet = scene.bodies.emplace_back();
  tet.name = "hand";
  tet.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  tet.triangles = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
  for (int f = 0; f < frames; ++f)
    for (size_t k = 0; k < tet.positions.size(); ++k) tet.frame_positions.push_back(tet.positions[k] * (1.f + 0.1f * f));
  t2h::GltfBody& box = scene.bodies.emplace_back();
  box.name = "object";
  box.positions = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  box.triangles = {0, 1, 2, 0, 2, 3};
  box.colors = {1, 0, 0, 1, 0, 0, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f};
  for (int f = 0; f < frames; ++f) {
    const float angle = 0.2f * f;
    box.frame_translation.insert(box.frame_translation.end(), {0.f, 0.01f * f, 0.f});
    box.frame_rotation.insert(box.frame_rotation.end(), {0.f, std::sin(angle / 2), 0.f, std::cos(angle / 2)});
  }
  return scene;
}

}  // namespace

TEST_CASE("GLB container: header, JSON chunk, BIN chunk, 4-byte alignment") {
  auto glb = t2h::encode_glb(sample_scene(5));
  REQUIRE_MESSAGE(glb, glb.status().message());
  const std::vector<uint8_t>& b = *glb;
  CHECK(u32_at(b, 0) == 0x46546C67u);
  CHECK(u32_at(b, 4) == 2);
  CHECK(u32_at(b, 8) == b.size());
  const uint32_t json_len = u32_at(b, 12);
  CHECK(json_len % 4 == 0);
  CHECK(u32_at(b, 16) == 0x4E4F534Au);
  const std::string json(reinterpret_cast<const char*>(b.data() + 20), json_len);
  CHECK(json.find("\"targets\"") != std::string::npos);
  CHECK(json.find("\"path\":\"weights\"") != std::string::npos);
  CHECK(json.find("\"path\":\"rotation\"") != std::string::npos);
  CHECK(json.find("\"COLOR_0\"") != std::string::npos);
  CHECK(u32_at(b, 20 + json_len + 4) == 0x004E4942u);
  CHECK((20 + json_len + 8 + u32_at(b, 20 + json_len)) == b.size());

  REQUIRE(t2h::detail::write_file_atomically(std::string(T2H_FIXTURE_DIR) + "/sample.glb", b.data(), b.size(), true));
  auto still = t2h::encode_glb(sample_scene(1));  // a single frame: no animation at all
  REQUIRE(still);
  const std::string still_json(reinterpret_cast<const char*>(still->data() + 20), u32_at(*still, 12));
  CHECK(still_json.find("animations") == std::string::npos);
  REQUIRE(t2h::detail::write_file_atomically(std::string(T2H_FIXTURE_DIR) + "/still.glb", still->data(), still->size(), true));
}

TEST_CASE("two outputs naming one file are refused and the file is kept") {
  const std::string dir = T2H_FIXTURE_DIR, path = dir + "/one_file.bin";
  const std::string old_bytes = "old", a = "first", b = "second";
  REQUIRE(t2h::detail::write_file_atomically(path, old_bytes.data(), old_bytes.size(), true));
  const t2h::Status s = t2h::detail::write_files_atomically(
      {{path, a.data(), a.size()}, {dir + "/./one_file.bin", b.data(), b.size()}}, true);
  CHECK(s.code() == t2h::StatusCode::invalid_argument);
  CHECK(s.message().find("are the same file") != std::string::npos);
  auto kept = t2h::detail::read_file_bytes(path);
  REQUIRE(kept);
  CHECK(std::string(reinterpret_cast<const char*>(kept->data), kept->size) == old_bytes);
  CHECK(!t2h::detail::same_file(path, dir + "/other.bin"));
}

TEST_CASE("GLB export refuses inconsistent input, naming the body") {
  auto scene = sample_scene(3);
  scene.bodies[0].triangles.push_back(9);
  scene.bodies[0].triangles.push_back(0);
  scene.bodies[0].triangles.push_back(1);
  CHECK(t2h::encode_glb(scene).status().message() == "glTF body 'hand': triangle index 9 is out of range for 4 vertices");
  scene = sample_scene(3);
  scene.bodies[1].frame_rotation.pop_back();
  CHECK(t2h::encode_glb(scene).status().message().find("'object': frame_translation and frame_rotation must be [3, 3] and [3, 4]") != std::string::npos);
  scene = sample_scene(3);
  scene.bodies[0].frame_positions[4] = std::nanf("");
  CHECK(t2h::encode_glb(scene).status().message() == "glTF body 'hand': animation contains NaN or Inf");
  scene = sample_scene(3);
  scene.frames = 0;
  CHECK(!t2h::encode_glb(scene));
}

TEST_CASE("vertex normals of a flat square point along +z") {
  const float p[12] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  const std::vector<float> n = t2h::vertex_normals(p, 4, {0, 1, 2, 0, 2, 3});
  for (int v = 0; v < 4; ++v) {
    CHECK(n[3 * v + 2] == doctest::Approx(1.0));
    CHECK(n[3 * v] == doctest::Approx(0.0));
  }
}
