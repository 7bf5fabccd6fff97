// text2hoi/geometry.hpp — the object as the networks see it: N points taken from the
// mesh, normalised for PointNet, and posed frame by frame.
//
//   t2h::Result<t2h::ObjectPoints> pts = t2h::sample_object_points(mesh, net.num_points(), t2h::Rng(seed));
//   t2h::Result<t2h::NormalizedPoints> unit = t2h::normalize_points(pts->points.data(), pts->points.rows());
//   // unit->points feeds PointNet; unit->scale (s_obj) and unit->centroid enter the conditions
//   t2h::Result<t2h::ObjectConvention> conv = t2h::ObjectConvention::load(file);
//   t2h::pose_object_points(*conv, x_obj + l * conv->pose_size(), pts->points.data(), n, pts->top_or_null(), posed);
//
// What the release does (weights_tools/reference/RELEASE_NOTES.md §9), and so this:
// * Points: farthest point sampling (FPS) of the mesh *vertices*, float32: start at vertex
//   0; every point's distance starts at 1e10 and is lowered (strict <) to its squared
//   Euclidean distance from each chosen point; the next point is the first one with the
//   largest distance (torch.max picks the lowest index on ties, CPU and CUDA alike). The
//   release ran this on CUDA, whose 3-element sum adds (dx² + dz²) + dy² (two lanes: x
//   and z in one, y in the other — read off PyTorch's reduction kernel, not yet checked on
//   a GPU); torch on the CPU adds (dx² + dy²) + dz². We use the CUDA order: on symmetric
//   meshes (cylinders, spheres) the two orders break near-ties differently. Sampling is
//   done on the mesh's own coordinates (ARCTIC: millimetres, the points are divided by
//   1000 afterwards — scale the points, not the mesh, to match) and vertex list (the
//   release's comes from trimesh.load, which drops vertices no face uses and merges
//   duplicates; mesh_io.hpp keeps the file's list).
// * Meshes with fewer vertices than N (the release has none; its FPS would repeat vertex
//   0): the pool is the vertices followed by area-weighted surface samples up to
//   surface_pool_factor · N points, then FPS as above. Surface sample k uses uniforms 3k,
//   3k+1, 3k+2 of RngStream::surface_points: the triangle by cumulative area (first with
//   cumulative > u·total), then the point a·v0 + b·v1 + c·v2 with a = 1 − √r1,
//   b = √r1 (1 − r2), c = √r1 r2, all in double, rounded to float.
// * Normalisation, float32 like the release's numpy: centroid = sequential sum / N,
//   s_obj = max ‖p − centroid‖, P_norm = (p − centroid) / s_obj.
// * Posing with the object vector [t (3) | rot6d (6) | angle (1, articulated only)]:
//   "transpose" (GRAB) p' = Rᵀ p + t, "direct" (H2O, ARCTIC) p' = R p + t; articulated
//   (ARCTIC) first turns the top part's points about the axis (0, 0, −1) by the angle.
//   Top part = parts.json value 0 (the release's mask is 1 − parts).
//
// Metadata read by ObjectConvention::load:
//   text2hoi.dataset.object_rotation  string  "transpose" | "direct"
//   text2hoi.dataset.articulated      bool    the object vector carries the top part's angle
// (written by weights_tools/stages/geometry.py). No tensors.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "mesh_io.hpp"
#include "rng.hpp"
#include "rotation.hpp"
#include "status.hpp"
#include "tensor.hpp"
#include "weights.hpp"

namespace t2h {

// A mesh with fewer vertices than the points asked for is topped up with surface samples
// to this many times the points asked for (the release's GRAB meshes have ~4 per point).
constexpr int64_t surface_pool_factor = 4;

// The release's farthest point sampling (above): indices[0 .. n) of points[count, 3].
// Fails on n < 1, count < n, or a NaN/infinite coordinate.
Status farthest_point_sampling(const float* points, int64_t count, int64_t n, int64_t* indices);

struct ObjectPoints {
  Tensor points;                // [n, 3], in the mesh's units
  std::vector<int64_t> vertex;  // the mesh vertex each point is, −1 for a surface sample
  std::vector<uint8_t> top;     // 1 on the articulated top part; empty without part labels
  const uint8_t* top_or_null() const { return top.empty() ? nullptr : top.data(); }
};

// n points of the mesh (above). `vertex_top` (optional, one per vertex, nonzero = top
// part) gives the points' part labels; a surface sample takes the label of its triangle
// corner with the largest barycentric weight.
Result<ObjectPoints> sample_object_points(const TriangleMesh& mesh, int64_t n, const Rng& rng, const uint8_t* vertex_top = nullptr);

struct NormalizedPoints {
  Tensor points;  // [count, 3] = (p − centroid) / scale
  Vec3 centroid{};
  float scale = 0;  // s_obj
};
Result<NormalizedPoints> normalize_points(const float* points, int64_t count);

enum class ObjectRotation {
  transpose,  // p' = Rᵀ p + t (GRAB)
  direct,     // p' = R p + t (H2O, ARCTIC)
};

struct ObjectConvention {
  ObjectRotation rotation = ObjectRotation::direct;
  bool articulated = false;

  // Values per frame in the object vector: t, rot6d and, when articulated, the angle.
  int64_t pose_size() const { return articulated ? 10 : 9; }
  // The pose rotation R (object frame → world: p' = R p + t) an object vector's rot6d
  // stands for, and the rot6d stored for R (its first two columns, the convention applied).
  Mat3 rotation_of(const float* rot6d) const {
    const Mat3 r = rot6d_to_matrix(rot6d);
    return rotation == ObjectRotation::transpose ? transpose(r) : r;
  }
  std::array<float, 6> rot6d_of(const Mat3& pose_rotation) const {
    std::array<float, 6> out{};
    matrix_to_rot6d(rotation == ObjectRotation::transpose ? transpose(pose_rotation) : pose_rotation, out.data());
    return out;
  }
  static Result<ObjectConvention> load(const WeightFile& file);
};

// out[count, 3] = points[count, 3] posed by one frame's object vector `pose`
// (pose_size() values). `top` (one per point, may be null) marks the articulated part;
// without it, or when not articulated, the angle is ignored (as in the release).
// out must not alias points.
void pose_object_points(const ObjectConvention& convention, const float* pose, const float* points, int64_t count,
                        const uint8_t* top, float* out);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

// The release's FPS picks points by exact float32 comparisons of (dx² + dz²) + dy², each
// term rounded on its own; a compiler contracting x·x + y into an FMA (GCC's default with
// -mfma) changes the picks. T2H_NO_FP_CONTRACT keeps such a function's arithmetic as
// written (clang: unless the user passes -ffp-contract=fast, which overrides pragmas).
#if defined(__clang__)
#define T2H_NO_FP_CONTRACT _Pragma("clang fp contract(off)")
#define T2H_NO_FP_CONTRACT_FUNCTION
#elif defined(__GNUC__)
#define T2H_NO_FP_CONTRACT
#define T2H_NO_FP_CONTRACT_FUNCTION __attribute__((optimize("fp-contract=off")))
#else
#define T2H_NO_FP_CONTRACT
#define T2H_NO_FP_CONTRACT_FUNCTION
#endif

inline Status geometry_error(const std::string& what) { return Status(StatusCode::invalid_argument, what); }

inline Status check_finite(const float* points, int64_t count, const char* what) {
  for (int64_t i = 0; i < 3 * count; ++i)
    if (!std::isfinite(points[i]))
      return geometry_error(std::string(what) + ": point " + std::to_string(i / 3) + " has a NaN or infinite coordinate");
  return ok_status();
}

// Appends `count` area-weighted surface samples to pool (see the header notes) and, when
// labels are given, the label of each sample's heaviest corner to top.
T2H_NO_FP_CONTRACT_FUNCTION inline Status sample_surface(const TriangleMesh& mesh, const Rng& rng, int64_t count,
                                                         const uint8_t* vertex_top, std::vector<float>& pool, std::vector<uint8_t>& top) {
  T2H_NO_FP_CONTRACT
  const float* v = mesh.vertices.data();
  const uint32_t* tri = mesh.triangles.data();
  const size_t faces = mesh.triangle_count();
  std::vector<double> cumulative(faces);
  double total = 0;
  for (size_t f = 0; f < faces; ++f) {
    const float *a = v + 3 * tri[3 * f], *b = v + 3 * tri[3 * f + 1], *c = v + 3 * tri[3 * f + 2];
    const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
    const double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
    const double nx = e1[1] * e2[2] - e1[2] * e2[1], ny = e1[2] * e2[0] - e1[0] * e2[2], nz = e1[0] * e2[1] - e1[1] * e2[0];
    total += std::sqrt(nx * nx + ny * ny + nz * nz);  // twice the area: only ratios matter
    cumulative[f] = total;
  }
  if (!(total > 0) || !std::isfinite(total))
    return geometry_error("the mesh's triangles have no area to sample points from");
  for (int64_t k = 0; k < count; ++k) {
    const uint64_t i = 3 * static_cast<uint64_t>(k);
    const double target = rng.uniform(RngStream::surface_points, i) * total;
    const size_t f = std::min(size_t(std::upper_bound(cumulative.begin(), cumulative.end(), target) - cumulative.begin()), faces - 1);
    const double r1 = std::sqrt(rng.uniform(RngStream::surface_points, i + 1)), r2 = rng.uniform(RngStream::surface_points, i + 2);
    const double w[3] = {1 - r1, r1 * (1 - r2), r1 * r2};
    const uint32_t* corner = tri + 3 * f;
    for (int d = 0; d < 3; ++d)
      pool.push_back(static_cast<float>(w[0] * v[3 * corner[0] + d] + w[1] * v[3 * corner[1] + d] + w[2] * v[3 * corner[2] + d]));
    if (vertex_top) {
      const int heaviest = w[1] > w[0] ? (w[2] > w[1] ? 2 : 1) : (w[2] > w[0] ? 2 : 0);
      top.push_back(vertex_top[corner[heaviest]] ? 1 : 0);
    }
  }
  return ok_status();
}

}  // namespace detail

T2H_NO_FP_CONTRACT_FUNCTION inline Status farthest_point_sampling(const float* points, int64_t count, int64_t n, int64_t* indices) {
  T2H_NO_FP_CONTRACT
  if (n < 1) return detail::geometry_error("farthest point sampling: asked for " + std::to_string(n) + " points");
  if (count < n)
    return detail::geometry_error("farthest point sampling: " + std::to_string(count) + " points given, fewer than the " +
                                  std::to_string(n) + " asked for");
  Status finite = detail::check_finite(points, count, "farthest point sampling");
  if (!finite) return finite;
  std::vector<float> distance(static_cast<size_t>(count), 1e10f);
  int64_t farthest = 0;
  for (int64_t k = 0; k < n; ++k) {
    indices[k] = farthest;
    const float cx = points[3 * farthest], cy = points[3 * farthest + 1], cz = points[3 * farthest + 2];
    float best = -1;
    for (int64_t i = 0; i < count; ++i) {
      const float* p = points + 3 * i;
      const float dx = p[0] - cx, dy = p[1] - cy, dz = p[2] - cz;
      const float d = (dx * dx + dz * dz) + dy * dy;
      if (d < distance[i]) distance[i] = d;
      if (distance[i] > best) best = distance[i], farthest = i;
    }
  }
  return ok_status();
}

inline Result<ObjectPoints> sample_object_points(const TriangleMesh& mesh, int64_t n, const Rng& rng, const uint8_t* vertex_top) {
  const std::string context = "sampling object points";
  if (n < 1) return detail::geometry_error(context + ": asked for " + std::to_string(n) + " points");
  if (mesh.vertices.empty() || mesh.vertices.size() % 3) return detail::geometry_error(context + ": the mesh has no vertices");
  const int64_t vertices = static_cast<int64_t>(mesh.vertex_count());
  std::vector<float> pool = mesh.vertices;
  std::vector<uint8_t> pool_top;
  if (vertex_top)
    for (int64_t i = 0; i < vertices; ++i) pool_top.push_back(vertex_top[i] ? 1 : 0);
  if (vertices < n) {
    // Surface samples need valid triangles; validate_mesh also rejects NaN vertices.
    Status valid = validate_mesh(mesh);
    if (!valid)
      return valid.with_context(context + ": the mesh has " + std::to_string(vertices) + " vertices, fewer than the " +
                                std::to_string(n) + " points needed, and cannot be sampled");
    Status s = detail::sample_surface(mesh, rng, surface_pool_factor * n - vertices, vertex_top, pool, pool_top);
    if (!s) return s.with_context(context);
  }
  const int64_t count = static_cast<int64_t>(pool.size() / 3);
  ObjectPoints out;
  out.vertex.resize(static_cast<size_t>(n));
  Status s = farthest_point_sampling(pool.data(), count, n, out.vertex.data());
  if (!s) return s.with_context(context);
  out.points.resize(Shape{n, 3});
  for (int64_t k = 0; k < n; ++k) {
    const int64_t i = out.vertex[k];
    std::copy(pool.begin() + 3 * i, pool.begin() + 3 * i + 3, out.points.row(k));
    if (vertex_top) out.top.push_back(pool_top[i]);
    if (i >= vertices) out.vertex[k] = -1;
  }
  return out;
}

T2H_NO_FP_CONTRACT_FUNCTION inline Result<NormalizedPoints> normalize_points(const float* points, int64_t count) {
  T2H_NO_FP_CONTRACT
  if (count < 1) return detail::geometry_error("normalising object points: no points");
  Status finite = detail::check_finite(points, count, "normalising object points");
  if (!finite) return finite;
  NormalizedPoints out;
  float sum[3] = {0, 0, 0};
  for (int64_t i = 0; i < count; ++i)
    for (int d = 0; d < 3; ++d) sum[d] += points[3 * i + d];
  for (int d = 0; d < 3; ++d) out.centroid[d] = sum[d] / static_cast<float>(count);
  out.points.resize(Shape{count, 3});
  float* p = out.points.data();
  for (int64_t i = 0; i < 3 * count; ++i) p[i] = points[i] - out.centroid[i % 3];
  for (int64_t i = 0; i < count; ++i)
    out.scale = std::max(out.scale, std::sqrt((p[3 * i] * p[3 * i] + p[3 * i + 1] * p[3 * i + 1]) + p[3 * i + 2] * p[3 * i + 2]));
  if (!(out.scale > 0) || !std::isfinite(out.scale))
    return detail::geometry_error("normalising object points: their spread is " + std::to_string(out.scale) +
                                  " (all points at one place, or coordinates too large)");
  for (int64_t i = 0; i < 3 * count; ++i) p[i] /= out.scale;
  return out;
}

inline Result<ObjectConvention> ObjectConvention::load(const WeightFile& file) {
  const std::string rotation_key = "text2hoi.dataset.object_rotation", articulated_key = "text2hoi.dataset.articulated";
  Result<std::string> rotation = file.get_string(rotation_key);
  if (!rotation) return rotation.status();
  Result<bool> articulated = file.get_bool(articulated_key);
  if (!articulated) return articulated.status();
  ObjectConvention c;
  if (*rotation == "transpose")
    c.rotation = ObjectRotation::transpose;
  else if (*rotation == "direct")
    c.rotation = ObjectRotation::direct;
  else
    return Status(StatusCode::format_error, "metadata '" + rotation_key + "' is '" + *rotation + "', expected 'transpose' or 'direct'");
  c.articulated = *articulated;
  return c;
}

inline void pose_object_points(const ObjectConvention& convention, const float* pose, const float* points, int64_t count,
                               const uint8_t* top, float* out) {
  const Mat3 r = convention.rotation_of(pose + 3);
  // Turning by the angle about (0, 0, −1) is turning by −angle about +z.
  const bool articulate = convention.articulated && top;
  const double angle = articulate ? pose[9] : 0;
  const float c = static_cast<float>(std::cos(angle)), s = static_cast<float>(std::sin(angle));
  for (int64_t i = 0; i < count; ++i) {
    const float* p = points + 3 * i;
    float q[3] = {p[0], p[1], p[2]};
    if (articulate && top[i]) q[0] = c * p[0] + s * p[1], q[1] = c * p[1] - s * p[0];
    const Vec3 v = rotate(r, q);
    for (int d = 0; d < 3; ++d) out[3 * i + d] = v[d] + pose[d];
  }
}

}  // namespace t2h
