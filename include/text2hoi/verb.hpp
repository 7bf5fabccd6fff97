// text2hoi/verb.hpp — the verb a prompt names, and its motion made visible in the object's
// path while a hand holds it.
//
//   t2h::Verb verb = t2h::verb_of(text);
//   t2h::VerbScene vs{verb, hand_type, &lowest, plan.up, plan.support, top, centre, mouth, wrists, &rng, fps};
//   t2h::adjust_plan(vs, plan, frames);                     // the holds the verb needs
//   t2h::ObjectPath path = t2h::held_path(scene, plan, sampled, t2h::verb_shape(vs));   // hold.hpp
//
// Not a stage of the release. The embedded default's motion network moves the object
// where the data's objects go but never turns it: its pours do not tilt, its inspections
// do not turn. Holding (hold.hpp) adds a verb's motion to each span of frames in which a
// hand holds the object, unless the span already shows it, so that a person sees the verb:
//
// Which verb: the prompt's lower-cased words by their stems, in this order: pass (pass,
// transfer, swap, switch, "one hand", "other hand", "between … hands", "left … to …
// right" or the other way), drink (drink, sip, mouth, gulp), pour (pour, tip, tilt, empty,
// spill), shake (shake, jiggle, rattle, wiggle, wave), open (open, "lid"), inspect (inspect,
// examine, look, rotate, study, observe, view, "turn … around"), put down ("put / set …
// down", "put … back", place, lower, "down" with table, rest or onto), hand over (give, offer, "hold out", "hand … over",
// someone, person, friend), pick up (pick, lift, grab, raise, take, grasp, hold, carry);
// none of them: no verb, and the network's motion is kept as it is. (A CLIP prototype of
// each verb, the mean feature of its release-form prompts, read 22 of 27 paraphrases
// right on the embedded default and costs 27 text encodings per model load.)
//
// The motions (their numbers drawn from rng.hpp's verb_motion stream, so seeds differ; the
// ranges are those of weights_tools/synth/interactions.py; s = the span's time, 0 … 1):
// pick up   lifted by U(0.10, 0.22) m minus what the span already lifts (ramps in s ≤ 0.35)
// put down  held from frame 0, starting U(0.12, 0.22) m up, down on the support at s = 0.7
// pour      lifted to max(0.16, height + 0.05), tipped by U(1.5, 2.1) rad about its top,
//           away from the holding wrist (s 0.3 → 0.5, back 0.65 → 0.85)
// drink     its top brought to the mouth (text2hoi.dataset.mouth; else 0.3 m up, towards
//           the wrist), tipped by U(0.7, 1.3) rad towards the person (s 0.35 → 0.5, back 0.6 → 0.75)
// inspect   lifted by U(0.14, 0.24) m, turned about up by ±U(0.6, 1.4) rad (s 0.3 → 0.55),
//           tilted by ±U(0.3, 0.7) rad about a level axis (s 0.55 → 0.75)
// shake     lifted by U(0.10, 0.22) m (s ≤ 0.25), then moved to and fro along up or a level
//           axis by U(0.025, 0.05) m at U(2.5, 4) Hz over s 0.3 … 0.85 (ramped in and out)
// open      the lid turned to U(1.2, 1.6) rad (s 0.1 → 0.6) while a hand holds it
// hand over moved away from the person (or up) by U(0.15, 0.25) m and up by U(0.12, 0.20) m
// pass      one hand alone, then both (overlap_frames), then the other alone
// Every verb but put down also carries it where the seed says: up to 8 cm to a side, towards
// or away from the person, and up (ramped in over s ≤ 0.25). A span that ends with a release
// returns every offset to zero over its last fifth (the object is put back where the
// network put it, then down on the support by hold.hpp).
// Shown already (no motion added): pour tilting 60° or more, drink lifting 8 cm and tilting
// 30°, inspect turning 30°, pick up / hand over lifting 8 cm, shake reversing 3 times.
#pragma once

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "hold.hpp"
#include "lookup.hpp"
#include "rng.hpp"

namespace t2h {

enum class Verb { none = 0, pick_up, put_down, pass, pour, shake, inspect, drink, open, hand_over };
constexpr int verb_count = 10;
const char* verb_name(Verb v);  // "pick_up", …; "none"

// The verb the words of `text` name, or Verb::none.
Verb verb_of(const std::string& text);
// The hands the words of `text` name: both for "both", "two hands", "each hand", a left and
// a right hand named together, or a pass; left or right for that hand alone ("left" or
// "right" within two words before "hand", "hands", "palm", "fingers" or "thumb"); none
// otherwise (then the release's CLIP lookup decides, lookup.hpp).
std::optional<HandType> hand_type_of(const std::string& text);

// What a verb's motion needs to know of the scene.
struct VerbScene {
  Verb verb = Verb::none;
  HandType hand_type = HandType::right;
  const LowestPoint* lowest = nullptr;
  Vec3d up{0, 0, 1};
  double support = 0;
  Vec3d top{0, 0, 0};     // object frame: the centre of its top (its highest point along its rest up)
  Vec3d centre{0, 0, 0};  // object frame: its bounding box's centre
  std::optional<Vec3d> mouth;           // world (text2hoi.dataset.mouth)
  std::array<std::optional<Vec3d>, 2> wrists;  // world, frame 0, per hand (left, right)
  const Rng* rng = nullptr;
  double fps = 30;
  int overlap_frames = 10;
};

// The holds the verb needs: a put down held from the first frame and let go before the
// end, a pass's hand-over, a lid held for open, both hands holding when both are named;
// a span for a verb when the plan has none.
void adjust_plan(const VerbScene& scene, HoldPlan& plan, int64_t frames);
// The motion added to each held span (empty for Verb::none).
SpanShape verb_shape(const VerbScene& scene);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline const char* verb_name(Verb v) {
  static const char* names[] = {"none", "pick_up", "put_down", "pass", "pour", "shake", "inspect", "drink", "open", "hand_over"};
  return names[static_cast<int>(v)];
}

namespace detail {

constexpr double pi = 3.14159265358979323846;

inline std::vector<std::string> lower_words(const std::string& text) {
  std::vector<std::string> words(1);
  for (char c : text) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (std::isalpha(u)) words.back() += static_cast<char>(std::tolower(u));
    else if (!words.back().empty()) words.emplace_back();
  }
  if (words.back().empty()) words.pop_back();
  return words;
}

// A word starting with one of `stems`.
inline bool has_stem(const std::vector<std::string>& words, std::initializer_list<const char*> stems, size_t* at = nullptr) {
  for (size_t i = 0; i < words.size(); ++i)
    for (const char* s : stems)
      if (words[i].rfind(s, 0) == 0) {
        if (at) *at = i;
        return true;
      }
  return false;
}
inline bool has_word(const std::vector<std::string>& words, const char* w) { return std::find(words.begin(), words.end(), w) != words.end(); }
// `second` within `span` words after some `first`.
inline bool followed(const std::vector<std::string>& words, const char* first, const char* second, size_t span) {
  for (size_t i = 0; i < words.size(); ++i)
    if (words[i] == first)
      for (size_t j = i + 1; j < words.size() && j <= i + span; ++j)
        if (words[j] == second) return true;
  return false;
}

}  // namespace detail

inline std::optional<HandType> hand_type_of(const std::string& text) {
  const std::vector<std::string> w = detail::lower_words(text);
  auto named = [&](const char* side) {
    for (const char* part : {"hand", "hands", "palm", "fingers", "thumb"})
      if (detail::followed(w, side, part, 2)) return true;
    return false;
  };
  const bool left = named("left"), right = named("right");
  if (detail::has_word(w, "both") || detail::followed(w, "two", "hands", 1) || detail::followed(w, "each", "hand", 1) ||
      (left && right) || verb_of(text) == Verb::pass)
    return HandType::both;
  if (left) return HandType::left;
  if (right) return HandType::right;
  return std::nullopt;
}

inline Verb verb_of(const std::string& text) {
  const std::vector<std::string> w = detail::lower_words(text);
  using detail::followed;
  using detail::has_stem;
  using detail::has_word;
  const bool hand_to_hand = (followed(w, "left", "to", 3) && followed(w, "to", "right", 3)) ||
                            (followed(w, "right", "to", 3) && followed(w, "to", "left", 3));
  if (has_stem(w, {"pass", "transfer", "swap", "switch"}) || followed(w, "one", "hand", 1) || followed(w, "other", "hand", 1) ||
      followed(w, "between", "hands", 2) || hand_to_hand)
    return Verb::pass;
  if (has_stem(w, {"drink", "drank", "sip", "mouth", "gulp"})) return Verb::drink;
  if (has_stem(w, {"pour", "tip", "tilt", "empty", "empties", "emptie", "spill"})) return Verb::pour;
  if (has_stem(w, {"shak", "shook", "jiggl", "rattl", "wiggl", "wav"})) return Verb::shake;
  if (has_stem(w, {"open", "unlid"}) || has_word(w, "lid") || has_word(w, "lids")) return Verb::open;  // not a lidded box
  if (has_stem(w, {"inspect", "examin", "look", "rotat", "stud", "observ", "view"}) || followed(w, "turn", "around", 3) ||
      followed(w, "turns", "around", 3))
    return Verb::inspect;
  if (followed(w, "put", "down", 4) || followed(w, "set", "down", 4) || followed(w, "puts", "down", 4) || followed(w, "sets", "down", 4) ||
      followed(w, "put", "back", 3) || has_stem(w, {"place", "lower"}) ||
      (has_word(w, "down") && (has_word(w, "table") || has_stem(w, {"rest", "onto"}))))
    return Verb::put_down;
  if (has_stem(w, {"give", "gave", "offer"}) || followed(w, "hold", "out", 3) || followed(w, "hand", "over", 3) ||
      followed(w, "hands", "over", 3) || has_word(w, "someone") || has_word(w, "person") || has_word(w, "friend"))
    return Verb::hand_over;
  if (has_stem(w, {"pick", "lift", "grab", "rais", "take", "grasp", "hold", "carr"})) return Verb::pick_up;
  return Verb::none;
}

namespace detail {

inline double angle_between(const Vec3d& a, const Vec3d& b) { return std::acos(std::clamp(dot(unit(a), unit(b)), -1.0, 1.0)); }

// Rotation angle of r (0 … π).
inline double rotation_angle(const Mat3d& r) { return std::acos(std::clamp((r[0] + r[4] + r[8] - 1) / 2, -1.0, 1.0)); }

inline Vec3d level(const Vec3d& v, const Vec3d& up) { return unit(sub(v, scaled(up, dot(v, up)))); }

// A unit level vector other than zero: `v` made level, else any level axis.
inline Vec3d level_or_any(const Vec3d& v, const Vec3d& up) {
  Vec3d l = level(v, up);
  if (dot(l, l) > 0.5) return l;
  l = level({1, 0, 0}, up);
  return dot(l, l) > 0.5 ? l : level({0, 1, 0}, up);
}

// What the span's path shows already.
struct SpanMotion {
  double lift = 0, tilt = 0, turn = 0, away = 0;  // away: the centre's most away from the person, or up
  int reversals = 0;
};
inline SpanMotion span_motion(const VerbScene& vs, const HoldSpan& span, const ObjectPath& path, const Vec3d& towards_person) {
  SpanMotion m;
  const RigidPose& first = path.pose[static_cast<size_t>(span.first)];
  const double base = (*vs.lowest)(first);
  const Vec3d object_up = mat_apply(mat_transpose(first.r), vs.up);
  std::vector<Vec3d> centres;
  for (int64_t f = span.first; f <= span.last; ++f) {
    const RigidPose& p = path.pose[static_cast<size_t>(f)];
    m.lift = std::max(m.lift, (*vs.lowest)(p) - base);
    m.tilt = std::max(m.tilt, angle_between(mat_apply(p.r, object_up), vs.up));
    m.turn = std::max(m.turn, rotation_angle(mat_mul(p.r, mat_transpose(first.r))));
    centres.push_back(pose_point(p, vs.centre));
    const Vec3d moved = sub(centres.back(), centres.front());
    const double out = std::max(0.0, -dot(moved, towards_person)), up = std::max(0.0, dot(moved, vs.up));
    m.away = std::max(m.away, std::sqrt(out * out + up * up));
  }
  // Reversals of the centre's velocity along each axis, at 0.2 m/s (a 2 cm, 2 Hz shake
  // peaks at 0.25 m/s; the network's jitter stays below).
  for (int d = 0; d < 3; ++d) {
    int count = 0, sign = 0;
    for (size_t f = 1; f < centres.size(); ++f) {
      const double v = (centres[f][d] - centres[f - 1][d]) * vs.fps;
      if (std::fabs(v) < 0.2) continue;
      const int s = v > 0 ? 1 : -1;
      if (sign && s != sign) ++count;
      sign = s;
    }
    m.reversals = std::max(m.reversals, count);
  }
  return m;
}

// A ramp up over [a, a + w] and, when `back`, down over [b, b + w] (minimum jerk).
inline double bump(double s, double a, double w, double b, double wb, bool back) {
  return min_jerk((s - a) / w) - (back ? min_jerk((s - b) / wb) : 0.0);
}

}  // namespace detail

inline void adjust_plan(const VerbScene& vs, HoldPlan& plan, int64_t frames) {
  if (vs.verb == Verb::none || frames < 8) return;
  const bool present[2] = {!plan.hold[0].empty(), !plan.hold[1].empty()};
  auto body_held = [&](int64_t f) {
    for (int h = 0; h < 2; ++h)
      if (present[h] && !plan.lid[static_cast<size_t>(h)] && plan.hold[static_cast<size_t>(h)][static_cast<size_t>(f)]) return true;
    return false;
  };
  // The hand nearest the object over the whole motion, and when.
  int nearest = present[1] ? 1 : 0;
  int64_t closest = 0;
  for (int h = 0; h < 2; ++h) {
    if (!present[h]) continue;
    const auto& g = plan.gap[static_cast<size_t>(h)];
    const int64_t k = std::min_element(g.begin(), g.end()) - g.begin();
    if (h == nearest || g[static_cast<size_t>(k)] < plan.gap[static_cast<size_t>(nearest)][static_cast<size_t>(closest)]) nearest = h, closest = k;
  }
  if (vs.verb != Verb::open) plan.lid = {false, false};  // only opening holds the lid alone
  plan.may_start_up = vs.verb == Verb::put_down;         // every other verb starts on the table
  if (vs.verb == Verb::open) {
    // The lid held for 45 % of the motion (the data's lid turns over about 30 %), from where
    // the plan's lid hand starts (else the nearest hand's closest approach), within 1/5 … 1/2.
    int opener = nearest;
    int64_t from = closest;
    for (int h = 0; h < 2; ++h) {
      if (!present[h] || !plan.lid[static_cast<size_t>(h)]) continue;
      const auto& m = plan.hold[static_cast<size_t>(h)];
      const auto held = std::find(m.begin(), m.end(), uint8_t(1));
      if (held != m.end()) opener = h, from = held - m.begin();
    }
    from = std::clamp<int64_t>(from, frames / 5, frames / 2);
    plan.lid[static_cast<size_t>(opener)] = true;
    std::vector<uint8_t>& m = plan.hold[static_cast<size_t>(opener)];
    std::fill(m.begin(), m.end(), uint8_t(0));
    std::fill(m.begin() + from, m.begin() + std::min(frames - 1, from + frames * 45 / 100) + 1, uint8_t(1));
    return;
  }
  bool any = false;
  for (int64_t f = 0; f < frames; ++f) any = any || body_held(f);
  const bool both = present[0] && present[1];
  if (!any) {  // the network never carries it: the nearest hand (both hands: both) take it at their closest
    const int64_t from = std::min(closest, frames / 3);
    for (int h = 0; h < 2; ++h)
      if (present[h] && (h == nearest || (both && vs.hand_type == HandType::both && vs.verb != Verb::pass))) {
        plan.lid[static_cast<size_t>(h)] = false;
        std::fill(plan.hold[static_cast<size_t>(h)].begin() + from, plan.hold[static_cast<size_t>(h)].end(), uint8_t(1));
      }
  }
  if (both && vs.hand_type == HandType::both && vs.verb != Verb::pass) {
    // Both hands named: both hold whenever either holds (the data's two-hand motions).
    for (int64_t f = 0; f < frames; ++f)
      if (body_held(f)) plan.hold[0][static_cast<size_t>(f)] = plan.hold[1][static_cast<size_t>(f)] = 1;
  }
  if (vs.verb == Verb::put_down) {
    // Held from the first frame by the hands that hold first; let go at 3/4 at the latest.
    int64_t first = 0;
    while (first < frames && !body_held(first)) ++first;
    const int64_t let_go = frames * 3 / 4;
    for (int h = 0; h < 2; ++h) {
      if (!present[h] || plan.lid[static_cast<size_t>(h)]) continue;
      std::vector<uint8_t>& m = plan.hold[static_cast<size_t>(h)];
      if (first < frames && m[static_cast<size_t>(first)]) std::fill(m.begin(), m.begin() + first, uint8_t(1));
      std::fill(m.begin() + let_go, m.end(), uint8_t(0));
    }
  }
  if (vs.verb == Verb::pass && both) {
    // One hand alone, both, the other alone: the first is the one that holds first.
    int64_t a = 0, b = frames - 1;
    while (a < frames && !body_held(a)) ++a;
    while (b > a && !body_held(b)) --b;
    if (a >= b) return;
    const int first = plan.hold[0][static_cast<size_t>(a)] && !plan.hold[1][static_cast<size_t>(a)]   ? 0
                      : plan.hold[1][static_cast<size_t>(a)] && !plan.hold[0][static_cast<size_t>(a)] ? 1
                      : plan.gap[0][static_cast<size_t>(a)] < plan.gap[1][static_cast<size_t>(a)]       ? 0
                                                                                                         : 1;
    // Where the first lets go: where the network's second hand is last away, else the middle.
    int64_t alone = a;
    for (int64_t f = a; f <= b; ++f)
      if (!plan.hold[static_cast<size_t>(1 - first)][static_cast<size_t>(f)]) alone = f;
    const int64_t mid = std::clamp<int64_t>(alone >= b ? (a + b) / 2 : alone, a + (b - a) / 4, b - (b - a) / 4);
    const int64_t half = std::max<int64_t>(vs.overlap_frames / 2, 1);
    std::vector<uint8_t>& m1 = plan.hold[static_cast<size_t>(first)];
    std::vector<uint8_t>& m2 = plan.hold[static_cast<size_t>(1 - first)];
    plan.lid[0] = plan.lid[1] = false;
    std::fill(m1.begin(), m1.end(), uint8_t(0));
    std::fill(m2.begin(), m2.end(), uint8_t(0));
    std::fill(m1.begin() + a, m1.begin() + std::min(mid + half, b) + 1, uint8_t(1));
    std::fill(m2.begin() + std::max(mid - half, a), m2.begin() + b + 1, uint8_t(1));
  }
}

inline SpanShape verb_shape(const VerbScene& vs) {
  if (vs.verb == Verb::none || vs.verb == Verb::pass || !vs.lowest || !vs.rng) return {};
  return [vs](const HoldSpan& span, ObjectPath& path) {
    if (span.lid != (vs.verb == Verb::open)) return;
    const int64_t n = span.last - span.first;
    if (n < 8) return;
    const uint64_t slot = static_cast<uint64_t>(span.first) * 16;
    auto uniform = [&](int k, double lo, double hi) { return lo + (hi - lo) * vs.rng->uniform(RngStream::verb_motion, slot + k); };
    const bool back = span.release;
    if (vs.verb == Verb::open) {  // closed until the hand opens it
      const double to = uniform(0, 1.2, 1.6);
      std::fill(path.angle.begin(), path.angle.begin() + span.first, 0.0);  // adjust_plan leaves one lid span
      const double from = 0.0;
      for (int64_t f = span.first; f <= span.last; ++f) {
        const double s = double(f - span.first) / double(n);
        path.angle[static_cast<size_t>(f)] = from + (to - from) * min_jerk((s - 0.1) / 0.6);
      }
      return;
    }
    const std::vector<RigidPose> base(path.pose.begin() + span.first, path.pose.begin() + span.last + 1);
    const RigidPose& first = base.front();
    const double height = detail::dot(vs.up, detail::mat_apply(first.r, detail::sub(vs.top, vs.centre))) * 2;  // about its height
    // The holding wrist's side: where the object tips away from (pour) at the span's start.
    Vec3d wrist = pose_point(first, vs.centre);
    for (int h = 1; h >= 0; --h)
      if (vs.wrists[static_cast<size_t>(h)] && (vs.hand_type == HandType::both || (h == 1) == (vs.hand_type == HandType::right))) {
        wrist = *vs.wrists[static_cast<size_t>(h)];
        break;
      }
    const Vec3d object_centre = pose_point(first, vs.centre);
    const Vec3d from_wrist = detail::level_or_any(detail::sub(object_centre, wrist), vs.up);
    const Vec3d towards_person = vs.mouth ? detail::level_or_any(detail::sub(*vs.mouth, object_centre), vs.up) : detail::scaled(from_wrist, -1);
    const detail::SpanMotion shown = detail::span_motion(vs, span, path, towards_person);
    auto lift_to = [&](double target) { return std::max(0.0, target - shown.lift); };
    // Where this seed carries it: up to 8 cm to a side, towards or away from the person, and up.
    const Vec3d side = detail::unit(detail::cross(vs.up, towards_person));
    Vec3d carry{0, 0, 0};
    for (int d = 0; d < 3; ++d)
      carry[d] = uniform(8, -0.08, 0.08) * side[d] + uniform(9, -0.08, 0.08) * towards_person[d] + uniform(10, 0, 0.08) * vs.up[d];
    for (int64_t f = span.first; f <= span.last; ++f) {
      const double s = double(f - span.first) / double(n);
      const RigidPose& p = base[static_cast<size_t>(f - span.first)];
      RigidPose out = p;
      auto move = [&](const Vec3d& by) {
        for (int d = 0; d < 3; ++d) out.t[d] += by[d];
      };
      if (vs.verb != Verb::put_down) move(detail::scaled(carry, detail::bump(s, 0, 0.25, 0.8, 0.2, back)));
      switch (vs.verb) {
        case Verb::pick_up: {
          if (shown.lift >= 0.08) break;
          move(detail::scaled(vs.up, lift_to(uniform(0, 0.10, 0.22)) * detail::bump(s, 0, 0.35, 0.75, 0.25, back)));
          break;
        }
        case Verb::hand_over: {
          if (shown.away >= 0.18) break;
          const double w = detail::bump(s, 0, 0.6, 0.75, 0.25, back);
          move(detail::scaled(vs.up, std::max(0.0, uniform(1, 0.12, 0.20) - shown.lift) * w));
          move(detail::scaled(towards_person, -uniform(2, 0.15, 0.25) * w));
          break;
        }
        case Verb::put_down: {
          // Up in the air at the start (as the network has it, at least U(0.12, 0.22) m), on
          // the support from s = 0.75 on: the hold ends there (adjust_plan).
          const double here = (*vs.lowest)(p) - vs.support, start = std::max(here, uniform(0, 0.12, 0.22));
          const double w = min_jerk(s / 0.75);
          move(detail::scaled(vs.up, (1 - w) * start - here));
          break;
        }
        case Verb::pour:
        case Verb::drink: {
          const bool pour = vs.verb == Verb::pour;
          if (pour ? shown.tilt >= 60 * detail::pi / 180 : (shown.tilt >= 30 * detail::pi / 180 && shown.lift >= 0.08)) break;
          const double w = detail::bump(s, 0, 0.3, 0.8, 0.2, back);
          Vec3d by = detail::scaled(vs.up, w * lift_to(pour ? std::max(0.16, height + 0.05) : 0.3));
          if (!pour && vs.mouth)  // the top to just in front of the mouth
            by = detail::scaled(detail::sub(detail::sub(*vs.mouth, pose_point(p, vs.top)), detail::scaled(towards_person, 0.03)), w);
          move(by);
          const Vec3d tip = pour ? from_wrist : towards_person;
          const Vec3d axis = detail::unit(detail::cross(vs.up, tip));
          const double angle = pour ? uniform(3, 1.5, 2.1) : uniform(3, 0.7, 1.3);
          const double t = pour ? detail::bump(s, 0.3, 0.2, 0.65, 0.2, true) : detail::bump(s, 0.35, 0.15, 0.6, 0.15, true);
          out = turned(out, rotation_about(axis, angle * t), pose_point(out, vs.top));
          break;
        }
        case Verb::inspect: {
          if (shown.turn >= 30 * detail::pi / 180) break;
          const double w = detail::bump(s, 0, 0.3, 0.8, 0.2, back);
          move(detail::scaled(vs.up, w * lift_to(uniform(0, 0.14, 0.24))));
          move(detail::scaled(towards_person, w * uniform(1, 0.0, 0.08)));
          const double turn = uniform(2, 0.6, 1.4) * (uniform(3, 0, 1) < 0.5 ? -1 : 1), tilt = uniform(4, -0.7, 0.7);
          const double tt = detail::bump(s, 0.3, 0.25, 0.8, 0.2, back), tl = detail::bump(s, 0.55, 0.2, 0.8, 0.2, back);
          const Vec3d centre = pose_point(out, vs.centre);
          out = turned(out, detail::mat_mul(rotation_about(side, tilt * tl), rotation_about(vs.up, turn * tt)), centre);
          break;
        }
        case Verb::shake: {  // (the network's path may reverse at jumps: the count shows no shake)
          const double w = detail::bump(s, 0, 0.25, 0.85, 0.15, back);
          move(detail::scaled(vs.up, w * lift_to(uniform(0, 0.10, 0.22))));
          const int which = static_cast<int>(uniform(1, 0, 3));
          const Vec3d axis = which == 0 ? vs.up : which == 1 ? towards_person : detail::unit(detail::cross(vs.up, towards_person));
          const double amplitude = uniform(2, 0.025, 0.05), hz = uniform(3, 2.5, 4);
          const double e = detail::bump(s, 0.3, 0.08, 0.77, 0.08, true);  // in, a plateau, out
          move(detail::scaled(axis, amplitude * e * std::sin(2 * detail::pi * hz * double(f - span.first) / vs.fps)));
          break;
        }
        default: break;
      }
      path.pose[static_cast<size_t>(f)] = out;
    }
  };
}

}  // namespace t2h
