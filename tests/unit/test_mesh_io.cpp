// OBJ, PLY and GLB reading: the forms real files use, and every kind of damage.
#include <doctest/doctest.h>

#include <text2hoi/gltf.hpp>
#include <text2hoi/mesh_io.hpp>

#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace {

t2h::Result<t2h::TriangleMesh> obj(const std::string& s) { return t2h::parse_obj(s.data(), s.size()); }
t2h::Result<t2h::TriangleMesh> ply(const std::string& s) {
  return t2h::parse_ply(reinterpret_cast<const uint8_t*>(s.data()), s.size());
}
bool says(const t2h::Status& s, const std::string& text) { return s.message().find(text) != std::string::npos; }

template <class T>
void put(std::string& out, T v, bool big_endian) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  for (size_t k = 0; k < sizeof(T); ++k) out += b[big_endian ? sizeof(T) - 1 - k : k];
}

std::string binary_square(bool big_endian) {
  std::string s = std::string("ply\nformat ") + (big_endian ? "binary_big_endian" : "binary_little_endian") +
                  " 1.0\ncomment made by the test\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                  "property uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const float v[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0.5f}};
  for (const auto& p : v) {
    for (float c : p) put(s, c, big_endian);
    put<uint8_t>(s, 200, big_endian);
  }
  put<uint8_t>(s, 4, big_endian);
  for (int32_t i : {0, 1, 2, 3}) put(s, i, big_endian);
  return s;
}

// A GLB from a JSON chunk and a BIN chunk (both padded to 4 bytes, as glTF requires).
std::vector<uint8_t> glb(std::string json, std::string bin) {
  while (json.size() % 4) json += ' ';
  while (bin.size() % 4) bin += '\0';
  std::string out;
  put<uint32_t>(out, 0x46546C67u, false);
  put<uint32_t>(out, 2, false);
  put<uint32_t>(out, uint32_t(12 + 8 + json.size() + (bin.empty() ? 0 : 8 + bin.size())), false);
  put<uint32_t>(out, uint32_t(json.size()), false);
  put<uint32_t>(out, 0x4E4F534Au, false);
  out += json;
  if (!bin.empty()) {
    put<uint32_t>(out, uint32_t(bin.size()), false);
    put<uint32_t>(out, 0x004E4942u, false);
    out += bin;
  }
  return std::vector<uint8_t>(out.begin(), out.end());
}
t2h::Result<t2h::TriangleMesh> parse(const std::vector<uint8_t>& b) { return t2h::parse_glb(b.data(), b.size()); }

// Three float vertices then their indices as unsigned bytes: one triangle, under `nodes_json`.
std::vector<uint8_t> triangle_glb(const std::string& nodes_json, const std::string& extra_accessor_fields = "",
                                  const std::string& mode = "") {
  std::string bin;
  for (float c : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) put(bin, c, false);
  for (uint8_t i : {0, 1, 2}) put(bin, i, false);
  const std::string json =
      R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)" + nodes_json +
      R"(,"meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1)" + mode + R"(}]}],)"
      R"("buffers":[{"byteLength":39}],"bufferViews":[{"buffer":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":3}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3")" + extra_accessor_fields + R"(},)"
      R"({"bufferView":1,"componentType":5121,"count":3,"type":"SCALAR"}]})";
  return glb(json, bin);
}

}  // namespace

TEST_CASE("OBJ: v/vt/vn faces, quads as fans, negative indices, comments") {
  auto m = obj("# a square and a triangle\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0.5\nvn 0 0 1\nvt 0 0\n"
               "f 1/1/1 2/1/1 3//1 4\nf -1 -2 -3\ng group\ns off\n");
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->vertex_count() == 4);
  CHECK(m->triangle_count() == 3);
  CHECK(m->triangles == std::vector<uint32_t>{0, 1, 2, 0, 2, 3, 3, 2, 1});
  CHECK(m->vertices[11] == 0.5f);
  CHECK(obj("v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n"));  // CRLF
}

TEST_CASE("OBJ: damage is reported with its line") {
  CHECK(obj("").status().message() == "OBJ: mesh has no vertices");
  CHECK(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n").status().message() == "OBJ: mesh has no triangles");
  CHECK(says(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").status(), "OBJ line 4: face index 4 is out of range (3 vertices so far)"));
  CHECK(says(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n").status(), "bad face index '0'"));
  CHECK(says(obj("v 0 nan 0\n").status(), "OBJ line 1: bad vertex coordinate 'nan'"));
  CHECK(says(obj("v 0 1e39 0\n").status(), "bad vertex coordinate"));
  CHECK(says(obj("v 0 0\n").status(), "needs 3 coordinates"));
  CHECK(says(obj("v 0 0 0\nf 1 1\n").status(), "at least 3 vertices"));
  CHECK(says(obj("v 0 0 0x\n").status(), "bad vertex coordinate '0x'"));
}

TEST_CASE("PLY: ASCII, binary little- and big-endian") {
  auto a = ply("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
               "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  REQUIRE_MESSAGE(a, a.status().message());
  CHECK(a->triangle_count() == 1);
  for (bool be : {false, true}) {
    auto b = ply(binary_square(be));
    REQUIRE_MESSAGE(b, b.status().message());
    CHECK(b->vertex_count() == 4);
    CHECK(b->triangles == std::vector<uint32_t>{0, 1, 2, 0, 2, 3});
    CHECK(b->vertices[11] == 0.5f);
  }
}

TEST_CASE("PLY: damage is reported") {
  CHECK(says(ply("not a ply").status(), "missing 'ply' magic"));
  CHECK(says(ply("ply\nformat ascii 1.0\nelement vertex 1\n").status(), "ends before 'end_header'"));
  CHECK(says(ply("ply\nformat weird 1.0\nend_header\n").status(), "unknown format 'weird'"));
  CHECK(says(ply("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n").status(), "lacks x, y or z"));
  const std::string square = binary_square(false);
  for (size_t cut = square.find("end_header") + 11; cut < square.size(); ++cut)
    REQUIRE_FALSE(ply(square.substr(0, cut)));  // every truncation of the body
  CHECK(says(ply("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").status(),
             "PLY face 0: vertex index 7"));
  CHECK(says(ply("ply\nformat ascii 1.0\nelement vertex 99999999999999\nend_header\n").status(), "bad element declaration"));
  // List lengths that are not whole numbers in range (NaN was undefined behaviour).
  const std::string face_header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                                  "element face 1\nproperty list float int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  for (const char* count : {"nan", "-nan", "2.5", "-1", "1e9", "inf"})
    CHECK(says(ply(face_header + count + " 0 1 2\n").status(), "PLY face 0: bad list length"));
}

TEST_CASE("load_mesh picks the parser by extension and names the file") {
  CHECK(says(t2h::load_mesh("model.stl").status(), "unsupported mesh format"));
  CHECK(says(t2h::load_mesh("/nonexistent/mug.glb").status(), "cannot open"));
  CHECK(says(t2h::load_mesh("/nonexistent/mug.OBJ").status(), "cannot open"));
}

TEST_CASE("OBJ: a group named \"top\" labels an articulated object's top part") {
  t2h::Result<t2h::TriangleMesh> m = obj("g base\nv 0 0 0\nv 1 0 0\ng top\nv 0 1 0\nv 1 1 0\no other\nv 0 0 1\nf 1 2 3\nf 3 4 5\n");
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->vertex_top == std::vector<uint8_t>{0, 0, 1, 1, 0});
  m = obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  REQUIRE(m);
  CHECK(m->vertex_top.empty());  // no "top" group: not articulated
  t2h::TriangleMesh bad = *m;
  bad.vertex_top = {1};
  CHECK(says(t2h::validate_mesh(bad), "top-part labels"));
}

TEST_CASE("GLB: our own writer's file reads back exactly") {
  t2h::GltfScene scene;
  t2h::GltfBody& body = scene.bodies.emplace_back();
  body.name = "box";
  body.positions = {0, 0, 0, 0.1f, 0, 0, 0.1f, 0.2f, 0, 0, 0.2f, 0.3f};
  body.triangles = {0, 1, 2, 0, 2, 3};
  t2h::Result<std::vector<uint8_t>> bytes = t2h::encode_glb(scene);
  REQUIRE_MESSAGE(bytes, bytes.status().message());
  t2h::Result<t2h::TriangleMesh> m = parse(*bytes);
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->vertices == body.positions);
  CHECK(m->triangles == body.triangles);
}

TEST_CASE("GLB: node transforms (TRS, matrix, children), strips and fans") {
  // Translation (1, 2, 3), a quarter turn about z, scale 2: (1, 0, 0) -> (1, 4, 3).
  t2h::Result<t2h::TriangleMesh> m = parse(triangle_glb(
      R"("nodes":[{"children":[1]},{"mesh":0,"translation":[1,2,3],"rotation":[0,0,0.70710678118,0.70710678118],"scale":[2,2,2]}])"));
  REQUIRE_MESSAGE(m, m.status().message());
  REQUIRE(m->vertex_count() == 3);
  CHECK(m->vertices[3] == doctest::Approx(1.f));
  CHECK(m->vertices[4] == doctest::Approx(4.f));
  CHECK(m->vertices[5] == doctest::Approx(3.f));
  CHECK(m->triangles == std::vector<uint32_t>{0, 1, 2});
  // A column-major matrix moving x by 5, under a parent moving y by 1.
  m = parse(triangle_glb(R"("nodes":[{"translation":[0,1,0],"children":[1]},{"mesh":0,"matrix":[1,0,0,0,0,1,0,0,0,0,1,0,5,0,0,1]}])"));
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->vertices[3] == doctest::Approx(6.f));
  CHECK(m->vertices[4] == doctest::Approx(1.f));
  for (const char* mode : {R"(,"mode":5)", R"(,"mode":6)"}) {
    m = parse(triangle_glb(R"("nodes":[{"mesh":0}])", "", mode));
    REQUIRE_MESSAGE(m, m.status().message());
    CHECK(m->triangle_count() == 1);
  }
  CHECK(says(parse(triangle_glb(R"("nodes":[{"mesh":0}])", "", R"(,"mode":1)")).status(), "no triangle primitives"));
}

TEST_CASE("GLB: damage is reported") {
  const std::vector<uint8_t> good = triangle_glb(R"("nodes":[{"mesh":0}])");
  REQUIRE(parse(good));
  for (size_t cut = 0; cut < good.size(); ++cut) {  // every truncation
    const std::vector<uint8_t> part(good.begin(), good.begin() + long(cut));
    CHECK_FALSE(parse(part));
  }
  std::vector<uint8_t> bad = good;
  bad[0] = 'x';
  CHECK(says(parse(bad).status(), "not a binary glTF"));
  bad = good;
  bad[4] = 1;
  CHECK(says(parse(bad).status(), "version 1"));
  CHECK(says(parse(glb(R"({"nodes": [)", "")).status(), "JSON at byte"));
  CHECK(says(parse(glb("[1]", "")).status(), "not an object"));
  const std::string deep = R"({"a":)" + std::string(100, '[') + std::string(100, ']') + "}";
  CHECK(says(parse(glb(deep, "")).status(), "nested deeper"));
  CHECK(says(parse(triangle_glb(R"("nodes":[{"mesh":0}])", R"(,"byteOffset":4)")).status(), "do not fit"));
  CHECK(says(parse(triangle_glb(R"("nodes":[{"mesh":0,"children":[0]}])")).status(), "not a tree"));
  CHECK(says(parse(triangle_glb(R"("nodes":[{"mesh":3}])")).status(), "bad 'mesh'"));
  CHECK(says(parse(triangle_glb(R"("nodes":[{"mesh":0,"scale":[1e300,1e300,1e300]}])")).status(), "infinite"));
  // An index past the vertices (the last index byte, before one byte of padding).
  std::vector<uint8_t> far = good;
  far[good.size() - 2] = 7;
  CHECK(says(parse(far).status(), "out of range"));
  // Data outside the file.
  const size_t json_size = size_t(good[12]) | size_t(good[13]) << 8;
  std::string json(reinterpret_cast<const char*>(good.data()) + 20, json_size);
  json.replace(json.find(R"({"byteLength":39})"), 17, R"({"byteLength":39,"uri":"x.bin"})");
  CHECK(says(parse(glb(json, std::string(39, '\0'))).status(), "outside the GLB's BIN chunk"));
}

TEST_CASE("PLY: NaN and infinite coordinates, bad indices, empty and huge element counts") {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                           "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  for (const char* c : {"nan", "inf", "-inf", "1e39"})
    CHECK(ply(head + "0 0 0\n1 " + c + " 0\n0 1 0\n3 0 1 2\n").status().message() ==
          "PLY vertex 1: has a NaN or infinite coordinate");
  CHECK(says(ply(head + "0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n").status(), "PLY face 0: vertex index -1"));
  CHECK(says(ply(head + "0 0 0\n1 0 0\n").status(), "PLY vertex 2: truncated or malformed"));
  CHECK(says(ply("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
                 "end_header\n").status(), "no vertices"));
  CHECK(says(ply("ply\nformat binary_little_endian 1.0\nelement vertex 16777217\nproperty float x\nproperty float y\n"
                 "property float z\nend_header\n").status(), "PLY: too many vertices"));

  // Binary: vertex 1's y, then face indices, patched in the body (13 bytes a vertex, then
  // the list length byte and four int32 indices).
  const std::string square = binary_square(false);
  const size_t body = square.find("end_header\n") + 11;
  for (float c : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    std::string s = square;
    std::memcpy(&s[body + 13 + 4], &c, 4);
    CHECK(ply(s).status().message() == "PLY vertex 1: has a NaN or infinite coordinate");
  }
  for (int32_t index : {-1, 4, 1 << 30}) {
    std::string s = square;
    std::memcpy(&s[body + 4 * 13 + 1 + 4], &index, 4);
    CHECK(says(ply(s).status(), "PLY face 0: vertex index " + std::to_string(index)));
  }
}

TEST_CASE("GLB: a NaN position in the BIN chunk") {
  std::vector<uint8_t> bad = triangle_glb(R"("nodes":[{"mesh":0}])");
  const size_t json_size = size_t(bad[12]) | size_t(bad[13]) << 8;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&bad[20 + json_size + 8 + 4], &nan, 4);  // vertex 0's y
  CHECK(says(parse(bad).status(), "a NaN or infinite position"));
}

TEST_CASE("files over the 512 MiB limit are refused before any byte is read") {
  // Each parser checks the size first, so these calls read none of the 8 bytes they are given.
  const char eight[8] = {'v', ' ', '0', ' ', '0', ' ', '0', '\n'};
  const auto* bytes = reinterpret_cast<const uint8_t*>(eight);
  const size_t over = t2h::max_mesh_bytes + 1;
  CHECK(t2h::parse_obj(eight, over).status().message() == "OBJ is larger than the 512 MiB limit");
  CHECK(t2h::parse_ply(bytes, over).status().message() == "PLY is larger than the 512 MiB limit");
  CHECK(t2h::parse_glb(bytes, over).status().message() == "GLB is larger than the 512 MiB limit");
}

TEST_CASE("degenerate triangles and non-manifold meshes are accepted") {
  // Three triangles on one edge (non-manifold), a repeated index and a point-like triangle.
  auto m = obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 2 5\nf 1 1 2\nf 3 3 3\n");
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->triangle_count() == 5);
  CHECK(t2h::validate_mesh(*m));
}
