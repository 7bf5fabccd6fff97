// text2hoi/hand.hpp — the MANO hand layer: pose (and shape) → mesh vertices and joints.
//
// Usage — the release's hand vectors [translation (3) | rot6d (16 × 6)] of `frames` frames:
//
//   t2h::Result<t2h::HandLayer> right = t2h::HandLayer::load(file, "hand.right");
//   if (!right) return fail(right.status());
//   std::vector<float> verts(frames * right->num_vertices() * 3), joints(frames * right->num_output_joints() * 3);
//   t2h::Status s = right->forward(right->network_input(x_rhand, frames), verts.data(), joints.data());
//
// What it computes, per frame (MANO, as the release runs it: smplx.MANO with use_pca=False,
// zero betas, translation added after the layer, 5 fingertip vertices appended):
//
//   v_shaped = v_template + shapedirs · β                    (β shared by all frames; null = 0)
//   J        = J_regressor · v_shaped                        (rest joints, J × 3)
//   R_j      = the rotation of joint j; j = 0 is the global orientation
//   v_posed  = v_shaped + posedirs · [R_j − I for j = 1 … J−1, each row by row]
//   G_j      = G_parent(j) · [R_j | J_j − J_parent(j)]        (forward kinematics, G_0 = [R_0 | J_0])
//   v        = Σ_j weights[v, j] · G_j · [I | −J_j] · (v_posed, 1)   (linear blend skinning)
//   joints   = translations of G_j (J joints), then the vertices tip_vertices[k] → J + tips
//   both     += translation of the frame
//
// Pose input, one block per joint in joint order: rot6d (6 floats, the first two columns
// of R row by row, see rotation.hpp) or axis-angle (3 floats). Mean pose: unless
// flat_hand_mean, hands_mean (axis-angle of joints 1 … J−1) is added to each joint's
// axis-angle before Rodrigues — in axis-angle space, as smplx does. A rot6d pose is then
// first turned into axis-angle (principal logarithm), as the release does (rot6d →
// matrix → axis-angle → MANO). With a flat mean a rot6d pose goes straight to R; the
// release's detour through axis-angle returns the same R up to rounding.
// The release: flat mean for GRAB and H2O, the model's mean pose for ARCTIC.
//
// Cost: one GEMM [frames, 9(J−1)] × [9(J−1), 3V] for the pose blend shapes over all frames,
// then per frame a [V, J] × [J, 12] GEMM for the skinning transforms (forward with a
// VertexSubset: the subset's rows only). Scratch is allocated once per call, never per frame. forward() is const and keeps no state: safe to call
// from several threads at once.
//
// Weight file (tensor names under the prefix, e.g. "hand.right." / "hand.left."; each hand
// has its own model file, MANO_RIGHT.pkl / MANO_LEFT.pkl — see weights_tools/convert_mano.py):
//   v_template      [V, 3]
//   shapedirs       [V, 3, S]            shape blend shapes (S = num_betas)
//   posedirs        [3V, 9(J−1)]         pose blend shapes: row 3v + c, column 9(j−1) + 3a + b
//                                        multiplies (R_j − I)[a][b]; MANO's [V, 3, 135] as it is
//   J_regressor     [J, V]               dense
//   weights         [V, J]               skinning weights
//   hands_mean      [3(J−1)]             mean pose (axis-angle), used unless flat_hand_mean
//   faces           I32 [F, 3]
//   kintree_parents I32 [J]              parents[0] = −1, 0 <= parents[j] < j
//   tip_vertices    I32 [T]              appended joints, in order (MANO: 317 index, 445 middle,
//                                        673 pinky, 556 ring, 745 thumb)
// Metadata (shared by both hands): text2hoi.hand.num_vertices (V), .num_faces (F),
// .num_joints (J), .num_betas (S), .num_tips (T) — u32; text2hoi.hand.flat_hand_mean — bool.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ops.hpp"
#include "rotation.hpp"
#include "weights.hpp"

namespace t2h {

enum class PoseFormat { rot6d, axis_angle };

// A batch of frames for HandLayer::forward. Frame f's pose starts at pose + f * pose_stride
// (num_joints blocks of 6 or 3 floats), its translation at translation + f * translation_stride.
struct HandInput {
  const float* pose = nullptr;
  PoseFormat format = PoseFormat::rot6d;
  int64_t pose_stride = 0;               // 0 = packed: 6 or 3 floats per joint
  const float* translation = nullptr;    // null = no translation
  int64_t translation_stride = 0;        // 0 = packed: 3
  const float* betas = nullptr;          // num_betas shape coefficients for all frames; null = 0
  int64_t frames = 0;
};

class HandLayer {
 public:
  static Result<HandLayer> load(const WeightFile& file, const std::string& prefix = "hand.right");

  int64_t num_vertices() const { return num_vertices_; }
  int64_t num_faces() const { return static_cast<int64_t>(faces_.size() / 3); }
  int64_t num_joints() const { return num_joints_; }  // kinematic joints (MANO: 16)
  int64_t num_output_joints() const { return num_joints_ + static_cast<int64_t>(tips_.size()); }  // + tips (21)
  int64_t num_betas() const { return num_betas_; }
  bool flat_hand_mean() const { return flat_hand_mean_; }
  const std::vector<int64_t>& faces() const { return faces_; }  // [F, 3] row-major
  const std::vector<int64_t>& parents() const { return parents_; }
  const std::vector<int64_t>& tip_vertices() const { return tips_; }
  // Floats in one of the release's hand vectors: 3 + 6 · num_joints (99).
  int64_t network_features() const { return 3 + 6 * num_joints_; }

  // The release's hand vectors, rows of network_features() floats
  // [translation | rot6d of each joint], with zero betas.
  HandInput network_input(const float* x, int64_t frames) const;

  // vertices: frames × num_vertices × 3, joints: frames × num_output_joints × 3 (caller-sized).
  // Bad arguments (negative frames, null pointers, strides shorter than a frame) are an
  // invalid_argument Status and nothing is written.
  Status forward(const HandInput& in, float* vertices, float* joints) const;

  // A few vertices of many poses (settle.hpp's finger searches): forward's values of the
  // vertices in `subset` only, frames × subset.vertices.size() × 3, equal to forward's up
  // to rounding (the blend-shape GEMM runs over the subset's rows alone); no joints.
  struct VertexSubset {
    std::vector<int64_t> vertices;  // indices into 0 … V − 1
    FloatBuffer posedirs;           // [3·|subset|, 9(J−1)] their rows
    FloatBuffer weights;            // [|subset|, J]
  };
  VertexSubset vertex_subset(const std::vector<int64_t>& vertices) const;  // indices must be < V
  Status forward(const HandInput& in, const VertexSubset& subset, float* vertices) const;

 private:
  Mat3 joint_rotation(const float* pose, PoseFormat format, int64_t joint) const;
  Status check_input(const HandInput& in) const;
  // v_shaped [3V] and the rest joints [3J]; per frame the rotations [J × 9] and the pose
  // feature [9(J−1)]; the skinning transforms [J × 12] of one frame's rotations, its joint
  // positions into joints (3 per joint) when not null.
  void shape(const HandInput& in, float* v_shaped, float* rest) const;
  void pose_features(const HandInput& in, float* rot, float* feature) const;
  void skinning(const float* rot, const float* rest, float* global, float* skin, float* joints) const;

  TensorView v_template_, shapedirs_, posedirs_, j_regressor_, weights_, hands_mean_;
  std::vector<int64_t> faces_, parents_, tips_;
  int64_t num_vertices_ = 0, num_joints_ = 0, num_betas_ = 0;
  bool flat_hand_mean_ = true;
};

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

// An integer tensor through the StageLoader's first-error bookkeeping.
inline std::vector<int64_t> hand_ints(StageLoader& in, const std::string& name, const Shape& expected) {
  if (!in.ok()) return {};
  Result<std::vector<int64_t>> t = in.file().int_tensor(in.prefix() + "." + name, expected);
  if (!t) {
    in.fail(t.status());
    return {};
  }
  return std::move(*t);
}

// Fails unless every value lies in [0, limit).
inline void hand_check_indices(StageLoader& in, const std::string& name, const std::vector<int64_t>& values, int64_t limit) {
  for (size_t k = 0; k < values.size() && in.ok(); ++k)
    if (values[k] < 0 || values[k] >= limit)
      in.fail(Status(StatusCode::format_error, "tensor '" + in.prefix() + "." + name + "' element " + std::to_string(k) + " is " +
                                                   std::to_string(values[k]) + ", expected a vertex index in [0, " +
                                                   std::to_string(limit) + ")"));
}

// 3×4 rigid transforms [R | t], row-major (12 floats).
inline void compose_rigid(const float* a, const float* b, float* out) {
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c)
      out[4 * r + c] = a[4 * r] * b[c] + a[4 * r + 1] * b[4 + c] + a[4 * r + 2] * b[8 + c] + (c == 3 ? a[4 * r + 3] : 0.f);
  }
}

}  // namespace detail

inline Result<HandLayer> HandLayer::load(const WeightFile& file, const std::string& prefix) {
  StageLoader in(file, prefix);
  HandLayer h;
  const int64_t v = in.positive_int("text2hoi.hand.num_vertices");
  const int64_t f = in.positive_int("text2hoi.hand.num_faces");
  const int64_t j = in.positive_int("text2hoi.hand.num_joints");
  const int64_t s = in.positive_int("text2hoi.hand.num_betas");
  const int64_t t = in.positive_int("text2hoi.hand.num_tips");
  if (in.ok() && j < 2)
    in.fail(Status(StatusCode::format_error, "metadata 'text2hoi.hand.num_joints' is 1, expected at least 2 (a root and a child)"));
  if (in.ok()) {
    Result<bool> flat = file.get_bool("text2hoi.hand.flat_hand_mean");
    if (flat)
      h.flat_hand_mean_ = *flat;
    else
      in.fail(flat.status());
  }
  h.v_template_ = in.tensor("v_template", {v, 3});
  h.shapedirs_ = in.tensor("shapedirs", {v, 3, s});
  h.posedirs_ = in.tensor("posedirs", {3 * v, 9 * (j - 1)});
  h.j_regressor_ = in.tensor("J_regressor", {j, v});
  h.weights_ = in.tensor("weights", {v, j});
  h.hands_mean_ = in.tensor("hands_mean", {3 * (j - 1)});
  h.faces_ = detail::hand_ints(in, "faces", {f, 3});
  h.parents_ = detail::hand_ints(in, "kintree_parents", {j});
  h.tips_ = detail::hand_ints(in, "tip_vertices", {t});
  detail::hand_check_indices(in, "faces", h.faces_, v);
  detail::hand_check_indices(in, "tip_vertices", h.tips_, v);
  // Forward kinematics visits joints in index order, so a parent must come first.
  for (int64_t k = 0; k < j && in.ok(); ++k) {
    const int64_t p = h.parents_[static_cast<size_t>(k)];
    if (k == 0 ? p != -1 : (p < 0 || p >= k))
      in.fail(Status(StatusCode::format_error, "tensor '" + prefix + ".kintree_parents' gives joint " + std::to_string(k) +
                                                   " the parent " + std::to_string(p) + ", expected " +
                                                   (k == 0 ? std::string("-1 (the root)") : "a joint in [0, " + std::to_string(k) + ")")));
  }
  if (!in.ok()) return in.status();
  h.num_vertices_ = v;
  h.num_joints_ = j;
  h.num_betas_ = s;
  return h;
}

inline HandInput HandLayer::network_input(const float* x, int64_t frames) const {
  HandInput in;
  in.pose = x ? x + 3 : nullptr;
  in.pose_stride = network_features();
  in.translation = x;
  in.translation_stride = network_features();
  in.frames = frames;
  return in;
}

inline Mat3 HandLayer::joint_rotation(const float* pose, PoseFormat format, int64_t joint) const {
  const bool add_mean = !flat_hand_mean_ && joint > 0;
  if (format == PoseFormat::rot6d) {
    const Mat3 r = rot6d_to_matrix(pose + 6 * joint);
    if (!add_mean) return r;
    Vec3 aa = matrix_to_axis_angle(r);
    for (int c = 0; c < 3; ++c) aa[c] += hands_mean_.data[3 * (joint - 1) + c];
    return axis_angle_to_matrix(aa.data());
  }
  Vec3 aa{pose[3 * joint], pose[3 * joint + 1], pose[3 * joint + 2]};
  if (add_mean)
    for (int c = 0; c < 3; ++c) aa[c] += hands_mean_.data[3 * (joint - 1) + c];
  return axis_angle_to_matrix(aa.data());
}

inline Status HandLayer::check_input(const HandInput& in) const {
  const int64_t pose_width = (in.format == PoseFormat::rot6d ? 6 : 3) * num_joints_;
  const int64_t pose_stride = in.pose_stride ? in.pose_stride : pose_width;
  auto bad = [](const std::string& m) { return Status(StatusCode::invalid_argument, "hand layer: " + m); };
  if (in.frames < 0) return bad("frames is " + std::to_string(in.frames) + ", expected >= 0");
  if (in.frames == 0) return ok_status();
  if (!in.pose) return bad("the pose pointer is null");
  if (pose_stride < pose_width)
    return bad("pose_stride " + std::to_string(pose_stride) + " is shorter than one frame's pose (" + std::to_string(pose_width) +
               " floats for " + std::to_string(num_joints_) + " joints)");
  if (in.translation && in.translation_stride && in.translation_stride < 3)
    return bad("translation_stride " + std::to_string(in.translation_stride) + " is shorter than 3");
  return ok_status();
}

inline void HandLayer::shape(const HandInput& in, float* v_shaped, float* rest) const {
  const int64_t nv = num_vertices_;
  std::copy(v_template_.data, v_template_.data + 3 * nv, v_shaped);
  if (in.betas) gemm_nt(shapedirs_.data, in.betas, v_shaped, 3 * nv, 1, num_betas_, /*accumulate=*/true);
  gemm_nn(j_regressor_.data, v_shaped, rest, num_joints_, 3, nv);
}

inline void HandLayer::pose_features(const HandInput& in, float* rot, float* feature) const {
  const int64_t nj = num_joints_, nf = 9 * (nj - 1);
  const int64_t pose_stride = in.pose_stride ? in.pose_stride : (in.format == PoseFormat::rot6d ? 6 : 3) * nj;
  for (int64_t f = 0; f < in.frames; ++f) {
    const float* pose = in.pose + f * pose_stride;
    for (int64_t j = 0; j < nj; ++j) {
      const Mat3 r = joint_rotation(pose, in.format, j);
      std::copy(r.begin(), r.end(), rot + (f * nj + j) * 9);
      if (j > 0)
        for (int k = 0; k < 9; ++k) feature[f * nf + (j - 1) * 9 + k] = r[k] - (k % 4 == 0 ? 1.f : 0.f);
    }
  }
}

inline void HandLayer::skinning(const float* rot, const float* rest, float* global, float* skin, float* joints) const {
  for (int64_t j = 0; j < num_joints_; ++j) {
    const float* r = rot + j * 9;
    const int64_t p = parents_[static_cast<size_t>(j)];
    float local[12];
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) local[4 * a + b] = r[3 * a + b];
      local[4 * a + 3] = rest[3 * j + a] - (p >= 0 ? rest[3 * p + a] : 0.f);
    }
    float* g = global + 12 * j;
    if (p >= 0)
      detail::compose_rigid(global + 12 * p, local, g);
    else
      std::copy(local, local + 12, g);
    float* s = skin + 12 * j;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) s[4 * a + b] = g[4 * a + b];
      s[4 * a + 3] = g[4 * a + 3] - (g[4 * a] * rest[3 * j] + g[4 * a + 1] * rest[3 * j + 1] + g[4 * a + 2] * rest[3 * j + 2]);
      if (joints) joints[3 * j + a] = g[4 * a + 3];
    }
  }
}

namespace detail {

// out[v] = M_v · (out[v], 1) for count vertices, M_v the 3 × 4 rows of per_vertex[12 v …], then + t.
inline void apply_skin(const float* per_vertex, int64_t count, const float* t, float* out) {
  for (int64_t v = 0; v < count; ++v) {
    const float* m = per_vertex + 12 * v;
    float* o = out + 3 * v;
    const float x = o[0], y = o[1], z = o[2];
    for (int a = 0; a < 3; ++a) o[a] = m[4 * a] * x + m[4 * a + 1] * y + m[4 * a + 2] * z + m[4 * a + 3];
  }
  if (t)
    for (int64_t v = 0; v < count; ++v)
      for (int a = 0; a < 3; ++a) out[3 * v + a] += t[a];
}

}  // namespace detail

inline Status HandLayer::forward(const HandInput& in, float* vertices, float* joints) const {
  const int64_t nv = num_vertices_, nj = num_joints_, nout = num_output_joints(), frames = in.frames;
  const int64_t trans_stride = in.translation_stride ? in.translation_stride : 3;
  if (Status s = check_input(in); !s) return s;
  if (frames == 0) return ok_status();
  if (!vertices || !joints) return Status(StatusCode::invalid_argument, "hand layer: an output pointer is null");

  // Shape: v_shaped and the rest joints, once for all frames.
  const int64_t nf = 9 * (nj - 1);
  FloatBuffer scratch(static_cast<size_t>(3 * nv + 3 * nj + frames * (9 * nj + nf) + 24 * nj + 12 * nv));
  float* v_shaped = scratch.data();
  float* rest = v_shaped + 3 * nv;
  float* rot = rest + 3 * nj;              // frames × J × 9
  float* feature = rot + frames * 9 * nj;  // frames × 9(J−1)
  float* global = feature + frames * nf;   // J × 12: G_j
  float* skin = global + 12 * nj;          // J × 12: G_j · [I | −J_j]
  float* per_vertex = skin + 12 * nj;      // V × 12: Σ_j w_vj (G_j · [I | −J_j])
  shape(in, v_shaped, rest);

  // Pose blend shapes for all frames in one GEMM, written straight into the output.
  pose_features(in, rot, feature);
  gemm_nt(feature, posedirs_.data, vertices, frames, 3 * nv, nf);

  for (int64_t f = 0; f < frames; ++f) {
    float* vf = vertices + f * 3 * nv;
    float* jf = joints + f * 3 * nout;
    for (int64_t k = 0; k < 3 * nv; ++k) vf[k] += v_shaped[k];
    skinning(rot + f * nj * 9, rest, global, skin, jf);
    gemm_nn(weights_.data, skin, per_vertex, nv, 12, nj);
    const float* t = in.translation ? in.translation + f * trans_stride : nullptr;
    detail::apply_skin(per_vertex, nv, t, vf);
    if (t)
      for (int64_t j = 0; j < nj; ++j)
        for (int a = 0; a < 3; ++a) jf[3 * j + a] += t[a];
    for (size_t k = 0; k < tips_.size(); ++k)
      for (int a = 0; a < 3; ++a) jf[3 * (nj + static_cast<int64_t>(k)) + a] = vf[3 * tips_[k] + a];
  }
  return ok_status();
}

inline HandLayer::VertexSubset HandLayer::vertex_subset(const std::vector<int64_t>& vertices) const {
  VertexSubset s;
  s.vertices = vertices;
  const int64_t nf = 9 * (num_joints_ - 1);
  for (int64_t v : vertices) {
    T2H_ASSERT(v >= 0 && v < num_vertices_);
    s.posedirs.insert(s.posedirs.end(), posedirs_.data + 3 * v * nf, posedirs_.data + (3 * v + 3) * nf);
    s.weights.insert(s.weights.end(), weights_.data + v * num_joints_, weights_.data + (v + 1) * num_joints_);
  }
  return s;
}

inline Status HandLayer::forward(const HandInput& in, const VertexSubset& subset, float* vertices) const {
  const int64_t nv = num_vertices_, nj = num_joints_, ns = static_cast<int64_t>(subset.vertices.size()), frames = in.frames;
  const int64_t trans_stride = in.translation_stride ? in.translation_stride : 3;
  if (Status s = check_input(in); !s) return s;
  if (frames == 0 || ns == 0) return ok_status();
  if (!vertices) return Status(StatusCode::invalid_argument, "hand layer: the output pointer is null");
  const int64_t nf = 9 * (nj - 1);
  FloatBuffer scratch(static_cast<size_t>(3 * nv + 3 * nj + frames * (9 * nj + nf) + 24 * nj + 12 * ns));
  float* v_shaped = scratch.data();
  float* rest = v_shaped + 3 * nv;
  float* rot = rest + 3 * nj;
  float* feature = rot + frames * 9 * nj;
  float* global = feature + frames * nf;
  float* skin = global + 12 * nj;
  float* per_vertex = skin + 12 * nj;  // |subset| × 12
  shape(in, v_shaped, rest);
  pose_features(in, rot, feature);
  gemm_nt(feature, subset.posedirs.data(), vertices, frames, 3 * ns, nf);
  for (int64_t f = 0; f < frames; ++f) {
    float* vf = vertices + f * 3 * ns;
    for (int64_t i = 0; i < ns; ++i)
      for (int a = 0; a < 3; ++a) vf[3 * i + a] += v_shaped[3 * subset.vertices[static_cast<size_t>(i)] + a];
    skinning(rot + f * nj * 9, rest, global, skin, nullptr);
    gemm_nn(subset.weights.data(), skin, per_vertex, ns, 12, nj);
    detail::apply_skin(per_vertex, ns, in.translation ? in.translation + f * trans_stride : nullptr, vf);
  }
  return ok_status();
}

}  // namespace t2h
