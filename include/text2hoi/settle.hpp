// text2hoi/settle.hpp — settling: the refined hands put onto the object on the frames where
// it moves, out of it where they sink in, and their fingers curled onto its surface.
//
//   t2h::Result<t2h::ObjectSurface> surface = t2h::ObjectSurface::build(mesh, vertex_top);
//   t2h::SettleInput in{&convention, object_params, L, points, n, point_top, fps};
//   t2h::Status s = t2h::settle_hands(*surface, in, {&left_layer, &right_layer}, {left_params, right_params});
//
// Not a stage of the release: its refiner is a network trained with penetration and
// contact losses, and a small one (the embedded default) leaves hands that stop short of a
// moving object or sink into it. Settling is geometry, no network and no random numbers,
// run after the refiner (GenerateOptions::settle, on by default; off gives the release's
// output). In order, on the hand vectors [translation | rot6d per joint] in place:
//
// 1. Moving frames: the fastest of the object's points (posed by the object vector) is
//    faster than hold_speed (central differences, one-sided at the ends), widened by one
//    frame either way. An object cannot move by itself, so a hand must hold it there.
//    (SettleInput::hold, per hand, replaces them with the frames hold.hpp planned.)
// 2. Translation, settle_passes times: per frame and hand, the hand vertex with the least
//    signed distance d to the object and the direction n in which the distance grows
//    there. On a moving frame with d < reach the nearest vertex is to go to −grip_depth
//    (onto the surface, as deep as a fingertip pad gives); elsewhere, when d < −push_depth,
//    to −push_slack (out). The hand moves by the difference along n, or, when it moves
//    out, along w = unit(Σ depth · n over all its vertices inside) — the way out of all of
//    them, not of the deepest alone (a hand between a lid and its box) — by the difference
//    over max(w · n, 0.3). The moves are smoothed over frames (Gaussian, σ = smooth_frames,
//    radius ⌊3σ + 0.5⌋, edges repeated) before they apply.
// 3. Fingers, on the moving frames with d < reach: each finger (MANO's five chains of
//    three joints, thumb last) curls by φ, φ/3 at each of its joints about its flexion
//    axis (a rest-frame axis, the turn right-multiplied onto the joint's rotation). Per
//    finger the candidate with the least cost |d_tip − tip_gap| + curl_cost · (|φ| + |the
//    base's turns|) among those with no vertex of the finger (the vertices its curl by
//    curl_max moves by more than 0.1 mm) at −finger_depth or deeper is kept, if its tip
//    comes within tip_reach (else the finger is left as it is). Candidates, in turn, each
//    search keeping the best so far: the curl_levels curls in [curl_min, curl_max]; for a
//    finger whose best tip is still spread_above beyond tip_gap, those curls with the first
//    joint spread about the palm normal by ±finger_spread (the thumb: its base turned first
//    by opposition 0, 1, 2 × thumb_turn and adduction −1, 0, 1 × thumb_turn, about the
//    forward axis and the palm normal); then 9 curls at a quarter of the grid's spacing
//    about the best. The kept turns are smoothed over frames (σ = smooth_frames / 2);
//    joints whose turns are all 0 keep their vectors as they are.
// 4. One more translation pass (2).
// Flexion axes, from the joints J (MANO's order) of the layer at identity rotations (the
// rest pose; with a mean pose, unless flat_hand_mean, that pose, and the turns then act
// before the mean is added, as the hand vectors' rotations do): forward f = J4 − J0,
// lateral l = J1 − J7 made normal to f, palm normal p = s·(l × f) with s = +1 for the
// right hand and −1 for the left (they also give the thumb base's opposition axis −s·f
// and adduction axis p); finger k's axis = unit(bone × p), the bone from its first
// joint to its second; the thumb's turns its bone J14 − J13 towards a point in
// front of the palm (palm centre J0 + 0.55·(mean of J1, J4, J7, J10 − J0), + 4.5 cm
// along p, + 2 cm along f).
//
// Signed distance (ObjectSurface): the nearest point of the mesh's triangles (a bounding
// volume tree), negative inside by the angle-weighted pseudo-normal of the nearest
// feature (face, edge or vertex; exact for a closed, consistently wound mesh). An
// articulated object's top part (its triangles whose three vertices are top) turns by
// the articulation angle as geometry.hpp poses it; the distance is the nearer part's.
// Everything is double precision; the result depends on nothing but its inputs.
// weights_tools/reference/settle.py is the same procedure in numpy (tests/unit/test_settle.cpp
// compares them). Cost: the finger search's hand-layer passes (each finger's own vertices
// only) and distances, 0.3 s for 128 frames of both hands on 2 threads (0.5 s posing whole
// hands); frames run in parallel on the generation's pool.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <tuple>
#include <utility>
#include <vector>

#include "geometry.hpp"
#include "hand.hpp"
#include "mesh_io.hpp"
#include "parallel.hpp"
#include "rotation.hpp"
#include "status.hpp"

namespace t2h {

struct SettleOptions {
  double hold_speed = 0.03;    // m/s: a faster object point needs a holding hand
  double reach = 0.04;         // m: a hand this near a moving object is moved onto it …
  double grip_depth = 0.0015;  // … its nearest vertex this deep (a fingertip pad gives as much)
  double push_depth = 0.001;   // m: deeper hands are pushed out …
  double push_slack = 0.0005;  // … to this depth
  double smooth_frames = 2;    // σ of the smoothing over frames
  int settle_passes = 3;
  double tip_gap = 0.001, tip_reach = 0.02, finger_depth = 0.002;  // m
  double curl_min = -0.4, curl_max = 1.4, curl_cost = 0.002;       // rad, m per rad
  int curl_levels = 19;
  // Fingers whose tip stays this far beyond tip_gap also try spreads of ±finger_spread, the
  // thumb its base turned by 0, 1, 2 × thumb_turn (opposition) and −1, 0, 1 × (adduction).
  double spread_above = 0.003, finger_spread = 0.2, thumb_turn = 0.3;
};

using Vec3d = std::array<double, 3>;

class ObjectSurface {
 public:
  // `mesh` in the object frame; `vertex_top` (null: none) marks an articulated object's top part.
  static Result<ObjectSurface> build(const TriangleMesh& mesh, const uint8_t* vertex_top);
  // Signed distance (m, negative inside) of p (object frame) with the top part turned by
  // `angle`, and in *away the unit direction in which it grows. Points farther than
  // `cutoff` from the surface get cutoff (and no direction).
  double distance(const Vec3d& p, double angle, double cutoff, Vec3d* away) const;
  // The same to the top part alone (cutoff when the object has none).
  double top_distance(const Vec3d& p, double angle, double cutoff, Vec3d* away) const;
  // A lower bound of |distance|: the distance of p to the parts' bounding boxes; 0 where p
  // may be inside. A point with a positive bound is outside the object.
  double box_distance(const Vec3d& p, double angle) const;

  struct Part;  // one closed set of triangles with its tree

 private:
  std::vector<Part> parts_;  // the body and the top part, those with triangles
};

struct SettleInput {
  const ObjectConvention* convention = nullptr;
  const float* object_params = nullptr;  // [frames, 9 | 10]
  int64_t frames = 0;
  const float* points = nullptr;  // [count, 3] object-frame points for the object's speed
  int64_t count = 0;
  const uint8_t* point_top = nullptr;  // [count] or null
  double fps = 30;
  // Per hand (left, right): [frames], nonzero where the hand holds the object, in place of
  // step 1's moving frames (hold.hpp plans them); null: the moving frames.
  std::array<const uint8_t*, 2> hold{};
};

// Settles the present hands' vectors (null = absent) in place, [frames, layer.network_features()].
Status settle_hands(const ObjectSurface& surface, const SettleInput& in, std::array<const HandLayer*, 2> layers,
                    std::array<float*, 2> params, const SettleOptions& options = {});

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

inline Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline double dot(const Vec3d& a, const Vec3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline Vec3d scaled(const Vec3d& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline Vec3d unit(const Vec3d& a) {
  const double n = std::sqrt(dot(a, a));
  return n > 0 ? scaled(a, 1 / n) : Vec3d{0, 0, 0};
}

// The nearest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection
// 5.1.5) and its feature: 0 the face, 1–3 the vertices a, b, c, 4–6 the edges ab, bc, ca.
inline std::pair<Vec3d, int> nearest_on_triangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  const Vec3d ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return {a, 1};
  const Vec3d bp = sub(p, b);
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return {b, 2};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {{a[0] + v * ab[0], a[1] + v * ab[1], a[2] + v * ab[2]}, 4};
  }
  const Vec3d cp = sub(p, c);
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return {c, 3};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return {{a[0] + w * ac[0], a[1] + w * ac[1], a[2] + w * ac[2]}, 6};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {{b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]), b[2] + w * (c[2] - b[2])}, 5};
  }
  const double denom = 1 / (va + vb + vc), v = vb * denom, w = vc * denom;
  return {{a[0] + ab[0] * v + ac[0] * w, a[1] + ab[1] * v + ac[1] * w, a[2] + ab[2] * v + ac[2] * w}, 0};
}

// Gaussian smoothing over frames (rows of `width` values), edges repeated.
inline void smooth_frames(std::vector<double>& x, int64_t frames, int64_t width, double sigma) {
  if (sigma <= 0 || frames < 2) return;
  const int64_t r = static_cast<int64_t>(3 * sigma + 0.5);
  std::vector<double> k(static_cast<size_t>(2 * r + 1));
  double sum = 0;
  for (int64_t i = -r; i <= r; ++i) sum += k[static_cast<size_t>(i + r)] = std::exp(-0.5 * (i / sigma) * (i / sigma));
  for (double& v : k) v /= sum;
  const std::vector<double> in = x;
  for (int64_t f = 0; f < frames; ++f)
    for (int64_t c = 0; c < width; ++c) {
      double s = 0;
      for (int64_t i = -r; i <= r; ++i) s += k[static_cast<size_t>(i + r)] * in[static_cast<size_t>(std::clamp<int64_t>(f + i, 0, frames - 1) * width + c)];
      x[static_cast<size_t>(f * width + c)] = s;
    }
}

inline Mat3 axis_rotation(const Vec3d& axis, double angle) {
  const float aa[3] = {static_cast<float>(axis[0] * angle), static_cast<float>(axis[1] * angle), static_cast<float>(axis[2] * angle)};
  return axis_angle_to_matrix(aa);
}

}  // namespace detail

// Memory, per triangle of a closed mesh (about half as many vertices): 66 bytes (float
// vertices 6, triangles 12, vertex pseudo-normals 12, edge rings 12, tree 24), 80 while it
// is built. Face and edge pseudo-normals are computed when a distance needs them, from the
// same numbers in the same order as if they had been stored.
struct ObjectSurface::Part {
  using Vec3f = std::array<float, 3>;
  std::vector<Vec3f> vertices;  // the mesh's (exact in double)
  std::vector<std::array<uint32_t, 3>> triangles;
  std::vector<Vec3d> vertex_normals;  // angle-weighted, unit
  // Side 3t + k of triangle t (its edge tri[k] → tri[k + 1]) → the next side on the same
  // undirected edge, in increasing order, the last back to the first.
  std::vector<uint32_t> next_side;
  struct Node {
    Vec3f lo, hi;  // of float vertices: exact
    int32_t left = -1, right = -1;  // children; a leaf when left < 0
    uint32_t first = 0, count = 0;  // a leaf's triangles in `order`
  };
  std::vector<Node> nodes;
  std::vector<uint32_t> order;
  bool top = false;  // turns with the articulation angle

  static constexpr uint32_t leaf_size = 4;

  Vec3d vertex(uint32_t v) const { return {vertices[v][0], vertices[v][1], vertices[v][2]}; }
  Vec3d face_normal(size_t t) const {
    const auto& tri = triangles[t];
    const Vec3d a = vertex(tri[0]);
    return detail::unit(detail::cross(detail::sub(vertex(tri[1]), a), detail::sub(vertex(tri[2]), a)));
  }
  // The unit sum of the face normals of the triangles on side `side`'s edge, in increasing
  // order of their sides.
  Vec3d edge_normal(uint32_t side) const {
    uint32_t first = side;
    for (uint32_t s = next_side[side]; s != side; s = next_side[s]) first = std::min(first, s);
    Vec3d sum{0, 0, 0};
    uint32_t s = first;
    do {
      const Vec3d face = face_normal(s / 3);
      for (int d = 0; d < 3; ++d) sum[d] += face[d];
      s = next_side[s];
    } while (s != first);
    return detail::unit(sum);
  }
  // The pseudo-normal of feature `feature` of triangle t (nearest_on_triangle's numbering).
  Vec3d feature_normal(size_t t, int feature) const {
    if (feature == 0) return face_normal(t);
    if (feature <= 3) return vertex_normals[triangles[t][static_cast<size_t>(feature - 1)]];
    return edge_normal(static_cast<uint32_t>(3 * t) + static_cast<uint32_t>(feature - 4));
  }

  // Squared distance of p to a node's box (0 inside it).
  static double box_distance(const Node& n, const Vec3d& p) {
    double box = 0;
    for (int d = 0; d < 3; ++d) {
      const double e = std::max({double(n.lo[d]) - p[d], 0.0, p[d] - double(n.hi[d])});
      box += e * e;
    }
    return box;
  }

  static size_t node_count(uint32_t count) { return count <= leaf_size ? 1 : 1 + node_count(count / 2) + node_count(count - count / 2); }

  int32_t build_node(uint32_t first, uint32_t count, const std::vector<Vec3f>& centre) {
    Node n;
    n.lo = {HUGE_VALF, HUGE_VALF, HUGE_VALF}, n.hi = {-HUGE_VALF, -HUGE_VALF, -HUGE_VALF};
    for (uint32_t k = first; k < first + count; ++k)
      for (uint32_t c : triangles[order[k]])
        for (int d = 0; d < 3; ++d) n.lo[d] = std::min(n.lo[d], vertices[c][d]), n.hi[d] = std::max(n.hi[d], vertices[c][d]);
    const int32_t id = static_cast<int32_t>(nodes.size());
    nodes.push_back(n);
    if (count <= leaf_size) {
      nodes[static_cast<size_t>(id)].first = first, nodes[static_cast<size_t>(id)].count = count;
      return id;
    }
    int axis = 0;
    for (int d = 1; d < 3; ++d)
      if (n.hi[d] - n.lo[d] > n.hi[axis] - n.lo[axis]) axis = d;
    const uint32_t half = count / 2;
    std::nth_element(order.begin() + first, order.begin() + first + half, order.begin() + first + count,
                     [&](uint32_t a, uint32_t b) { return centre[a][axis] < centre[b][axis] || (centre[a][axis] == centre[b][axis] && a < b); });
    const int32_t l = build_node(first, half, centre), r = build_node(first + half, count - half, centre);
    nodes[static_cast<size_t>(id)].left = l, nodes[static_cast<size_t>(id)].right = r;
    return id;
  }

  // The rings of sides of each undirected edge: sides bucketed by their smaller vertex (in
  // increasing order), each bucket sorted by the larger one.
  void build_edge_rings() {
    const size_t nv = vertices.size(), sides = 3 * triangles.size();
    const auto ends = [this](uint32_t s) {
      const auto& tri = triangles[s / 3];
      const uint32_t a = tri[s % 3], b = tri[(s % 3 + 1) % 3];
      return std::pair<uint32_t, uint32_t>(std::min(a, b), std::max(a, b));
    };
    std::vector<uint32_t> start(nv + 1, 0), bucketed(sides);
    for (uint32_t s = 0; s < sides; ++s) ++start[ends(s).first + 1];
    for (size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
    for (uint32_t s = 0; s < sides; ++s) bucketed[start[ends(s).first]++] = s;  // start[v] ends as bucket v's end
    next_side.resize(sides);
    for (size_t v = 0, from = 0; v < nv; from = start[v++]) {
      const auto by_other_end = [&](uint32_t a, uint32_t b) { return std::make_pair(ends(a).second, a) < std::make_pair(ends(b).second, b); };
      std::sort(bucketed.begin() + static_cast<std::ptrdiff_t>(from), bucketed.begin() + static_cast<std::ptrdiff_t>(start[v]), by_other_end);
      for (size_t i = from, j = from; i < start[v]; i = j) {
        for (j = i + 1; j < start[v] && ends(bucketed[j]).second == ends(bucketed[i]).second; ++j) next_side[bucketed[j - 1]] = bucketed[j];
        next_side[bucketed[j - 1]] = bucketed[i];
      }
    }
  }

  void build() {
    const size_t nf = triangles.size();
    vertex_normals.assign(vertices.size(), Vec3d{0, 0, 0});
    for (size_t t = 0; t < nf; ++t) {
      const auto& tri = triangles[t];
      const Vec3d face = face_normal(t);
      for (uint32_t k = 0; k < 3; ++k) {
        const uint32_t a = tri[k], b = tri[(k + 1) % 3], c = tri[(k + 2) % 3];
        const Vec3d e1 = detail::unit(detail::sub(vertex(b), vertex(a))), e2 = detail::unit(detail::sub(vertex(c), vertex(a)));
        const double angle = std::acos(std::clamp(detail::dot(e1, e2), -1.0, 1.0));
        for (int d = 0; d < 3; ++d) vertex_normals[a][d] += angle * face[d];
      }
    }
    for (Vec3d& n : vertex_normals) n = detail::unit(n);
    build_edge_rings();
    std::vector<Vec3f> centre(nf);
    for (size_t t = 0; t < nf; ++t)
      for (int d = 0; d < 3; ++d) {
        const auto& tri = triangles[t];
        centre[t][d] = static_cast<float>((double(vertices[tri[0]][d]) + vertices[tri[1]][d] + vertices[tri[2]][d]) / 3);
      }
    order.resize(nf);
    for (size_t t = 0; t < nf; ++t) order[t] = static_cast<uint32_t>(t);
    nodes.clear();
    nodes.reserve(node_count(static_cast<uint32_t>(nf)));
    build_node(0, static_cast<uint32_t>(nf), centre);
  }

  // Signed distance within cutoff (else cutoff, *away untouched). The nearest triangle is
  // the one of least squared distance, then of least index, whatever the tree's shape: a
  // box is passed over only when it is farther than the best so far.
  double distance(const Vec3d& p, double cutoff, Vec3d* away) const {
    double best = cutoff * cutoff;
    int64_t best_tri = -1;
    int best_feature = 0;
    Vec3d best_point{};
    int32_t stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes[static_cast<size_t>(stack[--top])];
      if (box_distance(n, p) > best) continue;
      if (n.left < 0) {
        for (uint32_t k = n.first; k < n.first + n.count; ++k) {
          const auto& tri = triangles[order[k]];
          const auto [q, feature] = detail::nearest_on_triangle(p, vertex(tri[0]), vertex(tri[1]), vertex(tri[2]));
          const Vec3d e = detail::sub(p, q);
          const double d2 = detail::dot(e, e);
          if (d2 < best || (d2 == best && best_tri >= 0 && order[k] < best_tri)) best = d2, best_tri = order[k], best_feature = feature, best_point = q;
        }
        continue;
      }
      if (top + 2 > 128) continue;  // depth beyond any balanced tree of 2^60 triangles
      // The nearer child is searched first (pushed last): the best distance shrinks sooner.
      const bool left_first = box_distance(nodes[static_cast<size_t>(n.left)], p) <= box_distance(nodes[static_cast<size_t>(n.right)], p);
      stack[top++] = left_first ? n.right : n.left;
      stack[top++] = left_first ? n.left : n.right;
    }
    if (best_tri < 0) return cutoff;
    const Vec3d e = detail::sub(p, best_point);
    const double dist = std::sqrt(best);
    const double sign = detail::dot(e, feature_normal(static_cast<size_t>(best_tri), best_feature)) < 0 ? -1.0 : 1.0;
    if (away) *away = dist > 1e-12 ? detail::scaled(e, sign / dist) : face_normal(static_cast<size_t>(best_tri));
    return sign * dist;
  }
};

inline Result<ObjectSurface> ObjectSurface::build(const TriangleMesh& mesh, const uint8_t* vertex_top) {
  if (Status s = validate_mesh(mesh); !s) return s.with_context("settling");
  ObjectSurface surface;
  const auto part_of = [&](const uint32_t* tri) { return vertex_top && vertex_top[tri[0]] && vertex_top[tri[1]] && vertex_top[tri[2]] ? 1 : 0; };
  size_t count[2] = {0, 0};
  for (size_t t = 0; t < mesh.triangle_count(); ++t) ++count[part_of(&mesh.triangles[3 * t])];
  surface.parts_.resize(2);
  for (int part = 0; part < 2; ++part) {
    Part& p = surface.parts_[static_cast<size_t>(part)];
    p.top = part == 1;
    if (!count[part]) continue;
    p.triangles.reserve(count[part]);
    p.vertices.reserve(std::min(mesh.vertex_count(), 3 * count[part]));
    {
      // The part's vertices, in the order its triangles first name them.
      std::vector<uint32_t> index(mesh.vertex_count(), UINT32_MAX);
      for (size_t t = 0; t < mesh.triangle_count(); ++t) {
        const uint32_t* tri = &mesh.triangles[3 * t];
        if (part_of(tri) != part) continue;
        std::array<uint32_t, 3> local{};
        for (int k = 0; k < 3; ++k) {
          uint32_t& id = index[tri[k]];
          if (id == UINT32_MAX) {
            id = static_cast<uint32_t>(p.vertices.size());
            const float* v = &mesh.vertices[3 * size_t(tri[k])];
            p.vertices.push_back({v[0], v[1], v[2]});
          }
          local[static_cast<size_t>(k)] = id;
        }
        p.triangles.push_back(local);
      }
    }
    p.vertices.shrink_to_fit();  // a top part's reserve was an upper bound
    p.build();
  }
  surface.parts_.erase(std::remove_if(surface.parts_.begin(), surface.parts_.end(), [](const Part& p) { return p.triangles.empty(); }),
                       surface.parts_.end());
  return surface;
}

namespace detail {
// The turn about +z by a part's angle as (cos, sin): the top part's points were turned by
// −angle (geometry.hpp), the other part's not at all (1, 0: exact, no trigonometry).
struct PartTurn {
  double c = 1, s = 0;
  PartTurn(bool top, double angle) {
    if (top) c = std::cos(angle), s = std::sin(angle);
  }
  Vec3d into(const Vec3d& p) const { return {c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]}; }  // object → part
  Vec3d back(const Vec3d& d) const { return {c * d[0] + s * d[1], c * d[1] - s * d[0], d[2]}; }  // part → object
};
}  // namespace detail

inline double ObjectSurface::box_distance(const Vec3d& p, double angle) const {
  double best = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < parts_.size(); ++k)
    best = std::min(best, std::sqrt(Part::box_distance(parts_[k].nodes[0], detail::PartTurn(parts_[k].top, angle).into(p))));
  return best;
}

inline double ObjectSurface::top_distance(const Vec3d& p, double angle, double cutoff, Vec3d* away) const {
  for (const Part& part : parts_) {
    if (!part.top) continue;
    const detail::PartTurn turn(true, angle);
    Vec3d dir{};
    const double d = part.distance(turn.into(p), cutoff, &dir);
    if (away && d < cutoff) *away = turn.back(dir);
    return d;
  }
  return cutoff;
}

inline double ObjectSurface::distance(const Vec3d& p, double angle, double cutoff, Vec3d* away) const {
  double best = cutoff;
  for (size_t k = 0; k < parts_.size(); ++k) {
    const detail::PartTurn turn(parts_[k].top, angle);
    const Vec3d q = turn.into(p);
    Vec3d dir{};
    const double d = parts_[k].distance(q, cutoff, &dir);
    if (d < best) {
      best = d;
      if (away) *away = turn.back(dir);
    }
  }
  return best;
}

namespace detail {

// One hand being settled: its vectors, the layer, the axes of its fingers' turns.
struct SettledHand {
  const HandLayer* layer = nullptr;
  float* params = nullptr;
  std::array<Vec3d, 5> flex_axis{};
  Vec3d opposition_axis{}, adduction_axis{};  // the thumb base's turns
  std::vector<uint8_t> finger_vertex[5];  // [V] per finger: the vertices its curl moves
  // Per finger, what its search poses: those vertices and its tip (the layer's subset), the
  // tip's place in it, and which of them the depth check looks at (all but an added tip).
  HandLayer::VertexSubset finger_subset[5];
  int64_t finger_tip[5] = {};
  std::vector<uint8_t> finger_checked[5];
  std::vector<float> vertices;            // [frames, V, 3] of params
  const uint8_t* hold = nullptr;          // SettleInput::hold's mask of this hand, or null
};

// Object pose of each frame as rotation R (object → world, direct) and translation.
struct ObjectFrames {
  std::vector<Mat3> rotation;
  std::vector<Vec3d> translation;
  std::vector<double> angle;
};

inline Vec3d to_object(const ObjectFrames& o, int64_t f, const float* w) {
  const Mat3& r = o.rotation[static_cast<size_t>(f)];
  const Vec3d& t = o.translation[static_cast<size_t>(f)];
  const Vec3d d{w[0] - t[0], w[1] - t[1], w[2] - t[2]};
  return {r[0] * d[0] + r[3] * d[1] + r[6] * d[2], r[1] * d[0] + r[4] * d[1] + r[7] * d[2], r[2] * d[0] + r[5] * d[1] + r[8] * d[2]};
}

inline Vec3d to_world_direction(const ObjectFrames& o, int64_t f, const Vec3d& d) {
  const Mat3& r = o.rotation[static_cast<size_t>(f)];
  return {r[0] * d[0] + r[1] * d[1] + r[2] * d[2], r[3] * d[0] + r[4] * d[1] + r[5] * d[2], r[6] * d[0] + r[7] * d[1] + r[8] * d[2]};
}

// Frames on which the object moves (step 1).
inline std::vector<uint8_t> moving_frames(const SettleInput& in, double hold_speed) {
  const int64_t L = in.frames, n = in.count;
  std::vector<float> posed(static_cast<size_t>(L * n * 3));
  for (int64_t f = 0; f < L; ++f)
    pose_object_points(*in.convention, in.object_params + f * in.convention->pose_size(), in.points, n, in.point_top,
                       posed.data() + f * n * 3);
  std::vector<uint8_t> fast(static_cast<size_t>(L), 0), moving(static_cast<size_t>(L), 0);
  for (int64_t f = 0; f < L && L > 1; ++f) {
    const int64_t a = std::max<int64_t>(f - 1, 0), b = std::min<int64_t>(f + 1, L - 1);
    double top = 0;
    for (int64_t i = 0; i < n; ++i) {
      double s = 0;
      for (int d = 0; d < 3; ++d) {
        const double v = (double(posed[static_cast<size_t>((b * n + i) * 3 + d)]) - posed[static_cast<size_t>((a * n + i) * 3 + d)]) / double(b - a);
        s += v * v;
      }
      top = std::max(top, s);
    }
    fast[static_cast<size_t>(f)] = std::sqrt(top) * in.fps > hold_speed;
  }
  for (int64_t f = 0; f < L; ++f)
    moving[static_cast<size_t>(f)] = fast[static_cast<size_t>(f)] || (f > 0 && fast[static_cast<size_t>(f - 1)]) ||
                                     (f + 1 < L && fast[static_cast<size_t>(f + 1)]);
  return moving;
}

inline ObjectFrames object_frames(const SettleInput& in) {
  ObjectFrames o;
  const int64_t width = in.convention->pose_size();
  for (int64_t f = 0; f < in.frames; ++f) {
    const float* pose = in.object_params + f * width;
    o.rotation.push_back(in.convention->rotation_of(pose + 3));
    o.translation.push_back({pose[0], pose[1], pose[2]});
    o.angle.push_back(in.convention->articulated ? pose[9] : 0.0);
  }
  return o;
}

// The nearest vertex of frame f's hand vertices [V, 3] (world): its signed distance and the
// world direction in which the distance grows.
struct Nearest {
  double distance = 0;
  Vec3d away{0, 0, 0};
  Vec3d out{0, 0, 0};  // Σ depth · away over the vertices inside: the way out of all of them
};
inline Nearest nearest_vertex(const ObjectSurface& surface, const ObjectFrames& o, int64_t f, const float* vertices, int64_t count,
                              const uint8_t* only, double cutoff) {
  Nearest best{cutoff, {0, 0, 0}};
  const double angle = o.angle[static_cast<size_t>(f)];
  for (int64_t v = 0; v < count; ++v) {
    if (only && !only[v]) continue;
    const Vec3d p = to_object(o, f, vertices + 3 * v);
    // A point outside the boxes is outside the object: it counts only when nearer than the
    // best so far, so its search can stop there; one inside may be deeper than any.
    const double box = surface.box_distance(p, angle);
    if (box > 0 && box >= best.distance) continue;
    Vec3d away{};
    const double d = surface.distance(p, angle, box > 0 ? best.distance : cutoff, &away);
    if (d >= best.distance && d >= 0) continue;
    const Vec3d world = to_world_direction(o, f, away);
    if (d < 0)
      for (int k = 0; k < 3; ++k) best.out[k] -= d * world[k];
    if (d < best.distance) best.distance = d, best.away = world;
  }
  return best;
}

// Whether some vertex (of those marked in `only`) is `depth` or deeper inside, the depth
// found within `cutoff` as nearest_vertex finds it. A vertex with a triangle nearer than
// `depth` is not that deep whatever its side, so most need only a search that near.
inline bool any_deeper(const ObjectSurface& surface, const ObjectFrames& o, int64_t f, const float* vertices, int64_t count,
                       const uint8_t* only, double depth, double cutoff) {
  const double angle = o.angle[static_cast<size_t>(f)];
  for (int64_t v = 0; v < count; ++v) {
    if (!only[v]) continue;
    const Vec3d p = to_object(o, f, vertices + 3 * v);
    if (surface.box_distance(p, angle) > 0 || surface.distance(p, angle, depth, nullptr) < depth) continue;
    if (surface.distance(p, angle, cutoff, nullptr) <= -depth) return true;
  }
  return false;
}

inline Status forward_hand(const HandLayer& layer, const float* params, int64_t frames, std::vector<float>& vertices) {
  vertices.resize(static_cast<size_t>(frames * layer.num_vertices() * 3));
  std::vector<float> joints(static_cast<size_t>(frames * layer.num_output_joints() * 3));
  return layer.forward(layer.network_input(params, frames), vertices.data(), joints.data());
}

// A finger's change (step 3): its curl and spread (adduction), and for the thumb its base's
// opposition and adduction.
struct FingerMove {
  double curl = 0, opposition = 0, adduction = 0;
};

inline void move_finger(const SettledHand& h, int finger, const FingerMove& m, float* params) {
  const Mat3 turn = axis_rotation(h.flex_axis[static_cast<size_t>(finger)], m.curl / 3);
  for (int k = 0; k < 3; ++k) {
    float* x = params + 3 + 6 * (1 + 3 * finger + k);
    Mat3 r = matmul(rot6d_to_matrix(x), turn);
    if (k == 0 && finger == 4 && (m.opposition != 0 || m.adduction != 0))
      r = matmul(matmul(axis_rotation(h.opposition_axis, m.opposition), axis_rotation(h.adduction_axis, m.adduction)), r);
    else if (k == 0 && m.adduction != 0)  // a finger's spread, about the palm normal
      r = matmul(rot6d_to_matrix(x), matmul(axis_rotation(h.adduction_axis, m.adduction), turn));
    matrix_to_rot6d(r, x);
  }
}

// Flexion axes (header) and the vertices each finger's curl moves.
inline Status prepare_hand(SettledHand& h, bool right, const SettleOptions& options) {
  const HandLayer& layer = *h.layer;
  const int64_t width = layer.network_features(), nv = layer.num_vertices();
  if (layer.num_joints() != 16) return Status(StatusCode::invalid_argument, "settling needs MANO's 16 joints, the hand layer has " + std::to_string(layer.num_joints()));
  std::vector<float> rest(static_cast<size_t>(width), 0.f);
  for (int64_t j = 0; j < layer.num_joints(); ++j) rest[static_cast<size_t>(3 + 6 * j)] = rest[static_cast<size_t>(3 + 6 * j + 3)] = 1.f;
  std::vector<float> joints(static_cast<size_t>(layer.num_output_joints() * 3)), verts(static_cast<size_t>(nv * 3));
  if (Status s = layer.forward(layer.network_input(rest.data(), 1), verts.data(), joints.data()); !s) return s;
  auto J = [&](int j) { return Vec3d{joints[static_cast<size_t>(3 * j)], joints[static_cast<size_t>(3 * j + 1)], joints[static_cast<size_t>(3 * j + 2)]}; };
  const Vec3d forward = unit(sub(J(4), J(0)));
  Vec3d lateral = sub(J(1), J(7));
  lateral = unit(sub(lateral, scaled(forward, dot(lateral, forward))));
  const Vec3d palm = scaled(cross(lateral, forward), right ? 1.0 : -1.0);
  for (int k = 0; k < 4; ++k) h.flex_axis[static_cast<size_t>(k)] = unit(cross(unit(sub(J(2 + 3 * k), J(1 + 3 * k))), palm));
  Vec3d centre = J(0);
  for (int d = 0; d < 3; ++d) centre[d] += 0.55 * ((J(1)[d] + J(4)[d] + J(7)[d] + J(10)[d]) / 4 - J(0)[d]) + 0.045 * palm[d] + 0.02 * forward[d];
  const Vec3d thumb = unit(sub(J(14), J(13)));
  Vec3d m = sub(centre, J(13));
  m = unit(sub(m, scaled(thumb, dot(m, thumb))));
  h.flex_axis[4] = unit(cross(thumb, m));
  h.opposition_axis = scaled(forward, right ? -1.0 : 1.0);
  h.adduction_axis = palm;
  for (int k = 0; k < 5; ++k) {
    std::vector<float> curled = rest, moved(static_cast<size_t>(nv * 3));
    move_finger(h, k, {options.curl_max, 0, 0}, curled.data());
    if (Status s = layer.forward(layer.network_input(curled.data(), 1), moved.data(), joints.data()); !s) return s;
    h.finger_vertex[k].assign(static_cast<size_t>(nv), 0);
    for (int64_t v = 0; v < nv; ++v) {
      double e = 0;
      for (int d = 0; d < 3; ++d) e += std::pow(double(moved[static_cast<size_t>(3 * v + d)]) - verts[static_cast<size_t>(3 * v + d)], 2);
      h.finger_vertex[k][static_cast<size_t>(v)] = std::sqrt(e) > 1e-4;
    }
    std::vector<int64_t> subset;
    for (int64_t v = 0; v < nv; ++v)
      if (h.finger_vertex[k][static_cast<size_t>(v)]) subset.push_back(v);
    h.finger_checked[k].assign(subset.size(), 1);
    const int64_t tip = layer.tip_vertices()[static_cast<size_t>(k)];
    const auto at = std::find(subset.begin(), subset.end(), tip);
    h.finger_tip[k] = at - subset.begin();
    if (at == subset.end()) subset.push_back(tip), h.finger_checked[k].push_back(0);
    h.finger_subset[k] = layer.vertex_subset(subset);
  }
  return ok_status();
}

// Step 2: one translation pass of one hand.
inline Status translate_hand(SettledHand& h, const ObjectSurface& surface, const ObjectFrames& o, const std::vector<uint8_t>& moving,
                             int64_t frames, const SettleOptions& options) {
  const int64_t width = h.layer->network_features(), nv = h.layer->num_vertices();
  if (Status s = forward_hand(*h.layer, h.params, frames, h.vertices); !s) return s;
  std::vector<double> move(static_cast<size_t>(frames * 3), 0.0);
  parallel_for(frames, [&](int64_t f) {
    const Nearest n = nearest_vertex(surface, o, f, h.vertices.data() + f * nv * 3, nv, nullptr, options.reach);
    const bool hold = moving[static_cast<size_t>(f)] && n.distance < options.reach;
    if (!hold && n.distance >= -options.push_depth) return;
    // By how much the nearest vertex must move along `away` to reach its target depth;
    // outwards, along the way out of all the vertices inside (its share along `away` counts).
    double by = (hold ? -options.grip_depth : -options.push_slack) - n.distance;
    Vec3d way = n.away;
    if (by > 0 && dot(n.out, n.out) > 0) {
      way = unit(n.out);
      by /= std::max(dot(way, n.away), 0.3);
    }
    for (int d = 0; d < 3; ++d) move[static_cast<size_t>(3 * f + d)] = by * way[d];
  });
  smooth_frames(move, frames, 3, options.smooth_frames);
  for (int64_t f = 0; f < frames; ++f)
    for (int d = 0; d < 3; ++d) h.params[f * width + d] = static_cast<float>(h.params[f * width + d] + move[static_cast<size_t>(3 * f + d)]);
  return ok_status();
}

// Step 3: the fingers of one hand.
inline Status curl_fingers(SettledHand& h, const ObjectSurface& surface, const ObjectFrames& o, const std::vector<uint8_t>& moving,
                           int64_t frames, const SettleOptions& options) {
  const int64_t width = h.layer->network_features(), nv = h.layer->num_vertices(), levels = options.curl_levels;
  if (Status s = forward_hand(*h.layer, h.params, frames, h.vertices); !s) return s;
  std::vector<FingerMove> moves(static_cast<size_t>(frames * 5));
  std::vector<Status> failed(static_cast<size_t>(frames));
  const double spacing = (options.curl_max - options.curl_min) / double(levels - 1);
  parallel_for(frames, [&](int64_t f) {
    if (!moving[static_cast<size_t>(f)]) return;
    const float* verts = h.vertices.data() + f * nv * 3;
    if (nearest_vertex(surface, o, f, verts, nv, nullptr, options.reach).distance >= options.reach) return;
    struct Best {
      double cost = std::numeric_limits<double>::infinity(), tip = 0;
      FingerMove move;
    };
    std::array<Best, 5> best{};
    std::vector<float> candidates, cand_vertices;
    // Evaluates candidates[k] for each finger k (the finger's own vertices posed) and keeps each finger's best.
    auto search = [&](const std::array<std::vector<FingerMove>, 5>& tries) {
      for (int k = 0; k < 5; ++k) {
        const std::vector<FingerMove>& tried = tries[static_cast<size_t>(k)];
        const int64_t count = static_cast<int64_t>(tried.size()), ns = static_cast<int64_t>(h.finger_subset[k].vertices.size());
        candidates.resize(static_cast<size_t>(count * width));
        for (int64_t row = 0; row < count; ++row) {
          float* x = candidates.data() + row * width;
          std::copy(h.params + f * width, h.params + (f + 1) * width, x);
          move_finger(h, k, tried[static_cast<size_t>(row)], x);
        }
        cand_vertices.resize(static_cast<size_t>(count * ns * 3));
        if (Status s = h.layer->forward(h.layer->network_input(candidates.data(), count), h.finger_subset[k], cand_vertices.data()); !s)
          return s;
        for (int64_t row = 0; row < count; ++row) {
          const FingerMove& m = tried[static_cast<size_t>(row)];
          const float* cv = cand_vertices.data() + row * ns * 3;
          if (any_deeper(surface, o, f, cv, ns, h.finger_checked[k].data(), options.finger_depth, options.reach)) continue;
          const double tip_distance =
              surface.distance(to_object(o, f, cv + 3 * h.finger_tip[k]), o.angle[static_cast<size_t>(f)], options.reach, nullptr);
          const double turn = std::abs(m.curl) + std::abs(m.opposition) + std::abs(m.adduction);
          const double cost = std::abs(tip_distance - options.tip_gap) + options.curl_cost * turn;
          if (cost < best[static_cast<size_t>(k)].cost) best[static_cast<size_t>(k)] = {cost, tip_distance, m};
        }
      }
      return ok_status();
    };
    // The curls; for the fingers whose tip stays off, the curls at each spread (the thumb:
    // each base turn); then a finer grid (a quarter of the spacing) about each best.
    std::array<std::vector<FingerMove>, 5> tries;
    for (int k = 0; k < 5; ++k)
      for (int64_t l = 0; l < levels; ++l) tries[static_cast<size_t>(k)].push_back({options.curl_min + spacing * double(l), 0, 0});
    Status s = search(tries);
    const double t = options.thumb_turn, spread = options.finger_spread;
    for (int k = 0; k < 5 && s; ++k) {
      std::vector<FingerMove>& next = tries[static_cast<size_t>(k)];
      next.clear();
      const Best& b = best[static_cast<size_t>(k)];
      if (b.cost < std::numeric_limits<double>::infinity() && b.tip < options.tip_gap + options.spread_above) continue;
      for (const auto& [opposition, adduction] : k == 4 ? std::vector<std::pair<double, double>>{{0, -t}, {0, t}, {t, -t}, {t, 0}, {t, t}, {2 * t, -t}, {2 * t, 0}, {2 * t, t}}
                                                      : std::vector<std::pair<double, double>>{{0, -spread}, {0, spread}})
        for (int64_t l = 0; l < levels; ++l) next.push_back({options.curl_min + spacing * double(l), opposition, adduction});
    }
    if (s) s = search(tries);
    for (int k = 0; k < 5 && s; ++k) {
      tries[static_cast<size_t>(k)].clear();
      const FingerMove& b = best[static_cast<size_t>(k)].move;
      for (int l = -4; l <= 4; ++l) tries[static_cast<size_t>(k)].push_back({b.curl + spacing * l / 4, b.opposition, b.adduction});
    }
    if (s) s = search(tries);
    if (!s) {
      failed[static_cast<size_t>(f)] = s;
      return;
    }
    for (int k = 0; k < 5; ++k)
      if (best[static_cast<size_t>(k)].cost < std::numeric_limits<double>::infinity() && best[static_cast<size_t>(k)].tip < options.tip_reach)
        moves[static_cast<size_t>(f * 5 + k)] = best[static_cast<size_t>(k)].move;
  });
  for (const Status& s : failed)
    if (!s) return s;
  std::vector<double> values(static_cast<size_t>(frames * 15));
  for (size_t i = 0; i < moves.size(); ++i)
    values[3 * i] = moves[i].curl, values[3 * i + 1] = moves[i].opposition, values[3 * i + 2] = moves[i].adduction;
  smooth_frames(values, frames, 15, options.smooth_frames / 2);
  for (int64_t f = 0; f < frames; ++f)
    for (int k = 0; k < 5; ++k) {
      const double* v = &values[static_cast<size_t>(3 * (f * 5 + k))];
      if (v[0] != 0 || v[1] != 0 || v[2] != 0) move_finger(h, k, {v[0], v[1], v[2]}, h.params + f * width);
    }
  return ok_status();
}

}  // namespace detail

inline Status settle_hands(const ObjectSurface& surface, const SettleInput& in, std::array<const HandLayer*, 2> layers,
                           std::array<float*, 2> params, const SettleOptions& options) {
  auto bad = [](const std::string& m) { return Status(StatusCode::invalid_argument, "settling: " + m); };
  if (!in.convention || !in.object_params || !in.points) return bad("a null input pointer");
  if (in.frames < 1 || in.count < 1) return bad("frames and points must be at least 1");
  if (!(in.fps > 0)) return bad("fps must be positive");
  if (options.curl_levels < 2 || options.settle_passes < 0 || !(options.reach > 0)) return bad("options out of range");
  const detail::ObjectFrames o = detail::object_frames(in);
  const std::vector<uint8_t> moving = detail::moving_frames(in, options.hold_speed);
  std::vector<detail::SettledHand> hands;
  for (int side = 0; side < 2; ++side) {
    if (!params[static_cast<size_t>(side)]) continue;
    if (!layers[static_cast<size_t>(side)]) return bad("a hand without its layer");
    detail::SettledHand h;
    h.layer = layers[static_cast<size_t>(side)];
    h.params = params[static_cast<size_t>(side)];
    h.hold = in.hold[static_cast<size_t>(side)];
    if (Status s = detail::prepare_hand(h, /*right=*/side == 1, options); !s) return s;
    hands.push_back(std::move(h));
  }
  for (detail::SettledHand& h : hands) {
    const std::vector<uint8_t> held = h.hold ? std::vector<uint8_t>(h.hold, h.hold + in.frames) : moving;
    for (int pass = 0; pass < options.settle_passes; ++pass)
      if (Status s = detail::translate_hand(h, surface, o, held, in.frames, options); !s) return s;
    if (Status s = detail::curl_fingers(h, surface, o, held, in.frames, options); !s) return s;
    if (Status s = detail::translate_hand(h, surface, o, held, in.frames, options); !s) return s;
  }
  return ok_status();
}

}  // namespace t2h
