// text2hoi/placement.hpp — a user's object mesh brought into the model's frame the way the
// catalogue's objects are: upright, a graspable size, standing on the support.
//
//   t2h::Result<t2h::SceneFrame> frame = t2h::SceneFrame::load(file);   // what the model's world is
//   t2h::PlacementOptions options;                                     // defaults: see below
//   options.units = t2h::LengthUnit::cm;                               // e.g. "the file is in cm"
//   t2h::Result<t2h::Placement> p = t2h::plan_placement(mesh, *frame, options);
//   t2h::TriangleMesh placed = p->applied(mesh);   // placed = scale · R · v + translation
//   std::puts(p->notice.c_str());                  // what was done, in one sentence
//
// The pipeline does this to every mesh a caller passes (GenerateOptions::object.mesh: the
// CLI's --object FILE, the C API, the WASM module, the page's upload); catalogue meshes are
// already in the model's frame and are never moved. Generation::placement records what was
// applied, the exports use the placed mesh and the JSON writes the transform.
//
// The model's frame (SceneFrame, from the weight file's metadata):
//   text2hoi.dataset.up_axis        "y" (default) or "z": the world's up axis
//   text2hoi.objects.origin         "base": catalogue meshes stand with their lowest point at
//                                   0 along up and their footprint (bounding box across up)
//                                   centred on the origin (our generator's objects); absent:
//                                   the meshes are in a dataset's own frame (the release's)
//   text2hoi.dataset.support_height the support's (table top's) height along up, metres
//   text2hoi.dataset.mouth          [3] the person's mouth, metres (hold.hpp's drinking)
//
// Steps, in order (each one only where it applies):
// 1. Up axis: the mesh's up (PlacementOptions::up; default +Y for OBJ, PLY and GLB — glTF's
//    own convention, and what Blender, Maya and 3ds Max export by default — and the model's
//    own up for a mesh built in memory) is turned onto the model's up by the 90° or 180°
//    rotation about a coordinate axis that maps one onto the other.
// 2. Units: scale = the unit's metres (PlacementOptions::units), or fit / longest side
//    (PlacementOptions::fit), else automatic: metres if the longest side is a graspable
//    size (min_graspable … max_graspable), else centimetres, else millimetres if that makes
//    it graspable, else scaled so that the longest side is default_size. Inches only when
//    asked (an automatic guess between cm and inches would be a coin toss).
// 3. Position: the footprint centred on the origin and the lowest point at 0 along up.
// Models whose meshes are in a dataset's frame (no text2hoi.objects.origin) keep a mesh's
// numbers unless asked: only a GLB's or a given --up's axis turn and given units or fit
// apply, about the origin, and nothing is moved. PlacementOptions::keep keeps the numbers
// exactly in every case (bit for bit: no arithmetic is done on them).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>

#include "mesh_io.hpp"
#include "status.hpp"
#include "weights.hpp"

namespace t2h {

enum class Axis { pos_x, neg_x, pos_y, neg_y, pos_z, neg_z };
// "x", "+x", "-x", … (case-insensitive).
Result<Axis> parse_axis(const std::string& text);
const char* axis_name(Axis a);  // "+x", "-x", …

enum class LengthUnit { m, cm, mm, in };
Result<LengthUnit> parse_length_unit(const std::string& text);  // "m", "cm", "mm", "in"
double unit_metres(LengthUnit u);
const char* unit_name(LengthUnit u);

// The weight file's world: its up axis, how its catalogue meshes sit, its support.
struct SceneFrame {
  Axis up = Axis::pos_y;
  bool objects_on_base = false;         // text2hoi.objects.origin = "base"
  std::optional<double> support_height;  // text2hoi.dataset.support_height
  std::optional<std::array<double, 3>> mouth;  // text2hoi.dataset.mouth: where a person drinks (verb.hpp)
  static Result<SceneFrame> load(const WeightFile& file);
};

struct PlacementOptions {
  bool keep = false;                 // the mesh's numbers exactly (then nothing else may be set)
  std::optional<Axis> up;            // the mesh's up axis (default: by its format, see the top)
  std::optional<LengthUnit> units;   // the mesh's unit (default: automatic)
  double fit = 0;                    // > 0: the longest side becomes this many metres (min_fit … max_fit)
};

constexpr double min_graspable = 0.03, max_graspable = 0.6;  // m: the longest side a hand can take
constexpr double default_size = 0.15;                        // m: the longest side of an automatic fit
constexpr double min_fit = 0.005, max_fit = 2.0;             // m: PlacementOptions::fit's range

// placed = scale · rotation · v + translation (rotation row-major, a proper rotation).
struct Placement {
  double scale = 1;
  std::array<double, 9> rotation{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 3> translation{0, 0, 0};
  std::string notice;  // what was done and how to undo it; empty when nothing was done

  bool identity() const;
  void apply(const float* in, float* out, size_t count) const;  // count points [count, 3]; may alias
  TriangleMesh applied(const TriangleMesh& mesh) const;         // a placed copy
};

// Plans the placement of `mesh` (validated by the caller) into `frame`.
Result<Placement> plan_placement(const TriangleMesh& mesh, const SceneFrame& frame, const PlacementOptions& options);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

inline std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

inline std::array<double, 3> axis_vector(Axis a) {
  std::array<double, 3> v{0, 0, 0};
  v[static_cast<int>(a) / 2] = static_cast<int>(a) % 2 ? -1 : 1;
  return v;
}

// The rotation taking unit axis `from` onto unit axis `to`: the identity, 90° about
// from × to, or 180° about the next coordinate axis (both axis-aligned, so the entries are
// exactly 0 and ±1).
inline std::array<double, 9> axis_turn(Axis from, Axis to) {
  const std::array<double, 3> a = axis_vector(from), b = axis_vector(to);
  std::array<double, 3> k{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  const double c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  std::array<double, 9> r{1, 0, 0, 0, 1, 0, 0, 0, 1};
  if (c > 0.5) return r;
  double scale = 1;  // R = I + sinθ K + (1 − cosθ) K²: θ = 90° gives I + K + K², θ = 180° I + 2K²
  if (c < -0.5) {
    k = {0, 0, 0};
    k[(static_cast<int>(from) / 2 + 1) % 3] = 1;
    scale = 2;
  }
  const std::array<double, 9> K{0, -k[2], k[1], k[2], 0, -k[0], -k[1], k[0], 0};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double kk = 0;
      for (int m = 0; m < 3; ++m) kk += K[3 * i + m] * K[3 * m + j];
      r[3 * i + j] += (c < -0.5 ? 0 : K[3 * i + j]) + scale * kk;
    }
  return r;
}

inline std::string metres_text(double m) {
  char buf[48];
  const double a = std::fabs(m);
  if (a >= 1) std::snprintf(buf, sizeof buf, "%.3g m", m);
  else if (a >= 0.01) std::snprintf(buf, sizeof buf, "%.3g cm", m * 100);
  else std::snprintf(buf, sizeof buf, "%.3g mm", m * 1000);
  return buf;
}

inline std::string number_text(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

}  // namespace detail

inline Result<Axis> parse_axis(const std::string& text) {
  const std::string t = detail::lower(text);
  const std::string name = !t.empty() && (t[0] == '+' || t[0] == '-') ? t.substr(1) : t;
  const bool negative = !t.empty() && t[0] == '-';
  if (name == "x") return negative ? Axis::neg_x : Axis::pos_x;
  if (name == "y") return negative ? Axis::neg_y : Axis::pos_y;
  if (name == "z") return negative ? Axis::neg_z : Axis::pos_z;
  return Status(StatusCode::invalid_argument, "an up axis is x, y, z, -x, -y or -z, got '" + text + "'");
}

inline const char* axis_name(Axis a) {
  static const char* names[] = {"+x", "-x", "+y", "-y", "+z", "-z"};
  return names[static_cast<int>(a)];
}

inline Result<LengthUnit> parse_length_unit(const std::string& text) {
  const std::string t = detail::lower(text);
  if (t == "m") return LengthUnit::m;
  if (t == "cm") return LengthUnit::cm;
  if (t == "mm") return LengthUnit::mm;
  if (t == "in") return LengthUnit::in;
  return Status(StatusCode::invalid_argument, "a unit is m, cm, mm or in, got '" + text + "'");
}

inline double unit_metres(LengthUnit u) {
  switch (u) {
    case LengthUnit::cm: return 0.01;
    case LengthUnit::mm: return 0.001;
    case LengthUnit::in: return 0.0254;
    default: return 1;
  }
}

inline const char* unit_name(LengthUnit u) {
  static const char* names[] = {"m", "cm", "mm", "in"};
  return names[static_cast<int>(u)];
}

inline Result<SceneFrame> SceneFrame::load(const WeightFile& file) {
  SceneFrame frame;
  if (file.find_meta("text2hoi.dataset.up_axis")) {
    Result<std::string> up = file.get_string("text2hoi.dataset.up_axis");
    if (!up) return up.status();
    if (*up != "y" && *up != "z") return Status(StatusCode::format_error, "metadata 'text2hoi.dataset.up_axis' is '" + *up + "', expected 'y' or 'z'");
    frame.up = *up == "z" ? Axis::pos_z : Axis::pos_y;
  }
  if (file.find_meta("text2hoi.objects.origin")) {
    Result<std::string> origin = file.get_string("text2hoi.objects.origin");
    if (!origin) return origin.status();
    if (*origin != "base") return Status(StatusCode::format_error, "metadata 'text2hoi.objects.origin' is '" + *origin + "', expected 'base'");
    frame.objects_on_base = true;
  }
  if (file.find_meta("text2hoi.dataset.mouth")) {
    const MetaValue* m = file.find_meta("text2hoi.dataset.mouth");
    if (m->type != MetaType::array || m->items.size() != 3) return Status(StatusCode::format_error, "metadata 'text2hoi.dataset.mouth' must be 3 numbers");
    std::array<double, 3> mouth{};
    for (int d = 0; d < 3; ++d) {
      const MetaValue& v = m->items[static_cast<size_t>(d)];
      if ((v.type != MetaType::f32 && v.type != MetaType::f64) || !std::isfinite(v.f))
        return Status(StatusCode::format_error, "metadata 'text2hoi.dataset.mouth' must be 3 finite numbers");
      mouth[static_cast<size_t>(d)] = v.f;
    }
    frame.mouth = mouth;
  }
  if (file.find_meta("text2hoi.dataset.support_height")) {
    Result<double> h = file.get_float("text2hoi.dataset.support_height");
    if (!h) return h.status();
    if (!std::isfinite(*h)) return Status(StatusCode::format_error, "metadata 'text2hoi.dataset.support_height' is not finite");
    frame.support_height = *h;
  }
  return frame;
}

inline bool Placement::identity() const {
  const std::array<double, 9> eye{1, 0, 0, 0, 1, 0, 0, 0, 1};
  return scale == 1 && rotation == eye && translation == std::array<double, 3>{0, 0, 0};
}

inline void Placement::apply(const float* in, float* out, size_t count) const {
  for (size_t i = 0; i < count; ++i) {
    const double p[3] = {in[3 * i], in[3 * i + 1], in[3 * i + 2]};
    for (int r = 0; r < 3; ++r)
      out[3 * i + r] = static_cast<float>(scale * (rotation[3 * r] * p[0] + rotation[3 * r + 1] * p[1] + rotation[3 * r + 2] * p[2]) +
                                          translation[r]);
  }
}

inline TriangleMesh Placement::applied(const TriangleMesh& mesh) const {
  TriangleMesh placed = mesh;
  if (!identity()) apply(placed.vertices.data(), placed.vertices.data(), placed.vertex_count());
  return placed;
}

inline Result<Placement> plan_placement(const TriangleMesh& mesh, const SceneFrame& frame, const PlacementOptions& options) {
  auto invalid = [](const std::string& why) { return Status(StatusCode::invalid_argument, "object placement: " + why); };
  if (options.keep && (options.up || options.units || options.fit != 0))
    return invalid("keeping the mesh's placement excludes an up axis, units or a fit size");
  if (options.fit != 0 && !(options.fit >= min_fit && options.fit <= max_fit))
    return invalid("a fit size is " + detail::number_text(min_fit) + " … " + detail::number_text(max_fit) + " m, got " +
                   detail::number_text(options.fit));
  if (options.fit != 0 && options.units) return invalid("give units or a fit size, not both");
  Placement p;
  if (options.keep || mesh.vertex_count() == 0) return p;
  const bool place = frame.objects_on_base;
  std::vector<std::string> done;  // the notice's clauses

  // 1. Up axis.
  const bool from_file = mesh.format != MeshFormat::memory;
  const std::optional<Axis> known_up = options.up ? options.up : mesh.format == MeshFormat::glb ? std::optional<Axis>(Axis::pos_y) : std::nullopt;
  const Axis up = known_up ? *known_up : place && from_file ? Axis::pos_y : frame.up;
  p.rotation = detail::axis_turn(up, frame.up);
  if (up != frame.up) {
    const char* why = options.up ? "as given" : mesh.format == MeshFormat::glb ? "glTF's convention" : "the usual convention of the format; --up to change";
    done.push_back(std::string("turned ") + axis_name(up) + " up (" + why + ") to the model's " + axis_name(frame.up) + " up");
  }

  // Bounds of the turned mesh.
  std::array<double, 3> lo{HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    const float* q = mesh.vertices.data() + 3 * v;
    for (int r = 0; r < 3; ++r) {
      const double x = p.rotation[3 * r] * q[0] + p.rotation[3 * r + 1] * q[1] + p.rotation[3 * r + 2] * q[2];
      lo[r] = std::min(lo[r], x), hi[r] = std::max(hi[r], x);
    }
  }
  const double longest = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});

  // 2. Units.
  auto graspable = [](double m) { return m >= min_graspable && m <= max_graspable; };
  const std::string size_hint = "; --units or --fit to choose";
  if (options.units) {
    p.scale = unit_metres(*options.units);
    const bool fits = graspable(longest * p.scale);
    if (*options.units != LengthUnit::m)
      done.push_back(std::string("read as ") + unit_name(*options.units) + " (scaled ×" + detail::number_text(p.scale) + ": longest side " +
                     detail::metres_text(longest * p.scale) + (fits ? ")" : ", not a size a hand can take)"));
    else if (!fits)
      done.push_back("kept in metres (longest side " + detail::metres_text(longest) + ", not a size a hand can take)");
  } else if (options.fit != 0) {
    if (longest > 0) p.scale = options.fit / longest;
    done.push_back("scaled ×" + detail::number_text(p.scale) + " to a longest side of " + detail::metres_text(options.fit) + " (as given)");
  } else if (place && longest > 0 && !graspable(longest)) {
    const std::string as_metres = detail::metres_text(longest) + " across in metres is not a graspable size";
    if (graspable(longest * 0.01)) {
      p.scale = 0.01;
      done.push_back("read as centimetres (" + as_metres + "): scaled ×0.01 to " + detail::metres_text(longest * p.scale) +
                     "; pass --units m to keep metres");
    } else if (graspable(longest * 0.001)) {
      p.scale = 0.001;
      done.push_back("read as millimetres (" + as_metres + "): scaled ×0.001 to " + detail::metres_text(longest * p.scale) +
                     "; pass --units m to keep metres");
    } else {
      p.scale = default_size / longest;
      done.push_back("scaled ×" + detail::number_text(p.scale) + " to a longest side of " + detail::metres_text(default_size) + " (" +
                     detail::number_text(longest) + " units across is graspable in no unit of m, cm, mm)" + size_hint);
    }
  }

  // 3. Position: footprint centred, lowest point on 0 along up.
  if (place) {
    const int u = static_cast<int>(frame.up) / 2;
    for (int r = 0; r < 3; ++r) p.translation[r] = -p.scale * (r == u ? lo[r] : (lo[r] + hi[r]) / 2);
    double moved = 0;
    for (double t : p.translation) moved = std::max(moved, std::fabs(t));
    if (moved > 1e-4) done.push_back("stood on the table, its footprint centred (moved by up to " + detail::metres_text(moved) + ")");
  }
  if (!done.empty()) {
    p.notice = "object mesh: ";
    for (size_t i = 0; i < done.size(); ++i) p.notice += (i ? "; " : "") + done[i];
    p.notice += "; --keep-placement keeps the file's numbers";
  }
  return p;
}

}  // namespace t2h
