// text2hoi/touch.hpp — where the generated hands touch the object: for points on the
// object, how near a hand came to each over the whole motion. It is what the GLB's
// contact colours show (export.hpp) and the JSON's contact.touch records, so the colours
// sit where a person sees the fingers, whatever the contact CVAE predicted.
//
//   t2h::TouchHands hands{{left_vertices, right_vertices}, hand_vertex_count};  // [frames, V, 3] or null
//   std::vector<float> touch = t2h::hand_touch(convention, object_params, frames, hands,
//                                              points, count, point_top);      // [count] in [0, 1]
//
// touch = 1 where some hand vertex came within TouchScale::touching of the point on some
// frame, 0 where none came within TouchScale::none, linear between. Points are in the
// object frame (metres); `point_top` (null: none) marks an articulated object's top part,
// which turns with the frame's lid angle (geometry.hpp's convention). The result is the
// same bits on any thread count (a maximum over frames).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "geometry.hpp"
#include "rotation.hpp"

namespace t2h {

struct TouchScale {
  double touching = 0.004;  // m: a hand vertex this near (the hand mesh's vertices lie ~4 mm apart)
  double none = 0.02;       // m: farther is no touch
};

struct TouchHands {
  std::array<const float*, 2> vertices{};  // per hand (left, right): [frames, V, 3] world, or null when absent
  int64_t count = 0;                       // V
};

std::vector<float> hand_touch(const ObjectConvention& convention, const float* object_params, int64_t frames, const TouchHands& hands,
                              const float* points, int64_t count, const uint8_t* point_top, const TouchScale& scale = {});

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

// One frame's hand vertices in the object frame, bucketed in cubes of side `cell` (sorted
// by cube), for the nearest-vertex queries within one cube's distance.
class HandCells {
 public:
  explicit HandCells(double cell) : cell_(cell) {}

  void assign(std::vector<std::array<double, 3>>& vertices) {
    entries_.clear();
    lo_ = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi_ = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
    for (const auto& v : vertices) {
      for (int d = 0; d < 3; ++d) lo_[d] = std::min(lo_[d], v[d]), hi_[d] = std::max(hi_[d], v[d]);
      entries_.push_back({key(cube(v)), v});
    }
    std::sort(entries_.begin(), entries_.end(), [](const Entry& a, const Entry& b) { return a.key < b.key; });
  }

  // The distance from p to the nearest vertex, or `cell_` when none is nearer.
  double nearest(const std::array<double, 3>& p) const {
    for (int d = 0; d < 3; ++d)
      if (p[d] < lo_[d] - cell_ || p[d] > hi_[d] + cell_) return cell_;
    double best = cell_ * cell_;
    const std::array<int64_t, 3> c = cube(p);
    for (int64_t dx = -1; dx <= 1; ++dx)
      for (int64_t dy = -1; dy <= 1; ++dy) {
        // The three cubes along z have consecutive keys: one search, one run.
        const int64_t first = key({c[0] + dx, c[1] + dy, c[2] - 1}), last = key({c[0] + dx, c[1] + dy, c[2] + 1});
        auto it = std::lower_bound(entries_.begin(), entries_.end(), first, [](const Entry& e, int64_t x) { return e.key < x; });
        for (; it != entries_.end() && it->key <= last; ++it) {
          const double ex = it->p[0] - p[0], ey = it->p[1] - p[1], ez = it->p[2] - p[2];
          best = std::min(best, ex * ex + ey * ey + ez * ez);
        }
      }
    return std::sqrt(best);
  }

 private:
  struct Entry {
    int64_t key;
    std::array<double, 3> p;
  };
  std::array<int64_t, 3> cube(const std::array<double, 3>& p) const {
    return {static_cast<int64_t>(std::floor(p[0] / cell_)), static_cast<int64_t>(std::floor(p[1] / cell_)),
            static_cast<int64_t>(std::floor(p[2] / cell_))};
  }
  // Cubes within ±2^20 of the object (±20 km at 2 cm) map one to one, z fastest; a hand
  // vertex farther (only in nonsense motion) shares a key with a far cube: a distance is
  // still computed from its true position, so it is never taken for near.
  static int64_t key(const std::array<int64_t, 3>& c) {
    const int64_t span = int64_t{1} << 21, half = span / 2;
    auto wrap = [&](int64_t x) { return ((x + half) % span + span) % span; };
    return (wrap(c[0]) * span + wrap(c[1])) * span + wrap(c[2]);
  }

  double cell_;
  std::vector<Entry> entries_;
  std::array<double, 3> lo_{}, hi_{};
};

}  // namespace detail

inline std::vector<float> hand_touch(const ObjectConvention& convention, const float* object_params, int64_t frames, const TouchHands& hands,
                                     const float* points, int64_t count, const uint8_t* point_top, const TouchScale& scale) {
  std::vector<float> touch(static_cast<size_t>(count), 0.f);
  const int64_t width = convention.pose_size();
  const bool turns_top = convention.articulated && point_top;
  detail::HandCells cells(scale.none);
  std::vector<std::array<double, 3>> local;
  std::vector<float> top_points, turned;  // the top part's points, and them turned by one frame's lid angle
  std::vector<int64_t> top_index;
  if (turns_top)
    for (int64_t i = 0; i < count; ++i)
      if (point_top[i]) top_index.push_back(i), top_points.insert(top_points.end(), points + 3 * i, points + 3 * i + 3);
  const std::vector<uint8_t> all_top(top_index.size(), 1);
  turned.resize(top_points.size());

  for (int64_t f = 0; f < frames; ++f) {
    const float* pose = object_params + f * width;
    const Mat3 r = convention.rotation_of(pose + 3);  // object → world: w = R p + t
    local.clear();
    for (const float* v : hands.vertices) {
      if (!v) continue;
      for (int64_t k = 0; k < hands.count; ++k) {
        const float* w = v + (f * hands.count + k) * 3;
        const double d[3] = {w[0] - pose[0], w[1] - pose[1], w[2] - pose[2]};
        local.push_back({r[0] * d[0] + r[3] * d[1] + r[6] * d[2], r[1] * d[0] + r[4] * d[1] + r[7] * d[2], r[2] * d[0] + r[5] * d[1] + r[8] * d[2]});
      }
    }
    if (local.empty()) break;
    cells.assign(local);
    auto raise = [&](int64_t i, const float* p) {
      const double d = cells.nearest({p[0], p[1], p[2]});
      const double t = std::min(1.0, std::max(0.0, (scale.none - d) / (scale.none - scale.touching)));
      touch[static_cast<size_t>(i)] = std::max(touch[static_cast<size_t>(i)], static_cast<float>(t));
    };
    if (!top_index.empty()) {  // the lid turned by this frame's angle, in the object frame
      const float lid_only[10] = {0, 0, 0, 1, 0, 0, 1, 0, 0, pose[9]};  // no move, identity rot6d (rotation.hpp), the angle
      pose_object_points(convention, lid_only, top_points.data(), static_cast<int64_t>(top_index.size()), all_top.data(), turned.data());
      for (size_t j = 0; j < top_index.size(); ++j) raise(top_index[j], turned.data() + 3 * j);
    }
    for (int64_t i = 0; i < count; ++i)
      if (!turns_top || !point_top[i]) raise(i, points + 3 * i);
  }
  return touch;
}

}  // namespace t2h
