// text2hoi/mesh_io.hpp — reading object meshes: Wavefront OBJ, PLY (ASCII and binary,
// either byte order) and binary glTF (GLB).
//
//   t2h::Result<t2h::TriangleMesh> mesh = t2h::load_mesh("mug.obj");   // by extension
//   t2h::Result<t2h::TriangleMesh> m2 = t2h::parse_obj(text);          // from memory
//
// GLB: every triangle primitive (modes triangles, strip, fan) of the meshes of the default
// scene (all root nodes when the file has no scene), positions placed by the node
// transforms (matrix or translation / rotation / scale); skins, morph targets, materials
// and other attributes are ignored. Data must be in the file's own BIN chunk (no external
// or data: URIs; no sparse accessors). Positions are FLOAT VEC3; indices unsigned
// byte / short / int.
//
// Polygons are triangulated as fans; OBJ's negative (relative) indices, v/vt/vn forms
// and PLY's extra properties are understood; normals and texture coordinates are
// ignored (the stages use positions only). Numbers are the file's own (the mesh records
// its format, whose up axis placement.hpp reads, and the pipeline places it). Every index is checked; NaN/Inf coordinates, indices out of range,
// empty meshes, files over `max_mesh_bytes` (512 MiB) and meshes over `max_mesh_vertices`
// (16 Mi) are errors naming the line or element. Degenerate triangles are kept (sampling
// skips triangles of zero area); non-manifold, open or self-intersecting meshes are accepted
// (the stages sample the surface and never need a closed one).
#pragma once

#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "detail/file_io.hpp"
#include "detail/json_reader.hpp"
#include "status.hpp"

namespace t2h {

// The file format a mesh was read from: it decides the default up axis of placement.hpp.
enum class MeshFormat { memory, obj, ply, glb };

struct TriangleMesh {
  std::vector<float> vertices;    // [V, 3]
  std::vector<uint32_t> triangles;  // [F, 3]
  // [V] or empty: 1 on an articulated object's top part (its lid). OBJ: the vertices listed
  // in a group or object named "top" ("g top" / "o top"); other formats leave it empty.
  std::vector<uint8_t> vertex_top;
  MeshFormat format = MeshFormat::memory;  // set by the parsers

  size_t vertex_count() const { return vertices.size() / 3; }
  size_t triangle_count() const { return triangles.size() / 3; }
};

// Largest mesh file accepted (a documented limit, so hostile input cannot exhaust memory).
constexpr size_t max_mesh_bytes = size_t(512) << 20;
constexpr size_t max_mesh_vertices = size_t(16) << 20;

Result<TriangleMesh> parse_obj(const char* data, size_t size);
Result<TriangleMesh> parse_ply(const uint8_t* data, size_t size);
Result<TriangleMesh> parse_glb(const uint8_t* data, size_t size);
// Chooses the parser by extension (.obj, .ply, .glb; case-insensitive).
Result<TriangleMesh> load_mesh(const std::string& path);
// Checks what every consumer needs: vertices, triangles, finite coordinates, indices in range.
Status validate_mesh(const TriangleMesh& mesh);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

inline Status mesh_error(const std::string& where, const std::string& why) {
  return Status(StatusCode::format_error, where + ": " + why);
}

// Parses a number token [begin, end) fully; false unless the whole token is a number.
inline bool parse_float_token(const char* begin, const char* end, double& out) {
  if (begin == end || end - begin > 64) return false;
  char buf[65];
  std::memcpy(buf, begin, size_t(end - begin));
  buf[end - begin] = 0;
  char* stop = nullptr;
  out = std::strtod(buf, &stop);
  return stop == buf + (end - begin);
}

inline bool parse_int_token(const char* begin, const char* end, long long& out) {
  if (begin == end || end - begin > 24) return false;
  char buf[25];
  std::memcpy(buf, begin, size_t(end - begin));
  buf[end - begin] = 0;
  char* stop = nullptr;
  out = std::strtoll(buf, &stop, 10);
  return stop == buf + (end - begin);
}

// Whitespace-separated tokens of one line.
inline std::vector<std::pair<const char*, const char*>> split_tokens(const char* p, const char* end) {
  std::vector<std::pair<const char*, const char*>> tokens;
  while (p < end) {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
    const char* start = p;
    while (p < end && *p != ' ' && *p != '\t' && *p != '\r') ++p;
    if (p > start) tokens.emplace_back(start, p);
  }
  return tokens;
}

inline void add_fan(std::vector<uint32_t>& triangles, const std::vector<uint32_t>& polygon) {
  for (size_t k = 1; k + 1 < polygon.size(); ++k) triangles.insert(triangles.end(), {polygon[0], polygon[k], polygon[k + 1]});
}

}  // namespace detail

inline Status validate_mesh(const TriangleMesh& mesh) {
  if (mesh.vertices.empty() || mesh.vertices.size() % 3) return Status(StatusCode::invalid_argument, "mesh has no vertices");
  if (mesh.vertex_count() > max_mesh_vertices)
    return Status(StatusCode::invalid_argument, "mesh has " + std::to_string(mesh.vertex_count()) + " vertices, more than the limit of " +
                                                    std::to_string(max_mesh_vertices));
  if (mesh.triangles.empty() || mesh.triangles.size() % 3) return Status(StatusCode::invalid_argument, "mesh has no triangles");
  if (!mesh.vertex_top.empty() && mesh.vertex_top.size() != mesh.vertex_count())
    return Status(StatusCode::invalid_argument, "mesh has " + std::to_string(mesh.vertex_top.size()) + " top-part labels for " +
                                                    std::to_string(mesh.vertex_count()) + " vertices");
  for (size_t i = 0; i < mesh.vertices.size(); ++i)
    if (!std::isfinite(mesh.vertices[i]))
      return Status(StatusCode::invalid_argument, "mesh vertex " + std::to_string(i / 3) + " has a NaN or infinite coordinate");
  for (size_t i = 0; i < mesh.triangles.size(); ++i)
    if (mesh.triangles[i] >= mesh.vertex_count())
      return Status(StatusCode::invalid_argument, "mesh triangle " + std::to_string(i / 3) + " uses vertex " + std::to_string(mesh.triangles[i]) +
                                                      " of " + std::to_string(mesh.vertex_count()));
  return ok_status();
}

inline Result<TriangleMesh> parse_obj(const char* data, size_t size) {
  if (size > max_mesh_bytes) return Status(StatusCode::invalid_argument, "OBJ is larger than the 512 MiB limit");
  TriangleMesh mesh;
  mesh.format = MeshFormat::obj;
  std::vector<uint32_t> polygon;
  bool in_top = false, has_top = false;
  const char* p = data;
  const char* end = data + size;
  for (size_t line = 1; p < end; ++line) {
    const char* eol = static_cast<const char*>(std::memchr(p, '\n', size_t(end - p)));
    if (!eol) eol = end;
    const auto tokens = detail::split_tokens(p, eol);
    p = eol + 1;
    if (tokens.empty() || *tokens[0].first == '#') continue;
    const std::string kind(tokens[0].first, tokens[0].second);
    const std::string where = "OBJ line " + std::to_string(line);
    if (kind == "g" || kind == "o") {
      in_top = tokens.size() == 2 && std::string(tokens[1].first, tokens[1].second) == "top";
      has_top = has_top || in_top;
    } else if (kind == "v") {
      if (tokens.size() < 4) return detail::mesh_error(where, "a vertex needs 3 coordinates");
      mesh.vertex_top.push_back(in_top);
      for (int k = 1; k <= 3; ++k) {
        double x;
        if (!detail::parse_float_token(tokens[k].first, tokens[k].second, x) || !std::isfinite(x) || std::fabs(x) > 3.4e38)
          return detail::mesh_error(where, "bad vertex coordinate '" + std::string(tokens[k].first, tokens[k].second) + "'");
        mesh.vertices.push_back(static_cast<float>(x));
      }
      if (mesh.vertex_count() > max_mesh_vertices) return detail::mesh_error(where, "too many vertices");
    } else if (kind == "f") {
      if (tokens.size() < 4) return detail::mesh_error(where, "a face needs at least 3 vertices");
      polygon.clear();
      const long long count = static_cast<long long>(mesh.vertex_count());
      for (size_t k = 1; k < tokens.size(); ++k) {
        const char* slash = static_cast<const char*>(std::memchr(tokens[k].first, '/', size_t(tokens[k].second - tokens[k].first)));
        long long index;
        if (!detail::parse_int_token(tokens[k].first, slash ? slash : tokens[k].second, index) || index == 0)
          return detail::mesh_error(where, "bad face index '" + std::string(tokens[k].first, tokens[k].second) + "'");
        const long long zero_based = index > 0 ? index - 1 : count + index;  // negative = relative to the end
        if (zero_based < 0 || zero_based >= count)
          return detail::mesh_error(where, "face index " + std::to_string(index) + " is out of range (" + std::to_string(count) + " vertices so far)");
        polygon.push_back(static_cast<uint32_t>(zero_based));
      }
      detail::add_fan(mesh.triangles, polygon);
    }
    // vt, vn, s, usemtl, mtllib, l, p: not needed for the object's shape.
  }
  if (!has_top) mesh.vertex_top.clear();
  if (Status s = validate_mesh(mesh); !s) return s.with_context("OBJ");
  return mesh;
}

namespace detail {

enum class PlyFormat { ascii, binary_le, binary_be };

struct PlyProperty {
  std::string name;
  std::string type;        // scalar type, or the item type of a list
  std::string count_type;  // list count type; empty for scalars
};

struct PlyElement {
  std::string name;
  size_t count = 0;
  std::vector<PlyProperty> properties;
};

inline int ply_type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

// Reads PLY values from either an ASCII token stream or binary data.
class PlyReader {
 public:
  PlyReader(const uint8_t* p, const uint8_t* end, PlyFormat format) : p_(p), end_(end), format_(format) {}

  bool read(const std::string& type, double& out) {
    if (format_ == PlyFormat::ascii) {
      while (p_ < end_ && std::isspace(*p_)) ++p_;
      const uint8_t* start = p_;
      while (p_ < end_ && !std::isspace(*p_)) ++p_;
      return parse_float_token(reinterpret_cast<const char*>(start), reinterpret_cast<const char*>(p_), out);
    }
    const int size = ply_type_size(type);
    if (size == 0 || end_ - p_ < size) return false;
    uint8_t b[8];
    for (int k = 0; k < size; ++k) b[k] = p_[format_ == PlyFormat::binary_le ? k : size - 1 - k];
    p_ += size;
    if (type == "char" || type == "int8") out = int8_t(b[0]);
    else if (type == "uchar" || type == "uint8") out = b[0];
    else if (type == "short" || type == "int16") out = int16_t(b[0] | b[1] << 8);
    else if (type == "ushort" || type == "uint16") out = uint16_t(b[0] | b[1] << 8);
    else if (type == "int" || type == "int32") out = int32_t(uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24);
    else if (type == "uint" || type == "uint32") out = uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
    else if (size == 4) {
      float f;
      std::memcpy(&f, b, 4);  // little-endian host (as the weight reader requires)
      out = f;
    } else {
      std::memcpy(&out, b, 8);
    }
    return true;
  }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
  PlyFormat format_;
};

}  // namespace detail

inline Result<TriangleMesh> parse_ply(const uint8_t* data, size_t size) {
  using detail::mesh_error;
  if (size > max_mesh_bytes) return Status(StatusCode::invalid_argument, "PLY is larger than the 512 MiB limit");
  const char* text = reinterpret_cast<const char*>(data);
  if (size < 4 || std::strncmp(text, "ply", 3) != 0) return mesh_error("PLY", "missing 'ply' magic line");

  // Header.
  detail::PlyFormat format = detail::PlyFormat::ascii;
  bool have_format = false;
  std::vector<detail::PlyElement> elements;
  size_t pos = 0;
  for (size_t line = 1;; ++line) {
    const char* eol = static_cast<const char*>(std::memchr(text + pos, '\n', size - pos));
    if (!eol) return mesh_error("PLY header", "ends before 'end_header'");
    const auto tokens = detail::split_tokens(text + pos, eol);
    pos = size_t(eol - text) + 1;
    if (tokens.empty()) continue;
    const std::string kind(tokens[0].first, tokens[0].second);
    auto tok = [&](size_t k) { return std::string(tokens[k].first, tokens[k].second); };
    const std::string where = "PLY header line " + std::to_string(line);
    if (kind == "end_header") break;
    if (kind == "format") {
      if (tokens.size() < 2) return mesh_error(where, "format needs a value");
      const std::string f = tok(1);
      if (f == "ascii") format = detail::PlyFormat::ascii;
      else if (f == "binary_little_endian") format = detail::PlyFormat::binary_le;
      else if (f == "binary_big_endian") format = detail::PlyFormat::binary_be;
      else return mesh_error(where, "unknown format '" + f + "'");
      have_format = true;
    } else if (kind == "element") {
      long long count;
      if (tokens.size() != 3 || !detail::parse_int_token(tokens[2].first, tokens[2].second, count) || count < 0 ||
          size_t(count) > max_mesh_bytes)
        return mesh_error(where, "bad element declaration");
      elements.push_back(detail::PlyElement{tok(1), size_t(count), {}});
    } else if (kind == "property") {
      if (elements.empty()) return mesh_error(where, "property before any element");
      if (tokens.size() == 5 && tok(1) == "list") {
        if (!detail::ply_type_size(tok(2)) || !detail::ply_type_size(tok(3))) return mesh_error(where, "unknown list type");
        elements.back().properties.push_back(detail::PlyProperty{tok(4), tok(3), tok(2)});
      } else if (tokens.size() == 3 && detail::ply_type_size(tok(1))) {
        elements.back().properties.push_back(detail::PlyProperty{tok(2), tok(1), ""});
      } else {
        return mesh_error(where, "bad property declaration");
      }
    }
    // comment, obj_info: ignored
  }
  if (!have_format) return mesh_error("PLY header", "no format line");

  // Body.
  TriangleMesh mesh;
  mesh.format = MeshFormat::ply;
  detail::PlyReader in(data + pos, data + size, format);
  std::vector<uint32_t> polygon;
  for (const detail::PlyElement& e : elements) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    int xyz[3] = {-1, -1, -1};
    int face_list = -1;
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const std::string& n = e.properties[k].name;
      if (n == "x" || n == "y" || n == "z") xyz[n[0] - 'x'] = int(k);
      if ((n == "vertex_indices" || n == "vertex_index") && !e.properties[k].count_type.empty()) face_list = int(k);
    }
    if (is_vertex && (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0)) return mesh_error("PLY", "vertex element lacks x, y or z");
    if (is_face && face_list < 0) return mesh_error("PLY", "face element lacks a vertex_indices list");
    if (is_vertex && e.count > max_mesh_vertices) return mesh_error("PLY", "too many vertices");
    for (size_t i = 0; i < e.count; ++i) {
      const std::string where = "PLY " + e.name + " " + std::to_string(i);
      double position[3] = {0, 0, 0};
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const detail::PlyProperty& prop = e.properties[k];
        double v;
        if (prop.count_type.empty()) {
          if (!in.read(prop.type, v)) return mesh_error(where, "truncated or malformed");
          for (int a = 0; a < 3; ++a)
            if (int(k) == xyz[a]) position[a] = v;
          continue;
        }
        double count;
        // Written so that NaN fails too (a float-typed or "nan" count); found by fuzz_mesh.
        if (!in.read(prop.count_type, count) || !(count >= 0 && count <= 1 << 16) || count != std::floor(count))
          return mesh_error(where, "bad list length");
        polygon.clear();
        for (int c = 0; c < int(count); ++c) {
          if (!in.read(prop.type, v)) return mesh_error(where, "truncated or malformed");
          if (int(k) == face_list) {
            if (v < 0 || v != std::floor(v) || v >= double(mesh.vertex_count()))
              return mesh_error(where, "vertex index " + std::to_string(v) + " is out of range");
            polygon.push_back(static_cast<uint32_t>(v));
          }
        }
        if (int(k) == face_list) {
          if (polygon.size() < 3) return mesh_error(where, "a face needs at least 3 vertices");
          detail::add_fan(mesh.triangles, polygon);
        }
      }
      if (is_vertex) {
        for (double c : position) {
          if (!std::isfinite(c) || std::fabs(c) > 3.4e38) return mesh_error(where, "has a NaN or infinite coordinate");
          mesh.vertices.push_back(static_cast<float>(c));
        }
      }
    }
  }
  if (Status s = validate_mesh(mesh); !s) return s.with_context("PLY");
  return mesh;
}

namespace detail {

// The parts of a GLB the mesh reader needs, checked on access.
class GlbReader {
 public:
  GlbReader(const JsonValue& root, const uint8_t* bin, size_t bin_size) : root_(root), bin_(bin), bin_size_(bin_size) {}

  Status read(TriangleMesh& mesh) {
    const JsonValue* nodes = root_.find("nodes");
    if (nodes && !nodes->is_array()) return error("'nodes' is not an array");
    const size_t node_count = nodes ? nodes->items.size() : 0;
    std::vector<size_t> roots;
    const JsonValue* scenes = root_.find("scenes");
    if (scenes && scenes->is_array() && !scenes->items.empty()) {
      size_t scene = 0;
      if (const JsonValue* sc = root_.find("scene"); sc && !index(*sc, scenes->items.size(), scene)) return error("bad 'scene'");
      const JsonValue* list = scenes->items[scene].find("nodes");
      if (list && !index_list(*list, node_count, roots)) return error("scene " + std::to_string(scene) + ": bad 'nodes'");
    } else {  // no scene: every node that is nobody's child
      std::vector<bool> child(node_count, false);
      for (size_t n = 0; n < node_count; ++n) {
        std::vector<size_t> kids;
        if (const JsonValue* c = nodes->items[n].find("children"); c && !index_list(*c, node_count, kids))
          return error("node " + std::to_string(n) + ": bad 'children'");
        for (size_t k : kids) child[k] = true;
      }
      for (size_t n = 0; n < node_count; ++n)
        if (!child[n]) roots.push_back(n);
    }
    const double identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    size_t visits = 0;
    for (size_t r : roots)
      if (Status s = node(*nodes, r, identity, 0, visits, mesh); !s) return s;
    if (mesh.triangles.empty()) return error("no triangle primitives in the scene");
    return ok_status();
  }

 private:
  static Status error(const std::string& why) { return Status(StatusCode::format_error, "GLB: " + why); }

  // `limit` is 64-bit so that the 2^32 and 2^52 bounds below hold where size_t is 32-bit (WASM).
  static bool index(const JsonValue& v, uint64_t limit, size_t& out) {
    if (!v.is_number() || !(v.number >= 0) || v.number != std::floor(v.number) || v.number >= double(limit) ||
        v.number > double(std::numeric_limits<size_t>::max()))
      return false;
    out = static_cast<size_t>(v.number);
    return true;
  }
  static bool index_list(const JsonValue& v, size_t limit, std::vector<size_t>& out) {
    if (!v.is_array()) return false;
    for (const JsonValue& item : v.items) {
      size_t i = 0;
      if (!index(item, limit, i)) return false;
      out.push_back(i);
    }
    return true;
  }
  // A non-negative integer member (or `fallback` when absent); false when malformed.
  static bool count(const JsonValue& object, const char* key, size_t& out, size_t fallback) {
    const JsonValue* v = object.find(key);
    if (!v) return out = fallback, true;
    return index(*v, uint64_t(1) << 52, out);
  }
  static bool numbers(const JsonValue* v, size_t n, double* out) {
    if (!v->is_array() || v->items.size() != n) return false;
    for (size_t i = 0; i < n; ++i) {
      if (!v->items[i].is_number()) return false;
      out[i] = v->items[i].number;
    }
    return true;
  }

  // The node's local matrix (column-major, glTF's layout).
  static bool local_matrix(const JsonValue& n, double m[16]) {
    if (const JsonValue* v = n.find("matrix")) return numbers(v, 16, m);
    double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, sc[3] = {1, 1, 1};
    if (const JsonValue* v = n.find("translation"); v && !numbers(v, 3, t)) return false;
    if (const JsonValue* v = n.find("rotation"); v && !numbers(v, 4, q)) return false;
    if (const JsonValue* v = n.find("scale"); v && !numbers(v, 3, sc)) return false;
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),   // column 0
                         2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),   // column 1
                         2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)};  // column 2
    for (int c = 0; c < 3; ++c) {
      for (int k = 0; k < 3; ++k) m[4 * c + k] = r[3 * c + k] * sc[c];
      m[4 * c + 3] = 0;
    }
    m[12] = t[0], m[13] = t[1], m[14] = t[2], m[15] = 1;
    return true;
  }

  Status node(const JsonValue& nodes, size_t n, const double* parent, int depth, size_t& visits, TriangleMesh& mesh) {
    // A tree visits each node once; more visits mean a cycle or shared subtrees.
    if (depth > max_json_depth || ++visits > nodes.items.size()) return error("the node hierarchy is not a tree");
    const JsonValue& nd = nodes.items[n];
    double local[16], world[16];
    if (!local_matrix(nd, local)) return error("node " + std::to_string(n) + ": bad transform");
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) {
        double v = 0;
        for (int k = 0; k < 4; ++k) v += parent[4 * k + r] * local[4 * c + k];
        world[4 * c + r] = v;
      }
    if (const JsonValue* m = nd.find("mesh")) {
      const JsonValue* meshes = root_.find("meshes");
      size_t mi = 0;
      if (!meshes || !meshes->is_array() || !index(*m, meshes->items.size(), mi)) return error("node " + std::to_string(n) + ": bad 'mesh'");
      const JsonValue* prims = meshes->items[mi].find("primitives");
      if (!prims || !prims->is_array()) return error("mesh " + std::to_string(mi) + ": no 'primitives'");
      for (size_t p = 0; p < prims->items.size(); ++p)
        if (Status s = primitive(prims->items[p], world, mesh); !s) return s.with_context("mesh " + std::to_string(mi) + " primitive " + std::to_string(p));
    }
    if (const JsonValue* c = nd.find("children")) {
      std::vector<size_t> kids;
      if (!index_list(*c, nodes.items.size(), kids)) return error("node " + std::to_string(n) + ": bad 'children'");
      for (size_t k : kids)
        if (Status s = node(nodes, k, world, depth + 1, visits, mesh); !s) return s;
    }
    return ok_status();
  }

  // Accessor `a`'s elements as doubles (components per element in `width`).
  Status accessor(size_t a, const char* type, bool indices, std::vector<double>& out) {
    const JsonValue* list = root_.find("accessors");
    if (!list || !list->is_array() || a >= list->items.size()) return error("accessor " + std::to_string(a) + " does not exist");
    const JsonValue& acc = list->items[a];
    const std::string where = "accessor " + std::to_string(a);
    const JsonValue* t = acc.find("type");
    if (!t || t->type != JsonValue::Type::string || t->string != type) return error(where + ": expected type " + type);
    if (acc.find("sparse")) return error(where + ": sparse accessors are not supported");
    size_t component = 0, n = 0, offset = 0, view_index = 0;
    if (!count(acc, "componentType", component, 0) || !count(acc, "count", n, 0) || !count(acc, "byteOffset", offset, 0))
      return error(where + ": bad componentType, count or byteOffset");
    const JsonValue* bv = acc.find("bufferView");
    const JsonValue* views = root_.find("bufferViews");
    if (!bv || !views || !views->is_array() || !index(*bv, views->items.size(), view_index)) return error(where + ": no valid bufferView");
    size_t size = 0;
    if (indices ? (component == 5121 ? (size = 1) : component == 5123 ? (size = 2) : component == 5125 ? (size = 4) : 0) == 0
                : (component == 5126 ? (size = 4) : 0) == 0)
      return error(where + ": component type " + std::to_string(component) + (indices ? " is not an unsigned index type" : " is not FLOAT"));
    const size_t width = indices ? 1 : 3, element = size * width;
    const JsonValue& view = views->items[view_index];
    size_t buffer = 0, view_offset = 0, view_length = 0, stride = 0;
    if (!count(view, "buffer", buffer, 0) || !count(view, "byteOffset", view_offset, 0) || !count(view, "byteLength", view_length, 0) ||
        !count(view, "byteStride", stride, 0))
      return error("bufferView " + std::to_string(view_index) + ": bad fields");
    const JsonValue* buffers = root_.find("buffers");
    if (buffer != 0 || !buffers || !buffers->is_array() || buffers->items.empty() || buffers->items[0].find("uri") || !bin_)
      return error("bufferView " + std::to_string(view_index) + ": data outside the GLB's BIN chunk is not supported");
    if (stride == 0) stride = element;
    if (stride < element || view_offset > bin_size_ || view_length > bin_size_ - view_offset)
      return error("bufferView " + std::to_string(view_index) + " lies outside the BIN chunk");
    if (n > max_mesh_vertices * 3 || (n > 0 && (offset > view_length || (n - 1) > (view_length - offset) / stride ||
                                                  (n - 1) * stride + element > view_length - offset)))
      return error(where + ": " + std::to_string(n) + " elements do not fit its bufferView");
    const uint8_t* base = bin_ + view_offset + offset;
    out.resize(n * width);
    for (size_t i = 0; i < n; ++i)
      for (size_t c = 0; c < width; ++c) {
        const uint8_t* q = base + i * stride + c * size;
        if (size == 1) out[i * width + c] = q[0];
        if (size == 2) out[i * width + c] = double(uint32_t(q[0]) | uint32_t(q[1]) << 8);
        if (size == 4) {
          const uint32_t bits = uint32_t(q[0]) | uint32_t(q[1]) << 8 | uint32_t(q[2]) << 16 | uint32_t(q[3]) << 24;
          float f;
          std::memcpy(&f, &bits, 4);
          out[i * width + c] = indices ? double(bits) : double(f);
        }
      }
    return ok_status();
  }

  Status primitive(const JsonValue& prim, const double* world, TriangleMesh& mesh) {
    size_t mode = 4;
    if (!count(prim, "mode", mode, 4)) return error("bad mode");
    if (mode < 4 || mode > 6) return ok_status();  // points and lines have no surface
    const JsonValue* attributes = prim.find("attributes");
    const JsonValue* position = attributes ? attributes->find("POSITION") : nullptr;
    size_t pa = 0;
    if (!position || !index(*position, uint64_t(1) << 32, pa)) return error("no POSITION attribute");
    std::vector<double> positions, ids;
    if (Status s = accessor(pa, "VEC3", false, positions); !s) return s;
    const size_t vertices = positions.size() / 3, first = mesh.vertex_count();
    if (first + vertices > max_mesh_vertices) return error("more than " + std::to_string(max_mesh_vertices) + " vertices");
    if (const JsonValue* ind = prim.find("indices")) {
      size_t ia = 0;
      if (!index(*ind, uint64_t(1) << 32, ia)) return error("bad 'indices'");
      if (Status s = accessor(ia, "SCALAR", true, ids); !s) return s;
    } else {
      for (size_t i = 0; i < vertices; ++i) ids.push_back(double(i));
    }
    for (double id : ids)
      if (id >= double(vertices)) return error("vertex index " + std::to_string(static_cast<uint64_t>(id)) + " is out of range");
    for (size_t v = 0; v < vertices; ++v)
      for (int r = 0; r < 3; ++r) {
        const double* p = &positions[3 * v];
        const double x = world[r] * p[0] + world[4 + r] * p[1] + world[8 + r] * p[2] + world[12 + r];
        if (!std::isfinite(x) || std::fabs(x) > 3.4e38) return error("a NaN or infinite position");
        mesh.vertices.push_back(static_cast<float>(x));
      }
    auto add = [&](double a, double b, double c) {
      for (double i : {a, b, c}) mesh.triangles.push_back(static_cast<uint32_t>(first + size_t(i)));
    };
    if (mode == 4) {
      for (size_t i = 0; i + 2 < ids.size(); i += 3) add(ids[i], ids[i + 1], ids[i + 2]);
    } else if (mode == 5) {  // strip: every other triangle reversed, to keep the winding
      for (size_t i = 0; i + 2 < ids.size(); ++i) i % 2 ? add(ids[i + 1], ids[i], ids[i + 2]) : add(ids[i], ids[i + 1], ids[i + 2]);
    } else {  // fan
      for (size_t i = 1; i + 1 < ids.size(); ++i) add(ids[0], ids[i], ids[i + 1]);
    }
    return ok_status();
  }

  const JsonValue& root_;
  const uint8_t* bin_;
  size_t bin_size_;
};

inline uint32_t read_le32(const uint8_t* p) { return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24; }

}  // namespace detail

inline Result<TriangleMesh> parse_glb(const uint8_t* data, size_t size) {
  auto error = [](const std::string& why) { return Status(StatusCode::format_error, "GLB: " + why); };
  if (size > max_mesh_bytes) return Status(StatusCode::invalid_argument, "GLB is larger than the 512 MiB limit");
  if (size < 20 || detail::read_le32(data) != 0x46546C67u) return error("not a binary glTF file (no 'glTF' header)");
  if (detail::read_le32(data + 4) != 2) return error("glTF version " + std::to_string(detail::read_le32(data + 4)) + ", only 2 is supported");
  const size_t length = detail::read_le32(data + 8);
  if (length > size || length < 20) return error("declared length " + std::to_string(length) + " does not match the " + std::to_string(size) + " bytes");
  const uint8_t* json = nullptr;
  const uint8_t* bin = nullptr;
  size_t json_size = 0, bin_size = 0;
  for (size_t at = 12; at < length;) {
    if (length - at < 8) return error("truncated chunk header at byte " + std::to_string(at));
    const size_t chunk = detail::read_le32(data + at), type = detail::read_le32(data + at + 4);
    if (chunk > length - at - 8) return error("chunk at byte " + std::to_string(at) + " runs past the end");
    if (at == 12 && type != 0x4E4F534Au) return error("the first chunk is not JSON");
    if (type == 0x4E4F534Au && at == 12) json = data + at + 8, json_size = chunk;
    if (type == 0x004E4942u && !bin) bin = data + at + 8, bin_size = chunk;
    at += 8 + chunk;
  }
  Result<detail::JsonValue> root = detail::parse_json(reinterpret_cast<const char*>(json), json_size);
  if (!root) return root.status().with_context("GLB");
  if (!root->is_object()) return error("the JSON chunk is not an object");
  TriangleMesh mesh;
  mesh.format = MeshFormat::glb;
  if (Status s = detail::GlbReader(*root, bin, bin_size).read(mesh); !s) return s;
  if (Status s = validate_mesh(mesh); !s) return s.with_context("GLB");
  return mesh;
}

inline Result<TriangleMesh> load_mesh(const std::string& path) {
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".obj" && ext != ".ply" && ext != ".glb")
    return Status(StatusCode::invalid_argument, "'" + path + "': unsupported mesh format (use .obj, .ply or .glb)");
  Result<detail::Bytes> bytes = detail::read_file_bytes(path);
  if (!bytes) return bytes.status();
  if (bytes->size > max_mesh_bytes) return Status(StatusCode::invalid_argument, "'" + path + "' is larger than the 512 MiB mesh limit");
  Result<TriangleMesh> mesh = ext == ".obj"   ? parse_obj(reinterpret_cast<const char*>(bytes->data), bytes->size)
                              : ext == ".ply" ? parse_ply(bytes->data, bytes->size)
                                              : parse_glb(bytes->data, bytes->size);
  if (!mesh) return mesh.status().with_context("'" + path + "'");
  return mesh;
}

}  // namespace t2h
