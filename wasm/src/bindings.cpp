// wasm/src/bindings.cpp — the embind surface of the WebAssembly build, over the C++ API
// (t2h::Model, include/text2hoi/pipeline.hpp). wasm/index.js wraps it: it checks the
// JavaScript types, turns the {error} objects below into exceptions and owns the handles.
//
// Nothing throws here (built with -fno-exceptions): every fallible call returns either
// {value: ...} or {error: {code, message}} with the library's Status text. Arrays handed to
// JavaScript are copies it owns (one per result), so they survive memory growth and the
// native objects' deletion.
#include <emscripten/bind.h>
#include <emscripten/val.h>

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include <text2hoi.hpp>
#include <text2hoi/export.hpp>

namespace {

using emscripten::val;

val failure(const std::string& code, const std::string& message) {
  val error = val::object();
  error.set("code", code);
  error.set("message", message);
  val out = val::object();
  out.set("error", error);
  return out;
}

val failure(const t2h::Status& s) { return failure(t2h::status_code_name(s.code()), s.message()); }

val success(const val& value) {
  val out = val::object();
  out.set("value", value);
  return out;
}

// A JavaScript-owned copy of n values of type T (Float32Array, Uint32Array, Uint8Array).
template <class T>
val js_copy(const char* array_type, const T* data, size_t n) {
  return val::global(array_type).new_(val(emscripten::typed_memory_view(n, data)));
}

// The bytes of a JavaScript typed array copied once into `out` (in the WASM heap).
template <class T>
void copy_in(const val& array, std::vector<T>& out) {
  out.resize(array["length"].as<size_t>());
  val(emscripten::typed_memory_view(out.size(), out.data())).call<void>("set", array);
}

// 64-byte aligned bytes, so the file's 64-byte aligned tensors are float views in place.
struct AlignedBytes {
  void operator()(uint8_t* p) const { std::free(p); }
};

const char* format_name(t2h::MeshFormat f) {
  return f == t2h::MeshFormat::obj ? "obj" : f == t2h::MeshFormat::ply ? "ply" : f == t2h::MeshFormat::glb ? "glb" : "";
}

val mesh_value(const t2h::TriangleMesh& mesh) {
  val out = val::object();
  out.set("vertices", js_copy("Float32Array", mesh.vertices.data(), mesh.vertices.size()));
  out.set("triangles", js_copy("Uint32Array", mesh.triangles.data(), mesh.triangles.size()));
  if (mesh.format != t2h::MeshFormat::memory) out.set("format", std::string(format_name(mesh.format)));
  return out;
}

val placement_value(const t2h::Placement& p) {
  val out = val::object();
  out.set("scale", p.scale);
  out.set("rotation", js_copy("Float64Array", p.rotation.data(), p.rotation.size()));
  out.set("translation", js_copy("Float64Array", p.translation.data(), p.translation.size()));
  out.set("notice", p.notice);
  return out;
}

val hand_value(const t2h::HandMotion& hand) {
  if (!hand.present) return val::null();
  val out = val::object();
  out.set("params", js_copy("Float32Array", hand.params.data(), hand.params.values().size()));
  out.set("refined", js_copy("Float32Array", hand.refined.data(), hand.refined.values().size()));
  out.set("coarse", js_copy("Float32Array", hand.coarse.data(), hand.coarse.values().size()));
  out.set("vertices", js_copy("Float32Array", hand.vertices.data(), hand.vertices.values().size()));
  out.set("joints", js_copy("Float32Array", hand.joints.data(), hand.joints.values().size()));
  out.set("holds", js_copy("Uint8Array", hand.holds.data(), hand.holds.size()));
  out.set("holdsLid", hand.holds_lid);
  out.set("paramCount", static_cast<double>(hand.params.cols()));
  out.set("vertexCount", static_cast<double>(hand.vertices.shape()[1]));
  out.set("jointCount", static_cast<double>(hand.joints.shape()[1]));
  return out;
}

class WasmModel;

// A caller's mesh and its placement options from index.js's checked object fields.
t2h::Status read_mesh(const val& o, t2h::TriangleMesh& mesh, t2h::PlacementOptions& placement) {
  copy_in(o["vertices"], mesh.vertices);
  copy_in(o["triangles"], mesh.triangles);
  const std::string format = o["format"].as<std::string>();
  mesh.format = format == "obj" ? t2h::MeshFormat::obj : format == "ply" ? t2h::MeshFormat::ply
                : format == "glb" ? t2h::MeshFormat::glb : t2h::MeshFormat::memory;
  if (const std::string up = o["up"].as<std::string>(); !up.empty()) {
    t2h::Result<t2h::Axis> axis = t2h::parse_axis(up);
    if (!axis) return axis.status();
    placement.up = *axis;
  }
  if (const std::string units = o["units"].as<std::string>(); !units.empty()) {
    t2h::Result<t2h::LengthUnit> unit = t2h::parse_length_unit(units);
    if (!unit) return unit.status();
    placement.units = *unit;
  }
  placement.fit = o["fit"].as<double>();
  placement.keep = o["keepPlacement"].as<bool>();
  return t2h::ok_status();
}

class WasmGeneration {
 public:
  // Everything the generation holds, as JavaScript values (copies).
  val result() const {
    const t2h::Generation& g = result_;
    val out = val::object();
    out.set("handType", std::string(t2h::hand_type_name(g.hand_type)));
    out.set("objectName", g.object_name);
    out.set("frames", static_cast<double>(g.frames));
    out.set("verb", std::string(t2h::verb_name(g.verb)));
    out.set("left", hand_value(g.left));
    out.set("right", hand_value(g.right));
    val object = val::object();
    object.set("params", js_copy("Float32Array", g.object_params.data(), g.object_params.values().size()));
    object.set("coarse", js_copy("Float32Array", g.object_coarse.data(), g.object_coarse.values().size()));
    object.set("paramCount", static_cast<double>(g.object_params.cols()));
    object.set("points", js_copy("Float32Array", g.object_points.data(), g.object_points.values().size()));
    object.set("placement", placement_value(g.placement));
    out.set("object", object);
    val notices = val::array();
    for (const std::string& n : g.notices) notices.call<void>("push", n);
    out.set("notices", notices);
    val contact = val::object();
    contact.set("probability", js_copy("Float32Array", g.contact_probability.data(), g.contact_probability.values().size()));
    contact.set("contact", js_copy("Float32Array", g.contact.data(), g.contact.values().size()));
    contact.set("touch", js_copy("Float32Array", g.contact_touch.data(), g.contact_touch.values().size()));
    out.set("contact", contact);
    out.set("textFeature", js_copy("Float32Array", g.text_feature.data(), g.text_feature.values().size()));
    val segments = val::array();
    for (const t2h::Generation::Segment& seg : g.segments) {
      val v = val::object();
      v.set("prompt", seg.text);
      v.set("seed", std::to_string(seg.seed));
      v.set("firstFrame", static_cast<double>(seg.first_frame));
      v.set("frames", static_cast<double>(seg.frames));
      v.set("handType", std::string(t2h::hand_type_name(seg.hand_type)));
      v.set("verb", std::string(t2h::verb_name(seg.verb)));
      segments.call<void>("push", v);
    }
    out.set("segments", segments);
    val timings = val::object();
    timings.set("text", g.timings.text);
    timings.set("object", g.timings.object);
    timings.set("diffusion", g.timings.diffusion);
    timings.set("hands", g.timings.hands);
    timings.set("refiner", g.timings.refiner);
    timings.set("settle", g.timings.settle);
    timings.set("total", g.timings.total);
    out.set("timings", timings);
    return out;
  }

  val glb() const;
  std::string json() const;

 private:
  friend class WasmModel;
  const WasmModel* model_ = nullptr;
  t2h::Generation result_;
  t2h::TriangleMesh mesh_;  // the caller's mesh, when one was given
  std::vector<uint8_t> vertex_top_;
  std::string prompt_;
  uint64_t seed_ = 0;

  t2h::ObjectInput object() const {
    t2h::ObjectInput o;
    o.name = result_.object_name;
    if (!mesh_.vertices.empty()) o.mesh = &mesh_;
    if (!vertex_top_.empty()) o.vertex_top = vertex_top_.data();
    return o;
  }
};

class WasmModel {
 public:
  // Copies the weight file once into the heap; the Model reads that copy in place.
  val load(const val& bytes) {
    const size_t n = bytes["length"].as<size_t>();  // below 2^31: index.js checks
    if (n == 0) return failure("invalid argument", "the weight file is empty (0 bytes)");
    bytes_.reset(static_cast<uint8_t*>(std::aligned_alloc(64, (n + 63) / 64 * 64)));
    if (!bytes_) return failure("out of memory", "no room for a weight file of " + std::to_string(n) + " bytes");
    val(emscripten::typed_memory_view(n, bytes_.get())).call<void>("set", bytes);
    t2h::Result<t2h::Model> model = t2h::Model::from_bytes(bytes_.get(), n);
    if (!model) return failure(model.status());
    t2h::Result<std::string> name = model->file().get_string("general.name");
    if (!name) return failure(name.status());
    const t2h::WeightFile& file = model->file();
    t2h::Result<std::string> up =
        file.find_meta("text2hoi.dataset.up_axis") ? file.get_string("text2hoi.dataset.up_axis") : t2h::Result<std::string>(std::string("y"));
    if (!up) return failure(up.status());
    model_.emplace(std::move(*model));
    name_ = std::move(*name);
    up_axis_ = std::move(*up);
    return success(val::undefined());
  }

  val info() const {
    const t2h::Pipeline& p = model_->pipeline();
    val objects = val::array();
    for (const std::string& name : p.object_names()) objects.call<void>("push", name);
    val out = val::object();
    out.set("name", name_);
    out.set("maxFrames", static_cast<double>(p.max_frames()));
    out.set("fps", p.fps());
    out.set("diffusionSteps", static_cast<double>(p.schedule().steps()));
    out.set("upAxis", up_axis_);
    out.set("articulated", p.object_convention().articulated);
    out.set("objects", objects);
    return out;
  }

  // Where a generation would place the mesh `o` ({vertices, triangles, format, up, units,
  // fit, keepPlacement} as generate's): {placement, size [3] (m, the model's axes), vertices
  // (placed, the model's frame)}.
  val place_mesh(const val& o) const {
    t2h::TriangleMesh mesh;
    t2h::PlacementOptions options;
    if (t2h::Status s = read_mesh(o, mesh, options); !s) return failure(s);
    if (t2h::Status s = t2h::validate_mesh(mesh); !s) return failure(s.with_context("object mesh"));
    t2h::Result<t2h::Placement> p = t2h::plan_placement(mesh, model_->pipeline().scene_frame(), options);
    if (!p) return failure(p.status());
    const t2h::TriangleMesh placed = p->applied(mesh);
    float lo[3] = {HUGE_VALF, HUGE_VALF, HUGE_VALF}, hi[3] = {-HUGE_VALF, -HUGE_VALF, -HUGE_VALF};
    for (size_t i = 0; i < placed.vertices.size(); ++i) lo[i % 3] = std::min(lo[i % 3], placed.vertices[i]), hi[i % 3] = std::max(hi[i % 3], placed.vertices[i]);
    const double size[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
    val out = val::object();
    out.set("placement", placement_value(*p));
    out.set("size", js_copy("Float64Array", size, 3));
    out.set("vertices", js_copy("Float32Array", placed.vertices.data(), placed.vertices.size()));
    return success(out);
  }

  // The hand mesh in its rest pose (every rotation the identity, no translation), the
  // model's frame: Float32Array [V * 3].
  val rest_hand(bool right) const {
    const t2h::HandLayer& layer = model_->pipeline().hand_layer(right);
    std::vector<float> x(static_cast<size_t>(layer.network_features()), 0.f);
    for (int64_t j = 0; j < layer.num_joints(); ++j) x[static_cast<size_t>(3 + 6 * j)] = x[static_cast<size_t>(6 + 6 * j)] = 1.f;
    std::vector<float> vertices(static_cast<size_t>(layer.num_vertices() * 3)), joints(static_cast<size_t>(layer.num_output_joints() * 3));
    if (t2h::Status s = layer.forward(layer.network_input(x.data(), 1), vertices.data(), joints.data()); !s) return failure(s);
    return success(js_copy("Float32Array", vertices.data(), vertices.size()));
  }

  val object_mesh(const std::string& name) const {
    t2h::Result<const t2h::Pipeline::CatalogueObject*> o = model_->pipeline().catalogue_object(name);
    if (!o) return failure(o.status());
    val mesh = mesh_value((*o)->mesh);
    if (!(*o)->vertex_top.empty()) mesh.set("top", js_copy("Uint8Array", (*o)->vertex_top.data(), (*o)->vertex_top.size()));
    return success(mesh);
  }

  val hand_faces(bool right) const {
    const std::vector<int64_t>& faces = model_->pipeline().hand_layer(right).faces();
    const std::vector<uint32_t> narrow(faces.begin(), faces.end());
    return js_copy("Uint32Array", narrow.data(), narrow.size());
  }

  // `o` is index.js's checked options: text, objectName, vertices/triangles/top (typed
  // arrays or null), format ("obj", "ply", "glb" or "" for a mesh built in memory), up
  // ("" = by format), units ("" = automatic), fit (0 = none), keepPlacement (placement.hpp),
  // seed (decimal string), frames, hand ("" = from the text), steps,
  // sampler, ddimEta, guidance, precision ("fp32" | "bf16"), refine, settle, handByClip, threads (1 … the module's workers + 1; index.js
  // caps it), progress (a function returning true to go on), constraints and continueFrom
  // (JSON text, "" = none; constraints.hpp), then (an array of prompts), overlap (0 = 10).
  val generate(const val& o, WasmGeneration& out) const {
    out = WasmGeneration();
    out.model_ = this;
    t2h::SequenceOptions sequence;
    sequence.constraints_json = o["constraints"].as<std::string>();
    sequence.constraints_source = "options.constraints";
    sequence.continue_json = o["continueFrom"].as<std::string>();
    sequence.continue_source = "options.continueFrom";
    const val then = o["then"];
    const int then_count = then["length"].as<int>();
    for (int i = 0; i < then_count; ++i) sequence.then.push_back(then[i].as<std::string>());
    const int64_t overlap = static_cast<int64_t>(o["overlap"].as<double>());
    if (overlap) sequence.overlap = overlap;
    t2h::GenerateOptions& options = sequence.options;
    options.text = o["text"].as<std::string>();
    options.object.name = o["objectName"].as<std::string>();
    if (!o["vertices"].isNull()) {
      if (t2h::Status s = read_mesh(o, out.mesh_, options.object.placement); !s) return failure(s);
      options.object.mesh = &out.mesh_;
      if (!o["top"].isNull()) {
        copy_in(o["top"], out.vertex_top_);
        if (out.vertex_top_.size() != out.mesh_.vertex_count())
          return failure(t2h::Status(t2h::StatusCode::invalid_argument, "object.top has " + std::to_string(out.vertex_top_.size()) +
                                                                            " values for " + std::to_string(out.mesh_.vertex_count()) + " vertices"));
        options.object.vertex_top = out.vertex_top_.data();
      }
    }
    options.seed = std::strtoull(o["seed"].as<std::string>().c_str(), nullptr, 10);
    options.frames = static_cast<int64_t>(o["frames"].as<double>());
    const std::string hand = o["hand"].as<std::string>();
    if (hand == "right") options.hand = t2h::HandType::right;
    if (hand == "left") options.hand = t2h::HandType::left;
    if (hand == "both") options.hand = t2h::HandType::both;
    options.steps = static_cast<int64_t>(o["steps"].as<double>());
    options.sampler = o["sampler"].as<std::string>() == "ddim" ? t2h::SamplerMethod::ddim : t2h::SamplerMethod::ddpm;
    options.ddim_eta = o["ddimEta"].as<float>();
    options.guidance = o["guidance"].as<float>();
    options.precision = o["precision"].as<std::string>() == "bf16" ? t2h::Precision::bf16 : t2h::Precision::fp32;
    options.refine = o["refine"].as<bool>();
    options.settle = o["settle"].as<bool>();
    options.hand_from_words = !o["handByClip"].as<bool>();
    // The single-threaded build starts no thread whatever this says (T2H_NO_THREADS).
    options.threads = o["threads"].as<int>();
    const val progress = o["progress"];
    options.progress = [progress](int64_t done, int64_t total) {
      return progress(static_cast<double>(done), static_cast<double>(total)).as<bool>();
    };
    t2h::Result<t2h::Generation> g = t2h::generate_sequence(model_->pipeline(), sequence);
    if (!g) return failure(g.status());
    out.result_ = std::move(*g);
    out.prompt_ = options.text;
    for (const std::string& next : sequence.then) out.prompt_ += " Then: " + next;
    out.seed_ = options.seed;
    return success(val::undefined());
  }

 private:
  friend class WasmGeneration;
  std::unique_ptr<uint8_t, AlignedBytes> bytes_;  // declared first: the Model's views point into it
  std::optional<t2h::Model> model_;
  std::string name_, up_axis_;
};

val WasmGeneration::glb() const {
  t2h::Result<std::vector<uint8_t>> glb = t2h::generation_glb(*model_->model_, result_, object());
  if (!glb) return failure(glb.status());
  return success(js_copy("Uint8Array", glb->data(), glb->size()));
}

std::string WasmGeneration::json() const {
  return t2h::generation_json(model_->model_->pipeline(), result_, t2h::GenerationInfo{prompt_, seed_, model_->name_});
}

// OBJ, PLY or GLB bytes → {vertices, triangles}; the parsers' messages name the line or element.
val parse_mesh(const val& bytes, const std::string& format) {
  std::vector<uint8_t> data;
  copy_in(bytes, data);
  t2h::Result<t2h::TriangleMesh> mesh = format == "obj"   ? t2h::parse_obj(reinterpret_cast<const char*>(data.data()), data.size())
                                        : format == "ply" ? t2h::parse_ply(data.data(), data.size())
                                        : format == "glb" ? t2h::parse_glb(data.data(), data.size())
                                                          : t2h::Result<t2h::TriangleMesh>(t2h::Status(
                                                                t2h::StatusCode::invalid_argument, "mesh format '" + format + "': use obj, ply or glb"));
  if (!mesh) return failure(mesh.status());
  return success(mesh_value(*mesh));
}

}  // namespace

EMSCRIPTEN_BINDINGS(text2hoi) {
  emscripten::class_<WasmGeneration>("Generation")
      .constructor<>()
      .function("result", &WasmGeneration::result)
      .function("glb", &WasmGeneration::glb)
      .function("json", &WasmGeneration::json);
  emscripten::class_<WasmModel>("Model")
      .constructor<>()
      .function("load", &WasmModel::load)
      .function("info", &WasmModel::info)
      .function("objectMesh", &WasmModel::object_mesh)
      .function("placeMesh", &WasmModel::place_mesh)
      .function("restHand", &WasmModel::rest_hand)
      .function("handFaces", &WasmModel::hand_faces)
      .function("generate", &WasmModel::generate);
  emscripten::function("parseMesh", &parse_mesh);
}
