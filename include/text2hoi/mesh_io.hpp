// text2hoi/mesh_io.hpp — reading object meshes: Wavefront OBJ, PLY (ASCII and binary,
// either byte order) and binary glTF (GLB); and a simplified copy of a large mesh for
// display.
//
//   t2h::Result<t2h::TriangleMesh> mesh = t2h::load_mesh("mug.obj");   // by extension
//   t2h::Result<t2h::TriangleMesh> m2 = t2h::parse_obj(text);          // from memory
//   t2h::Result<t2h::TriangleMesh> shown = t2h::simplify_mesh(*mesh, 200000);
//
// GLB: every triangle primitive (modes triangles, strip, fan) of the meshes of the default
// scene (all root nodes when the file has no scene), positions placed by the node
// transforms (matrix or translation / rotation / scale); skins, morph targets, materials
// and other attributes are ignored. Data must be in the file's own BIN chunk (no external
// or data: URIs; no sparse accessors). Positions are FLOAT VEC3; indices unsigned
// byte / short / int.
//
// Polygons are triangulated as fans; OBJ's negative (relative) indices, v/vt/vn forms,
// comments after a statement and line continuations (a '\' ending a line joins the next
// one to it) are understood, as are PLY's extra properties and its triangle strips
// (element "tristrips", a vertex_indices list per strip, -1 starting a new strip; every
// other triangle turned to keep the winding, the degenerate ones that join strips
// dropped); normals and texture coordinates are ignored (the stages use positions only).
// A UTF-8 byte-order mark at the start of an OBJ, a PLY or a GLB's JSON chunk is skipped;
// UTF-16 text is refused. Numbers are the file's own (the mesh records its format, whose
// up axis placement.hpp reads, and the pipeline places it). Every index is checked;
// NaN/Inf coordinates, indices out of range (named as written in the file), empty meshes,
// files over `max_mesh_bytes` (512 MiB) and meshes over `max_mesh_vertices` (16 Mi) or
// `max_mesh_triangles` (32 Mi) are errors naming the line or element. Degenerate
// triangles are kept (sampling skips triangles of zero area); non-manifold, open or
// self-intersecting meshes are accepted (the stages sample the surface and never need a
// closed one).
//
// Memory: load_mesh reads OBJ and PLY files in blocks of 1 MiB and sizes the mesh's arrays
// before filling them (an OBJ is read twice: once to count), so the peak is the mesh
// itself, 12 bytes a vertex and 12 a triangle (13 a vertex with top-part labels); a GLB is
// mapped whole (its BIN chunk is read in place).
#pragma once

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <utility>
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

// Largest mesh file accepted and largest mesh (documented limits, so hostile input cannot
// exhaust memory).
constexpr size_t max_mesh_bytes = size_t(512) << 20;
constexpr size_t max_mesh_vertices = size_t(16) << 20;
constexpr size_t max_mesh_triangles = size_t(32) << 20;

Result<TriangleMesh> parse_obj(const char* data, size_t size);
Result<TriangleMesh> parse_ply(const uint8_t* data, size_t size);
Result<TriangleMesh> parse_glb(const uint8_t* data, size_t size);
// Chooses the parser by extension (.obj, .ply, .glb; case-insensitive).
Result<TriangleMesh> load_mesh(const std::string& path);
// Checks what every consumer needs: vertices, triangles, finite coordinates, indices in range.
Status validate_mesh(const TriangleMesh& mesh);
// A copy of `mesh` with at most `max_triangles` triangles, for showing it (the GLB of a
// generation): the vertices of each cell of a uniform grid merge into their mean, triangles
// that collapse or repeat go (vertex clustering), with the finest grid that keeps the count
// (cells along the longest side: a power-of-two search); top-part vertices never merge with
// others, so the labels stay. The mesh as it is when it has no more triangles than that.
// O(V + F) per grid tried, 20 of them; about 20 bytes a vertex besides the copy.
Result<TriangleMesh> simplify_mesh(const TriangleMesh& mesh, size_t max_triangles);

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

// A whole token of an optional sign and decimal digits, of any length.
inline bool is_integer_token(const char* begin, const char* end) {
  if (begin < end && (*begin == '-' || *begin == '+')) ++begin;
  if (begin == end) return false;
  for (; begin < end; ++begin)
    if (*begin < '0' || *begin > '9') return false;
  return true;
}

// Parses an integer token fully; false when it is not one or does not fit in 64 bits.
inline bool parse_int_token(const char* begin, const char* end, long long& out) {
  if (!is_integer_token(begin, end) || end - begin > 24) return false;
  char buf[25];
  std::memcpy(buf, begin, size_t(end - begin));
  buf[end - begin] = 0;
  errno = 0;
  out = std::strtoll(buf, nullptr, 10);
  return errno != ERANGE;
}

using Tokens = std::vector<std::pair<const char*, const char*>>;

inline bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

// The whitespace-separated tokens of one line, into `tokens` (reused: no allocation per line).
inline void split_tokens(const char* p, const char* end, Tokens& tokens) {
  tokens.clear();
  while (p < end) {
    while (p < end && is_blank(*p)) ++p;
    const char* start = p;
    while (p < end && !is_blank(*p)) ++p;
    if (p > start) tokens.emplace_back(start, p);
  }
}

inline std::string token_text(const std::pair<const char*, const char*>& t) { return std::string(t.first, t.second); }

// Past a UTF-8 byte-order mark at `data`; an error for UTF-16 text, which no parser reads.
inline Status skip_byte_order_mark(const uint8_t* data, size_t size, size_t& skipped, const char* format) {
  skipped = size >= 3 && data[0] == 0xEF && data[1] == 0xBB && data[2] == 0xBF ? 3 : 0;
  if (size >= 2 && ((data[0] == 0xFF && data[1] == 0xFE) || (data[0] == 0xFE && data[1] == 0xFF)))
    return mesh_error(format, "the file is UTF-16 text (it starts with a UTF-16 byte-order mark): save it as UTF-8 or ASCII");
  return ok_status();
}

inline void add_fan(std::vector<uint32_t>& triangles, const std::vector<uint32_t>& polygon) {
  for (size_t k = 1; k + 1 < polygon.size(); ++k) triangles.insert(triangles.end(), {polygon[0], polygon[k], polygon[k + 1]});
}

// A triangle strip: every other triangle turned, to keep the winding; `skip_degenerate`
// drops those with a repeated vertex (the joints between the strips of one list).
inline void add_strip(std::vector<uint32_t>& triangles, const std::vector<uint32_t>& strip, bool skip_degenerate) {
  for (size_t i = 0; i + 2 < strip.size(); ++i) {
    const uint32_t a = strip[i + (i % 2)], b = strip[i + 1 - (i % 2)], c = strip[i + 2];
    if (!skip_degenerate || (a != b && b != c && a != c)) triangles.insert(triangles.end(), {a, b, c});
  }
}

// The bytes of a mesh in order, from memory or from a file read in blocks: the parsers see
// the window [data(), data() + available()), which fill(n) grows to at least n bytes (fewer
// only at the end of the input) and consume() moves past. Pointers into the window stay
// valid until the next fill.
class ByteStream {
 public:
  static constexpr size_t block = size_t(1) << 20;

  ByteStream(const uint8_t* data, size_t size) : begin_(data), p_(data), end_(data + size), size_(size) {}
  explicit ByteStream(InputFile& file) : file_(&file), size_(file.size()) {}

  const uint8_t* data() const { return p_; }
  size_t available() const { return size_t(end_ - p_); }
  size_t remaining() const { return size_ > offset_ ? size_ - offset_ : 0; }  // by the size when opened
  void consume(size_t n) { p_ += n, offset_ += n; }
  // False when a read failed (status() says why).
  bool fill(size_t n) {
    if (available() >= n || !file_ || !status_) return status_.ok();
    const size_t keep = available();
    if (buffer_.size() < std::max(n, block)) {
      std::vector<uint8_t> bigger(std::max(n, block));
      if (keep) std::memcpy(bigger.data(), p_, keep);
      buffer_.swap(bigger);
    } else if (keep) {
      std::memmove(buffer_.data(), p_, keep);
    }
    p_ = buffer_.data(), end_ = p_ + keep;
    while (available() < n) {
      Result<size_t> got = file_->read(const_cast<uint8_t*>(end_), size_t(buffer_.data() + buffer_.size() - end_));
      if (!got) return status_ = got.status(), false;
      if (*got == 0) break;
      end_ += *got;
    }
    return true;
  }
  // The next line without its '\n' (valid until the next call); false at the end.
  bool next_line(const char*& begin, const char*& end) {
    const void* nl = nullptr;
    for (size_t searched = 0;;) {
      if (available() > searched && (nl = std::memchr(p_ + searched, '\n', available() - searched))) break;
      searched = available();
      if (!fill(std::max(searched + block, 2 * searched))) return false;  // a read error (a long line: doubling)
      if (available() == searched) break;         // the end: a last line without '\n'
    }
    if (!nl && available() == 0) return false;
    begin = reinterpret_cast<const char*>(p_);
    end = nl ? static_cast<const char*>(nl) : begin + available();
    consume(size_t(end - begin) + (nl ? 1 : 0));
    return true;
  }
  Status rewind() {
    if (file_) {
      if (Status s = file_->rewind(); !s) return s;
      p_ = end_ = buffer_.data();
    } else {
      p_ = begin_;
    }
    offset_ = 0;
    return ok_status();
  }
  const Status& status() const { return status_; }

 private:
  InputFile* file_ = nullptr;
  std::vector<uint8_t> buffer_;
  const uint8_t* begin_ = nullptr;  // memory: the whole input
  const uint8_t* p_ = nullptr;
  const uint8_t* end_ = nullptr;
  size_t size_ = 0, offset_ = 0;
  Status status_;
};

}  // namespace detail

inline Status validate_mesh(const TriangleMesh& mesh) {
  if (mesh.vertices.empty() || mesh.vertices.size() % 3) return Status(StatusCode::invalid_argument, "mesh has no vertices");
  if (mesh.vertex_count() > max_mesh_vertices)
    return Status(StatusCode::invalid_argument, "mesh has " + std::to_string(mesh.vertex_count()) + " vertices, more than the limit of " +
                                                    std::to_string(max_mesh_vertices));
  if (mesh.triangles.empty() || mesh.triangles.size() % 3) return Status(StatusCode::invalid_argument, "mesh has no triangles");
  if (mesh.triangle_count() > max_mesh_triangles)
    return Status(StatusCode::invalid_argument, "mesh has " + std::to_string(mesh.triangle_count()) + " triangles, more than the limit of " +
                                                    std::to_string(max_mesh_triangles));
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

namespace detail {

// Calls f(tokens, line) for every statement of an OBJ: a line, or lines joined by a '\' at
// the end of all but the last (`line` is the first's number); stops at the first failure.
template <class F>
Status for_each_obj_statement(ByteStream& in, F&& f) {
  Tokens tokens;
  std::string joined;  // a statement over several lines
  bool joining = false;
  size_t line = 0, first = 0;
  const char *b, *e;
  while (in.next_line(b, e)) {
    ++line;
    const char* last = e;
    while (last > b && is_blank(last[-1])) --last;
    const bool continues = last > b && last[-1] == '\\';
    if (!joining) first = line, joined.clear();
    if (continues || joining) {
      joined.append(b, continues ? last - 1 : e).push_back(' ');
      joining = continues;
      if (joining) continue;
      split_tokens(joined.data(), joined.data() + joined.size(), tokens);
    } else {
      split_tokens(b, e, tokens);
    }
    if (Status s = f(tokens, first); !s) return s;
  }
  if (!in.status()) return in.status();
  if (!joining) return ok_status();
  split_tokens(joined.data(), joined.data() + joined.size(), tokens);  // a '\' on the last line
  return f(tokens, first);
}

// The statement's tokens before a comment.
inline size_t obj_statement_size(const Tokens& tokens) {
  size_t n = 0;
  while (n < tokens.size() && *tokens[n].first != '#') ++n;
  return n;
}

inline Result<TriangleMesh> parse_obj_stream(ByteStream& in) {
  size_t bom = 0;
  if (!in.fill(3)) return in.status();
  if (Status s = skip_byte_order_mark(in.data(), in.available(), bom, "OBJ"); !s) return s;
  in.consume(bom);
  // First pass: the sizes, so the arrays are allocated once.
  size_t vertices = 0, triangles = 0;
  Status counted = for_each_obj_statement(in, [&](const Tokens& t, size_t) {
    const size_t n = obj_statement_size(t);
    if (n == 0 || t[0].second - t[0].first != 1) return ok_status();
    if (*t[0].first == 'v') ++vertices;
    if (*t[0].first == 'f' && n >= 4) triangles += n - 3;
    return ok_status();
  });
  if (!counted) return counted;
  if (vertices > max_mesh_vertices) return Status(StatusCode::invalid_argument, "OBJ has " + std::to_string(vertices) +
                                                                                    " vertices, more than the limit of " +
                                                                                    std::to_string(max_mesh_vertices));
  if (triangles > max_mesh_triangles) return Status(StatusCode::invalid_argument, "OBJ has " + std::to_string(triangles) +
                                                                                      " triangles, more than the limit of " +
                                                                                      std::to_string(max_mesh_triangles));
  if (Status s = in.rewind(); !s) return s;
  if (!in.fill(bom)) return in.status();
  in.consume(bom);

  TriangleMesh mesh;
  mesh.format = MeshFormat::obj;
  mesh.vertices.reserve(3 * vertices);
  mesh.vertex_top.reserve(vertices);
  mesh.triangles.reserve(3 * triangles);
  std::vector<uint32_t> polygon;
  bool in_top = false, has_top = false;
  Status parsed = for_each_obj_statement(in, [&](const Tokens& tokens, size_t line) {
    const size_t n = obj_statement_size(tokens);
    if (n == 0) return ok_status();
    const std::string kind = token_text(tokens[0]);
    const auto where = [line] { return "OBJ line " + std::to_string(line); };
    if (kind == "g" || kind == "o") {
      in_top = n == 2 && token_text(tokens[1]) == "top";
      has_top = has_top || in_top;
    } else if (kind == "v") {
      if (n < 4) return mesh_error(where(), "a vertex needs 3 coordinates");
      if (mesh.vertex_count() == vertices) return mesh_error(where(), "the file changed while it was read");
      mesh.vertex_top.push_back(in_top);
      for (int k = 1; k <= 3; ++k) {
        double x;
        if (!parse_float_token(tokens[k].first, tokens[k].second, x) || !std::isfinite(x) || std::fabs(x) > 3.4e38)
          return mesh_error(where(), "bad vertex coordinate '" + token_text(tokens[k]) + "'");
        mesh.vertices.push_back(static_cast<float>(x));
      }
    } else if (kind == "f") {
      if (n < 4) return mesh_error(where(), "a face needs at least 3 vertices");
      if (mesh.triangle_count() + n - 3 > triangles) return mesh_error(where(), "the file changed while it was read");
      polygon.clear();
      const long long count = static_cast<long long>(mesh.vertex_count());
      for (size_t k = 1; k < n; ++k) {
        const char* slash = static_cast<const char*>(std::memchr(tokens[k].first, '/', size_t(tokens[k].second - tokens[k].first)));
        const char* stop = slash ? slash : tokens[k].second;
        if (!is_integer_token(tokens[k].first, stop)) return mesh_error(where(), "bad face index '" + token_text(tokens[k]) + "'");
        long long index = 0;
        const bool fits = parse_int_token(tokens[k].first, stop, index);  // false: beyond 64 bits
        if (fits && index == 0) return mesh_error(where(), "bad face index '" + token_text(tokens[k]) + "'");
        const long long zero_based = index > 0 ? index - 1 : count + index;  // negative = relative to the end
        if (!fits || zero_based < 0 || zero_based >= count)
          return mesh_error(where(), "face index '" + std::string(tokens[k].first, stop) + "' is out of range (" + std::to_string(count) +
                                         " vertices so far)");
        polygon.push_back(static_cast<uint32_t>(zero_based));
      }
      add_fan(mesh.triangles, polygon);
    }
    // vt, vn, s, usemtl, mtllib, l, p: not needed for the object's shape.
    return ok_status();
  });
  if (!parsed) return parsed;
  if (!has_top) mesh.vertex_top = std::vector<uint8_t>();
  if (Status s = validate_mesh(mesh); !s) return s.with_context("OBJ");
  return mesh;
}

}  // namespace detail

inline Result<TriangleMesh> parse_obj(const char* data, size_t size) {
  if (size > max_mesh_bytes) return Status(StatusCode::invalid_argument, "OBJ is larger than the 512 MiB limit");
  detail::ByteStream in(reinterpret_cast<const uint8_t*>(data), size);
  return detail::parse_obj_stream(in);
}

namespace detail {

enum class PlyFormat { ascii, binary_le, binary_be };
enum class PlyType : uint8_t { none, int8, uint8, int16, uint16, int32, uint32, float32, float64 };

inline PlyType ply_type(const std::string& t) {
  if (t == "char" || t == "int8") return PlyType::int8;
  if (t == "uchar" || t == "uint8") return PlyType::uint8;
  if (t == "short" || t == "int16") return PlyType::int16;
  if (t == "ushort" || t == "uint16") return PlyType::uint16;
  if (t == "int" || t == "int32") return PlyType::int32;
  if (t == "uint" || t == "uint32") return PlyType::uint32;
  if (t == "float" || t == "float32") return PlyType::float32;
  if (t == "double" || t == "float64") return PlyType::float64;
  return PlyType::none;
}

inline size_t ply_type_size(PlyType t) {
  static constexpr size_t sizes[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
  return sizes[static_cast<int>(t)];
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::none;        // scalar type, or the item type of a list
  PlyType count_type = PlyType::none;  // list count type; none for scalars
};

struct PlyElement {
  std::string name;
  size_t count = 0;
  std::vector<PlyProperty> properties;
};

// Reads PLY values from either an ASCII token stream or binary data.
class PlyReader {
 public:
  PlyReader(ByteStream& in, PlyFormat format) : in_(in), format_(format) {}

  bool read(PlyType type, double& out) {
    if (format_ == PlyFormat::ascii) return read_token(out);
    const size_t size = ply_type_size(type);
    if (!in_.fill(size) || in_.available() < size) return false;
    uint8_t b[8];
    for (size_t k = 0; k < size; ++k) b[k] = in_.data()[format_ == PlyFormat::binary_le ? k : size - 1 - k];
    in_.consume(size);
    const uint32_t u32 = size < 4 ? 0 : uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
    switch (type) {
      case PlyType::int8: out = int8_t(b[0]); break;
      case PlyType::uint8: out = b[0]; break;
      case PlyType::int16: out = int16_t(b[0] | b[1] << 8); break;
      case PlyType::uint16: out = uint16_t(b[0] | b[1] << 8); break;
      case PlyType::int32: out = int32_t(u32); break;
      case PlyType::uint32: out = u32; break;
      case PlyType::float32: {
        float f;
        std::memcpy(&f, &u32, 4);
        out = f;
        break;
      }
      default: std::memcpy(&out, b, 8);  // little-endian host (as the weight reader requires)
    }
    last_ = out;
    return true;
  }
  // The value read last, for messages: its token as written (ASCII), else its number.
  std::string last() const {
    if (format_ == PlyFormat::ascii) return std::string(token_, token_size_);
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", last_);
    return buf;
  }

 private:
  bool read_token(double& out) {
    for (;;) {  // past whitespace, through as many blocks as it takes
      if (!in_.fill(1) || in_.available() == 0) return false;
      while (in_.available() && std::isspace(*in_.data())) in_.consume(1);
      if (in_.available()) break;
    }
    if (!in_.fill(sizeof token_ + 1)) return false;
    size_t n = 0;
    while (n < in_.available() && !std::isspace(in_.data()[n])) ++n;
    if (n > sizeof token_) return false;  // no number is that long
    std::memcpy(token_, in_.data(), n);
    token_size_ = n;
    in_.consume(n);
    return parse_float_token(token_, token_ + n, out);
  }

  ByteStream& in_;
  PlyFormat format_;
  char token_[64] = {};
  size_t token_size_ = 0;
  double last_ = 0;
};

inline Result<TriangleMesh> parse_ply_stream(ByteStream& in) {
  size_t bom = 0;
  if (!in.fill(4)) return in.status();
  if (Status s = skip_byte_order_mark(in.data(), in.available(), bom, "PLY"); !s) return s;
  in.consume(bom);
  if (!in.fill(3) || in.available() < 3 || std::memcmp(in.data(), "ply", 3) != 0) return mesh_error("PLY", "missing 'ply' magic line");

  // Header.
  PlyFormat format = PlyFormat::ascii;
  bool have_format = false;
  std::vector<PlyElement> elements;
  Tokens tokens;
  const char *b, *e;
  for (size_t line = 1;; ++line) {
    if (!in.next_line(b, e)) return in.status() ? mesh_error("PLY header", "ends before 'end_header'") : in.status();
    split_tokens(b, e, tokens);
    if (tokens.empty()) continue;
    const std::string kind = token_text(tokens[0]);
    auto tok = [&](size_t k) { return token_text(tokens[k]); };
    const std::string where = "PLY header line " + std::to_string(line);
    if (kind == "end_header") break;
    if (kind == "format") {
      if (tokens.size() < 2) return mesh_error(where, "format needs a value");
      const std::string f = tok(1);
      if (f == "ascii") format = PlyFormat::ascii;
      else if (f == "binary_little_endian") format = PlyFormat::binary_le;
      else if (f == "binary_big_endian") format = PlyFormat::binary_be;
      else return mesh_error(where, "unknown format '" + f + "'");
      have_format = true;
    } else if (kind == "element") {
      long long count;
      if (tokens.size() != 3 || !parse_int_token(tokens[2].first, tokens[2].second, count) || count < 0 || size_t(count) > max_mesh_bytes)
        return mesh_error(where, "bad element declaration");
      elements.push_back(PlyElement{tok(1), size_t(count), {}});
    } else if (kind == "property") {
      if (elements.empty()) return mesh_error(where, "property before any element");
      if (tokens.size() == 5 && tok(1) == "list") {
        if (ply_type(tok(2)) == PlyType::none || ply_type(tok(3)) == PlyType::none) return mesh_error(where, "unknown list type");
        elements.back().properties.push_back(PlyProperty{tok(4), ply_type(tok(3)), ply_type(tok(2))});
      } else if (tokens.size() == 3 && ply_type(tok(1)) != PlyType::none) {
        elements.back().properties.push_back(PlyProperty{tok(2), ply_type(tok(1)), PlyType::none});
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
  PlyReader reader(in, format);
  std::vector<uint32_t> polygon;
  for (const PlyElement& el : elements) {
    // Sized from the header, within what the rest of the file can hold (3 bytes a vertex
    // at least, 4 a face).
    if (el.name == "vertex") mesh.vertices.reserve(3 * std::min(el.count, in.remaining() / 3));
    if (el.name == "face") mesh.triangles.reserve(mesh.triangles.size() + 3 * std::min(el.count, in.remaining() / 4));
  }
  const auto malformed = [&in](const std::string& where) { return in.status() ? mesh_error(where, "truncated or malformed") : in.status(); };
  for (const PlyElement& el : elements) {
    const bool is_vertex = el.name == "vertex", is_face = el.name == "face", is_strips = el.name == "tristrips";
    int xyz[3] = {-1, -1, -1};
    int index_list = -1;
    for (size_t k = 0; k < el.properties.size(); ++k) {
      const std::string& n = el.properties[k].name;
      if (n == "x" || n == "y" || n == "z") xyz[n[0] - 'x'] = int(k);
      if ((n == "vertex_indices" || n == "vertex_index") && el.properties[k].count_type != PlyType::none) index_list = int(k);
    }
    if (is_vertex && (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0)) return mesh_error("PLY", "vertex element lacks x, y or z");
    if ((is_face || is_strips) && index_list < 0) return mesh_error("PLY", el.name + " element lacks a vertex_indices list");
    if (is_vertex && el.count > max_mesh_vertices) return mesh_error("PLY", "too many vertices");
    for (size_t i = 0; i < el.count; ++i) {
      const auto where = [&] { return "PLY " + el.name + " " + std::to_string(i); };
      double position[3] = {0, 0, 0};
      for (size_t k = 0; k < el.properties.size(); ++k) {
        const PlyProperty& prop = el.properties[k];
        double v;
        if (prop.count_type == PlyType::none) {
          if (!reader.read(prop.type, v)) return malformed(where());
          for (int a = 0; a < 3; ++a)
            if (int(k) == xyz[a]) position[a] = v;
          continue;
        }
        double count;
        // Written so that NaN fails too (a float-typed or "nan" count; found by fuzz_mesh);
        // every item takes a byte at least.
        if (!reader.read(prop.count_type, count)) return malformed(where());
        if (!(count >= 0 && count <= double(in.remaining())) || count != std::floor(count)) return mesh_error(where(), "bad list length");
        const bool indices = int(k) == index_list;
        polygon.clear();
        for (size_t c = 0; c < size_t(count); ++c) {
          if (!reader.read(prop.type, v)) return malformed(where());
          if (!indices) continue;
          if (is_strips && v == -1) {  // a new strip
            add_strip(mesh.triangles, polygon, true);
            polygon.clear();
          } else if (v < 0 || v != std::floor(v) || v >= double(mesh.vertex_count())) {
            return mesh_error(where(), "vertex index " + reader.last() + " is out of range (" + std::to_string(mesh.vertex_count()) +
                                           " vertices)");
          } else {
            polygon.push_back(static_cast<uint32_t>(v));
          }
        }
        if (!indices) continue;
        if (is_strips) {
          add_strip(mesh.triangles, polygon, true);
        } else {
          if (polygon.size() < 3) return mesh_error(where(), "a face needs at least 3 vertices");
          add_fan(mesh.triangles, polygon);
        }
        if (mesh.triangle_count() > max_mesh_triangles) return mesh_error(where(), "too many triangles");
      }
      if (is_vertex) {
        for (double c : position) {
          if (!std::isfinite(c) || std::fabs(c) > 3.4e38) return mesh_error(where(), "has a NaN or infinite coordinate");
          mesh.vertices.push_back(static_cast<float>(c));
        }
      }
    }
  }
  if (!in.status()) return in.status();
  if (Status s = validate_mesh(mesh); !s) return s.with_context("PLY");
  return mesh;
}

}  // namespace detail

inline Result<TriangleMesh> parse_ply(const uint8_t* data, size_t size) {
  if (size > max_mesh_bytes) return Status(StatusCode::invalid_argument, "PLY is larger than the 512 MiB limit");
  detail::ByteStream in(data, size);
  return detail::parse_ply_stream(in);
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

  // An accessor's elements where they lie in the BIN chunk, read on access.
  struct View {
    const uint8_t* base = nullptr;
    size_t count = 0, stride = 0, size = 0;  // elements, bytes between them, bytes of a component
    bool indices = false;
    double get(size_t i, size_t c) const {
      const uint8_t* q = base + i * stride + c * size;
      if (size == 1) return q[0];
      if (size == 2) return double(uint32_t(q[0]) | uint32_t(q[1]) << 8);
      const uint32_t bits = uint32_t(q[0]) | uint32_t(q[1]) << 8 | uint32_t(q[2]) << 16 | uint32_t(q[3]) << 24;
      float f;
      std::memcpy(&f, &bits, 4);
      return indices ? double(bits) : double(f);
    }
  };

  // Accessor `a`, checked: `type` ("VEC3" or "SCALAR"), FLOAT or an unsigned index type,
  // inside its bufferView, inside the BIN chunk.
  Status accessor(size_t a, const char* type, bool indices, View& out) {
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
    if (n > max_mesh_triangles * 3 || (n > 0 && (offset > view_length || (n - 1) > (view_length - offset) / stride ||
                                                   (n - 1) * stride + element > view_length - offset)))
      return error(where + ": " + std::to_string(n) + " elements do not fit its bufferView");
    out = View{bin_ + view_offset + offset, n, stride, size, indices};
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
    View positions, ids;
    if (Status s = accessor(pa, "VEC3", false, positions); !s) return s;
    const size_t vertices = positions.count, first = mesh.vertex_count();
    if (first + vertices > max_mesh_vertices) return error("more than " + std::to_string(max_mesh_vertices) + " vertices");
    const bool indexed = prim.find("indices") != nullptr;
    if (indexed) {
      size_t ia = 0;
      if (!index(*prim.find("indices"), uint64_t(1) << 32, ia)) return error("bad 'indices'");
      if (Status s = accessor(ia, "SCALAR", true, ids); !s) return s;
    }
    const size_t n = indexed ? ids.count : vertices;
    const auto id = [&](size_t i) { return indexed ? size_t(ids.get(i, 0)) : i; };
    for (size_t i = 0; indexed && i < n; ++i)
      if (id(i) >= vertices) return error("vertex index " + std::to_string(id(i)) + " is out of range");
    const size_t triangles = mode == 4 ? n / 3 : n < 3 ? 0 : n - 2;
    if (mesh.triangle_count() + triangles > max_mesh_triangles) return error("more than " + std::to_string(max_mesh_triangles) + " triangles");
    mesh.vertices.reserve(mesh.vertices.size() + 3 * vertices);
    for (size_t v = 0; v < vertices; ++v)
      for (int r = 0; r < 3; ++r) {
        const double x = world[r] * positions.get(v, 0) + world[4 + r] * positions.get(v, 1) + world[8 + r] * positions.get(v, 2) + world[12 + r];
        if (!std::isfinite(x) || std::fabs(x) > 3.4e38) return error("a NaN or infinite position");
        mesh.vertices.push_back(static_cast<float>(x));
      }
    mesh.triangles.reserve(mesh.triangles.size() + 3 * triangles);
    auto add = [&](size_t a, size_t b, size_t c) {
      for (size_t i : {a, b, c}) mesh.triangles.push_back(static_cast<uint32_t>(first + id(i)));
    };
    if (mode == 4) {
      for (size_t i = 0; i + 2 < n; i += 3) add(i, i + 1, i + 2);
    } else if (mode == 5) {  // strip: every other triangle reversed, to keep the winding
      for (size_t i = 0; i + 2 < n; ++i) i % 2 ? add(i + 1, i, i + 2) : add(i, i + 1, i + 2);
    } else {  // fan
      for (size_t i = 1; i + 1 < n; ++i) add(0, i, i + 1);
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
  size_t bom = 0;  // not allowed by glTF, but some writers put one
  if (Status s = detail::skip_byte_order_mark(json, json_size, bom, "GLB JSON chunk"); !s) return s;
  Result<detail::JsonValue> root = detail::parse_json(reinterpret_cast<const char*>(json + bom), json_size - bom);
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
  Result<detail::InputFile> file = detail::InputFile::open(path);
  if (!file) return file.status();
  if (file->size() > max_mesh_bytes) return Status(StatusCode::invalid_argument, "'" + path + "' is larger than the 512 MiB mesh limit");
  if (file->size() == 0) return Status(StatusCode::format_error, "'" + path + "' is empty");
  const auto parse = [&]() -> Result<TriangleMesh> {
    if (ext != ".glb") {  // streamed
      detail::ByteStream in(*file);
      return ext == ".obj" ? detail::parse_obj_stream(in) : detail::parse_ply_stream(in);
    }
    Result<detail::Bytes> bytes = file->map();  // read in place: the JSON chunk points anywhere into the BIN chunk
    if (!bytes) return bytes.status();
    return parse_glb(bytes->data, bytes->size);
  };
  Result<TriangleMesh> mesh = parse();
  if (!mesh) return mesh.status().with_context("'" + path + "'");
  return mesh;
}

namespace detail {

// The cell of each vertex of `mesh` in a grid of `cells` cells along the longest side of
// the box [lo, lo + side], packed with its top-part label: 20 bits an axis, 1 bit the label.
inline void cluster_keys(const TriangleMesh& mesh, const std::array<double, 3>& lo, double side, uint32_t cells, std::vector<uint64_t>& keys) {
  const double scale = side > 0 ? cells / side : 0;
  keys.resize(mesh.vertex_count());
  for (size_t v = 0; v < keys.size(); ++v) {
    uint64_t key = mesh.vertex_top.empty() ? 0 : mesh.vertex_top[v] != 0;
    for (int d = 0; d < 3; ++d) {
      const double cell = std::floor((mesh.vertices[3 * v + size_t(d)] - lo[size_t(d)]) * scale);
      key = key << 20 | uint64_t(std::min<double>(std::max(cell, 0.0), cells - 1));
    }
    keys[v] = key;
  }
}

// Triangles whose three vertices lie in three different cells (an upper bound of what the
// clustering keeps: some of them repeat).
inline size_t surviving_triangles(const TriangleMesh& mesh, const std::vector<uint64_t>& keys) {
  size_t n = 0;
  for (size_t t = 0; t < mesh.triangles.size(); t += 3) {
    const uint64_t a = keys[mesh.triangles[t]], b = keys[mesh.triangles[t + 1]], c = keys[mesh.triangles[t + 2]];
    n += a != b && b != c && a != c;
  }
  return n;
}

}  // namespace detail

inline Result<TriangleMesh> simplify_mesh(const TriangleMesh& mesh, size_t max_triangles) {
  if (Status s = validate_mesh(mesh); !s) return s.with_context("simplifying the mesh");
  if (mesh.triangle_count() <= max_triangles) return mesh;
  std::array<double, 3> lo{HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  for (size_t i = 0; i < mesh.vertices.size(); ++i) lo[i % 3] = std::min<double>(lo[i % 3], mesh.vertices[i]), hi[i % 3] = std::max<double>(hi[i % 3], mesh.vertices[i]);
  const double side = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  // The finest grid that keeps few enough triangles: 1 cell keeps none, 2^20 separates
  // every vertex of a float mesh that still has too many.
  std::vector<uint64_t> keys;
  uint32_t fits = 1, too_fine = uint32_t(1) << 20;
  while (too_fine - fits > 1) {
    const uint32_t cells = fits + (too_fine - fits) / 2;
    detail::cluster_keys(mesh, lo, side, cells, keys);
    if (detail::surviving_triangles(mesh, keys) <= max_triangles)
      fits = cells;
    else
      too_fine = cells;
  }
  detail::cluster_keys(mesh, lo, side, fits, keys);

  // Clusters in key order; each vertex's cluster, each cluster's mean.
  std::vector<uint64_t> unique = keys;
  std::sort(unique.begin(), unique.end());
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  TriangleMesh out;
  out.format = mesh.format;
  std::vector<double> sum(3 * unique.size(), 0.0);
  std::vector<uint32_t> count(unique.size(), 0), cluster(keys.size());
  if (!mesh.vertex_top.empty()) out.vertex_top.resize(unique.size());
  for (size_t v = 0; v < keys.size(); ++v) {
    const auto c = static_cast<uint32_t>(std::lower_bound(unique.begin(), unique.end(), keys[v]) - unique.begin());
    cluster[v] = c;
    for (int d = 0; d < 3; ++d) sum[3 * c + size_t(d)] += mesh.vertices[3 * v + size_t(d)];
    ++count[c];
    if (!mesh.vertex_top.empty()) out.vertex_top[c] = mesh.vertex_top[v];
  }
  out.vertices.resize(sum.size());
  for (size_t i = 0; i < sum.size(); ++i) out.vertices[i] = static_cast<float>(sum[i] / count[i / 3]);

  // Triangles between three clusters, each once per winding (rotated to start at its least).
  std::vector<std::array<uint32_t, 3>> kept;
  for (size_t t = 0; t < mesh.triangles.size(); t += 3) {
    std::array<uint32_t, 3> c{cluster[mesh.triangles[t]], cluster[mesh.triangles[t + 1]], cluster[mesh.triangles[t + 2]]};
    if (c[0] == c[1] || c[1] == c[2] || c[0] == c[2]) continue;
    std::rotate(c.begin(), std::min_element(c.begin(), c.end()), c.end());
    kept.push_back(c);
  }
  std::sort(kept.begin(), kept.end());
  kept.erase(std::unique(kept.begin(), kept.end()), kept.end());
  if (kept.empty())
    return Status(StatusCode::invalid_argument, "simplifying the mesh: a grid coarse enough for at most " + std::to_string(max_triangles) +
                                                    " triangles leaves none: allow more");
  out.triangles.reserve(3 * kept.size());
  for (const auto& c : kept) out.triangles.insert(out.triangles.end(), c.begin(), c.end());
  // Clusters no kept triangle uses stay as vertices: harmless, and the exports only draw triangles.
  return out;
}

}  // namespace t2h
