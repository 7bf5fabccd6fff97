// text2hoi/export.hpp — a Generation as files people open: an animated GLB (both hands,
// the object, the contact map as heat colours) and a JSON of every per-frame value.
//
//   t2h::Result<std::vector<uint8_t>> glb = t2h::generation_glb(*model, *g, options.object);
//   std::string json = t2h::generation_json(model->pipeline(), *g, info);
//
// GLB: the hands are deforming meshes (every frame exactly as the hand layer computed
// it), the object a rigid node per part (its pose per frame in the model's convention;
// an articulated object's top part is a second node turning about its hinge), with where
// the hands touch it as vertex colour (touch.hpp at each mesh vertex, the value the JSON's
// contact.touch gives the points: blue = no hand within 2 cm, white = 1.2 cm, red = a hand
// vertex within 4 mm on some frame). Positions are metres in the model's frame; when the model's frame is
// z-up (metadata text2hoi.dataset.up_axis = "z") they are turned to glTF's +Y up.
// JSON: {"prompt", "seed", "model", "hand_type", "object_name", "frames", "fps", "timings_ms",
// "precision" ("fp32" | "bf16", as the denoiser ran), "verb", "segments" (a sequence's, sequence.hpp:
// [{"prompt", "seed", "first_frame", "frames", "hand_type", "verb"}]; absent for one prompt), "object": {"params": [frames][9|10] (final: held), "coarse" (the sampler's), "placement": {"scale", "rotation" [9, row-major],
// "translation" [3], "notice"}: the caller's mesh as placed = scale · R · v + t (identity
// for a catalogue object)}, "notices": [sentences], "left"/"right": {"params" (final: settled),
// "refined" (the refiner's), "coarse" (the sampler's), "holds" [frames] (1 where it grips the
// object; [] with settling off), "holds_lid", "joints" (of params)},
// "contact": {"points": [N][3], "probability": [N] and "contact": [N] (the contact CVAE's
// map, which conditions the sampler), "touch": [N] (where the final hands touch, touch.hpp)}} — arrays row-major,
// frames first, as in pipeline.hpp.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "detail/json_writer.hpp"
#include "gltf.hpp"
#include "pipeline.hpp"
#include "rotation.hpp"
#include "touch.hpp"

namespace t2h {

// What the JSON records besides the generation itself.
struct GenerationInfo {
  std::string prompt;
  uint64_t seed = 0;
  std::string model;  // e.g. the weight file's general.name
};

// `mesh` (and `vertex_top` for articulated models) must be the object the generation used.
Result<std::vector<uint8_t>> generation_glb(const Pipeline& pipeline, const Generation& g, const TriangleMesh& mesh,
                                            const uint8_t* vertex_top = nullptr, bool z_up = false);
std::string generation_json(const Pipeline& pipeline, const Generation& g, const GenerationInfo& info);
const char* hand_type_name(HandType h);
// The same for a generation by `model` from `object` (the GenerateOptions' object): its mesh,
// or the catalogue's mesh of g.object_name; z-up when the file says so (dataset.up_axis).
Result<std::vector<uint8_t>> generation_glb(const Model& model, const Generation& g, const ObjectInput& object);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline const char* hand_type_name(HandType h) {
  return h == HandType::left ? "left" : h == HandType::right ? "right" : "both";
}

namespace detail {

// Heat colour of a probability: blue (0) → white (0.5) → red (1), linear RGB.
inline std::array<float, 3> heat(float p) {
  p = std::min(std::max(p, 0.f), 1.f);
  return p < 0.5f ? std::array<float, 3>{2 * p, 2 * p, 1} : std::array<float, 3>{1, 2 - 2 * p, 2 - 2 * p};
}

// glTF is +Y up: a z-up point (x, y, z) becomes (x, z, −y), a rotation R becomes C R Cᵀ.
constexpr Mat3 z_up_to_y_up{1, 0, 0, 0, 0, 1, 0, -1, 0};

// The object as the GLB draws it: vertex colours only show the touch at vertices, so a
// mesh with long edges (a 66-vertex cylinder has none along its side) has each triangle
// cut into k² alike triangles, edges shared, until its edges are at most `edge` long (k
// the same for the whole mesh, the output at most `max_triangles` or the mesh's own
// count). The shape is the mesh's own; its normals are the mesh's vertex normals
// interpolated, so it shades as before; a new vertex takes the top label of its
// triangle's nearest corner, as geometry.hpp's surface samples do.
// Without a cut (k = 1) it is the given mesh itself, no copy (large meshes stay cheap).
struct DisplayMesh {
  TriangleMesh cut;
  std::vector<float> normals;  // [V, 3] of the cut mesh; empty without a cut
  const TriangleMesh* mesh = nullptr;
  const uint8_t* vertex_top = nullptr;
};

inline void display_mesh(const TriangleMesh& mesh, const uint8_t* vertex_top, DisplayMesh& out, double edge = 0.01,
                         size_t max_triangles = 200000) {
  out.mesh = &mesh, out.vertex_top = vertex_top;
  const float* p = mesh.vertices.data();
  double longest = 0;
  for (size_t t = 0; t < mesh.triangles.size(); t += 3)
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = mesh.triangles[t + e], b = mesh.triangles[t + (e + 1) % 3];
      longest = std::max(longest, std::hypot(double(p[3 * b]) - p[3 * a], double(p[3 * b + 1]) - p[3 * a + 1], double(p[3 * b + 2]) - p[3 * a + 2]));
    }
  const size_t triangles = mesh.triangle_count();
  const int64_t by_size = static_cast<int64_t>(std::ceil(longest / edge));
  const int64_t by_count = static_cast<int64_t>(std::sqrt(double(std::max(max_triangles, triangles)) / double(std::max<size_t>(triangles, 1))));
  const int64_t k = std::max<int64_t>(1, std::min(by_size, by_count));
  if (k == 1) return;
  const std::vector<float> normals = vertex_normals(p, mesh.vertex_count(), mesh.triangles);
  out.cut.vertices = mesh.vertices;
  out.normals = normals;
  if (vertex_top) out.cut.vertex_top.assign(vertex_top, vertex_top + mesh.vertex_count());
  auto add = [&](const std::array<uint32_t, 3>& corner, const std::array<double, 3>& w) {
    for (int d = 0; d < 3; ++d) {
      double x = 0, n = 0;
      for (int c = 0; c < 3; ++c) x += w[c] * p[3 * corner[c] + d], n += w[c] * normals[3 * corner[c] + d];
      out.cut.vertices.push_back(static_cast<float>(x));
      out.normals.push_back(static_cast<float>(n));
    }
    float* n = out.normals.data() + out.normals.size() - 3;
    const float len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (len > 0) n[0] /= len, n[1] /= len, n[2] /= len;
    else n[0] = 0, n[1] = 1, n[2] = 0;
    if (vertex_top) {
      const int nearest = w[0] >= w[1] && w[0] >= w[2] ? 0 : w[1] >= w[2] ? 1 : 2;
      out.cut.vertex_top.push_back(vertex_top[corner[nearest]]);
    }
    return static_cast<uint32_t>(out.cut.vertices.size() / 3 - 1);
  };
  // The k − 1 points inside each edge, made once from its lower-numbered end.
  std::vector<std::pair<std::pair<uint32_t, uint32_t>, uint32_t>> edges;  // (lower, upper) → first point
  for (size_t t = 0; t < mesh.triangles.size(); t += 3)
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = mesh.triangles[t + e], b = mesh.triangles[t + (e + 1) % 3];
      edges.push_back({{std::min(a, b), std::max(a, b)}, 0});
    }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end(), [](const auto& x, const auto& y) { return x.first == y.first; }), edges.end());
  for (auto& [ends, first] : edges) {
    first = static_cast<uint32_t>(out.cut.vertices.size() / 3);
    for (int64_t i = 1; i < k; ++i) add({ends.first, ends.second, ends.second}, {double(k - i) / k, double(i) / k, 0});
  }
  // The point i/k of the way from a to b.
  auto on_edge = [&](uint32_t a, uint32_t b, int64_t i) {
    if (i == 0) return a;
    if (i == k) return b;
    const auto it = std::lower_bound(edges.begin(), edges.end(), std::pair{std::min(a, b), std::max(a, b)},
                                     [](const auto& e, const auto& key) { return e.first < key; });
    return it->second + static_cast<uint32_t>((a < b ? i : k - i) - 1);
  };
  std::vector<uint32_t> grid;  // (i, j) → vertex, row i holding j = 0 … k − i
  std::vector<size_t> row(static_cast<size_t>(k + 1));  // where row i starts in grid
  for (size_t t = 0; t < mesh.triangles.size(); t += 3) {
    const std::array<uint32_t, 3> c{mesh.triangles[t], mesh.triangles[t + 1], mesh.triangles[t + 2]};
    grid.clear();
    for (int64_t i = 0; i <= k; ++i) {
      row[static_cast<size_t>(i)] = grid.size();
      for (int64_t j = 0; j <= k - i; ++j) {  // a + i/k (b − a) + j/k (c − a)
        if (j == 0) grid.push_back(on_edge(c[0], c[1], i));
        else if (i == 0) grid.push_back(on_edge(c[0], c[2], j));
        else if (i + j == k) grid.push_back(on_edge(c[1], c[2], j));
        else grid.push_back(add(c, {double(k - i - j) / k, double(i) / k, double(j) / k}));
      }
    }
    auto at = [&](int64_t i, int64_t j) { return grid[row[static_cast<size_t>(i)] + static_cast<size_t>(j)]; };
    for (int64_t i = 0; i < k; ++i)
      for (int64_t j = 0; i + j < k; ++j) {
        out.cut.triangles.insert(out.cut.triangles.end(), {at(i, j), at(i + 1, j), at(i, j + 1)});
        if (i + j + 2 <= k) out.cut.triangles.insert(out.cut.triangles.end(), {at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)});
      }
  }
  out.mesh = &out.cut;
  out.vertex_top = vertex_top ? out.cut.vertex_top.data() : nullptr;
}

}  // namespace detail

inline Result<std::vector<uint8_t>> generation_glb(const Pipeline& pipeline, const Generation& g, const TriangleMesh& given,
                                                   const uint8_t* given_top, bool z_up) {
  if (Status s = validate_mesh(given); !s) return s.with_context("object mesh");
  detail::DisplayMesh display;
  detail::display_mesh(given, given_top, display);
  const TriangleMesh& mesh = *display.mesh;
  const uint8_t* vertex_top = display.vertex_top;
  const int64_t frames = g.frames;
  const Mat3 axes = z_up ? detail::z_up_to_y_up : Mat3{1, 0, 0, 0, 1, 0, 0, 0, 1};
  auto to_gltf = [&](const float* p, float* out) {
    const Vec3 q = rotate(axes, p);
    out[0] = q[0], out[1] = q[1], out[2] = q[2];
  };
  GltfScene scene;
  scene.frames = static_cast<int>(frames);
  scene.fps = static_cast<float>(pipeline.fps());

  const HandMotion* hands[2] = {&g.left, &g.right};
  for (int h = 0; h < 2; ++h) {
    if (!hands[h]->present) continue;
    const HandLayer& layer = pipeline.hand_layer(h == 1);
    GltfBody& body = scene.bodies.emplace_back();
    body.name = h == 0 ? "left_hand" : "right_hand";
    body.base_color = {0.86f, 0.63f, 0.52f, 1.f};
    body.roughness = 0.5f;
    body.triangles.assign(layer.faces().begin(), layer.faces().end());
    body.frame_positions.resize(hands[h]->vertices.values().size());
    for (size_t v = 0; v < body.frame_positions.size(); v += 3) to_gltf(hands[h]->vertices.data() + v, body.frame_positions.data() + v);
    body.positions.assign(body.frame_positions.begin(), body.frame_positions.begin() + 3 * layer.num_vertices());
  }

  // Object: one rigid part, or bottom + top for an articulated model.
  // The colours: where the hands touch it (touch.hpp, as contact.touch for the points).
  const ObjectConvention& convention = pipeline.object_convention();
  const std::vector<float> touch =
      hand_touch(convention, g.object_params.data(), frames,
                 {{hands[0]->present ? hands[0]->vertices.data() : nullptr, hands[1]->present ? hands[1]->vertices.data() : nullptr},
                  pipeline.hand_layer(true).num_vertices()},
                 mesh.vertices.data(), static_cast<int64_t>(mesh.vertex_count()), vertex_top);
  std::vector<float> colors(mesh.vertices.size());
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    const auto c = detail::heat(touch[v]);
    std::copy(c.begin(), c.end(), colors.begin() + 3 * v);
  }
  const bool split = convention.articulated && vertex_top;
  for (int part = 0; part < (split ? 2 : 1); ++part) {
    GltfBody& body = scene.bodies.emplace_back();
    body.name = !split ? "object" : part == 0 ? "object_bottom" : "object_top";
    std::vector<uint32_t> remap(mesh.vertex_count(), UINT32_MAX);
    for (size_t v = 0; v < mesh.vertex_count(); ++v) {
      if (split && (vertex_top[v] != 0) != (part == 1)) continue;
      remap[v] = static_cast<uint32_t>(body.positions.size() / 3);
      body.positions.insert(body.positions.end(), mesh.vertices.begin() + 3 * v, mesh.vertices.begin() + 3 * v + 3);
      if (!display.normals.empty()) body.normals.insert(body.normals.end(), display.normals.begin() + 3 * v, display.normals.begin() + 3 * v + 3);
      body.colors.insert(body.colors.end(), colors.begin() + 3 * v, colors.begin() + 3 * v + 3);
    }
    for (size_t t = 0; t < mesh.triangles.size(); t += 3) {
      const uint32_t a = remap[mesh.triangles[t]], b = remap[mesh.triangles[t + 1]], c = remap[mesh.triangles[t + 2]];
      if (a != UINT32_MAX && b != UINT32_MAX && c != UINT32_MAX) body.triangles.insert(body.triangles.end(), {a, b, c});
    }
    if (body.triangles.empty()) {
      scene.bodies.pop_back();  // a part without whole triangles (e.g. labels on a few vertices)
      continue;
    }
    for (int64_t f = 0; f < frames; ++f) {
      const float* pose = g.object_params.row(f);
      Mat3 r = convention.rotation_of(pose + 3);
      if (part == 1) {  // the release turns the top by (0, 0, −angle) about its own frame's z
        const float aa[3] = {0, 0, -pose[9]};
        r = matmul(r, axis_angle_to_matrix(aa));
      }
      const auto q = matrix_to_quaternion(matmul(matmul(axes, r), transpose(axes)));
      float t[3];
      to_gltf(pose, t);
      body.frame_translation.insert(body.frame_translation.end(), {t[0], t[1], t[2]});
      body.frame_rotation.insert(body.frame_rotation.end(), {float(q[0]), float(q[1]), float(q[2]), float(q[3])});
    }
    // Rest positions and normals in glTF axes: the node rotation then acts on them as R acts on the model's.
    for (std::vector<float>* values : {&body.positions, &body.normals})
      for (size_t k = 0; k < values->size(); k += 3) {
        const float p[3] = {(*values)[k], (*values)[k + 1], (*values)[k + 2]};
        to_gltf(p, values->data() + k);
      }
  }
  scene.generator = "text2hoi";
  return encode_glb(scene);
}

inline Result<std::vector<uint8_t>> generation_glb(const Model& model, const Generation& g, const ObjectInput& object) {
  Result<Pipeline::ObjectGeometry> geometry = model.pipeline().object_geometry(object, g.object_name);
  if (!geometry) return geometry.status();
  const bool z_up = model.pipeline().scene_frame().up == Axis::pos_z;
  if (object.mesh && !g.placement.identity())
    return generation_glb(model.pipeline(), g, g.placement.applied(*geometry->mesh), geometry->vertex_top, z_up);
  return generation_glb(model.pipeline(), g, *geometry->mesh, geometry->vertex_top, z_up);
}

inline std::string generation_json(const Pipeline& pipeline, const Generation& g, const GenerationInfo& info) {
  detail::JsonWriter j;
  auto rows = [&](const Tensor& t, int64_t width) {
    j.begin_array();
    for (int64_t r = 0; r < t.numel() / width; ++r) j.array(t.data() + r * width, static_cast<size_t>(width));
    j.end_array();
  };
  j.begin_object();
  j.key("prompt").value(info.prompt).key("seed").value(std::to_string(info.seed)).key("model").value(info.model);
  j.key("hand_type").value(hand_type_name(g.hand_type)).key("object_name").value(g.object_name);
  j.key("frames").value(g.frames).key("fps").value(pipeline.fps());
  j.key("units").value("metres; rot6d = first two rotation columns, row by row");
  j.key("timings_ms").begin_object().key("text").value(g.timings.text).key("object").value(g.timings.object);
  j.key("diffusion").value(g.timings.diffusion).key("refiner").value(g.timings.refiner).key("settle").value(g.timings.settle).key("hands").value(g.timings.hands);
  j.key("total").value(g.timings.total).end_object();
  j.key("precision").value(g.precision == Precision::bf16 ? "bf16" : "fp32");
  j.key("verb").value(verb_name(g.verb));
  if (!g.segments.empty()) {
    j.key("segments").begin_array();
    for (const Generation::Segment& seg : g.segments) {
      j.begin_object().key("prompt").value(seg.text).key("seed").value(std::to_string(seg.seed));
      j.key("first_frame").value(seg.first_frame).key("frames").value(seg.frames);
      j.key("hand_type").value(hand_type_name(seg.hand_type)).key("verb").value(verb_name(seg.verb)).end_object();
    }
    j.end_array();
  }
  j.key("object").begin_object().key("params");
  rows(g.object_params, g.object_params.cols());
  j.key("coarse");
  rows(g.object_coarse, g.object_coarse.cols());
  const Placement& p = g.placement;
  j.key("placement").begin_object().key("scale").value(p.scale);
  j.key("rotation").array(p.rotation.data(), p.rotation.size()).key("translation").array(p.translation.data(), p.translation.size());
  j.key("notice").value(p.notice).end_object();
  j.end_object();
  j.key("notices").begin_array();
  for (const std::string& n : g.notices) j.value(n);
  j.end_array();
  for (const auto& [side, hand] : {std::pair{"left", &g.left}, std::pair{"right", &g.right}}) {
    if (!hand->present) continue;
    j.key(side).begin_object().key("params");
    rows(hand->params, hand->params.cols());
    j.key("refined");
    rows(hand->refined, hand->refined.cols());
    j.key("coarse");
    rows(hand->coarse, hand->coarse.cols());
    j.key("holds").array(hand->holds).key("holds_lid").value(hand->holds_lid);
    j.key("joints");
    j.begin_array();
    const int64_t joints = hand->joints.shape()[1];
    for (int64_t f = 0; f < g.frames; ++f) {
      j.begin_array();
      for (int64_t k = 0; k < joints; ++k) j.array(hand->joints.data() + (f * joints + k) * 3, 3);
      j.end_array();
    }
    j.end_array().end_object();
  }
  j.key("contact").begin_object().key("points");
  rows(g.object_points, 3);
  j.key("probability").array(g.contact_probability.data(), g.contact_probability.values().size());
  j.key("contact").array(g.contact.data(), g.contact.values().size());
  j.key("touch").array(g.contact_touch.data(), g.contact_touch.values().size());
  j.end_object().end_object();
  return j.str();
}

}  // namespace t2h
