// text2hoi/pipeline.hpp — text + object → a hand–object interaction: the whole Text2HOI
// generation as one call.
//
//   t2h::Result<t2h::Model> model = t2h::Model::open("model.t2h.gguf");
//   t2h::GenerateOptions options;
//   options.text = "Pass the mug from the left hand to the right hand.";
//   options.object.name = "mug";        // a catalogue object of the file; or .mesh = &my_mesh
//   options.seed = 7;
//   t2h::Result<t2h::Generation> g = model->generate(options);
//   if (!g) return fail(g.status());   // every failure is a Status with a message
//   // g->right.vertices: [frames, V, 3] metres; g->object_params: [frames, 9 | 10]; ...
//
// The data path (release demo order; each arrow one stage header):
//   text → tokenizer.hpp (22 tokens, zero padded to 77; an empty text is refused, the words
//            past the context and a text of no known word are notices) → clip.hpp c_text
//   c_text → lookup.hpp hand type (unless given or named by the words: verb.hpp, not the
//            release's) and object name (unless given)
//   c_text → cvae.hpp length L (unless given; at least 1 frame, where the release would
//            fail with NaN on 0)
//   a caller's mesh → placement.hpp (not the release's: upright, graspable size, on the
//            support; ObjectInput::placement, Generation::placement)
//   mesh → geometry.hpp 1024 FPS points, normalised → pointnet.hpp → cvae.hpp contact map
//   both → denoiser.hpp × sampler.hpp (1000 DDPM steps, x0 prediction) → coarse motion
//   coarse hands → hand.hpp joints; object pose → posed points → refiner.hpp → refined hands
//   refined hands, object path → hold.hpp + verb.hpp (not the release's: the object moves
//            only in a gripping hand, rests on the support otherwise, the verb's motion
//            shows; GenerateOptions::settle)
//   held hands, object mesh → settle.hpp (not the release's: hands onto the held object,
//            out of it, fingers curled onto it; GenerateOptions::settle)
//   settled hands → hand.hpp vertices and joints → touch.hpp where they touch the object
// Random draws come from one rng.hpp generator seeded with options.seed (the sampler's
// header documents which numbers each draw uses), so the same seed gives the same
// result on every platform, and weights_tools/reference/pipeline.py replays it exactly.
//
// Units and frames: metres, in the model's own coordinate frame (a converted release
// model: its dataset's frame; the embedded default: documented in its file's metadata).
// 30 frames per second (text2hoi.dataset.fps, default 30). Per-frame arrays are
// row-major with the frame first. Hand vectors are [translation (3) | rot6d of each
// joint (6 each)], object vectors [translation | rot6d | articulation angle when the
// model is articulated]; see rotation.hpp for rot6d.
//
// Object catalogue of the file: metadata text2hoi.objects.names (string array) and,
// for names that have one, the mesh as tensors objects.<name>.vertices (F32 [V, 3]),
// objects.<name>.triangles (I32 [F, 3]) and, for articulated objects,
// objects.<name>.top (integer [V], nonzero on the top part). A converted release file
// has names only (the datasets' meshes are not part of the release): pass a mesh.
//
// A Model is immutable after open(); generate() is const and may run on several threads
// at once (each call has its own buffers).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "clip.hpp"
#include "constraints.hpp"
#include "cvae.hpp"
#include "denoiser.hpp"
#include "geometry.hpp"
#include "hand.hpp"
#include "hold.hpp"
#include "lookup.hpp"
#include "mesh_io.hpp"
#include "parallel.hpp"
#include "placement.hpp"
#include "pointnet.hpp"
#include "refiner.hpp"
#include "rng.hpp"
#include "sampler.hpp"
#include "settle.hpp"
#include "tokenizer.hpp"
#include "touch.hpp"
#include "verb.hpp"
#include "weights.hpp"

namespace t2h {

struct ObjectInput {
  // A catalogue name; empty = chosen by text similarity among the catalogue's names.
  std::string name;
  // The object's mesh (any units and up axis: `placement` brings it into the model's
  // frame); null = the catalogue's mesh of `name`.
  const TriangleMesh* mesh = nullptr;
  // Articulated models: one value per mesh vertex, nonzero on the top part (may be null:
  // then the mesh's own labels, TriangleMesh::vertex_top, if it has them).
  const uint8_t* vertex_top = nullptr;
  // How `mesh` is brought into the model's frame (placement.hpp: up axis, units, on the
  // support); catalogue meshes are never moved.
  PlacementOptions placement;
};

struct GenerateOptions {
  std::string text;
  ObjectInput object;
  uint64_t seed = 0;
  std::optional<HandType> hand;  // overrides the text lookup
  // The hand type from the prompt's words where they name it (verb.hpp hand_type_of: "left
  // hand", "both hands", a pass …), else the release's CLIP lookup; false: the lookup alone,
  // as the release (whose output this and settle = false give).
  bool hand_from_words = true;
  int64_t frames = 0;            // 0 = the length CVAE's; else 1 … max_frames
  bool refine = true;            // run the refiner on the sampler's hands
  // Hold and settle (hold.hpp, verb.hpp, settle.hpp): the object moves only in a gripping
  // hand, the verb's motion shows, the fingers close on the surface. Not in the release,
  // whose output this gives when false.
  bool settle = true;
  // Diffusion steps: 0 = all of the schedule's (1000, the release); fewer (2 … T) run the
  // respaced process, DDPM or DDIM (sampler.hpp).
  int64_t steps = 0;
  SamplerMethod sampler = SamplerMethod::ddpm;
  float ddim_eta = 0.f;
  // Classifier-free guidance scale (denoiser.hpp): 1 = none, the release; above 1 follows
  // the text and object more closely, at twice the work per step.
  float guidance = 1.f;
  // The denoiser's arithmetic (bf16.hpp): fp32, or bf16 for its transformer layers' products
  // (about 1.6× faster per step where the CPU has AVX512-BF16; elsewhere it runs fp32 and
  // a notice says so). Not the release's numbers: its output is exact in fp32 only.
  Precision precision = Precision::fp32;
  // What the motion must do (constraints.hpp): object keyframes or a whole path, hand frames,
  // a continuation (continuation_of). With an automatic length the motion is made long
  // enough for the last frame named.
  MotionConstraints constraints;
  // Called after every diffusion step with (steps done, total); returning false cancels
  // the generation (StatusCode::cancelled).
  std::function<bool(int64_t done, int64_t total)> progress;
  // Threads of the generation, the calling one included: 0 = one per CPU, 1 = none
  // started. The result does not depend on it (parallel.hpp). A caller that generates
  // often passes a pool of its own instead, which then overrides `threads`.
  int threads = 0;
  ThreadPool* pool = nullptr;
};

struct HandMotion {
  bool present = false;
  Tensor coarse;    // [frames, hand_features] the sampler's hand vectors
  Tensor refined;   // [frames, hand_features] the refiner's (the coarse ones when refine is off)
  Tensor params;    // [frames, hand_features] settled (the refined ones when settle is off)
  Tensor vertices;  // [frames, V, 3] from params
  Tensor joints;    // [frames, J + tips, 3] (MANO: 16 + 5 = 21)
  std::vector<uint8_t> holds;  // [frames] 1 where the hand grips the object (hold.hpp); empty when settle is off
  bool holds_lid = false;      // its grip is on the lid (articulated objects)
};

struct Generation {
  HandType hand_type = HandType::right;
  std::string object_name;        // the catalogue name used ("" for a mesh without a name)
  int64_t frames = 0;             // L
  HandMotion left, right;
  Verb verb = Verb::none;         // the verb the text names (verb.hpp)
  Tensor object_params;           // [frames, 9 | 10] held (the sampler's when settle is off)
  Tensor object_coarse;           // [frames, 9 | 10] the sampler's object vectors
  Tensor object_points;           // [N, 3] the sampled points, object frame (metres)
  std::vector<int64_t> object_point_vertex;  // mesh vertex of each point, −1 = surface sample
  std::vector<uint8_t> object_point_top;     // [N] 1 on an articulated object's top part; empty when not articulated
  Tensor contact_probability;     // [N]
  Tensor contact;                 // [N] 1 = contact, 0 = none (probability > threshold)
  Tensor contact_touch;           // [N] how near the final hands came to each point (touch.hpp): 1 touching … 0 none
  Tensor text_feature;            // [embed_dim] c_text
  Placement placement;            // what was applied to ObjectInput::mesh (identity for the catalogue's)
  // A sequence of prompts (sequence.hpp): each one's part of the frames; empty for one generation.
  struct Segment {
    std::string text;
    uint64_t seed = 0;
    int64_t first_frame = 0, frames = 0;  // its frames in the sequence (the first `overlap` shared with the one before)
    HandType hand_type = HandType::right;
    Verb verb = Verb::none;
  };
  std::vector<Segment> segments;
  std::vector<std::string> notices;  // what the generation did that the caller did not ask for, one sentence each
  Precision precision = Precision::fp32;  // the denoiser's arithmetic as it ran
  struct Timings {                // milliseconds
    double text = 0, object = 0, diffusion = 0, hands = 0, refiner = 0, settle = 0, total = 0;
  } timings;
};

class Pipeline {
 public:
  static constexpr int max_threads = 256;  // GenerateOptions::threads
  // Loads every stage from `file`, which must outlive the Pipeline (views, no copies).
  static Result<Pipeline> load(const WeightFile& file);

  Result<Generation> generate(const GenerateOptions& options) const;
  // The hand type generate() uses for these options (options.hand, else the text's words,
  // else the CLIP lookup), without generating.
  Result<HandType> hand_type_for(const GenerateOptions& options) const;
  // The length generate() gives these options without constraints (options.frames, else the
  // length CVAE's for the text and seed), without generating.
  Result<int64_t> length_for(const GenerateOptions& options) const;
  // Constraints that continue `previous` (a generation of this model): its last `overlap`
  // frames, hands and object, become the next generation's first (constraints.hpp).
  Result<MotionConstraints> continuation_of(const Generation& previous, int64_t overlap) const {
    return t2h::continuation_of(convention_, previous.object_params.data(), previous.object_params.cols(),
                                {previous.left.present ? previous.left.params.data() : nullptr,
                                 previous.right.present ? previous.right.params.data() : nullptr},
                                denoiser_.sizes().hand_features, previous.frames, overlap);
  }

  const std::vector<std::string>& object_names() const { return object_names_; }
  struct CatalogueObject {
    TriangleMesh mesh;
    std::vector<uint8_t> vertex_top;  // empty unless articulated
  };
  // The catalogue object `name` with its mesh; an error when the file has no mesh for it.
  Result<const CatalogueObject*> catalogue_object(const std::string& name) const;
  // What `object` stands for in a generation that chose `name`: its mesh and top-part labels
  // (the given ones, else the mesh's own from its file), or the catalogue's mesh of `name`.
  struct ObjectGeometry {
    const TriangleMesh* mesh = nullptr;
    const uint8_t* vertex_top = nullptr;  // null: not articulated
  };
  Result<ObjectGeometry> object_geometry(const ObjectInput& object, const std::string& name) const;
  int64_t max_frames() const { return denoiser_.sizes().max_frames; }
  double fps() const { return fps_; }
  const ObjectConvention& object_convention() const { return convention_; }
  const SceneFrame& scene_frame() const { return frame_; }
  const HandLayer& hand_layer(bool right) const { return right ? right_hand_ : left_hand_; }

  // The stages, for callers who want one only.
  const Tokenizer& tokenizer() const { return tokenizer_; }
  const ClipTextEncoder& text_encoder() const { return clip_; }
  const LengthDecoder& length_decoder() const { return length_; }
  const PointNet& point_features() const { return pointnet_; }
  const ContactDecoder& contact_decoder() const { return contact_; }
  const Denoiser& denoiser() const { return denoiser_; }
  const Schedule& schedule() const { return schedule_; }
  const Refiner& refiner() const { return refiner_; }

 private:
  Result<std::vector<float>> encode_text(const std::string& text, TokenizeReport* report) const;
  Result<int64_t> predicted_length(const float* c_text, const Rng& rng) const;  // ≥ 1
  HandType hand_type_of(const GenerateOptions& options, const float* c_text) const {
    const std::optional<HandType> named = options.hand_from_words ? t2h::hand_type_of(options.text) : std::nullopt;
    return options.hand ? *options.hand : named ? *named : hand_lookup_.choose(c_text);
  }
  Status hold_and_settle(Generation& g, const TriangleMesh& mesh, const uint8_t* vertex_top, const std::vector<uint8_t>& point_top,
                         const Rng& rng, const MotionConstraints& constraints) const;
  static Result<CatalogueObject> read_catalogue_object(const WeightFile& file, const std::string& name);

  Tokenizer tokenizer_;
  ClipTextEncoder clip_;
  HandTypeLookup hand_lookup_;
  std::optional<ObjectLookup> object_lookup_;
  std::vector<std::string> object_names_;
  std::vector<std::optional<CatalogueObject>> catalogue_;  // per name; empty = no mesh in the file
  LengthDecoder length_;
  PointNet pointnet_;
  ContactDecoder contact_;
  Denoiser denoiser_;
  Schedule schedule_;
  Refiner refiner_;
  HandLayer left_hand_, right_hand_;
  ObjectConvention convention_;
  SceneFrame frame_;
  double fps_ = 30;
};

// A weight file and the pipeline over it, as one movable value.
class Model {
 public:
  static Result<Model> open(const std::string& path, const LoadOptions& options = {});
  // `data` must outlive the Model (it is read in place).
  static Result<Model> from_bytes(const void* data, size_t size, const LoadOptions& options = {});

  Result<Generation> generate(const GenerateOptions& options) const { return pipeline_.generate(options); }
  const Pipeline& pipeline() const { return pipeline_; }
  const WeightFile& file() const { return file_; }

 private:
  Model(WeightFile file, Pipeline pipeline) : file_(std::move(file)), pipeline_(std::move(pipeline)) {}
  static Result<Model> build(Result<WeightFile> file);

  WeightFile file_;    // the pipeline's views point into its data, which stays put when the file moves
  Pipeline pipeline_;
};

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

namespace detail {

// Takes the value of a Result or records its failure, so load() reads as a list.
template <class T>
bool take(Result<T>&& r, T& out, Status& first_error) {
  if (!first_error.ok()) return false;
  if (!r) {
    first_error = r.status();
    return false;
  }
  out = std::move(*r);
  return true;
}

inline double elapsed_ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace detail

inline Result<Pipeline> Pipeline::load(const WeightFile& file) {
  Pipeline p;
  Status error;
  detail::take(Tokenizer::load(file), p.tokenizer_, error);
  detail::take(ClipTextEncoder::load(file), p.clip_, error);
  detail::take(LengthDecoder::load(file), p.length_, error);
  detail::take(PointNet::load(file), p.pointnet_, error);
  detail::take(ContactDecoder::load(file), p.contact_, error);
  detail::take(Denoiser::load(file), p.denoiser_, error);
  detail::take(Schedule::load(file), p.schedule_, error);
  detail::take(Refiner::load(file), p.refiner_, error);
  detail::take(HandLayer::load(file, "hand.left"), p.left_hand_, error);
  detail::take(HandLayer::load(file, "hand.right"), p.right_hand_, error);
  detail::take(ObjectConvention::load(file), p.convention_, error);
  detail::take(SceneFrame::load(file), p.frame_, error);
  detail::take(HandTypeLookup::build(p.clip_, p.tokenizer_), p.hand_lookup_, error);
  if (!error) return error;

  // Sizes that must agree between stages.
  const DenoiserSizes& d = p.denoiser_.sizes();
  const RefinerConfig& r = p.refiner_.config();
  auto mismatch = [](const std::string& what) { return Status(StatusCode::format_error, "the stages disagree: " + what); };
  if (d.text_features != p.clip_.embed_dim() || p.length_.text_dim() != p.clip_.embed_dim() || p.contact_.text_dim() != p.clip_.embed_dim())
    return mismatch("the text feature size of clip, seq_cvae, contact_estimator and texthom");
  if (p.contact_.point_feature_dim() != p.pointnet_.feature_dim())
    return mismatch("contact_estimator's point features and pointfeat's output");
  if (d.object_condition != p.pointnet_.global_dim() + p.pointnet_.num_points() + 4)
    return mismatch("texthom's object condition and [global feature | contact map | scale | centroid]");
  if (d.object_features != p.convention_.pose_size()) return mismatch("texthom's object features and the dataset's object vector");
  if (d.hand_features != p.right_hand_.network_features() || r.hand_features != d.hand_features ||
      p.left_hand_.network_features() != d.hand_features)
    return mismatch("the hand vector size of texthom, refiner and the hand layers");
  if (r.joints != p.right_hand_.num_output_joints() || r.points != p.pointnet_.num_points())
    return mismatch("the refiner's joints or points and the hand layer's joints or pointfeat's points");
  if (p.length_.max_frames() != d.max_frames || r.position_rows < d.max_frames)
    return mismatch("the maximum number of frames of seq_cvae, texthom and refiner");

  if (file.find_meta("text2hoi.dataset.fps")) {
    Result<double> fps = file.get_float("text2hoi.dataset.fps");
    if (!fps || !(*fps > 0)) return Status(StatusCode::format_error, "metadata 'text2hoi.dataset.fps' must be a positive number");
    p.fps_ = *fps;
  }
  if (file.find_meta("text2hoi.objects.names")) {
    Result<std::vector<std::string>> names = file.get_strings("text2hoi.objects.names");
    if (!names) return names.status();
    p.object_names_ = std::move(*names);
    for (const std::string& name : p.object_names_) {
      if (!file.find_tensor("objects." + name + ".vertices")) {
        p.catalogue_.emplace_back();
        continue;
      }
      Result<CatalogueObject> object = read_catalogue_object(file, name);
      if (!object) return object.status();
      p.catalogue_.emplace_back(std::move(*object));
    }
    if (!p.object_names_.empty()) {
      Result<ObjectLookup> lookup = ObjectLookup::build(p.clip_, p.tokenizer_, p.object_names_);
      if (!lookup) return lookup.status().with_context("object catalogue");
      p.object_lookup_ = std::move(*lookup);
    }
  }
  return p;
}

inline Result<Pipeline::CatalogueObject> Pipeline::read_catalogue_object(const WeightFile& file, const std::string& name) {
  const std::string prefix = "objects." + name + ".";
  const TensorInfo* v = file.find_tensor(prefix + "vertices");
  const TensorInfo* f = file.find_tensor(prefix + "triangles");
  if (!f || v->shape.rank() != 2 || v->shape[1] != 3 || f->shape.rank() != 2 || f->shape[1] != 3)
    return Status(StatusCode::format_error, "object '" + name + "': the catalogue needs vertices [V, 3] and triangles [F, 3]");
  Result<TensorView> vertices = file.tensor(prefix + "vertices", v->shape);
  Result<std::vector<int64_t>> triangles = file.int_tensor(prefix + "triangles", f->shape);
  if (!vertices) return vertices.status();
  if (!triangles) return triangles.status();
  CatalogueObject object;
  object.mesh.vertices.assign(vertices->data, vertices->data + vertices->numel());
  object.mesh.triangles.reserve(triangles->size());
  for (int64_t i : *triangles) {
    if (i < 0 || i >= v->shape[0]) return Status(StatusCode::format_error, "object '" + name + "': a triangle index is out of range");
    object.mesh.triangles.push_back(static_cast<uint32_t>(i));
  }
  if (file.find_tensor(prefix + "top")) {
    Result<std::vector<int64_t>> top = file.int_tensor(prefix + "top", {v->shape[0]});
    if (!top) return top.status();
    for (int64_t t : *top) object.vertex_top.push_back(t != 0);
  }
  if (Status s = validate_mesh(object.mesh); !s) return s.with_context("object '" + name + "'");
  return object;
}

inline Result<const Pipeline::CatalogueObject*> Pipeline::catalogue_object(const std::string& name) const {
  for (size_t i = 0; i < object_names_.size(); ++i) {
    if (object_names_[i] != name) continue;
    if (!catalogue_[i]) return Status(StatusCode::not_found, "object '" + name + "' has no mesh in the weight file: pass the object's mesh");
    return &*catalogue_[i];
  }
  return Status(StatusCode::not_found, "object '" + name + "' is not in the weight file's catalogue");
}

inline Result<Pipeline::ObjectGeometry> Pipeline::object_geometry(const ObjectInput& object, const std::string& name) const {
  if (object.mesh) {
    const uint8_t* top = object.vertex_top ? object.vertex_top : object.mesh->vertex_top.empty() ? nullptr : object.mesh->vertex_top.data();
    return ObjectGeometry{object.mesh, top};
  }
  Result<const CatalogueObject*> found = catalogue_object(name);
  if (!found) return found.status();
  return ObjectGeometry{&(*found)->mesh, (*found)->vertex_top.empty() ? nullptr : (*found)->vertex_top.data()};
}

inline Result<std::vector<float>> Pipeline::encode_text(const std::string& text, TokenizeReport* report) const {
  Result<std::vector<int32_t>> ids = tokenizer_.tokenize(text, clip_.token_context(), clip_.context_length(), report);
  if (!ids) return ids.status().with_context("text");
  return clip_.encode(*ids);
}

inline Result<HandType> Pipeline::hand_type_for(const GenerateOptions& options) const {
  if (options.hand) return *options.hand;
  Result<std::vector<float>> text = encode_text(options.text, nullptr);
  if (!text) return text.status();
  return hand_type_of(options, text->data());
}

inline Result<int64_t> Pipeline::predicted_length(const float* c_text, const Rng& rng) const {
  std::vector<float> z(static_cast<size_t>(length_.latent_dim()));
  length_.draw_latent(rng, z.data());
  Result<int64_t> frames = length_.frames(c_text, z.data());
  if (!frames) return frames.status();
  return std::max<int64_t>(*frames, 1);
}

inline Result<int64_t> Pipeline::length_for(const GenerateOptions& options) const {
  if (options.frames > 0) return options.frames;
  Result<std::vector<float>> text = encode_text(options.text, nullptr);
  if (!text) return text.status();
  return predicted_length(text->data(), Rng(options.seed));
}

inline Result<Generation> Pipeline::generate(const GenerateOptions& options) const {
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  const DenoiserSizes& sizes = denoiser_.sizes();
  if (options.frames < 0 || options.frames > sizes.max_frames)
    return Status(StatusCode::invalid_argument, "frames must be 0 (automatic) or 1 … " + std::to_string(sizes.max_frames) + ", got " +
                                                    std::to_string(options.frames));
  if (options.threads < 0 || options.threads > max_threads)
    return Status(StatusCode::invalid_argument, "threads must be 0 (one per CPU) or 1 … " + std::to_string(max_threads) + ", got " +
                                                    std::to_string(options.threads));
  std::optional<ThreadPool> own_pool;
  if (!options.pool && options.threads != 1) own_pool.emplace(options.threads);
  const ParallelScope parallel(options.pool ? options.pool : own_pool ? &*own_pool : nullptr);
  Generation g;
  const Rng rng(options.seed);

  // Text: feature, hand type, object name, length.
  if (Tokenizer::blank(options.text))
    return Status(StatusCode::invalid_argument, "text: the prompt is empty: say what the hands do, e.g. \"Pick up the mug with your right hand.\"");
  TokenizeReport read;
  Result<std::vector<float>> text = encode_text(options.text, &read);
  if (!text) return text.status();
  if (!read.dropped.empty())
    g.notices.push_back("the model reads " + std::to_string(clip_.token_context() - 2) + " tokens of text (its context of " +
                        std::to_string(clip_.token_context()) + " with the start and end tokens), so \"" + read.dropped + "\" was left out");
  if (read.known_words == 0)
    g.notices.push_back("the text has no word the model's vocabulary knows (only emoji, symbols, digits or control characters): "
                        "what it asks for cannot be read from it, so the hand type, the object and the motion are the model's guesses");
  const auto text_size = static_cast<int64_t>(text->size());
  g.text_feature = Tensor(Shape{text_size}, text->data());
  const float* c_text = g.text_feature.data();
  g.hand_type = hand_type_of(options, c_text);
  g.object_name = options.object.name;
  if (g.object_name.empty() && !options.object.mesh) {
    if (!object_lookup_) return Status(StatusCode::invalid_argument, "the weight file has no object catalogue: pass the object's mesh");
    g.object_name = object_lookup_->name(object_lookup_->choose(c_text));
  }
  if (options.frames > 0) {
    g.frames = options.frames;
  } else {
    Result<int64_t> frames = predicted_length(c_text, rng);
    if (!frames) return frames.status();
    g.frames = *frames;
    const int64_t last = options.constraints.last_frame();
    if (last >= g.frames && last < sizes.max_frames) {
      g.notices.push_back("the length model gave " + std::to_string(g.frames) + " frames; the constraints name frame " + std::to_string(last) +
                          ", so the motion has " + std::to_string(last + 1));
      g.frames = last + 1;
    }
  }
  const bool left = has_left_hand(g.hand_type), right = has_right_hand(g.hand_type);
  Imputation known;  // none without constraints
  if (!options.constraints.empty()) {
    Result<Imputation> checked = imputation_of(options.constraints, sizes, convention_, g.frames, left, right);
    if (!checked) return checked.status();
    known = std::move(*checked);
  }
  g.timings.text = detail::elapsed_ms(start);

  // Object: points, features, contact map, the condition F.
  auto t0 = clock::now();
  Result<ObjectGeometry> object = object_geometry(options.object, g.object_name);
  if (!object) return object.status();
  const TriangleMesh* mesh = object->mesh;
  const uint8_t* vertex_top = object->vertex_top;
  if (Status s = validate_mesh(*mesh); !s) return s.with_context("object mesh");
  TriangleMesh placed;  // the caller's mesh in the model's frame, when placement moves it
  if (options.object.mesh) {
    Result<Placement> placement = plan_placement(*mesh, frame_, options.object.placement);
    if (!placement) return placement.status();
    g.placement = std::move(*placement);
    if (!g.placement.notice.empty()) g.notices.push_back(g.placement.notice);
    if (!g.placement.identity()) {
      placed = g.placement.applied(*mesh);
      mesh = &placed;
    }
  }
  const int64_t n = pointnet_.num_points();
  Result<ObjectPoints> sampled = sample_object_points(*mesh, n, rng, vertex_top);
  if (!sampled) return sampled.status().with_context("object mesh");
  Result<NormalizedPoints> normalized = normalize_points(sampled->points.data(), n);
  if (!normalized) return normalized.status().with_context("object mesh");
  Tensor features(Shape{n, pointnet_.feature_dim()});
  if (Status s = pointnet_.forward(normalized->points.data(), n, features.data()); !s) return s;
  std::vector<float> z(static_cast<size_t>(contact_.latent_dim()));
  contact_.draw_latent(rng, z.data());
  g.contact_probability = Tensor(Shape{n});
  g.contact = Tensor(Shape{n});
  if (Status s = contact_.decode(normalized->scale, features.data(), n, c_text, z.data(), g.contact_probability.data(), g.contact.data()); !s)
    return s;
  FloatBuffer condition;  // F = [g | contact map | s_obj | centroid]
  condition.insert(condition.end(), features.row(0), features.row(0) + pointnet_.global_dim());
  condition.insert(condition.end(), g.contact.data(), g.contact.data() + n);
  condition.push_back(normalized->scale);
  condition.insert(condition.end(), normalized->centroid.begin(), normalized->centroid.end());
  g.object_points = std::move(sampled->points);
  g.object_point_vertex = std::move(sampled->vertex);
  g.object_point_top = std::move(sampled->top);
  const std::vector<uint8_t>& point_top = g.object_point_top;
  g.timings.object = detail::elapsed_ms(t0);

  // Diffusion.
  t0 = clock::now();
  g.precision = options.precision;
  if (g.precision == Precision::bf16 && !bf16_supported()) {
    g.precision = Precision::fp32;
    g.notices.push_back(std::string("bf16 was asked for, but ") + bf16_missing() + ": computed in fp32");
  }
  const DenoiserCondition cond{c_text, condition.data(), g.frames, left, right, options.guidance, g.precision};
  SamplerOptions sampler;
  sampler.seed = options.seed;
  sampler.steps = options.steps;
  sampler.method = options.sampler;
  sampler.ddim_eta = options.ddim_eta;
  sampler.progress = options.progress;
  sampler.imputation = std::move(known);
  FloatBuffer motion(static_cast<size_t>(sizes.motion_size()));
  if (Status s = sample(denoiser_, schedule_, cond, sampler, motion.data()); !s) return s;
  g.timings.diffusion = detail::elapsed_ms(t0);

  // Coarse motion out of the layout: frames 0 … L−1 of each present agent.
  const int64_t L = g.frames, H = sizes.hand_features, O = sizes.object_features;
  auto rows = [&](int64_t offset, int64_t width) {
    return Tensor(Shape{L, width}, motion.data() + offset);
  };
  g.object_coarse = rows(sizes.object_offset(), O);
  g.object_params = g.object_coarse;
  HandMotion* hands[2] = {&g.left, &g.right};
  const HandLayer* layers[2] = {&left_hand_, &right_hand_};
  const bool present[2] = {left, right};
  for (int h = 0; h < 2; ++h) {
    hands[h]->present = present[h];
    if (present[h]) hands[h]->coarse = rows(h == 0 ? 0 : sizes.right_offset(), H);
  }

  // Refiner: joints of the coarse hands, posed object points, then the offsets.
  t0 = clock::now();
  const int64_t V = right_hand_.num_vertices(), J = right_hand_.num_output_joints();
  Tensor vertices(Shape{L, V, 3}), joints(Shape{L, J, 3});
  if (options.refine) {
    const RefinerConfig& rc = refiner_.config();
    Tensor posed(Shape{L, n, 3});
    for (int64_t f = 0; f < L; ++f)
      pose_object_points(convention_, g.object_params.row(f), g.object_points.data(), n, point_top.empty() ? nullptr : point_top.data(),
                         posed.data() + f * n * 3);
    Tensor inputs[2];
    for (int h = 0; h < 2; ++h) {
      if (!present[h]) continue;
      if (Status s = layers[h]->forward(layers[h]->network_input(hands[h]->coarse.data(), L), vertices.data(), joints.data()); !s) return s;
      inputs[h] = Tensor(Shape{L, rc.input_features});
      if (Status s = refiner_.assemble_input(hands[h]->coarse.data(), joints.data(), posed.data(), g.contact.data(), L, inputs[h].data()); !s)
        return s;
      hands[h]->refined = Tensor(Shape{L, H});
    }
    if (Status s = refiner_.refine(left ? inputs[0].data() : nullptr, right ? inputs[1].data() : nullptr, L,
                                   left ? g.left.refined.data() : nullptr, right ? g.right.refined.data() : nullptr);
        !s)
      return s;
  } else {
    for (int h = 0; h < 2; ++h)
      if (present[h]) hands[h]->refined = hands[h]->coarse;
  }
  g.timings.refiner = detail::elapsed_ms(t0);

  // Holding and settling (their time 0 when off).
  g.verb = verb_of(options.text);
  for (int h = 0; h < 2; ++h)
    if (present[h]) hands[h]->params = hands[h]->refined;
  if (options.settle) {
    t0 = clock::now();
    if (Status s = hold_and_settle(g, *mesh, vertex_top, point_top, rng, options.constraints); !s) return s;
    g.timings.settle = detail::elapsed_ms(t0);
  }
  // The given hand entries, put back after the refiner and settling changed them.
  if (!options.constraints.hands.empty())
    for (int h = 0; h < 2; ++h)
      if (present[h]) {
        const int64_t offset = h == 0 ? 0 : sizes.right_offset();
        impose_known(hands[h]->params.data(), sampler.imputation.weight.data() + offset, sampler.imputation.value.data() + offset, L, H,
                     hand_border_frames(options.constraints, h == 1, hands[h]->params.data(), H, L));
      }

  // Final hands.
  t0 = clock::now();
  for (int h = 0; h < 2; ++h) {
    if (!present[h]) continue;
    hands[h]->vertices = Tensor(Shape{L, V, 3});
    hands[h]->joints = Tensor(Shape{L, J, 3});
    if (Status s = layers[h]->forward(layers[h]->network_input(hands[h]->params.data(), L), hands[h]->vertices.data(), hands[h]->joints.data());
        !s)
      return s;
  }
  const std::vector<float> touch = hand_touch(convention_, g.object_params.data(), L, {{g.left.present ? g.left.vertices.data() : nullptr,
                                                                                        g.right.present ? g.right.vertices.data() : nullptr}, V},
                                              g.object_points.data(), n, point_top.empty() ? nullptr : point_top.data());
  g.contact_touch = Tensor(Shape{n});
  std::copy(touch.begin(), touch.end(), g.contact_touch.data());
  g.timings.hands = detail::elapsed_ms(t0);
  g.timings.total = detail::elapsed_ms(start);
  return g;
}

// hold.hpp's plan, verb.hpp's motion, the hands attached, then settle.hpp on the held frames.
inline Status Pipeline::hold_and_settle(Generation& g, const TriangleMesh& mesh, const uint8_t* vertex_top,
                                        const std::vector<uint8_t>& point_top, const Rng& rng, const MotionConstraints& constraints) const {
  const int64_t L = g.frames, n = g.object_points.rows();
  Result<ObjectSurface> surface = ObjectSurface::build(mesh, vertex_top);
  if (!surface) return surface.status();
  const uint8_t* top = point_top.empty() ? nullptr : point_top.data();
  const HoldScene scene{&convention_, &frame_, &*surface, g.object_points.data(), n, top, &mesh, fps_, L, {&left_hand_, &right_hand_}};
  const std::array<float*, 2> hands{g.left.present ? g.left.params.data() : nullptr, g.right.present ? g.right.params.data() : nullptr};
  const ObjectPath sampled = object_path(convention_, g.object_coarse.data(), L);
  Result<HoldPlan> plan = plan_holds(scene, sampled, {hands[0], hands[1]});
  if (!plan) return plan.status();

  // What the verb's motion needs: the object's top and centre (object frame, its up the
  // world's up on the first frame), the mouth, the wrists where they start.
  VerbScene vs;
  const LowestPoint lowest(mesh, plan->up);
  vs.verb = g.verb, vs.hand_type = g.hand_type, vs.lowest = &lowest, vs.up = plan->up, vs.support = plan->support, vs.rng = &rng, vs.fps = fps_;
  const Vec3d object_up = detail::mat_apply(detail::mat_transpose(sampled.pose[0].r), plan->up);
  Vec3d lo{HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  double highest = -HUGE_VAL;
  for (size_t v = 0; v < mesh.vertex_count(); ++v)
    for (int d = 0; d < 3; ++d) lo[d] = std::min<double>(lo[d], mesh.vertices[3 * v + d]), hi[d] = std::max<double>(hi[d], mesh.vertices[3 * v + d]);
  for (int d = 0; d < 3; ++d) vs.centre[d] = (lo[d] + hi[d]) / 2;
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    const Vec3d p{mesh.vertices[3 * v], mesh.vertices[3 * v + 1], mesh.vertices[3 * v + 2]};
    highest = std::max(highest, detail::dot(detail::sub(p, vs.centre), object_up));
  }
  for (int d = 0; d < 3; ++d) vs.top[d] = vs.centre[d] + highest * object_up[d];
  if (frame_.mouth) vs.mouth = Vec3d{(*frame_.mouth)[0], (*frame_.mouth)[1], (*frame_.mouth)[2]};
  for (int h = 0; h < 2; ++h)
    if (hands[h]) {
      const Vec3d j0 = detail::rest_root(h == 0 ? left_hand_ : right_hand_);
      vs.wrists[static_cast<size_t>(h)] = Vec3d{j0[0] + hands[h][0], j0[1] + hands[h][1], j0[2] + hands[h][2]};
    }
  adjust_plan(vs, *plan, L);

  ObjectPath path = held_path(scene, *plan, sampled, verb_shape(vs));
  const ObjectPath* planned_on = &sampled;
  if (!constraints.object.empty()) {
    // The path bent through the keyframes may lift or move the object where no hand held
    // it: the holds are planned again on that path (without the verb's changes to the plan,
    // such as put down's letting go at 3/4: the caller's path says when the object moves),
    // and the hands carry it as it is.
    pin_object_path(constraints, convention_, path);
    lift_onto_support(constraints, lowest, plan->support, plan->up, path);
    plan = plan_holds(scene, path, {hands[0], hands[1]});
    if (!plan) return plan.status();
    planned_on = &path;
  }
  if (Status s = attach_hands(scene, *plan, *planned_on, path, hands); !s) return s;
  write_object_path(convention_, path, g.object_params.data());
  HandMotion* motions[2] = {&g.left, &g.right};
  for (int h = 0; h < 2; ++h)
    if (hands[h]) motions[h]->holds = plan->hold[static_cast<size_t>(h)], motions[h]->holds_lid = plan->lid[static_cast<size_t>(h)];
  SettleInput in{&convention_, g.object_params.data(), L, g.object_points.data(), n, top, fps_};
  for (int h = 0; h < 2; ++h)
    if (hands[h]) in.hold[static_cast<size_t>(h)] = plan->hold[static_cast<size_t>(h)].data();
  return settle_hands(*surface, in, {&left_hand_, &right_hand_}, hands);
}

inline Result<Model> Model::build(Result<WeightFile> file) {
  if (!file) return file.status();
  WeightFile owned = std::move(*file);
  Result<Pipeline> pipeline = Pipeline::load(owned);  // views into owned's heap data survive the move below
  if (!pipeline) return pipeline.status();
  return Model(std::move(owned), std::move(*pipeline));
}

inline Result<Model> Model::open(const std::string& path, const LoadOptions& options) {
  Result<Model> m = build(WeightFile::open(path, options));
  if (!m) return m.status().with_context("'" + path + "'");
  return m;
}

inline Result<Model> Model::from_bytes(const void* data, size_t size, const LoadOptions& options) {
  return build(WeightFile::from_bytes(data, size, options));
}

}  // namespace t2h
