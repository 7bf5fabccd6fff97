// text2hoi/hold.hpp — holding: the object moves only while a hand grips it, rests on the
// support otherwise, and a gripping hand moves rigidly with it.
//
//   t2h::HoldScene scene{&convention, &frame, &surface, points, n, point_top, &mesh, fps, L, {&left, &right}};
//   t2h::ObjectPath sampled = t2h::object_path(convention, object_params, L);
//   t2h::Result<t2h::HoldPlan> plan = t2h::plan_holds(scene, sampled, {left_params, right_params});
//   t2h::ObjectPath path = t2h::held_path(scene, *plan, sampled, shape);   // shape: a verb's motion (verb.hpp)
//   t2h::attach_hands(scene, *plan, sampled, path, {left_params, right_params});
//   t2h::write_object_path(convention, path, object_params);
//   // then settle.hpp with SettleInput::hold = the plan's masks
//
// Not a stage of the release, whose motion network puts the object where it will: the
// embedded default's object hangs in the air with no hand on it, or sinks into the table.
// Holding is geometry, no network and no random numbers, run after the refiner and before
// settling (GenerateOptions::settle switches both; off gives the release's output). It
// reads the network's motion as a plan — who is near the object when it must be held —
// and makes the motion consistent with it:
//
// 1. Must-hold frames (plan_holds): the sampled object is off the support (its lowest
//    point more than `lifted` above it) or moving (a point faster than hold_speed). The
//    support is SceneFrame::support_height, else the sampled object's lowest point on its
//    first frame. Each must-hold frame is held by every hand whose nearest vertex is within
//    `near` of the object, else by the nearest hand. Per hand, gaps of up to gap_frames are
//    closed and holds shorter than min_frames dropped (unless no other hand holds then). An
//    articulated object's hand holds its lid when the object point nearest to the hand's
//    nearest vertex, on the frame of its closest approach, is on the lid.
// 2. The object's path (held_path): spans of frames in which some hand holds the body (a
//    lid alone does not carry it). Outside them the object rests: where the previous span
//    left it, or, before the first, in its sampled first pose lowered or raised onto the
//    support (unless held from the first frame more than release_height above it and
//    HoldPlan::may_start_up). In a span it moves as the sampled object moves from the span's first frame
//    (its relative motion, smoothed over frames with σ = smooth_frames, applied to the pose
//    it rests in: the network's object may jump 10 cm in a frame). A verb's motion (verb.hpp) is
//    then added to each span. A span that ends before the last frame ends with the
//    object on the support: when it is within release_height of it, its last settle_frames
//    lower it onto the support and turn it back to the span's first rotation (minimum jerk);
//    otherwise the hands that hold it at the end keep holding to the last frame. No frame
//    leaves the object below the support: it is raised by what it sinks. The lid turns
//    only while a hand holds it.
// 3. The hands (attach_hands): for each run of frames a hand holds, the frame of its run
//    where it is nearest to the sampled object gives its grip, the hand's pose relative to
//    the object (or the lid) then; the grip is moved onto the surface (its nearest vertex
//    grip_depth in, along the surface's normal, three times) and, when too few fingertips
//    are near the surface for settling to close them on it, turned about the contact
//    point to where most are (detail::GripSearch), and on every frame of the run
//    the hand is that grip on the object's path: rigidly carried. Over reach_frames before
//    a run the hand goes from its own path to the grip, and over as many after it back
//    (minimum jerk in translation, slerp of every joint's rotation).
// Settling then curls the fingers onto the surface on the held frames (settle.hpp).
// Everything is double precision; the result depends on nothing but its inputs.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "geometry.hpp"
#include "hand.hpp"
#include "mesh_io.hpp"
#include "parallel.hpp"
#include "placement.hpp"
#include "rotation.hpp"
#include "settle.hpp"
#include "status.hpp"

namespace t2h {

struct HoldOptions {
  double near = 0.05;            // m: a hand this near a must-hold object holds it
  double lifted = 0.03;          // m above the support: the object must be held (the default's objects hover 1–2 cm)
  double hold_speed = 0.03;      // m/s: an object point faster than this must be held
  int gap_frames = 12;           // a hand's shorter gaps in holding are closed
  int min_frames = 6;            // a hand's shorter holds are dropped
  int reach_frames = 18;         // the reach to a grip, and back from it
  int settle_frames = 12;        // a release's lowering onto the support
  double release_height = 0.03;  // m: an object this near the support at a release is put on it
  double grip_depth = 0.0015;    // m: a grip's nearest vertex this deep (settle.hpp's)
  double smooth_frames = 3;      // σ of the smoothing of the sampled motion in a span (frames)
};

using Mat3d = std::array<double, 9>;  // row-major

// x ↦ r x + t.
struct RigidPose {
  Mat3d r{1, 0, 0, 0, 1, 0, 0, 0, 1};
  Vec3d t{0, 0, 0};
};

// The object's motion: its pose (object frame → world, the convention applied) and the lid's
// angle per frame.
struct ObjectPath {
  std::vector<RigidPose> pose;
  std::vector<double> angle;
  int64_t frames() const { return static_cast<int64_t>(pose.size()); }
};

struct HoldScene {
  const ObjectConvention* convention = nullptr;
  const SceneFrame* frame = nullptr;
  const ObjectSurface* surface = nullptr;
  const float* points = nullptr;  // [count, 3] the sampled object points, object frame
  int64_t count = 0;
  const uint8_t* point_top = nullptr;  // [count] or null
  const TriangleMesh* mesh = nullptr;  // the object's mesh (its lowest point)
  double fps = 30;
  int64_t frames = 0;
  std::array<const HandLayer*, 2> layers{};  // left, right
};

// Frames [first, last] in which some hand holds the object's body (lid = false) or its lid.
struct HoldSpan {
  int64_t first = 0, last = 0;
  bool lid = false;
  bool release = false;  // it ends before the last frame: the object is to be let go there
};

struct HoldPlan {
  std::array<std::vector<uint8_t>, 2> hold;  // per hand (left, right): [frames], 1 = grips
  std::array<bool, 2> lid{};                 // the hand's grip is on the lid
  std::array<std::vector<double>, 2> gap;    // per hand: [frames] nearest vertex to the sampled object (m)
  double support = 0;                        // the support's height along up (m)
  Vec3d up{0, 0, 1};
  bool may_start_up = true;                  // false: the object starts on the support (verb.hpp: all but put down)
};

ObjectPath object_path(const ObjectConvention& convention, const float* object_params, int64_t frames);
void write_object_path(const ObjectConvention& convention, const ObjectPath& path, float* object_params);
// The height along up of the lowest point of the object posed by `pose` (its mesh's
// extreme vertices in 256 directions; the lid is not turned).
class LowestPoint {
 public:
  LowestPoint(const TriangleMesh& mesh, const Vec3d& up);
  double operator()(const RigidPose& pose) const;

 private:
  std::vector<Vec3d> candidates_;
  Vec3d up_;
};

Result<HoldPlan> plan_holds(const HoldScene& scene, const ObjectPath& sampled, std::array<const float*, 2> hands,
                            const HoldOptions& options = {});
// A verb's motion added to a span of the path (verb.hpp); may be empty.
using SpanShape = std::function<void(const HoldSpan& span, ObjectPath& path)>;
ObjectPath held_path(const HoldScene& scene, HoldPlan& plan, const ObjectPath& sampled, const SpanShape& shape,
                     const HoldOptions& options = {});
Status attach_hands(const HoldScene& scene, const HoldPlan& plan, const ObjectPath& sampled, const ObjectPath& path,
                    std::array<float*, 2> hands, const HoldOptions& options = {});

// Spans of `plan` (body spans, then lid spans, each in frame order).
std::vector<HoldSpan> hold_spans(const HoldPlan& plan, int64_t frames);

// Rigid-motion helpers the verbs use.
RigidPose compose(const RigidPose& a, const RigidPose& b);  // a ∘ b
RigidPose inverse(const RigidPose& a);
Mat3d rotation_about(const Vec3d& unit_axis, double angle);
// The pose turned by `r` about the world point `pivot`, then moved by `move`.
RigidPose turned(const RigidPose& pose, const Mat3d& r, const Vec3d& pivot, const Vec3d& move = {0, 0, 0});
Vec3d pose_point(const RigidPose& p, const Vec3d& x);
inline double min_jerk(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

inline Mat3d mat_mul(const Mat3d& a, const Mat3d& b) {
  Mat3d c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
  return c;
}
inline Mat3d mat_transpose(const Mat3d& a) { return {a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]}; }
inline Vec3d mat_apply(const Mat3d& a, const Vec3d& x) {
  return {a[0] * x[0] + a[1] * x[1] + a[2] * x[2], a[3] * x[0] + a[4] * x[1] + a[5] * x[2], a[6] * x[0] + a[7] * x[1] + a[8] * x[2]};
}
inline Mat3d to_double(const Mat3& m) {
  Mat3d d{};
  for (int i = 0; i < 9; ++i) d[i] = m[i];
  return d;
}
inline Mat3 to_float(const Mat3d& m) {
  Mat3 f{};
  for (int i = 0; i < 9; ++i) f[i] = static_cast<float>(m[i]);
  return f;
}

// Unit quaternion (w, x, y, z) of a rotation matrix and back (Shepperd).
inline std::array<double, 4> quat_of(const Mat3d& r) {
  const double tr = r[0] + r[4] + r[8];
  std::array<double, 4> q{};
  if (tr >= r[0] && tr >= r[4] && tr >= r[8]) {
    const double s = std::sqrt(1 + tr) * 2;
    q = {s / 4, (r[7] - r[5]) / s, (r[2] - r[6]) / s, (r[3] - r[1]) / s};
  } else if (r[0] >= r[4] && r[0] >= r[8]) {
    const double s = std::sqrt(1 + r[0] - r[4] - r[8]) * 2;
    q = {(r[7] - r[5]) / s, s / 4, (r[1] + r[3]) / s, (r[2] + r[6]) / s};
  } else if (r[4] >= r[8]) {
    const double s = std::sqrt(1 + r[4] - r[0] - r[8]) * 2;
    q = {(r[2] - r[6]) / s, (r[1] + r[3]) / s, s / 4, (r[5] + r[7]) / s};
  } else {
    const double s = std::sqrt(1 + r[8] - r[0] - r[4]) * 2;
    q = {(r[3] - r[1]) / s, (r[2] + r[6]) / s, (r[5] + r[7]) / s, s / 4};
  }
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (double& v : q) v /= n;
  return q;
}
inline Mat3d mat_of(const std::array<double, 4>& q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  return {1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), 2 * (x * y + z * w), 1 - 2 * (x * x + z * z),
          2 * (y * z - x * w),     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)};
}
inline Mat3d slerp(const Mat3d& a, const Mat3d& b, double s) {
  std::array<double, 4> p = quat_of(a), q = quat_of(b);
  double c = p[0] * q[0] + p[1] * q[1] + p[2] * q[2] + p[3] * q[3];
  if (c < 0) {
    for (double& v : q) v = -v;
    c = -c;
  }
  std::array<double, 4> out{};
  if (c > 0.9995) {
    for (int i = 0; i < 4; ++i) out[i] = p[i] + s * (q[i] - p[i]);
  } else {
    const double theta = std::acos(std::min(c, 1.0)), sa = std::sin((1 - s) * theta) / std::sin(theta), sb = std::sin(s * theta) / std::sin(theta);
    for (int i = 0; i < 4; ++i) out[i] = sa * p[i] + sb * q[i];
  }
  const double n = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
  for (double& v : out) v /= n;
  return mat_of(out);
}

// The lid's turn (geometry.hpp): a top-part point turned by −angle about +z.
inline RigidPose lid_turn(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {{c, s, 0, -s, c, 0, 0, 0, 1}, {0, 0, 0}};
}

inline Vec3d axis_vector3(Axis a) {
  const std::array<double, 3> v = axis_vector(a);
  return {v[0], v[1], v[2]};
}

// The hand's rigid pose from its vector x = [t | rot6d of joint 0 | …]: x_world = R0 (x − J0) + J0 + t.
inline RigidPose hand_pose(const float* x, const Vec3d& j0) {
  RigidPose p;
  p.r = to_double(rot6d_to_matrix(x + 3));
  const Vec3d rj = mat_apply(p.r, j0);
  for (int d = 0; d < 3; ++d) p.t[d] = j0[d] + x[d] - rj[d];
  return p;
}
inline void set_hand_pose(const RigidPose& p, const Vec3d& j0, float* x) {
  matrix_to_rot6d(to_float(p.r), x + 3);
  const Vec3d rj = mat_apply(p.r, j0);
  for (int d = 0; d < 3; ++d) x[d] = static_cast<float>(p.t[d] - j0[d] + rj[d]);
}

inline Vec3d rest_root(const HandLayer& layer) {
  const int64_t width = layer.network_features();
  std::vector<float> rest(static_cast<size_t>(width), 0.f);
  for (int64_t j = 0; j < layer.num_joints(); ++j) rest[static_cast<size_t>(3 + 6 * j)] = rest[static_cast<size_t>(3 + 6 * j + 3)] = 1.f;
  std::vector<float> verts(static_cast<size_t>(layer.num_vertices() * 3)), joints(static_cast<size_t>(layer.num_output_joints() * 3));
  if (!layer.forward(layer.network_input(rest.data(), 1), verts.data(), joints.data())) return {0, 0, 0};
  return {joints[0], joints[1], joints[2]};
}

inline ObjectFrames as_frames(const ObjectPath& path) {
  ObjectFrames o;
  for (int64_t f = 0; f < path.frames(); ++f) {
    o.rotation.push_back(to_float(path.pose[static_cast<size_t>(f)].r));
    o.translation.push_back(path.pose[static_cast<size_t>(f)].t);
    o.angle.push_back(path.angle[static_cast<size_t>(f)]);
  }
  return o;
}

// The poses of frames first … last of `path` smoothed over frames (Gaussian, σ = sigma,
// radius ⌊3σ + 0.5⌋, edges repeated): translations averaged, rotations as the normalised
// average of their (sign-aligned) quaternions. The network's object may jump centimetres
// from one frame to the next; a hand cannot carry it so.
inline std::vector<RigidPose> smoothed(const ObjectPath& path, int64_t first, int64_t last, double sigma) {
  std::vector<RigidPose> out(path.pose.begin() + first, path.pose.begin() + last + 1);
  const int64_t n = last - first + 1, r = static_cast<int64_t>(3 * sigma + 0.5);
  if (sigma <= 0 || n < 2) return out;
  std::vector<std::array<double, 4>> q(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    q[static_cast<size_t>(i)] = quat_of(out[static_cast<size_t>(i)].r);
    const auto& p = q[static_cast<size_t>(i > 0 ? i - 1 : 0)];
    if (i > 0 && p[0] * q[static_cast<size_t>(i)][0] + p[1] * q[static_cast<size_t>(i)][1] + p[2] * q[static_cast<size_t>(i)][2] + p[3] * q[static_cast<size_t>(i)][3] < 0)
      for (double& v : q[static_cast<size_t>(i)]) v = -v;
  }
  const std::vector<RigidPose> in = out;
  for (int64_t i = 0; i < n; ++i) {
    std::array<double, 4> qs{};
    Vec3d t{0, 0, 0};
    double total = 0;
    for (int64_t j = -r; j <= r; ++j) {
      const double w = std::exp(-0.5 * (j / sigma) * (j / sigma));
      const size_t at = static_cast<size_t>(std::clamp<int64_t>(i + j, 0, n - 1));
      for (int c = 0; c < 4; ++c) qs[c] += w * q[at][c];
      for (int c = 0; c < 3; ++c) t[c] += w * in[at].t[c];
      total += w;
    }
    const double norm = std::sqrt(qs[0] * qs[0] + qs[1] * qs[1] + qs[2] * qs[2] + qs[3] * qs[3]);
    for (double& v : qs) v /= norm;
    out[static_cast<size_t>(i)].r = mat_of(qs);
    for (int c = 0; c < 3; ++c) out[static_cast<size_t>(i)].t[c] = t[c] / total;
  }
  return out;
}

// Runs [first, last] of nonzero values.
inline std::vector<std::pair<int64_t, int64_t>> runs(const std::vector<uint8_t>& mask) {
  std::vector<std::pair<int64_t, int64_t>> out;
  const int64_t n = static_cast<int64_t>(mask.size());
  for (int64_t f = 0; f < n; ++f) {
    if (!mask[static_cast<size_t>(f)]) continue;
    int64_t g = f;
    while (g + 1 < n && mask[static_cast<size_t>(g + 1)]) ++g;
    out.push_back({f, g});
    f = g;
  }
  return out;
}

}  // namespace detail

inline RigidPose compose(const RigidPose& a, const RigidPose& b) {
  RigidPose c;
  c.r = detail::mat_mul(a.r, b.r);
  const Vec3d bt = detail::mat_apply(a.r, b.t);
  for (int d = 0; d < 3; ++d) c.t[d] = bt[d] + a.t[d];
  return c;
}

inline RigidPose inverse(const RigidPose& a) {
  RigidPose i;
  i.r = detail::mat_transpose(a.r);
  const Vec3d t = detail::mat_apply(i.r, a.t);
  for (int d = 0; d < 3; ++d) i.t[d] = -t[d];
  return i;
}

inline Vec3d pose_point(const RigidPose& p, const Vec3d& x) {
  const Vec3d y = detail::mat_apply(p.r, x);
  return {y[0] + p.t[0], y[1] + p.t[1], y[2] + p.t[2]};
}

inline Mat3d rotation_about(const Vec3d& k, double angle) {
  const double c = std::cos(angle), s = std::sin(angle), t = 1 - c;
  return {t * k[0] * k[0] + c,        t * k[0] * k[1] - s * k[2], t * k[0] * k[2] + s * k[1],
          t * k[0] * k[1] + s * k[2], t * k[1] * k[1] + c,        t * k[1] * k[2] - s * k[0],
          t * k[0] * k[2] - s * k[1], t * k[1] * k[2] + s * k[0], t * k[2] * k[2] + c};
}

inline RigidPose turned(const RigidPose& pose, const Mat3d& r, const Vec3d& pivot, const Vec3d& move) {
  RigidPose out;
  out.r = detail::mat_mul(r, pose.r);
  const Vec3d d = detail::mat_apply(r, detail::sub(pose.t, pivot));
  for (int k = 0; k < 3; ++k) out.t[k] = d[k] + pivot[k] + move[k];
  return out;
}

inline ObjectPath object_path(const ObjectConvention& convention, const float* object_params, int64_t frames) {
  ObjectPath path;
  const int64_t width = convention.pose_size();
  for (int64_t f = 0; f < frames; ++f) {
    const float* x = object_params + f * width;
    path.pose.push_back({detail::to_double(convention.rotation_of(x + 3)), {x[0], x[1], x[2]}});
    path.angle.push_back(convention.articulated ? x[9] : 0.0);
  }
  return path;
}

inline void write_object_path(const ObjectConvention& convention, const ObjectPath& path, float* object_params) {
  const int64_t width = convention.pose_size();
  for (int64_t f = 0; f < path.frames(); ++f) {
    float* x = object_params + f * width;
    const RigidPose& p = path.pose[static_cast<size_t>(f)];
    for (int d = 0; d < 3; ++d) x[d] = static_cast<float>(p.t[d]);
    const std::array<float, 6> r6 = convention.rot6d_of(detail::to_float(p.r));
    std::copy(r6.begin(), r6.end(), x + 3);
    if (convention.articulated) x[9] = static_cast<float>(path.angle[static_cast<size_t>(f)]);
  }
}

inline LowestPoint::LowestPoint(const TriangleMesh& mesh, const Vec3d& up) : up_(up) {
  // The vertex farthest along each of 256 directions (a Fibonacci sphere, 0.22 rad apart):
  // the lowest point under any rotation is within 1 − cos 0.11 (0.6 %) of the object's radius
  // of theirs, a few tenths of a millimetre for a hand-sized object.
  const int64_t nv = static_cast<int64_t>(mesh.vertex_count());
  std::vector<uint8_t> chosen(static_cast<size_t>(nv), 0);
  constexpr int64_t directions = 256;
  std::vector<int64_t> arg(directions, 0);
  detail::parallel_for(directions, [&](int64_t i) {
    const double z = 1 - (2 * i + 1) / double(directions), r = std::sqrt(1 - z * z), phi = double(i) * 2.399963229728653;
    const double dx = r * std::cos(phi), dy = r * std::sin(phi);
    double best = -HUGE_VAL;
    for (int64_t v = 0; v < nv; ++v) {
      const float* p = &mesh.vertices[static_cast<size_t>(3 * v)];
      const double d = dx * p[0] + dy * p[1] + z * p[2];
      if (d > best) best = d, arg[static_cast<size_t>(i)] = v;
    }
  });
  for (int64_t i = 0; i < directions && nv; ++i) chosen[static_cast<size_t>(arg[static_cast<size_t>(i)])] = 1;
  for (size_t v = 0; v < chosen.size(); ++v)
    if (chosen[v]) candidates_.push_back({mesh.vertices[3 * v], mesh.vertices[3 * v + 1], mesh.vertices[3 * v + 2]});
}

inline double LowestPoint::operator()(const RigidPose& pose) const {
  double low = HUGE_VAL;
  for (const Vec3d& c : candidates_) low = std::min(low, detail::dot(up_, pose_point(pose, c)));
  return low;
}

inline std::vector<HoldSpan> hold_spans(const HoldPlan& plan, int64_t frames) {
  std::vector<HoldSpan> spans;
  for (int lid = 0; lid < 2; ++lid) {
    std::vector<uint8_t> held(static_cast<size_t>(frames), 0);
    for (int h = 0; h < 2; ++h)
      if (!plan.hold[static_cast<size_t>(h)].empty() && plan.lid[static_cast<size_t>(h)] == (lid == 1))
        for (int64_t f = 0; f < frames; ++f) held[static_cast<size_t>(f)] |= plan.hold[static_cast<size_t>(h)][static_cast<size_t>(f)];
    for (const auto& [a, b] : detail::runs(held)) spans.push_back({a, b, lid == 1, b < frames - 1});
  }
  return spans;
}

inline Result<HoldPlan> plan_holds(const HoldScene& scene, const ObjectPath& sampled, std::array<const float*, 2> hands,
                                   const HoldOptions& options) {
  const int64_t L = scene.frames, n = scene.count;
  if (!scene.convention || !scene.frame || !scene.surface || !scene.points || !scene.mesh || L < 1 || n < 1 || sampled.frames() != L)
    return Status(StatusCode::invalid_argument, "holding: a missing input");
  HoldPlan plan;
  plan.up = detail::axis_vector3(scene.frame->up);
  const LowestPoint lowest(*scene.mesh, plan.up);
  plan.support = scene.frame->support_height ? *scene.frame->support_height : lowest(sampled.pose[0]);

  // Must-hold frames: off the support, or a point moving faster than hold_speed.
  std::vector<float> posed(static_cast<size_t>(L * n * 3));
  for (int64_t f = 0; f < L; ++f) {
    const RigidPose& p = sampled.pose[static_cast<size_t>(f)];
    const double angle = sampled.angle[static_cast<size_t>(f)];
    for (int64_t i = 0; i < n; ++i) {
      Vec3d q{scene.points[3 * i], scene.points[3 * i + 1], scene.points[3 * i + 2]};
      if (scene.point_top && scene.point_top[i]) q = detail::mat_apply(detail::lid_turn(angle).r, q);
      const Vec3d w = pose_point(p, q);
      for (int d = 0; d < 3; ++d) posed[static_cast<size_t>((f * n + i) * 3 + d)] = static_cast<float>(w[d]);
    }
  }
  std::vector<uint8_t> must(static_cast<size_t>(L), 0);
  for (int64_t f = 0; f < L; ++f) {
    const int64_t a = std::max<int64_t>(f - 1, 0), b = std::min<int64_t>(f + 1, L - 1);
    double fastest = 0;
    for (int64_t i = 0; i < n && b > a; ++i) {
      double s = 0;
      for (int d = 0; d < 3; ++d) {
        const double v = (double(posed[static_cast<size_t>((b * n + i) * 3 + d)]) - posed[static_cast<size_t>((a * n + i) * 3 + d)]) / double(b - a);
        s += v * v;
      }
      fastest = std::max(fastest, s);
    }
    must[static_cast<size_t>(f)] = lowest(sampled.pose[static_cast<size_t>(f)]) > plan.support + options.lifted ||
                                   std::sqrt(fastest) * scene.fps > options.hold_speed;
  }

  // Each hand's nearest vertex to the sampled object, per frame.
  const detail::ObjectFrames o = detail::as_frames(sampled);
  std::array<std::vector<float>, 2> verts;
  for (int h = 0; h < 2; ++h) {
    if (!hands[static_cast<size_t>(h)]) continue;
    const HandLayer& layer = *scene.layers[static_cast<size_t>(h)];
    if (Status s = detail::forward_hand(layer, hands[static_cast<size_t>(h)], L, verts[static_cast<size_t>(h)]); !s) return s;
    std::vector<double>& gap = plan.gap[static_cast<size_t>(h)];
    gap.assign(static_cast<size_t>(L), 0.0);
    const int64_t nv = layer.num_vertices();
    detail::parallel_for(L, [&](int64_t f) {
      gap[static_cast<size_t>(f)] =
          detail::nearest_vertex(*scene.surface, o, f, verts[static_cast<size_t>(h)].data() + f * nv * 3, nv, nullptr, 1.0).distance;
    });
    plan.hold[static_cast<size_t>(h)].assign(static_cast<size_t>(L), 0);
  }
  for (int64_t f = 0; f < L; ++f) {
    if (!must[static_cast<size_t>(f)]) continue;
    int nearest = -1;
    bool any = false;
    for (int h = 0; h < 2; ++h) {
      if (!hands[static_cast<size_t>(h)]) continue;
      const double g = plan.gap[static_cast<size_t>(h)][static_cast<size_t>(f)];
      if (g < options.near) plan.hold[static_cast<size_t>(h)][static_cast<size_t>(f)] = 1, any = true;
      if (nearest < 0 || g < plan.gap[static_cast<size_t>(nearest)][static_cast<size_t>(f)]) nearest = h;
    }
    if (!any && nearest >= 0) plan.hold[static_cast<size_t>(nearest)][static_cast<size_t>(f)] = 1;
  }
  // Close short gaps, drop short holds another hand covers.
  for (int h = 0; h < 2; ++h) {
    std::vector<uint8_t>& m = plan.hold[static_cast<size_t>(h)];
    if (m.empty()) continue;
    const auto r = detail::runs(m);
    for (size_t k = 1; k < r.size(); ++k)
      if (r[k].first - r[k - 1].second - 1 <= options.gap_frames)
        std::fill(m.begin() + r[k - 1].second + 1, m.begin() + r[k].first, uint8_t(1));
  }
  for (int h = 0; h < 2; ++h) {
    std::vector<uint8_t>& m = plan.hold[static_cast<size_t>(h)];
    const std::vector<uint8_t>& other = plan.hold[static_cast<size_t>(1 - h)];
    for (const auto& [a, b] : detail::runs(m)) {
      if (b - a + 1 >= options.min_frames) continue;
      bool covered = true;
      for (int64_t f = a; f <= b; ++f) covered = covered && (!must[static_cast<size_t>(f)] || (!other.empty() && other[static_cast<size_t>(f)]));
      if (covered) std::fill(m.begin() + a, m.begin() + b + 1, uint8_t(0));
    }
  }
  // Lid grips: the object point nearest to the hand's nearest vertex at its closest approach.
  if (scene.convention->articulated && scene.point_top) {
    for (int h = 0; h < 2; ++h) {
      if (plan.hold[static_cast<size_t>(h)].empty()) continue;
      const auto& gap = plan.gap[static_cast<size_t>(h)];
      const int64_t k = std::min_element(gap.begin(), gap.end()) - gap.begin();
      const HandLayer& layer = *scene.layers[static_cast<size_t>(h)];
      const float* v = verts[static_cast<size_t>(h)].data() + k * layer.num_vertices() * 3;
      double best = HUGE_VAL;
      int64_t point = 0;
      for (int64_t u = 0; u < layer.num_vertices(); ++u)
        for (int64_t i = 0; i < n; ++i) {
          double d = 0;
          for (int c = 0; c < 3; ++c) d += std::pow(double(v[3 * u + c]) - posed[static_cast<size_t>((k * n + i) * 3 + c)], 2);
          if (d < best) best = d, point = i;
        }
      plan.lid[static_cast<size_t>(h)] = scene.point_top[point] != 0;
    }
  }
  return plan;
}

inline ObjectPath held_path(const HoldScene& scene, HoldPlan& plan, const ObjectPath& sampled, const SpanShape& shape,
                            const HoldOptions& options) {
  const int64_t L = scene.frames;
  const LowestPoint lowest(*scene.mesh, plan.up);
  auto onto_support = [&](RigidPose p) {
    const double by = plan.support - lowest(p);
    for (int d = 0; d < 3; ++d) p.t[d] += by * plan.up[d];
    return p;
  };
  auto raise_above_support = [&](RigidPose& p) {
    const double by = plan.support - lowest(p);
    if (by > 0)
      for (int d = 0; d < 3; ++d) p.t[d] += by * plan.up[d];
  };
  ObjectPath path = sampled;
  std::vector<HoldSpan> spans = hold_spans(plan, L);
  std::vector<HoldSpan> body;
  for (const HoldSpan& s : spans)
    if (!s.lid) body.push_back(s);

  // The body: at rest between spans, moved as the sampled object moves within them.
  // It starts on the support unless it is held up in the air from the first frame.
  const bool starts_up = plan.may_start_up && !body.empty() && body[0].first == 0 &&
                         lowest(sampled.pose[0]) - plan.support > options.release_height;
  RigidPose rest = starts_up ? sampled.pose[0] : onto_support(sampled.pose[0]);
  raise_above_support(rest);
  int64_t f = 0;
  for (size_t k = 0; k <= body.size(); ++k) {
    const int64_t until = k < body.size() ? body[k].first : L;
    for (; f < until; ++f) path.pose[static_cast<size_t>(f)] = rest;
    if (k == body.size()) break;
    HoldSpan& span = body[k];
    const std::vector<RigidPose> smooth = detail::smoothed(sampled, span.first, span.last, options.smooth_frames);
    const RigidPose from = compose(rest, inverse(smooth.front()));
    for (f = span.first; f <= span.last; ++f) path.pose[static_cast<size_t>(f)] = compose(from, smooth[static_cast<size_t>(f - span.first)]);
    if (shape) shape(span, path);
    for (f = span.first; f <= span.last; ++f) raise_above_support(path.pose[static_cast<size_t>(f)]);
    if (span.release) {
      const RigidPose end = path.pose[static_cast<size_t>(span.last)];
      if (lowest(end) - plan.support <= options.release_height) {
        // Put down: lowered onto the support and turned upright over the span's last frames.
        const int64_t n = std::min<int64_t>(options.settle_frames, (span.last - span.first) / 2 + 1);
        RigidPose down = end;
        down.r = path.pose[static_cast<size_t>(span.first)].r;
        down = onto_support(down);
        for (int64_t g = span.last - n + 1; g <= span.last; ++g) {
          const double s = min_jerk(double(g - (span.last - n)) / double(n));
          RigidPose& p = path.pose[static_cast<size_t>(g)];
          p.r = detail::slerp(p.r, down.r, s);
          for (int d = 0; d < 3; ++d) p.t[d] += s * (down.t[d] - p.t[d]);
        }
        rest = path.pose[static_cast<size_t>(span.last)];
        f = span.last + 1;
        continue;
      }
      // Not near the support: the hands holding at the end keep holding to the last frame,
      // the object going on as the sampled one does from there.
      for (int h = 0; h < 2; ++h) {
        std::vector<uint8_t>& m = plan.hold[static_cast<size_t>(h)];
        if (!m.empty() && !plan.lid[static_cast<size_t>(h)] && m[static_cast<size_t>(span.last)])
          std::fill(m.begin() + span.last, m.end(), uint8_t(1));
      }
      const RigidPose on = compose(end, inverse(sampled.pose[static_cast<size_t>(span.last)]));
      for (f = span.last + 1; f < L; ++f) {
        path.pose[static_cast<size_t>(f)] = compose(on, sampled.pose[static_cast<size_t>(f)]);
        raise_above_support(path.pose[static_cast<size_t>(f)]);
      }
      break;  // later spans are inside the extended one
    }
    f = span.last + 1;
  }

  // The lid: it turns only while a hand holds it (as sampled, then the verb's motion), and
  // stays where it was left.
  std::vector<uint8_t> lid_held(static_cast<size_t>(L), 0);
  for (const HoldSpan& s : hold_spans(plan, L)) {
    if (!s.lid) continue;
    std::fill(lid_held.begin() + s.first, lid_held.begin() + s.last + 1, uint8_t(1));
    if (shape) shape(s, path);
  }
  double angle = path.angle[0];
  for (f = 0; f < L; ++f) {
    if (lid_held[static_cast<size_t>(f)]) angle = path.angle[static_cast<size_t>(f)];
    path.angle[static_cast<size_t>(f)] = angle;
  }
  return path;
}

namespace detail {

// A grip of one hand on the object (its frame): moved onto the surface, its nearest vertex
// grip_depth in, and, when fewer than a grip's fingertips are then within settling's reach
// (the thumb and two fingers, or four fingers), the best of the hand turned about that
// contact point by ±0.4, ±0.8, ±1.2 and ±1.6 rad about the surface normal and two axes across it: the
// most fingertips within reach (the thumb counting 1.5), the least turn on ties.
struct GripSearch {
  const HandLayer* layer;
  const ObjectSurface* surface;
  bool lid;      // onto the lid alone
  double angle;  // the lid's angle
  const float* x;  // the hand's vector on the grip's frame (its fingers)
  Vec3d j0;
  HoldOptions options;
  static constexpr double tip_reach = 0.02;  // settle.hpp's: a fingertip this near is curled onto the surface

  struct Placed {
    RigidPose grip;
    Vec3d contact{0, 0, 0}, away{0, 0, 0};
    double score = 0;
  };

  double distance(const Vec3d& p, Vec3d* away) const {
    return lid ? surface->top_distance(p, angle, 1.0, away) : surface->distance(p, angle, 1.0, away);
  }

  // `grip` moved onto the surface (three passes) and scored.
  Result<Placed> place(RigidPose grip) const {
    const int64_t width = layer->network_features(), nv = layer->num_vertices();
    std::vector<float> xk(x, x + width), vk;
    Placed out;
    for (int pass = 0; pass < 3; ++pass) {
      set_hand_pose(grip, j0, xk.data());
      if (Status s = forward_hand(*layer, xk.data(), 1, vk); !s) return s;
      double nearest = HUGE_VAL;
      for (int64_t v = 0; v < nv; ++v) {
        const Vec3d p{vk[static_cast<size_t>(3 * v)], vk[static_cast<size_t>(3 * v + 1)], vk[static_cast<size_t>(3 * v + 2)]};
        Vec3d dir{};
        const double d = distance(p, &dir);
        if (d < nearest) nearest = d, out.away = dir, out.contact = p;
      }
      if (!(nearest < 1.0)) break;
      const double by = -options.grip_depth - nearest;
      for (int d = 0; d < 3; ++d) grip.t[d] += by * out.away[d], out.contact[d] += by * out.away[d];
    }
    set_hand_pose(grip, j0, xk.data());
    if (Status s = forward_hand(*layer, xk.data(), 1, vk); !s) return s;
    const std::vector<int64_t>& tips = layer->tip_vertices();
    for (size_t t = 0; t < tips.size(); ++t) {
      const float* p = &vk[static_cast<size_t>(3 * tips[t])];
      if (std::fabs(distance({p[0], p[1], p[2]}, nullptr)) < tip_reach) out.score += t + 1 == tips.size() ? 1.5 : 1.0;
    }
    out.grip = grip;
    return out;
  }

  Result<RigidPose> best(const RigidPose& start) const {
    Result<Placed> first = place(start);
    if (!first) return first.status();
    Placed best = *first;
    if (best.score >= 3.5) return best.grip;  // the thumb and two fingers, or four fingers
    const Vec3d n = unit(best.away);
    Vec3d a = unit(cross(n, std::fabs(n[0]) < 0.9 ? Vec3d{1, 0, 0} : Vec3d{0, 1, 0}));
    const Vec3d axes[3] = {n, a, cross(n, a)};
    double best_turn = 0;
    for (const Vec3d& axis : axes)
      for (double turn : {-1.6, -1.2, -0.8, -0.4, 0.4, 0.8, 1.2, 1.6}) {
        const RigidPose turned_grip = turned(first->grip, rotation_about(axis, turn), first->contact);
        Result<Placed> c = place(turned_grip);
        if (!c) return c.status();
        if (c->score > best.score || (c->score == best.score && std::fabs(turn) < best_turn)) best = *c, best_turn = std::fabs(turn);
      }
    return best.grip;
  }
};

}  // namespace detail

inline Status attach_hands(const HoldScene& scene, const HoldPlan& plan, const ObjectPath& sampled, const ObjectPath& path,
                           std::array<float*, 2> hands, const HoldOptions& options) {
  const int64_t L = scene.frames;
  for (int h = 0; h < 2; ++h) {
    float* x = hands[static_cast<size_t>(h)];
    if (!x || plan.hold[static_cast<size_t>(h)].empty()) continue;
    const HandLayer& layer = *scene.layers[static_cast<size_t>(h)];
    const int64_t width = layer.network_features(), joints = layer.num_joints();
    const Vec3d j0 = detail::rest_root(layer);
    const std::vector<float> own(x, x + L * width);  // the hand's path before it holds
    const bool lid = plan.lid[static_cast<size_t>(h)];
    // The object's (or lid's) frame on frame f of a path.
    auto carrier = [&](const ObjectPath& p, int64_t f) {
      const RigidPose& pose = p.pose[static_cast<size_t>(f)];
      return lid ? compose(pose, detail::lid_turn(p.angle[static_cast<size_t>(f)])) : pose;
    };
    const auto held = detail::runs(plan.hold[static_cast<size_t>(h)]);
    for (size_t r = 0; r < held.size(); ++r) {
      const auto [a, b] = held[r];
      const std::vector<double>& gap = plan.gap[static_cast<size_t>(h)];
      const int64_t k = std::min_element(gap.begin() + a, gap.begin() + b + 1) - gap.begin();
      // The grip: the hand relative to the sampled object on frame k, moved onto its surface.
      const detail::GripSearch search{&layer, scene.surface, lid, sampled.angle[static_cast<size_t>(k)], &own[static_cast<size_t>(k * width)], j0, options};
      Result<RigidPose> found = search.best(compose(inverse(sampled.pose[static_cast<size_t>(k)]), detail::hand_pose(&own[static_cast<size_t>(k * width)], j0)));
      if (!found) return found.status();
      RigidPose grip = *found;
      if (lid) grip = compose(inverse(detail::lid_turn(sampled.angle[static_cast<size_t>(k)])), grip);
      const float* fingers = &own[static_cast<size_t>(k * width + 9)];
      auto gripped = [&](int64_t f, float* out) {
        std::copy(own.begin() + f * width, own.begin() + (f + 1) * width, out);
        std::copy(fingers, fingers + 6 * (joints - 1), out + 9);
        detail::set_hand_pose(compose(carrier(path, f), grip), j0, out);
      };
      for (int64_t f = a; f <= b; ++f) gripped(f, x + f * width);
      // Reach and release: from its own path to the grip, and back.
      const int64_t before = r > 0 ? held[r - 1].second + 1 : 0, after = r + 1 < held.size() ? held[r + 1].first - 1 : L - 1;
      std::vector<float> target(static_cast<size_t>(width));
      auto blend = [&](int64_t f, const float* from, const float* to, double s) {
        float* out = x + f * width;
        for (int d = 0; d < 3; ++d) out[d] = static_cast<float>(from[d] + s * (double(to[d]) - from[d]));
        for (int64_t j = 0; j < joints; ++j) {
          const Mat3d ra = detail::to_double(rot6d_to_matrix(from + 3 + 6 * j)), rb = detail::to_double(rot6d_to_matrix(to + 3 + 6 * j));
          matrix_to_rot6d(detail::to_float(detail::slerp(ra, rb, s)), out + 3 + 6 * j);
        }
      };  // (the wrist is at J0 + t whatever the rotation: blending t moves it in a straight line)
      const int64_t reach_from = std::max(before, a - options.reach_frames);
      gripped(a, target.data());
      for (int64_t f = reach_from; f < a; ++f)
        blend(f, &own[static_cast<size_t>(f * width)], target.data(), min_jerk(double(f - reach_from + 1) / double(a - reach_from + 1)));
      const int64_t release_to = std::min(after, b + options.reach_frames);
      gripped(b, target.data());
      for (int64_t f = b + 1; f <= release_to; ++f)
        blend(f, target.data(), &own[static_cast<size_t>(f * width)], min_jerk(double(f - b) / double(release_to - b + 1)));
    }
  }
  return ok_status();
}

}  // namespace t2h
