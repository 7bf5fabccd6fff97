// text2hoi/sequence.hpp — several actions one after the other, and motions longer than the
// model's frame limit: generations chained by continuation into one sequence, one object,
// one Generation (one GLB, one JSON).
//
//   t2h::SequenceOptions s;
//   s.options.text = "Pick up the mug.";            // the first prompt, and every setting
//   s.options.object.name = "mug";
//   s.then = {"Pour from the mug.", "Put the mug down."};
//   t2h::Result<t2h::Generation> g = t2h::generate_sequence(model->pipeline(), s);
//   // g->segments: each prompt's frames (empty when one generation did it all); g->frames: all
//
//   s.then.clear();
//   s.total_frames = 400;                            // one prompt, 400 frames (the model: 150)
//
// Not in the release. Segment i (0, 1, …) runs Pipeline::generate with its prompt, the
// seed options.seed + i, the first segment's object (by name, or the same mesh and
// placement) and every other option of `options`; a later prompt that names no hands (verb.hpp
// hand_type_of) keeps the previous segment's hand type; from the second on, its first `overlap`
// frames are the previous segment's last (continuation_of: hands and object, every entry
// given, constraints.hpp), so the sequence passes each seam without a jump, and the
// segments are joined with the shared frames once. The first segment's hand type is its
// prompt's (options.hand, else its words, else the CLIP lookup); the sequence has every
// hand some segment has, and a hand absent from a segment keeps the pose it had last (or,
// before it first appears, its first). An object named by a later prompt is not switched
// to: the sequence keeps the first's, and a notice says so.
// Long motions (total_frames > 0, one prompt): windows of max_frames frames, each sharing
// `overlap` frames with the one before, the last as long as what remains needs.
// The joined Generation: per-frame arrays over all frames (coarse and refined hands as
// each segment made them, the frozen pose where a hand is absent), the object's points,
// contact map and placement of the first segment, contact_touch over the whole sequence,
// timings summed, notices prefixed with their segment. The progress callback counts the
// steps of all segments. Caller constraints (options.constraints: a path, keyframes, a
// continuation of an earlier generation) apply to the first segment, in its frames.
#pragma once

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "constraints.hpp"
#include "pipeline.hpp"
#include "touch.hpp"

namespace t2h {

constexpr int64_t max_total_frames = 100000;  // a sequence's frames at most (55 min at 30 fps)

struct SequenceOptions {
  GenerateOptions options;        // the first segment's prompt, and the settings of every segment
  std::vector<std::string> then;  // the prompts after the first, in order
  int64_t overlap = 10;           // frames each segment shares with the one before (≥ 1), and with continue_json's
  // One prompt this long (past max_frames: windows); 0 = each segment's own length, or
  // options.frames when that is past max_frames with no `then`.
  int64_t total_frames = 0;
  // What the bindings pass as text (constraints.hpp): constraints in their JSON form, which
  // replace options.constraints, and an earlier generation's JSON export to continue (its
  // last `overlap` frames become the first's; its hands unless options.hand says else, and
  // its catalogue object unless options.object names one or gives a mesh). "" = none;
  // `source` names them in errors (a file's path).
  std::string constraints_json, constraints_source = "constraints";
  std::string continue_json, continue_source = "continuation";
};

inline Result<Generation> generate_sequence(const Pipeline& pipeline, const SequenceOptions& sequence);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

struct SequencePart {
  std::string text;
  int64_t frames = 0;  // 0 = the length model's
};

// The segments' prompts and lengths (frames before the overlap is shared).
inline Result<std::vector<SequencePart>> sequence_parts(const Pipeline& pipeline, const SequenceOptions& s) {
  const int64_t max_frames = pipeline.max_frames(), K = s.overlap;
  auto bad = [](const std::string& why) { return Status(StatusCode::invalid_argument, "sequence: " + why); };
  if (s.total_frames < 0) return bad("total_frames = " + std::to_string(s.total_frames) + " is negative");
  if (s.total_frames > 0 && !s.then.empty())
    return bad("a total length is for one prompt repeated in windows; with several prompts give each segment's frames (options.frames)");
  if (!s.then.empty() && s.options.frames > max_frames)
    return bad("with several prompts, frames is each prompt's length: 1 … " + std::to_string(max_frames) + " for this model");
  if (K < 1 || K >= max_frames) return bad("an overlap of " + std::to_string(K) + " frames; 1 … " + std::to_string(max_frames - 1) + " are allowed");
  // One prompt longer than the model's frames: total_frames, or options.frames past the maximum.
  const int64_t total = s.total_frames ? s.total_frames : s.then.empty() && s.options.frames > max_frames ? s.options.frames : 0;
  std::vector<SequencePart> parts;
  if (total > 0) {
    if (s.options.frames != 0 && s.options.frames != total)
      return bad("give the length once: frames " + std::to_string(s.options.frames) + " and total_frames " + std::to_string(total));
    if (total > max_total_frames) return bad(std::to_string(total) + " frames; at most " + std::to_string(max_total_frames));
    int64_t covered = std::min(total, max_frames);
    parts.push_back({s.options.text, covered});
    while (covered < total) {
      const int64_t fresh = std::min(max_frames - K, total - covered);
      parts.push_back({s.options.text, fresh + K});
      covered += fresh;
    }
    return parts;
  }
  if (s.options.frames != 0 && s.options.frames <= K && !s.then.empty())
    return bad("each segment has " + std::to_string(s.options.frames) + " frames, no more than the overlap of " + std::to_string(K));
  parts.push_back({s.options.text, s.options.frames});
  for (const std::string& text : s.then) {
    if (Tokenizer::blank(text)) return bad("prompt " + std::to_string(parts.size() + 1) + " is empty");
    parts.push_back({text, s.options.frames});
  }
  return parts;
}

// The first catalogue name that `text` has as a word (case ignored; "_" in a name reads as a
// space), or "".
inline std::string catalogue_name_in(const std::string& text, const std::vector<std::string>& names) {
  auto lower = [](std::string x) {
    for (char& c : x) c = c == '_' ? ' ' : static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return x;
  };
  const std::string t = lower(text);
  auto letter = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0; };
  for (const std::string& name : names) {
    const std::string n = lower(name);
    for (size_t at = t.find(n); !n.empty() && at != std::string::npos; at = t.find(n, at + 1))
      if ((at == 0 || !letter(t[at - 1])) && (at + n.size() == t.size() || !letter(t[at + n.size()]))) return name;
  }
  return "";
}

// Rows [first, first + count) of a [frames, width] tensor appended to `out`.
inline void append_rows(std::vector<float>& out, const Tensor& t, int64_t first, int64_t count) {
  out.insert(out.end(), t.row(first), t.row(first) + count * t.cols());
}

}  // namespace detail

inline Result<Generation> generate_sequence(const Pipeline& pipeline, const SequenceOptions& request) {
  SequenceOptions s = request;
  if (!s.constraints_json.empty()) {
    Result<MotionConstraints> c = parse_constraints(s.constraints_json, s.constraints_source);
    if (!c) return c.status();
    s.options.constraints = std::move(*c);
  }
  if (!s.continue_json.empty()) {
    Result<JsonContinuation> previous = continuation_from_json(s.continue_json, pipeline.object_convention(),
                                                               pipeline.denoiser().sizes().hand_features, s.overlap, s.continue_source);
    if (!previous) return previous.status();
    MotionConstraints& c = s.options.constraints;
    c.object.insert(c.object.end(), previous->constraints.object.begin(), previous->constraints.object.end());
    c.hands.insert(c.hands.end(), previous->constraints.hands.begin(), previous->constraints.hands.end());
    const std::array<bool, 2>& had = previous->hands;
    if (!s.options.hand) s.options.hand = had[0] && had[1] ? HandType::both : had[0] ? HandType::left : HandType::right;
    if (s.options.object.name.empty() && !s.options.object.mesh) {
      const std::vector<std::string>& names = pipeline.object_names();
      if (previous->object_name.empty() || std::find(names.begin(), names.end(), previous->object_name) == names.end())
        return Status(StatusCode::invalid_argument, s.continue_source + ": the earlier generation used a mesh of the caller's, not one of "
                                                                        "this model's catalogue: pass the same mesh again");
      s.options.object.name = previous->object_name;
    }
  }
  Result<std::vector<detail::SequencePart>> parts = detail::sequence_parts(pipeline, s);
  if (!parts) return parts.status();
  const int64_t n = static_cast<int64_t>(parts->size()), K = s.overlap;
  const int64_t steps = s.options.steps == 0 ? pipeline.schedule().steps() : s.options.steps;
  std::vector<Generation> done;
  for (int64_t i = 0; i < n; ++i) {
    const detail::SequencePart& part = (*parts)[size_t(i)];
    GenerateOptions o = s.options;
    o.text = part.text;
    o.frames = part.frames;
    o.seed = s.options.seed + uint64_t(i);
    if (s.options.progress)
      o.progress = [&, i](int64_t step, int64_t) { return s.options.progress(i * steps + step, n * steps); };
    if (i > 0) {
      const Generation& previous = done.back();
      if (!o.object.mesh) o.object.name = done.front().object_name;
      if (previous.frames < K)
        return Status(StatusCode::invalid_argument, "sequence: segment " + std::to_string(i) + " has " + std::to_string(previous.frames) +
                                                        " frames, fewer than the overlap of " + std::to_string(K) + ": give longer segments (frames)");
      if (part.frames == 0) {  // the length model's length for the action, after the shared frames
        Result<int64_t> own = pipeline.length_for(o);
        if (!own) return own.status();
        o.frames = std::min(pipeline.max_frames(), K + *own);
      }
      Result<MotionConstraints> c = pipeline.continuation_of(previous, K);
      if (!c) return c.status();
      // A prompt that does not name its hands keeps the previous segment's (the CLIP lookup
      // would pick one per prompt, and a hand would come and go).
      if (!o.hand && !(o.hand_from_words && hand_type_of(o.text))) o.hand = previous.hand_type;
      // Only the hands this segment has; a hand it gains starts where it was left, if it was.
      Result<HandType> type = pipeline.hand_type_for(o);
      if (!type) return type.status();
      const bool has[2] = {has_left_hand(*type), has_right_hand(*type)};
      std::vector<HandKeyframe> kept;
      for (const HandKeyframe& k : c->hands)
        if (has[k.right ? 1 : 0]) kept.push_back(k);
      for (int h = 0; h < 2; ++h) {
        const HandMotion& before = h == 0 ? previous.left : previous.right;
        if (!has[h] || before.present) continue;
        for (auto g = done.rbegin(); g != done.rend(); ++g) {  // the latest segment that had it
          const HandMotion& m = h == 0 ? g->left : g->right;
          if (!m.present) continue;
          const float* last = m.params.row(g->frames - 1);
          for (int64_t k = 0; k < K; ++k) kept.push_back({k, h == 1, std::vector<float>(last, last + m.params.cols())});
          break;
        }
      }
      c->hands = std::move(kept);
      o.constraints = std::move(*c);
      o.constraints.border_frames = s.options.constraints.border_frames;
      o.constraints.passes = s.options.constraints.passes;
    }
    Result<Generation> g = pipeline.generate(o);
    if (!g) return n == 1 ? g.status() : g.status().with_context("segment " + std::to_string(i + 1) + " (\"" + part.text + "\")");
    done.push_back(std::move(*g));
  }
  if (n == 1) return std::move(done.front());  // one prompt, one window: a plain generation

  // Join: each segment after the first without its shared frames.
  Generation whole = std::move(done.front());
  const Generation& first = whole;
  const int64_t H = first.left.present ? first.left.params.cols() : first.right.params.cols();
  const int64_t O = first.object_params.cols();
  std::vector<int64_t> starts(size_t(n), 0), skips(size_t(n), 0);
  int64_t total = 0;
  for (int64_t i = 0; i < n; ++i) {
    const Generation& g = i == 0 ? whole : done[size_t(i)];
    skips[size_t(i)] = i == 0 ? 0 : K;
    starts[size_t(i)] = i == 0 ? 0 : total - K;
    total += g.frames - skips[size_t(i)];
  }
  std::vector<float> object_params, object_coarse;
  // Per hand: its rows per frame (params, refined, coarse, holds), or none where absent.
  struct HandRows {
    std::vector<std::optional<std::array<const float*, 3>>> rows;
    std::vector<uint8_t> holds;
    bool any = false, lid = false;
  };
  HandRows hand_rows[2];
  for (auto& h : hand_rows) h.rows.assign(size_t(total), std::nullopt), h.holds.assign(size_t(total), 0);
  std::vector<std::string> notices;
  Generation::Timings timings;
  for (int64_t i = 0; i < n; ++i) {
    const Generation& g = i == 0 ? whole : done[size_t(i)];
    const int64_t skip = skips[size_t(i)], count = g.frames - skip, at = starts[size_t(i)] + skip;
    detail::append_rows(object_params, g.object_params, skip, count);
    detail::append_rows(object_coarse, g.object_coarse, skip, count);
    const HandMotion* hands[2] = {&g.left, &g.right};
    for (int h = 0; h < 2; ++h) {
      if (!hands[h]->present) continue;
      HandRows& r = hand_rows[h];
      r.any = true, r.lid = r.lid || hands[h]->holds_lid;
      for (int64_t f = 0; f < count; ++f) {
        r.rows[size_t(at + f)] = std::array<const float*, 3>{hands[h]->params.row(skip + f), hands[h]->refined.row(skip + f), hands[h]->coarse.row(skip + f)};
        if (!hands[h]->holds.empty()) r.holds[size_t(at + f)] = hands[h]->holds[size_t(skip + f)];
      }
    }
    for (const std::string& notice : g.notices)
      notices.push_back("segment " + std::to_string(i + 1) + ": " + notice);
    const std::string named = i > 0 ? detail::catalogue_name_in((*parts)[size_t(i)].text, pipeline.object_names()) : "";
    if (!named.empty() && named != first.object_name)
      notices.push_back("segment " + std::to_string(i + 1) + " names the " + named + ", but a sequence has one object: it keeps " +
                        (first.object_name.empty() ? std::string("your mesh") : "the " + first.object_name));
    const auto& t = g.timings;
    timings.text += t.text, timings.object += t.object, timings.diffusion += t.diffusion, timings.refiner += t.refiner;
    timings.settle += t.settle, timings.hands += t.hands, timings.total += t.total;
    whole.segments.push_back({(*parts)[size_t(i)].text, s.options.seed + uint64_t(i), starts[size_t(i)], g.frames, g.hand_type, g.verb});
  }
  const bool left = hand_rows[0].any, right = hand_rows[1].any;
  whole.hand_type = left && right ? HandType::both : left ? HandType::left : HandType::right;
  whole.frames = total;
  whole.object_params = Tensor(Shape{total, O}, object_params.data());
  whole.object_coarse = Tensor(Shape{total, O}, object_coarse.data());
  HandMotion joined[2];  // built beside the segments' hands, whose rows it reads
  const int64_t V = pipeline.hand_layer(true).num_vertices(), J = pipeline.hand_layer(true).num_output_joints();
  for (int h = 0; h < 2; ++h) {
    HandRows& r = hand_rows[h];
    HandMotion& m = joined[h];
    if (!r.any) continue;
    m.present = true, m.holds_lid = r.lid, m.holds = r.holds;
    // A hand absent from a segment keeps its last pose (before it first appears: its first).
    const auto first_seen = std::find_if(r.rows.begin(), r.rows.end(), [](const auto& x) { return bool(x); });
    std::array<const float*, 3> held{(**first_seen)[0], (**first_seen)[0], (**first_seen)[0]};
    Tensor* tensors[3] = {&m.params, &m.refined, &m.coarse};
    for (Tensor* t : tensors) *t = Tensor(Shape{total, H});
    for (int64_t f = 0; f < total; ++f) {
      if (r.rows[size_t(f)]) held = *r.rows[size_t(f)];
      else held = {held[0], held[0], held[0]};
      for (int k = 0; k < 3; ++k) std::copy(held[size_t(k)], held[size_t(k)] + H, tensors[k]->row(f));
    }
    const HandLayer& layer = pipeline.hand_layer(h == 1);
    m.vertices = Tensor(Shape{total, V, 3});
    m.joints = Tensor(Shape{total, J, 3});
    if (Status st = layer.forward(layer.network_input(m.params.data(), total), m.vertices.data(), m.joints.data()); !st) return st;
  }
  whole.left = std::move(joined[0]);
  whole.right = std::move(joined[1]);
  whole.notices.clear();
  whole.notices.insert(whole.notices.end(), notices.begin(), notices.end());
  whole.timings = timings;
  const std::vector<float> touch =
      hand_touch(pipeline.object_convention(), whole.object_params.data(), total,
                 {{left ? whole.left.vertices.data() : nullptr, right ? whole.right.vertices.data() : nullptr}, V}, whole.object_points.data(),
                 whole.object_points.rows(), whole.object_point_top.empty() ? nullptr : whole.object_point_top.data());
  whole.contact_touch = Tensor(Shape{whole.object_points.rows()}, touch.data());
  return whole;
}

}  // namespace t2h
