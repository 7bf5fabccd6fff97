// OBJ, PLY and GLB reading: the forms real files use, and every kind of damage.
#include <doctest/doctest.h>

#include <text2hoi/gltf.hpp>
#include <text2hoi/mesh_io.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <sys/stat.h>
#include <unistd.h>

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
  CHECK(says(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").status(), "OBJ line 4: face index '4' is out of range (3 vertices so far)"));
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

TEST_CASE("a UTF-8 byte-order mark is skipped (OBJ, PLY, GLB's JSON), UTF-16 text refused") {
  // A tetrahedron whose last vertex no face uses: with the mark read as part of the first
  // line, vertex 1 was lost and every face silently used the next vertex.
  const std::string bom = "\xEF\xBB\xBF";
  const std::string tetra = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 9 9 9\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n";
  auto m = obj(bom + tetra);
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->vertices == std::vector<float>{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 9, 9, 9});
  CHECK(m->triangles == std::vector<uint32_t>{0, 2, 1, 0, 1, 3, 1, 2, 3, 2, 0, 3});
  CHECK(m->vertices == obj(tetra)->vertices);

  auto p = ply(bom + "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                     "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  REQUIRE_MESSAGE(p, p.status().message());
  CHECK(p->triangle_count() == 1);

  const std::vector<uint8_t> good = triangle_glb(R"("nodes":[{"mesh":0}])");
  const size_t json_size = size_t(good[12]) | size_t(good[13]) << 8;
  std::string json(reinterpret_cast<const char*>(good.data()) + 20, json_size), bin(good.begin() + long(28 + json_size), good.end());
  auto g = parse(glb(bom + json, bin));
  REQUIRE_MESSAGE(g, g.status().message());
  CHECK(g->triangles == std::vector<uint32_t>{0, 1, 2});

  CHECK(says(obj("\xFF\xFEv\0 \0").status(), "UTF-16 text"));
  CHECK(says(ply("\xFE\xFFply").status(), "UTF-16 text"));
}

TEST_CASE("PLY: triangle strips, -1 starting a new one, in ASCII and binary") {
  // igea.ply's layout: one list of strips joined by -1. A square as a strip (0 1 3 2:
  // triangles 0 1 3 and, turned, 3 1 2), then a strip of the triangle 1 4 3.
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
                           "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
                           "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n";
  auto m = ply(head + "8 0 1 3 2 -1 1 4 3\n");
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->triangles == std::vector<uint32_t>{0, 1, 3, 3, 1, 2, 1, 4, 3});
  // The degenerate triangles that stitch strips without a -1 are dropped.
  m = ply(head + "7 0 1 3 2 2 2 4\n");
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->triangles == std::vector<uint32_t>{0, 1, 3, 3, 1, 2});
  CHECK(says(ply(head + "3 0 1 7\n").status(), "PLY tristrips 0: vertex index 7 is out of range (5 vertices)"));
  CHECK(says(ply(head + "3 0 1 -2\n").status(), "vertex index -2 is out of range"));

  // Binary, one strip longer than 2^16 (the old list limit): a zigzag over two rows.
  const int columns = 40000;
  std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(2 * columns) +
                  "\nproperty float x\nproperty float y\nproperty float z\nelement tristrips 1\n"
                  "property list int int vertex_indices\nend_header\n";
  for (int c = 0; c < columns; ++c)
    for (float y : {0.f, 1.f}) {
      put(s, float(c), false), put(s, y, false), put(s, 0.f, false);
    }
  put<int32_t>(s, 2 * columns, false);
  for (int32_t i = 0; i < 2 * columns; ++i) put(s, i, false);
  m = ply(s);
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->triangle_count() == size_t(2 * columns - 2));
  CHECK(std::vector<uint32_t>(m->triangles.begin(), m->triangles.begin() + 6) == std::vector<uint32_t>{0, 1, 2, 2, 1, 3});
}

TEST_CASE("OBJ: line continuations, comments after a statement, indices named as written") {
  auto m = obj("v 0 0 0\nv 1 0 \\\n  0\nv 1 1 0\nv 0 1 0\nf 1 2 \\\r\n 3 4 # a quad\n");
  REQUIRE_MESSAGE(m, m.status().message());
  CHECK(m->vertex_count() == 4);
  CHECK(m->triangles == std::vector<uint32_t>{0, 1, 2, 0, 2, 3});
  // A statement over lines 2-3 is reported at line 2; the next line keeps its number.
  CHECK(says(obj("v 0 0 0\nf 1 \\\n 2 3\nf 1 2 3\n").status(), "OBJ line 2: face index '2' is out of range"));
  CHECK(says(obj("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\nf 1 2 \\\n 4\n").status(), "OBJ line 5: face index '4'"));
  CHECK(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 \\")->triangle_count() == 1);  // a '\' on the last line
  // Numbers past 64 bits, as the file writes them (was 9223372036854775807).
  CHECK(says(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 100000000000000000000000\n").status(),
             "OBJ line 4: face index '100000000000000000000000' is out of range (3 vertices so far)"));
  CHECK(says(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -100000000000000000000000/5\n").status(),
             "face index '-100000000000000000000000' is out of range"));
  CHECK(says(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3x\n").status(), "bad face index '3x'"));
}

namespace {

std::string fixture(const std::string& name) { return std::string(T2H_FIXTURE_DIR) + "/mesh_io_" + name; }

void write_text(const std::string& path, const std::string& text) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  REQUIRE(f);
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

}  // namespace

TEST_CASE("load_mesh streams files in blocks: lines across blocks and longer than one read the same") {
  // About 3 MiB of OBJ: vertices with long comments, so lines cross the 1 MiB blocks, and one
  // face longer than a block.
  std::string text = "\xEF\xBB\xBF";
  const int ring = 60000;
  for (int i = 0; i < ring; ++i)
    text += "v " + std::to_string(std::cos(i * 1e-4)) + " " + std::to_string(std::sin(i * 1e-4)) + " 0.5 # " + std::string(size_t(i % 50), 'x') + "\n";
  text += "v 0 0 0\nf";
  for (int i = 1; i <= ring; ++i) text += " " + std::to_string(i) + "/" + std::to_string(i) + "/" + std::to_string(i);
  text += "\nf -1 1 2";  // no '\n' at the end
  REQUIRE(text.size() > (size_t(3) << 20));
  write_text(fixture("stream.obj"), text);
  auto streamed = t2h::load_mesh(fixture("stream.obj"));
  auto memory = obj(text);
  REQUIRE_MESSAGE(streamed, streamed.status().message());
  REQUIRE_MESSAGE(memory, memory.status().message());
  CHECK(streamed->vertices == memory->vertices);
  CHECK(streamed->triangles == memory->triangles);
  CHECK(streamed->triangle_count() == size_t(ring - 2 + 1));
  CHECK(streamed->format == t2h::MeshFormat::obj);

  // A binary PLY over several blocks, and an ASCII one.
  std::string square = binary_square(false);
  write_text(fixture("square.ply"), square);
  auto p = t2h::load_mesh(fixture("square.ply"));
  REQUIRE_MESSAGE(p, p.status().message());
  CHECK(p->triangles == std::vector<uint32_t>{0, 1, 2, 0, 2, 3});
  std::string big = "ply\nformat binary_little_endian 1.0\nelement vertex 300000\nproperty float x\nproperty float y\nproperty float z\n"
                    "element face 299998\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 300000; ++i) put(big, float(i), false), put(big, float(i % 2), false), put(big, 0.f, false);
  for (int32_t i = 0; i + 2 < 300000; ++i) put<uint8_t>(big, 3, false), put(big, i, false), put(big, i + 1, false), put(big, i + 2, false);
  write_text(fixture("big.ply"), big);
  p = t2h::load_mesh(fixture("big.ply"));
  REQUIRE_MESSAGE(p, p.status().message());
  CHECK(p->triangle_count() == 299998);
  CHECK(p->triangles[3 * 299997 + 2] == 299999);
  write_text(fixture("cut.ply"), big.substr(0, big.size() - 3));
  CHECK(says(t2h::load_mesh(fixture("cut.ply")).status(), "PLY face 299997: truncated or malformed"));
  write_text(fixture("empty.obj"), "");
  CHECK(says(t2h::load_mesh(fixture("empty.obj")).status(), "is empty"));
}

TEST_CASE("load_mesh refuses a FIFO, a device and a folder at once, without waiting for a writer") {
  const std::string fifo = fixture("fifo.obj");
  ::unlink(fifo.c_str());
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  const auto start = std::chrono::steady_clock::now();
  CHECK(says(t2h::load_mesh(fifo).status(), "is a FIFO (named pipe), not a regular file"));
  CHECK(std::chrono::steady_clock::now() - start < std::chrono::seconds(1));
  ::unlink(fifo.c_str());
  const std::string device = fixture("device.obj");
  ::unlink(device.c_str());
  REQUIRE(::symlink("/dev/zero", device.c_str()) == 0);
  CHECK(says(t2h::load_mesh(device).status(), "is a character device, not a regular file"));
  const std::string folder = fixture("folder.ply");
  ::mkdir(folder.c_str(), 0700);
  CHECK(says(t2h::load_mesh(folder).status(), "is a folder, not a regular file"));
}

TEST_CASE("simplify_mesh keeps at most the triangles asked for, the shape and the top-part labels") {
  // A sphere of 80 x 160 cells (25 k triangles), its top half labelled as a lid.
  std::string text;
  const int rings = 80, segments = 160;
  for (int r = 0; r <= rings; ++r)
    for (int c = 0; c < segments; ++c) {
      const double t = M_PI * r / rings, p = 2 * M_PI * c / segments;
      text += "v " + std::to_string(std::sin(t) * std::cos(p)) + " " + std::to_string(std::sin(t) * std::sin(p)) + " " +
              std::to_string(std::cos(t)) + "\n";
    }
  for (int r = 0; r < rings; ++r)
    for (int c = 0; c < segments; ++c) {
      const int a = r * segments + c + 1, b = r * segments + (c + 1) % segments + 1;
      text += "f " + std::to_string(a) + " " + std::to_string(a + segments) + " " + std::to_string(b + segments) + "\n";
      text += "f " + std::to_string(a) + " " + std::to_string(b + segments) + " " + std::to_string(b) + "\n";
    }
  auto sphere = obj(text);
  REQUIRE_MESSAGE(sphere, sphere.status().message());
  sphere->vertex_top.resize(sphere->vertex_count());
  for (size_t v = 0; v < sphere->vertex_count(); ++v) sphere->vertex_top[v] = sphere->vertices[3 * v + 2] > 0;
  for (size_t limit : {size_t(20000), size_t(2000), size_t(200)}) {
    auto small = t2h::simplify_mesh(*sphere, limit);
    REQUIRE_MESSAGE(small, small.status().message());
    CHECK(t2h::validate_mesh(*small));
    CHECK(small->triangle_count() <= limit);
    CHECK(small->triangle_count() > limit / 3);  // the finest grid that fits, not a much coarser one
    CHECK(small->vertex_top.size() == small->vertex_count());
    for (size_t v = 0; v < small->vertex_count(); ++v) {
      const float* p = &small->vertices[3 * v];
      CHECK(std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) > 0.8f);  // still on the sphere, roughly
      if (small->vertex_top[v]) CHECK(p[2] > 0);
    }
  }
  CHECK(t2h::simplify_mesh(*sphere, 1000000)->triangles == sphere->triangles);  // small enough: as it is
  CHECK(says(t2h::simplify_mesh(*sphere, 1).status(), "leaves none"));
}
