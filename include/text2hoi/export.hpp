// text2hoi/export.hpp — a Generation as files people open: an animated GLB (both hands,
// the object, the contact map as heat colours) and a JSON of every per-frame value.
//
//   t2h::Result<std::vector<uint8_t>> glb = t2h::generation_glb(*model, *g, options.object);
//   std::string json = t2h::generation_json(model->pipeline(), *g, info);
//
// GLB: the hands are deforming meshes (every frame exactly as the hand layer computed
// it), the object a rigid node per part (its pose per frame in the model's convention;
// an articulated object's top part is a second node turning about its hinge), with the
// contact probability of the nearest sampled point as vertex colour (blue = none,
// red = contact). Positions are metres in the model's frame; when the model's frame is
// z-up (metadata text2hoi.dataset.up_axis = "z") they are turned to glTF's +Y up.
// JSON: {"prompt", "seed", "model", "hand_type", "object_name", "frames", "fps", "timings_ms",
// "precision" ("fp32" | "bf16", as the denoiser ran), "verb", "object": {"params": [frames][9|10] (final: held), "coarse" (the sampler's), "placement": {"scale", "rotation" [9, row-major],
// "translation" [3], "notice"}: the caller's mesh as placed = scale · R · v + t (identity
// for a catalogue object)}, "notices": [sentences], "left"/"right": {"params" (final: settled),
// "refined" (the refiner's), "coarse" (the sampler's), "holds" [frames] (1 where it grips the
// object; [] with settling off), "holds_lid", "joints" (of params)},
// "contact": {"points": [N][3], "probability": [N], "contact": [N]}} — arrays row-major,
// frames first, as in pipeline.hpp.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "detail/json_writer.hpp"
#include "gltf.hpp"
#include "pipeline.hpp"
#include "rotation.hpp"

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

}  // namespace detail

inline Result<std::vector<uint8_t>> generation_glb(const Pipeline& pipeline, const Generation& g, const TriangleMesh& mesh,
                                                   const uint8_t* vertex_top, bool z_up) {
  if (Status s = validate_mesh(mesh); !s) return s.with_context("object mesh");
  const int64_t frames = g.frames, n = g.object_points.rows();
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
  const ObjectConvention& convention = pipeline.object_convention();
  std::vector<float> colors(mesh.vertices.size());
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    const float* p = mesh.vertices.data() + 3 * v;
    int64_t nearest = 0;
    float best = std::numeric_limits<float>::max();
    for (int64_t i = 0; i < n; ++i) {
      const float* q = g.object_points.row(i);
      const float d = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]);
      if (d < best) best = d, nearest = i;
    }
    const auto c = detail::heat(g.contact_probability.data()[nearest]);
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
      Mat3 r = rot6d_to_matrix(pose + 3);
      if (convention.rotation == ObjectRotation::transpose) r = transpose(r);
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
    // Rest positions in glTF axes: the node rotation then acts on them as R acts on the model's.
    for (size_t k = 0; k < body.positions.size(); k += 3) {
      const float p[3] = {body.positions[k], body.positions[k + 1], body.positions[k + 2]};
      to_gltf(p, body.positions.data() + k);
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
  j.end_object().end_object();
  return j.str();
}

}  // namespace t2h
