// text2hoi/constraints.hpp — what a caller fixes of a generation's motion: the object's
// path or some keyframes of it, hand frames (the first frames of a continuation), and how
// they are kept through the stages after the sampler.
//
//   t2h::GenerateOptions options;
//   options.text = "Lift the mug.";
//   t2h::ObjectKeyframe up;
//   up.frame = 45, up.position = {0.f, 0.25f, 0.f};   // metres, the model's frame
//   options.constraints.object.push_back(up);
//   // or: options.constraints = t2h::continuation_of(previous, 10);   (pipeline.hpp)
//
// Not in the release; no retraining: the sampler imputes the given values (imputation.hpp)
// and the motion network generates the rest around them. Then:
// * Object keyframes: the object vector's translation, optionally its rotation and the
//   lid's angle, on one frame each. The sampler's object passes through them exactly.
//   Holding (hold.hpp) reshapes the object's path; pin_object_path() then bends that path
//   back through every keyframe: on a keyframe the pose is the given one, between two
//   keyframes the correction (a turn about the object's origin, a shift, an angle) is
//   interpolated (slerp, linear), and before the first and after the last it fades out
//   over border_frames, or longer where it is large (at most 1 cm and 0.05 rad a frame on
//   average; minimum jerk). lift_onto_support() then raises any other frame the bend left
//   below the support by what it sinks. The hands attached afterwards carry the object on
//   that path.
// * Hand keyframes: the first 3 entries of a hand vector (its translation), the first 9 (and
//   its global orientation) or all of them, on one frame each. The refiner and settling
//   change the hands, so the given entries are put back after them with impose_known()'s
//   border blend (imputation.hpp), over border_frames or longer where the hand has moved
//   far from them (hand_border_frames: at most 1 cm a frame on average).
// An object path given on every frame is followed exactly; the verb's own motion (verb.hpp)
// shows only between sparse keyframes.
//
// As JSON (the CLI's --object-path FILE.json, the npm module, the page; parse_constraints):
//   {"object": [{"frame": 0, "position": [x, y, z],
//                "rotation": [[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]],  (optional)
//                "angle": 0.4},                                                 (optional)
//               …],
//    "left":  [{"frame": 0, "translation": [x, y, z], "orientation": [[…], […], […]]}, …],
//    "right": [{"frame": 0, "params": [99 numbers]}, …],
//    "passes": 1, "border_frames": 8}
// every member optional; a hand keyframe gives "params" (3, 9 or all hand_features numbers)
// or "translation" with an optional "orientation" (the global orientation's matrix). An
// unknown member is an error (a misspelt "postion" is not ignored). continuation_from_json
// reads the CLI's --json output of an earlier generation instead.
//
// imputation_of() checks everything before any step runs: frames in [0, frames), one keyframe
// per frame and agent, finite numbers, a proper rotation (orthonormal within 1e-3, det +1;
// rounded to the nearest rot6d), a hand the generation has, an angle only for articulated
// models, passes and border in range.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "denoiser.hpp"
#include "detail/json_reader.hpp"
#include "geometry.hpp"
#include "hold.hpp"
#include "imputation.hpp"
#include "rotation.hpp"
#include "status.hpp"

namespace t2h {

struct ObjectKeyframe {
  int64_t frame = 0;
  Vec3 position{};               // the object vector's translation: its origin, metres, the model's frame
  std::optional<Mat3> rotation;  // object frame → world (p' = R p + t), row-major; none: free
  std::optional<float> angle;    // the lid's angle in radians (articulated models); none: free
};

struct HandKeyframe {
  int64_t frame = 0;
  bool right = true;
  // The hand vector's first 3 entries (translation), first 9 (and the global orientation's
  // rot6d) or all hand_features of it (docs/conventions.md).
  std::vector<float> params;
};

struct MotionConstraints {
  std::vector<ObjectKeyframe> object;
  std::vector<HandKeyframe> hands;
  int passes = 1;             // resampling passes per step (Imputation::passes): r× the diffusion's time
  int64_t border_frames = 8;  // the blend around given values (imputation.hpp, pin_object_path)
  bool empty() const { return object.empty() && hands.empty(); }
  // The last frame any keyframe names (−1 when empty).
  int64_t last_frame() const {
    int64_t last = -1;
    for (const ObjectKeyframe& k : object) last = std::max(last, k.frame);
    for (const HandKeyframe& k : hands) last = std::max(last, k.frame);
    return last;
  }
};

// The constraints as the sampler's known values, for a motion of `frames` frames with the
// hands present (left, right); an error naming the keyframe at fault otherwise.
inline Result<Imputation> imputation_of(const MotionConstraints& constraints, const DenoiserSizes& sizes, const ObjectConvention& convention,
                                        int64_t frames, bool left, bool right);

// A continuation: the last `overlap` frames of an earlier motion (object vectors
// [frames, object_features]; hand vectors [frames, hand_features], null for an absent hand)
// as keyframes of the first `overlap` frames of the next one, every entry given.
// Pipeline::continuation_of takes a Generation.
inline Result<MotionConstraints> continuation_of(const ObjectConvention& convention, const float* object_params, int64_t object_features,
                                                 std::array<const float*, 2> hands, int64_t hand_features, int64_t frames, int64_t overlap);

// Constraints from their JSON form (above); errors name the member at fault (the numbers
// are checked against the model by imputation_of).
inline Result<MotionConstraints> parse_constraints(const std::string& json, const std::string& source = "constraints");

// A continuation of an earlier generation from its JSON export (export.hpp: object.params,
// left/right.params): the constraints, and which hands it had.
struct JsonContinuation {
  MotionConstraints constraints;
  std::array<bool, 2> hands{};  // left, right
  std::string object_name;      // its catalogue object ("" for a mesh of the caller's)
  int64_t frames = 0;
};
inline Result<JsonContinuation> continuation_from_json(const std::string& json, const ObjectConvention& convention, int64_t hand_features,
                                                       int64_t overlap, const std::string& source = "continuation");

// Bends `path` through the object keyframes (see the top of this header).
inline void pin_object_path(const MotionConstraints& constraints, const ObjectConvention& convention, ObjectPath& path);
// Raises every frame but the keyframes whose lowest point is below `support` (along `up`) onto it.
inline void lift_onto_support(const MotionConstraints& constraints, const LowestPoint& lowest, double support, const Vec3d& up,
                              ObjectPath& path);
// The border of the blend that puts the given hand entries back on `params` [frames, H] of
// hand `right`: border_frames, or more where the hand's translation is far from them.
inline int64_t hand_border_frames(const MotionConstraints& constraints, bool right, const float* params, int64_t hand_features,
                                  int64_t frames);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

// The pose rotation that the object vector's rot6d of R stands for (Gram–Schmidt of it):
// R itself, rounded, for a proper rotation.
inline Mat3 stored_pose_rotation(const ObjectConvention& convention, const Mat3& pose_rotation) {
  return convention.rotation_of(convention.rot6d_of(pose_rotation).data());
}

inline Status check_rotation(const Mat3& r, const std::string& where) {
  for (float v : r)
    if (!std::isfinite(v)) return Status(StatusCode::invalid_argument, where + ": the rotation has a number that is not finite");
  double worst = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double dot = 0;
      for (int k = 0; k < 3; ++k) dot += double(r[3 * k + i]) * r[3 * k + j];
      worst = std::max(worst, std::fabs(dot - (i == j ? 1.0 : 0.0)));
    }
  const double det = double(r[0]) * (double(r[4]) * r[8] - double(r[5]) * r[7]) - double(r[1]) * (double(r[3]) * r[8] - double(r[5]) * r[6]) +
                     double(r[2]) * (double(r[3]) * r[7] - double(r[4]) * r[6]);
  if (worst > 1e-3 || det < 0)
    return Status(StatusCode::invalid_argument, where + ": the rotation is not a proper rotation matrix (orthonormal within 1e-3, det +1; " +
                                                    "its columns are off by " + std::to_string(worst) + ", det " + std::to_string(det) + ")");
  return ok_status();
}

}  // namespace detail

inline Result<Imputation> imputation_of(const MotionConstraints& c, const DenoiserSizes& z, const ObjectConvention& convention, int64_t frames,
                                        bool left, bool right) {
  auto bad = [](const std::string& why) { return Status(StatusCode::invalid_argument, why); };
  if (c.passes < 1 || c.passes > Imputation::max_passes)
    return bad("constraints: " + std::to_string(c.passes) + " resampling passes; 1 … " + std::to_string(Imputation::max_passes) + " are allowed");
  if (c.border_frames < 0 || c.border_frames > z.max_frames)
    return bad("constraints: a border of " + std::to_string(c.border_frames) + " frames; 0 … " + std::to_string(z.max_frames) + " are allowed");
  Imputation out;
  out.passes = c.passes;
  out.border_frames = c.border_frames;
  out.weight.assign(static_cast<size_t>(z.motion_size()), 0.f);
  out.value.assign(out.weight.size(), 0.f);
  auto frame_ok = [&](int64_t frame, const std::string& what) -> Status {
    if (frame < 0 || frame >= frames)
      return bad(what + " names frame " + std::to_string(frame) + ", but the motion has frames 0 … " + std::to_string(frames - 1));
    return ok_status();
  };
  auto give = [&](int64_t offset, float value, const std::string& what) -> Status {
    const size_t i = static_cast<size_t>(offset);
    if (!std::isfinite(value)) return bad(what + " has a number that is not finite");
    if (out.weight[i] != 0.f) return bad(what + ": that frame is given twice");
    out.weight[i] = 1.f, out.value[i] = value;
    return ok_status();
  };
  const int64_t O = z.object_features, H = z.hand_features;
  for (const ObjectKeyframe& k : c.object) {
    const std::string what = "object keyframe at frame " + std::to_string(k.frame);
    if (Status s = frame_ok(k.frame, "an object keyframe"); !s) return s;
    const int64_t row = z.object_offset() + k.frame * O;
    for (int d = 0; d < 3; ++d)
      if (Status s = give(row + d, k.position[size_t(d)], what); !s) return s;
    if (k.rotation) {
      if (Status s = detail::check_rotation(*k.rotation, what); !s) return s;
      const std::array<float, 6> nearest = convention.rot6d_of(detail::stored_pose_rotation(convention, *k.rotation));
      for (int d = 0; d < 6; ++d)
        if (Status s = give(row + 3 + d, nearest[size_t(d)], what); !s) return s;
    }
    if (k.angle) {
      if (!convention.articulated || O < 10)
        return bad(what + " gives a lid angle, but the model's objects are rigid (" + std::to_string(O) + " object features, no angle)");
      if (Status s = give(row + 9, *k.angle, what); !s) return s;
    }
  }
  for (const HandKeyframe& k : c.hands) {
    const char* side = k.right ? "right" : "left";
    const std::string what = std::string(side) + "-hand keyframe at frame " + std::to_string(k.frame);
    if (!(k.right ? right : left))
      return bad(what + ": the generation has no " + side + " hand (its hand type is " +
                 (left && right ? "both" : left ? "left" : "right") + ")");
    if (Status s = frame_ok(k.frame, "a " + std::string(side) + "-hand keyframe"); !s) return s;
    const int64_t n = static_cast<int64_t>(k.params.size());
    if (n != 3 && n != 9 && n != H)
      return bad(what + " has " + std::to_string(n) + " numbers; 3 (translation), 9 (and global orientation) or " + std::to_string(H) +
                 " (the whole hand vector) are accepted");
    const int64_t row = (k.right ? z.right_offset() : 0) + k.frame * H;
    for (int64_t d = 0; d < n; ++d)
      if (Status s = give(row + d, k.params[size_t(d)], what); !s) return s;
  }
  return out;
}

inline Result<MotionConstraints> continuation_of(const ObjectConvention& convention, const float* object_params, int64_t object_features,
                                                 std::array<const float*, 2> hands, int64_t hand_features, int64_t frames, int64_t overlap) {
  if (overlap < 1 || overlap > frames)
    return Status(StatusCode::invalid_argument, "continuation: an overlap of " + std::to_string(overlap) + " frames; the earlier motion has " +
                                                    std::to_string(frames) + ", so 1 … " + std::to_string(frames) + " are allowed");
  if (object_features != convention.pose_size())
    return Status(StatusCode::invalid_argument, "continuation: the earlier object vectors have " + std::to_string(object_features) +
                                                    " numbers, this model's " + std::to_string(convention.pose_size()));
  MotionConstraints c;
  for (int64_t k = 0; k < overlap; ++k) {
    const int64_t from = frames - overlap + k;
    const float* x = object_params + from * object_features;
    ObjectKeyframe key;
    key.frame = k;
    key.position = {x[0], x[1], x[2]};
    key.rotation = convention.rotation_of(x + 3);
    if (convention.articulated) key.angle = x[9];
    c.object.push_back(key);
    for (int h = 0; h < 2; ++h)
      if (hands[size_t(h)]) {
        const float* p = hands[size_t(h)] + from * hand_features;
        c.hands.push_back({k, h == 1, std::vector<float>(p, p + hand_features)});
      }
  }
  return c;
}

namespace detail {

// Reads JSON members into constraints; `where` names the value for error messages.
class ConstraintReader {
 public:
  explicit ConstraintReader(std::string source) : source_(std::move(source)) {}

  Status numbers(const JsonValue* v, const std::string& where, std::vector<float>& out) const {
    out.clear();
    if (!v || !v->is_array()) return bad(where + " must be an array of numbers");
    for (const JsonValue& item : v->items) {
      if (!item.is_number()) return bad(where + " must be an array of numbers");
      out.push_back(static_cast<float>(item.number));
    }
    return ok_status();
  }
  Status vec3(const JsonValue* v, const std::string& where, Vec3& out) const {
    std::vector<float> n;
    if (Status s = numbers(v, where, n); !s) return s;
    if (n.size() != 3) return bad(where + " must have 3 numbers, not " + std::to_string(n.size()));
    out = {n[0], n[1], n[2]};
    return ok_status();
  }
  // A 3×3 matrix as 3 rows of 3 numbers, or 9 numbers row by row.
  Status matrix(const JsonValue* v, const std::string& where, Mat3& out) const {
    std::vector<float> all, row;
    if (v && v->is_array() && v->items.size() == 3 && v->items[0].is_array()) {
      for (size_t r = 0; r < 3; ++r) {
        if (Status s = numbers(&v->items[r], where + " row " + std::to_string(r), row); !s) return s;
        if (row.size() != 3) return bad(where + " row " + std::to_string(r) + " must have 3 numbers");
        all.insert(all.end(), row.begin(), row.end());
      }
    } else if (Status s = numbers(v, where, all); !s || all.size() != 9) {
      return bad(where + " must be a 3×3 matrix: 3 rows of 3 numbers, or 9 numbers row by row");
    }
    std::copy(all.begin(), all.end(), out.begin());
    return ok_status();
  }
  Status frame(const JsonValue* v, const std::string& where, int64_t& out) const {
    if (!v) return bad(where + " needs a \"frame\"");
    if (!v->is_number() || v->number != std::floor(v->number) || std::fabs(v->number) > 1e9)
      return bad(where + ": \"frame\" must be a whole number");
    out = static_cast<int64_t>(v->number);
    return ok_status();
  }
  Status only(const JsonValue& object, std::initializer_list<const char*> keys, const std::string& where) const {
    if (!object.is_object()) return bad(where + " must be a JSON object");
    for (const auto& member : object.members)
      if (std::none_of(keys.begin(), keys.end(), [&](const char* k) { return member.first == k; })) {
        std::string known;
        for (const char* k : keys) known += (known.empty() ? "" : ", ") + std::string(k);
        return bad(where + " has an unknown member \"" + member.first + "\" (known: " + known + ")");
      }
    return ok_status();
  }
  Status bad(const std::string& why) const { return Status(StatusCode::invalid_argument, source_ + ": " + why); }

 private:
  std::string source_;
};

}  // namespace detail

inline Result<MotionConstraints> parse_constraints(const std::string& json, const std::string& source) {
  const detail::ConstraintReader in(source);
  Result<detail::JsonValue> doc = detail::parse_json(json.data(), json.size());
  if (!doc) return in.bad(doc.status().message());
  if (Status s = in.only(*doc, {"object", "left", "right", "passes", "border_frames"}, "the document"); !s) return s;
  MotionConstraints c;
  auto whole = [&](const char* key, int64_t low, int64_t high, int64_t& out) -> Status {
    const detail::JsonValue* v = doc->find(key);
    if (!v) return ok_status();
    if (!v->is_number() || v->number != std::floor(v->number) || v->number < double(low) || v->number > double(high))
      return in.bad(std::string("\"") + key + "\" must be a whole number " + std::to_string(low) + " … " + std::to_string(high));
    out = static_cast<int64_t>(v->number);
    return ok_status();
  };
  int64_t passes = c.passes;
  if (Status s = whole("passes", 1, Imputation::max_passes, passes); !s) return s;
  c.passes = static_cast<int>(passes);
  if (Status s = whole("border_frames", 0, 100000, c.border_frames); !s) return s;
  if (const detail::JsonValue* list = doc->find("object")) {
    if (!list->is_array()) return in.bad("\"object\" must be an array of keyframes");
    for (size_t i = 0; i < list->items.size(); ++i) {
      const detail::JsonValue& item = list->items[i];
      const std::string where = "object keyframe " + std::to_string(i);
      if (Status s = in.only(item, {"frame", "position", "rotation", "angle"}, where); !s) return s;
      ObjectKeyframe k;
      if (Status s = in.frame(item.find("frame"), where, k.frame); !s) return s;
      if (Status s = in.vec3(item.find("position"), where + " \"position\"", k.position); !s) return s;
      if (const detail::JsonValue* r = item.find("rotation")) {
        Mat3 m{};
        if (Status s = in.matrix(r, where + " \"rotation\"", m); !s) return s;
        k.rotation = m;
      }
      if (const detail::JsonValue* a = item.find("angle")) {
        if (!a->is_number()) return in.bad(where + " \"angle\" must be a number (radians)");
        k.angle = static_cast<float>(a->number);
      }
      c.object.push_back(k);
    }
  }
  for (const char* side : {"left", "right"}) {
    const detail::JsonValue* list = doc->find(side);
    if (!list) continue;
    if (!list->is_array()) return in.bad(std::string("\"") + side + "\" must be an array of keyframes");
    for (size_t i = 0; i < list->items.size(); ++i) {
      const detail::JsonValue& item = list->items[i];
      const std::string where = std::string(side) + "-hand keyframe " + std::to_string(i);
      if (Status s = in.only(item, {"frame", "params", "translation", "orientation"}, where); !s) return s;
      HandKeyframe k;
      k.right = std::string(side) == "right";
      if (Status s = in.frame(item.find("frame"), where, k.frame); !s) return s;
      const detail::JsonValue* params = item.find("params");
      const detail::JsonValue* translation = item.find("translation");
      if (bool(params) == bool(translation)) return in.bad(where + " needs \"params\" or \"translation\" (one of them)");
      if (params) {
        if (item.find("orientation")) return in.bad(where + ": \"orientation\" goes with \"translation\", not \"params\"");
        if (Status s = in.numbers(params, where + " \"params\"", k.params); !s) return s;
      } else {
        Vec3 t{};
        if (Status s = in.vec3(translation, where + " \"translation\"", t); !s) return s;
        k.params.assign(t.begin(), t.end());
        if (const detail::JsonValue* o = item.find("orientation")) {
          Mat3 m{};
          if (Status s = in.matrix(o, where + " \"orientation\"", m); !s) return s;
          if (Status s = detail::check_rotation(m, where); !s) return s;
          float r6[6];
          matrix_to_rot6d(m, r6);
          k.params.insert(k.params.end(), r6, r6 + 6);
        }
      }
      c.hands.push_back(std::move(k));
    }
  }
  return c;
}

inline Result<JsonContinuation> continuation_from_json(const std::string& json, const ObjectConvention& convention, int64_t hand_features,
                                                       int64_t overlap, const std::string& source) {
  const detail::ConstraintReader in(source);
  Result<detail::JsonValue> doc = detail::parse_json(json.data(), json.size());
  if (!doc) return in.bad(doc.status().message());
  if (!doc->is_object()) return in.bad("the document is not a generation's JSON (an object with \"object\" and \"frames\")");
  JsonContinuation out;
  // Rows [frames][width] of a generation's array into one flat vector.
  auto rows = [&](const detail::JsonValue* v, const std::string& where, int64_t width, std::vector<float>& flat) -> Status {
    if (!v || !v->is_array() || v->items.empty()) return in.bad(where + " is missing or empty: not a generation's JSON (text2hoi --json)");
    flat.clear();
    std::vector<float> row;
    for (size_t f = 0; f < v->items.size(); ++f) {
      if (Status s = in.numbers(&v->items[f], where + " frame " + std::to_string(f), row); !s) return s;
      if (int64_t(row.size()) != width)
        return in.bad(where + " frame " + std::to_string(f) + " has " + std::to_string(row.size()) + " numbers; this model's have " +
                      std::to_string(width));
      flat.insert(flat.end(), row.begin(), row.end());
    }
    return ok_status();
  };
  const detail::JsonValue* object = doc->find("object");
  std::vector<float> object_params, hands[2];
  if (Status s = rows(object && object->is_object() ? object->find("params") : nullptr, "object.params", convention.pose_size(), object_params);
      !s)
    return s;
  out.frames = static_cast<int64_t>(object_params.size()) / convention.pose_size();
  for (int h = 0; h < 2; ++h) {
    const detail::JsonValue* hand = doc->find(h == 0 ? "left" : "right");
    if (!hand) continue;
    const std::string where = std::string(h == 0 ? "left" : "right") + ".params";
    if (Status s = rows(hand->is_object() ? hand->find("params") : nullptr, where, hand_features, hands[h]); !s) return s;
    if (int64_t(hands[h].size()) != out.frames * hand_features)
      return in.bad(where + " has " + std::to_string(hands[h].size() / size_t(hand_features)) + " frames, object.params " +
                    std::to_string(out.frames));
    out.hands[size_t(h)] = true;
  }
  if (const detail::JsonValue* name = doc->find("object_name"); name && name->type == detail::JsonValue::Type::string)
    out.object_name = name->string;
  Result<MotionConstraints> c = continuation_of(convention, object_params.data(), convention.pose_size(),
                                                {out.hands[0] ? hands[0].data() : nullptr, out.hands[1] ? hands[1].data() : nullptr},
                                                hand_features, out.frames, overlap);
  if (!c) return in.bad(c.status().message());
  out.constraints = std::move(*c);
  return out;
}

namespace detail {

// A correction of the object's pose: a turn about its origin, a shift, the lid's angle.
struct PathCorrection {
  Mat3d turn{1, 0, 0, 0, 1, 0, 0, 0, 1};
  Vec3d shift{0, 0, 0};
  double angle = 0;
};

// Frames over which a correction fades out: border_frames, or more where the correction is
// large, so that it moves the object by at most fade_step per frame on average (minimum
// jerk peaks at 1.875 times its mean speed).
constexpr double fade_step = 0.01;       // m a frame
constexpr double fade_turn_step = 0.05;  // rad a frame
inline double fade_frames(int64_t border_frames, const PathCorrection& c) {
  const double distance = std::sqrt(c.shift[0] * c.shift[0] + c.shift[1] * c.shift[1] + c.shift[2] * c.shift[2]);
  const double turn = std::acos(std::clamp((c.turn[0] + c.turn[4] + c.turn[8] - 1) / 2, -1.0, 1.0));
  const double needed = 1.875 * std::max({distance / fade_step, turn / fade_turn_step, std::fabs(c.angle) / fade_turn_step});
  return std::max(double(std::max<int64_t>(border_frames, 0)), std::ceil(needed));
}

}  // namespace detail

inline void pin_object_path(const MotionConstraints& c, const ObjectConvention& convention, ObjectPath& path) {
  const int64_t L = path.frames();
  using Correction = detail::PathCorrection;  // per frame, given on keyframes
  std::vector<std::optional<Correction>> given(static_cast<size_t>(L));
  for (const ObjectKeyframe& k : c.object) {
    if (k.frame < 0 || k.frame >= L) continue;
    const RigidPose& p = path.pose[size_t(k.frame)];
    Correction corr;
    if (k.rotation) corr.turn = detail::mat_mul(detail::to_double(detail::stored_pose_rotation(convention, *k.rotation)), detail::mat_transpose(p.r));
    for (int d = 0; d < 3; ++d) corr.shift[size_t(d)] = double(k.position[size_t(d)]) - p.t[size_t(d)];
    if (k.angle) corr.angle = double(*k.angle) - path.angle[size_t(k.frame)];
    given[size_t(k.frame)] = corr;
  }
  auto mix = [](const Correction& a, const Correction& b, double s) {
    Correction m;
    m.turn = detail::slerp(a.turn, b.turn, s);
    for (int d = 0; d < 3; ++d) m.shift[size_t(d)] = a.shift[size_t(d)] + s * (b.shift[size_t(d)] - a.shift[size_t(d)]);
    m.angle = a.angle + s * (b.angle - a.angle);
    return m;
  };
  std::vector<int64_t> keys;
  for (int64_t f = 0; f < L; ++f)
    if (given[size_t(f)]) keys.push_back(f);
  if (keys.empty()) return;
  for (int64_t f = 0; f < L; ++f) {
    Correction corr;
    const auto next = std::lower_bound(keys.begin(), keys.end(), f);
    if (next != keys.end() && *next == f) {
      corr = *given[size_t(f)];
    } else if (next == keys.begin() || next == keys.end()) {  // before the first or after the last keyframe
      const int64_t k = next == keys.end() ? keys.back() : *next;
      const double d = double(k > f ? k - f : f - k);
      const double B = detail::fade_frames(c.border_frames, *given[size_t(k)]);
      if (d > B) continue;
      corr = mix(Correction{}, *given[size_t(k)], 1 - min_jerk(d / (B + 1)));
    } else {
      const int64_t a = *(next - 1), b = *next;
      corr = mix(*given[size_t(a)], *given[size_t(b)], double(f - a) / double(b - a));
    }
    RigidPose& p = path.pose[size_t(f)];
    p.r = detail::mat_mul(corr.turn, p.r);
    for (int d = 0; d < 3; ++d) p.t[size_t(d)] += corr.shift[size_t(d)];
    path.angle[size_t(f)] += corr.angle;
  }
}

inline void lift_onto_support(const MotionConstraints& c, const LowestPoint& lowest, double support, const Vec3d& up, ObjectPath& path) {
  std::vector<uint8_t> key(static_cast<size_t>(path.frames()), 0);
  for (const ObjectKeyframe& k : c.object)
    if (k.frame >= 0 && k.frame < path.frames()) key[size_t(k.frame)] = 1;
  for (int64_t f = 0; f < path.frames(); ++f) {
    if (key[size_t(f)]) continue;
    RigidPose& p = path.pose[size_t(f)];
    const double sink = support - lowest(p);
    if (sink > 0)
      for (int d = 0; d < 3; ++d) p.t[size_t(d)] += sink * up[size_t(d)];
  }
}

inline int64_t hand_border_frames(const MotionConstraints& c, bool right, const float* params, int64_t hand_features, int64_t frames) {
  double far = 0;
  for (const HandKeyframe& k : c.hands) {
    if (k.right != right || k.frame < 0 || k.frame >= frames) continue;
    const float* x = params + k.frame * hand_features;
    double d2 = 0;
    for (size_t d = 0; d < 3 && d < k.params.size(); ++d) d2 += (double(k.params[d]) - x[d]) * (double(k.params[d]) - x[d]);
    far = std::max(far, std::sqrt(d2));
  }
  return std::max<int64_t>(c.border_frames, static_cast<int64_t>(std::ceil(1.875 * far / detail::fade_step)));
}

}  // namespace t2h
