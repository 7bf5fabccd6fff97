// text2hoi/gltf.hpp — animated binary glTF 2.0 (GLB) of hands and objects.
//
//   t2h::GltfScene scene;
//   scene.frames = 120;  scene.fps = 30;
//   t2h::GltfBody& hand = scene.bodies.emplace_back();
//   hand.name = "right_hand";  hand.positions = rest;  hand.triangles = faces;
//   hand.frame_positions = per_frame_vertices;          // [frames, V, 3]: deforming body
//   t2h::GltfBody& mug = scene.bodies.emplace_back();
//   mug.positions = mesh;  mug.frame_translation = t;  mug.frame_rotation = q;  // rigid body
//   t2h::Result<std::vector<uint8_t>> glb = t2h::encode_glb(scene);
//
// A deforming body (a hand) is one mesh whose frames are morph targets, animated by a
// weights channel with linear interpolation, so every frame shows exactly the vertices
// the hand layer computed; per-frame normals go with them. A rigid body (the object) is
// a node animated by translation and rotation channels. Vertex colours (e.g. the
// contact map as heat colours) go to COLOR_0. Units are metres; glTF's frame is right-
// handed with +Y up, and positions are written as given (the caller chooses the frame).
// Plays in three.js (GLTFLoader) and imports into Blender (shape keys + object action).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "detail/json_writer.hpp"
#include "status.hpp"

namespace t2h {

struct GltfBody {
  std::string name;
  std::vector<float> positions;      // [V, 3] rest positions (frame 0 for a deforming body)
  std::vector<uint32_t> triangles;   // [F, 3] vertex indices, counter-clockwise = front
  std::vector<float> colors;         // [V, 3] linear RGB in [0, 1], optional
  std::vector<float> normals;        // [V, 3] unit, optional (else area-weighted from the triangles); rigid bodies only
  std::array<float, 4> base_color{0.8f, 0.8f, 0.8f, 1.f};
  float roughness = 0.6f;
  // Animation over GltfScene::frames, optional: either deforming...
  std::vector<float> frame_positions;    // [frames, V, 3] absolute positions
  // ...or rigid (both or neither):
  std::vector<float> frame_translation;  // [frames, 3]
  std::vector<float> frame_rotation;     // [frames, 4] unit quaternion (x, y, z, w)
};

struct GltfScene {
  std::vector<GltfBody> bodies;
  int frames = 1;
  float fps = 30.f;
  std::string generator = "text2hoi";
};

Result<std::vector<uint8_t>> encode_glb(const GltfScene& scene);

// Area-weighted vertex normals of a triangle mesh, [V, 3]; +Y for a vertex no triangle
// with area touches (glTF requires unit normals).
std::vector<float> vertex_normals(const float* positions, size_t vertex_count, const std::vector<uint32_t>& triangles);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline std::vector<float> vertex_normals(const float* p, size_t vertex_count, const std::vector<uint32_t>& triangles) {
  std::vector<float> n(vertex_count * 3, 0.f);
  for (size_t f = 0; f + 2 < triangles.size(); f += 3) {
    const uint32_t a = triangles[f], b = triangles[f + 1], c = triangles[f + 2];
    const float u[3] = {p[3 * b] - p[3 * a], p[3 * b + 1] - p[3 * a + 1], p[3 * b + 2] - p[3 * a + 2]};
    const float v[3] = {p[3 * c] - p[3 * a], p[3 * c + 1] - p[3 * a + 1], p[3 * c + 2] - p[3 * a + 2]};
    const float cr[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    for (uint32_t vi : {a, b, c})
      for (int k = 0; k < 3; ++k) n[3 * vi + k] += cr[k];  // |cross| = 2·area: area weighting
  }
  for (size_t v = 0; v < vertex_count; ++v) {
    const float len = std::sqrt(n[3 * v] * n[3 * v] + n[3 * v + 1] * n[3 * v + 1] + n[3 * v + 2] * n[3 * v + 2]);
    if (len > 0 && std::isfinite(len)) {
      for (int k = 0; k < 3; ++k) n[3 * v + k] /= len;
    } else {
      n[3 * v] = 0, n[3 * v + 1] = 1, n[3 * v + 2] = 0;
    }
  }
  return n;
}

namespace detail {

// Lays out binary data and the bufferView/accessor JSON that describes it: with `out`
// null it only measures (offsets and size), else it copies the data to out + offset, a
// zeroed buffer of at least the measured size (so the GLB is made in one allocation).
class GlbBuilder {
 public:
  explicit GlbBuilder(uint8_t* out = nullptr) : out_(out) {}
  size_t size() const { return size_; }

  static constexpr int float_type = 5126, uint_type = 5125;
  static constexpr int array_buffer = 34962, element_buffer = 34963;

  // Adds count elements of `type` ("SCALAR", "VEC3", ...) and returns the accessor index.
  // POSITION data and animation inputs need min/max; pass with_bounds.
  int add_floats(const float* data, size_t count, int components, const char* type, int target, bool with_bounds) {
    const size_t offset = append(data, count * components * sizeof(float));
    std::vector<float> lo(components, 0.f), hi(components, 0.f);
    if (with_bounds && count > 0) {
      for (int k = 0; k < components; ++k) lo[k] = hi[k] = data[k];
      for (size_t i = 0; i < count; ++i)
        for (int k = 0; k < components; ++k) {
          lo[k] = std::min(lo[k], data[i * components + k]);
          hi[k] = std::max(hi[k], data[i * components + k]);
        }
    }
    return add_accessor(offset, count * components * sizeof(float), float_type, count, type, target,
                        with_bounds ? &lo : nullptr, with_bounds ? &hi : nullptr);
  }
  int add_indices(const std::vector<uint32_t>& idx) {
    const size_t offset = append(idx.data(), idx.size() * sizeof(uint32_t));
    return add_accessor(offset, idx.size() * sizeof(uint32_t), uint_type, idx.size(), "SCALAR", element_buffer, nullptr, nullptr);
  }

  void write_views_and_accessors(JsonWriter& j) const {
    j.key("bufferViews").begin_array();
    for (const View& v : views_) {
      j.begin_object().key("buffer").value(0).key("byteOffset").value(v.offset).key("byteLength").value(v.length);
      if (v.target) j.key("target").value(v.target);
      j.end_object();
    }
    j.end_array();
    j.key("accessors").begin_array();
    for (const Accessor& a : accessors_) {
      j.begin_object().key("bufferView").value(a.view).key("componentType").value(a.component).key("count").value(a.count).key("type").value(a.type);
      if (!a.min.empty()) j.key("min").array(a.min).key("max").array(a.max);
      j.end_object();
    }
    j.end_array();
    j.key("buffers").begin_array().begin_object().key("byteLength").value(size_).end_object().end_array();
  }

 private:
  struct View {
    size_t offset, length;
    int target;
  };
  struct Accessor {
    int view, component;
    size_t count;
    std::string type;
    std::vector<float> min, max;
  };

  size_t append(const void* data, size_t bytes) {
    const size_t offset = (size_ + 3) / 4 * 4;  // accessor alignment (zero bytes between)
    if (out_ && bytes) std::memcpy(out_ + offset, data, bytes);
    size_ = offset + bytes;
    return offset;
  }
  int add_accessor(size_t offset, size_t bytes, int component, size_t count, const char* type, int target,
                   const std::vector<float>* lo, const std::vector<float>* hi) {
    views_.push_back(View{offset, bytes, target});
    accessors_.push_back(Accessor{static_cast<int>(views_.size() - 1), component, count, type, lo ? *lo : std::vector<float>{},
                                  hi ? *hi : std::vector<float>{}});
    return static_cast<int>(accessors_.size() - 1);
  }

  uint8_t* out_;
  size_t size_ = 0;
  std::vector<View> views_;
  std::vector<Accessor> accessors_;
};

inline Status check_body(const GltfBody& b, int frames) {
  auto bad = [&](const std::string& why) { return Status(StatusCode::invalid_argument, "glTF body '" + b.name + "': " + why); };
  const size_t v = b.positions.size() / 3;
  if (b.positions.empty() || b.positions.size() % 3) return bad("positions must be a non-empty [V, 3] array");
  if (b.triangles.empty() || b.triangles.size() % 3) return bad("triangles must be a non-empty [F, 3] array");
  for (uint32_t i : b.triangles)
    if (i >= v) return bad("triangle index " + std::to_string(i) + " is out of range for " + std::to_string(v) + " vertices");
  for (float x : b.positions)
    if (!std::isfinite(x)) return bad("positions contain NaN or Inf");
  if (!b.colors.empty() && b.colors.size() != b.positions.size()) return bad("colors must be [V, 3] like positions");
  if (!b.normals.empty() && (b.normals.size() != b.positions.size() || !b.frame_positions.empty()))
    return bad("normals must be [V, 3] like positions, and only on a rigid body");
  const bool deforming = !b.frame_positions.empty();
  const bool rigid = !b.frame_translation.empty() || !b.frame_rotation.empty();
  if (deforming && rigid) return bad("a body is either deforming (frame_positions) or rigid (translation/rotation), not both");
  if (deforming && b.frame_positions.size() != size_t(frames) * b.positions.size())
    return bad("frame_positions must be [" + std::to_string(frames) + ", " + std::to_string(v) + ", 3]");
  if (rigid && (b.frame_translation.size() != size_t(frames) * 3 || b.frame_rotation.size() != size_t(frames) * 4))
    return bad("frame_translation and frame_rotation must be [" + std::to_string(frames) + ", 3] and [" + std::to_string(frames) + ", 4]");
  for (const std::vector<float>* a : {&b.frame_positions, &b.frame_translation, &b.frame_rotation})
    for (float x : *a)
      if (!std::isfinite(x)) return bad("animation contains NaN or Inf");
  return ok_status();
}

}  // namespace detail

inline Result<std::vector<uint8_t>> encode_glb(const GltfScene& scene) {
  if (scene.frames < 1) return Status(StatusCode::invalid_argument, "glTF scene needs at least one frame");
  if (!(scene.fps > 0) || !std::isfinite(scene.fps)) return Status(StatusCode::invalid_argument, "glTF scene fps must be positive");
  for (const GltfBody& b : scene.bodies)
    if (Status s = detail::check_body(b, scene.frames); !s) return s;

  // The scene's buffers and JSON, laid out by `bin` (measured, then written: the same layout).
  const auto lay_out = [&scene](detail::GlbBuilder& bin) {
    detail::JsonWriter j;
    const int frames = scene.frames;
    std::vector<float> times(static_cast<size_t>(frames));
    for (int f = 0; f < frames; ++f) times[f] = static_cast<float>(f) / scene.fps;
    const bool animated = frames > 1;
    const int time_accessor = animated ? bin.add_floats(times.data(), times.size(), 1, "SCALAR", 0, true) : -1;

    j.begin_object();
    j.key("asset").begin_object().key("version").value("2.0").key("generator").value(scene.generator).end_object();
    j.key("scene").value(0);
    j.key("scenes").begin_array().begin_object().key("nodes").begin_array();
    for (size_t i = 0; i < scene.bodies.size(); ++i) j.value(i);
    j.end_array().end_object().end_array();

    j.key("nodes").begin_array();
    for (size_t i = 0; i < scene.bodies.size(); ++i) j.begin_object().key("name").value(scene.bodies[i].name).key("mesh").value(i).end_object();
    j.end_array();

    j.key("materials").begin_array();
    for (const GltfBody& b : scene.bodies) {
      j.begin_object().key("name").value(b.name + "_material").key("pbrMetallicRoughness").begin_object();
      j.key("baseColorFactor").array(b.base_color.data(), 4).key("metallicFactor").value(0.0).key("roughnessFactor").value(b.roughness);
      j.end_object().key("doubleSided").value(true).end_object();
    }
    j.end_array();

    // Meshes; the animation channels are gathered on the way.
    struct Channel {
      int node, output;
      const char* path;
    };
    std::vector<Channel> channels;
    j.key("meshes").begin_array();
    for (size_t i = 0; i < scene.bodies.size(); ++i) {
      const GltfBody& b = scene.bodies[i];
      const size_t v = b.positions.size() / 3;
      const std::vector<float> normals = b.normals.empty() ? vertex_normals(b.positions.data(), v, b.triangles) : b.normals;
      const int pos = bin.add_floats(b.positions.data(), v, 3, "VEC3", detail::GlbBuilder::array_buffer, true);
      const int nor = bin.add_floats(normals.data(), v, 3, "VEC3", detail::GlbBuilder::array_buffer, false);
      const int col = b.colors.empty() ? -1 : bin.add_floats(b.colors.data(), v, 3, "VEC3", detail::GlbBuilder::array_buffer, false);
      const int idx = bin.add_indices(b.triangles);
      const bool deforming = animated && !b.frame_positions.empty();

      j.begin_object().key("name").value(b.name).key("primitives").begin_array().begin_object();
      j.key("attributes").begin_object().key("POSITION").value(pos).key("NORMAL").value(nor);
      if (col >= 0) j.key("COLOR_0").value(col);
      j.end_object().key("indices").value(idx).key("material").value(i).key("mode").value(4);
      if (deforming) {
        // Target k moves the rest mesh (frame 0) to frame k + 1.
        j.key("targets").begin_array();
        std::vector<float> delta(v * 3), delta_n(v * 3);
        for (int f = 1; f < frames; ++f) {
          const float* fp = b.frame_positions.data() + size_t(f) * v * 3;
          const std::vector<float> fn = vertex_normals(fp, v, b.triangles);
          for (size_t k = 0; k < v * 3; ++k) {
            delta[k] = fp[k] - b.positions[k];
            delta_n[k] = fn[k] - normals[k];
          }
          const int dp = bin.add_floats(delta.data(), v, 3, "VEC3", detail::GlbBuilder::array_buffer, true);
          const int dn = bin.add_floats(delta_n.data(), v, 3, "VEC3", detail::GlbBuilder::array_buffer, false);
          j.begin_object().key("POSITION").value(dp).key("NORMAL").value(dn).end_object();
        }
        j.end_array();
      }
      j.end_object().end_array();
      if (deforming) {
        std::vector<float> zeros(size_t(frames - 1), 0.f);
        j.key("weights").array(zeros);
        std::vector<float> weights(size_t(frames) * size_t(frames - 1), 0.f);  // one-hot per key frame
        for (int f = 1; f < frames; ++f) weights[size_t(f) * (frames - 1) + (f - 1)] = 1.f;
        channels.push_back({int(i), bin.add_floats(weights.data(), weights.size(), 1, "SCALAR", 0, false), "weights"});
      }
      j.end_object();
      if (animated && !b.frame_translation.empty()) {
        channels.push_back({int(i), bin.add_floats(b.frame_translation.data(), size_t(frames), 3, "VEC3", 0, false), "translation"});
        channels.push_back({int(i), bin.add_floats(b.frame_rotation.data(), size_t(frames), 4, "VEC4", 0, false), "rotation"});
      }
    }
    j.end_array();

    if (!channels.empty()) {
      j.key("animations").begin_array().begin_object().key("name").value("text2hoi");
      j.key("samplers").begin_array();
      for (const Channel& c : channels)
        j.begin_object().key("input").value(time_accessor).key("output").value(c.output).key("interpolation").value("LINEAR").end_object();
      j.end_array().key("channels").begin_array();
      for (size_t k = 0; k < channels.size(); ++k)
        j.begin_object().key("sampler").value(k).key("target").begin_object().key("node").value(channels[k].node).key("path").value(channels[k].path).end_object().end_object();
      j.end_array().end_object().end_array();
    }
  bin.write_views_and_accessors(j);
    j.end_object();
    std::string json = j.str();
    while (json.size() % 4) json += ' ';
    return json;
  };
  detail::GlbBuilder measured;
  const std::string json = lay_out(measured);

  // GLB container: 12-byte header, JSON chunk (space-padded), BIN chunk (zero-padded).
  const size_t data_size = (measured.size() + 3) / 4 * 4, data_at = 12 + 8 + json.size() + 8;
  std::vector<uint8_t> glb(data_at + data_size, 0);
  uint8_t* at = glb.data();
  auto put32 = [&at](uint32_t x) {
    for (int k = 0; k < 4; ++k) *at++ = uint8_t(x >> (8 * k));
  };
  put32(0x46546C67u);  // "glTF"
  put32(2);
  put32(static_cast<uint32_t>(glb.size()));
  put32(static_cast<uint32_t>(json.size()));
  put32(0x4E4F534Au);  // "JSON"
  at = std::copy(json.begin(), json.end(), at);
  put32(static_cast<uint32_t>(data_size));
  put32(0x004E4942u);  // "BIN\0"
  detail::GlbBuilder written(glb.data() + data_at);
  lay_out(written);
  return glb;
}

}  // namespace t2h
