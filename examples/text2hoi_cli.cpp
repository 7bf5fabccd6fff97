// text2hoi — command-line tool: generate a hand–object interaction from text, or look
// inside a weight file. `text2hoi --help` explains everything.
#include <text2hoi.hpp>
#include <text2hoi/export.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <signal.h>
#include <unistd.h>

// The embedded default model: where `cmake --install` puts it, else the source tree's
// copy (both set by examples/CMakeLists.txt).
#ifndef T2H_DEFAULT_WEIGHTS
#define T2H_DEFAULT_WEIGHTS "text2hoi-default.t2h.gguf"
#endif
#ifndef T2H_SOURCE_WEIGHTS
#define T2H_SOURCE_WEIGHTS T2H_DEFAULT_WEIGHTS
#endif

namespace {

const char* usage =
    "usage: text2hoi <command> [arguments]\n"
    "\n"
    "  text2hoi generate TEXT [options]\n"
    "      Generates both hands and the object moving for TEXT and writes an animated\n"
    "      binary glTF (hands and object per frame at the model's frame rate, where the\n"
    "      hands touch the object as vertex colours: blue = none, red = touching).\n"
    "      --weights FILE     weight file (default: the embedded default model,\n"
    "                         " T2H_DEFAULT_WEIGHTS " or " T2H_SOURCE_WEIGHTS ")\n"
    "      --object NAME      an object of the weight file's catalogue (default: chosen from\n"
    "                         TEXT by similarity among the catalogue's names)\n"
    "      --object MESH      or a mesh file, .obj, .ply or .glb (at most 512 MiB and\n"
    "                         16 Mi vertices; an OBJ's group \"top\" = a lid), placed the way\n"
    "                         the catalogue's objects are: turned upright, scaled to a\n"
    "                         graspable size when its own is not, standing on the table (a\n"
    "                         note says what was done; the JSON records the transform)\n"
    "      --up AXIS          the mesh's up axis: x, y, z, -x, -y or -z (default: +y for\n"
    "                         .obj and .ply, what Blender, Maya and 3ds Max export; .glb is\n"
    "                         +y by the glTF spec)\n"
    "      --units U          the mesh's unit: m, cm, mm or in (default: metres when that is\n"
    "                         a graspable size, 3 to 60 cm, else cm or mm when one is, else\n"
    "                         --fit 0.15)\n"
    "      --fit SIZE         scale the mesh so that its longest side is SIZE metres\n"
    "                         (0.005 … 2)\n"
    "      --keep-placement   keep the mesh file's numbers exactly (metres, the model's frame)\n"
    "      --object-max-triangles N\n"
    "                         show the mesh in the GLB simplified to at most N triangles\n"
    "                         (vertex clustering; the generation samples, holds and settles\n"
    "                         on the mesh as it is): a small file for a large mesh\n"
    "      --seed N           random seed, 0 … 2^64-1 (default 0): same seed, same result\n"
    "      --frames N         motion length in frames (default: predicted from TEXT); past\n"
    "                         the model's maximum (150 for the release), overlapping windows\n"
    "                         of TEXT continuing each other, up to 100000\n"
    "      --hand H           left, right or both (default: the hands TEXT names, else\n"
    "                         predicted from TEXT by CLIP similarity)\n"
    "      --hand-by-clip     the hand type by CLIP similarity alone, as the release does\n"
    "                         (with --no-settle: the release's output)\n"
    "      --steps N          diffusion steps, 2 … the schedule's (default: all, 1000 = the\n"
    "                         release's DDPM); fewer run the respaced process, faster\n"
    "      --sampler S        ddpm (default) or ddim, for fewer steps\n"
    "      --eta X            DDIM's noise, 0 (default, deterministic) … 1\n"
    "      --guidance S       classifier-free guidance scale, 0 … 20 (default 1 = none);\n"
    "                         above 1 follows TEXT more closely, twice the work per step\n"
    "      --precision P      fp32 (default, the release's numbers) or bf16: the denoiser's\n"
    "                         transformer products in bfloat16, faster on a CPU with\n"
    "                         AVX512-BF16 (elsewhere fp32, with a note)\n"
    "      --object-path FILE.json\n"
    "                         what the motion must do: object keyframes or a whole path\n"
    "                         (position, optional rotation and lid angle per frame), hand\n"
    "                         frames (docs/constraints.md has the schema); the object is at\n"
    "                         each keyframe exactly, the rest is generated around them\n"
    "      --continue PREV.json\n"
    "                         start where an earlier generation ended (its --json output):\n"
    "                         its last --overlap frames, hands and object, are this one's\n"
    "                         first; its hands and object unless --hand / --object say else\n"
    "      --then TEXT        then do TEXT (repeat for more): one sequence, each prompt\n"
    "                         continuing the one before (its first --overlap frames are\n"
    "                         the last of the one before), one object, one output file;\n"
    "                         --frames is then each prompt's length\n"
    "      --overlap K        frames shared with PREV.json, or between the prompts of a\n"
    "                         sequence or the windows of a long motion (default 10)\n"
    "      --resample R       resampling passes per diffusion step for the constraints,\n"
    "                         1 … 32 (default 1 or the file's): R× the diffusion's time\n"
    "      --no-refine        skip the hand refiner (the sampler's hands as they are)\n"
    "      --no-settle        skip holding and settling (the object moved only in a\n"
    "                         gripping hand, the verb's motion, the hands onto it and out\n"
    "                         of it, fingers curled onto it; not stages of the release)\n"
    "      --threads N        threads to compute on, the result is the same for any N\n"
    "                         (default 0 = one per CPU)\n"
    "      --out FILE.glb     the animation (default text2hoi.glb)\n"
    "      --json FILE.json   also every per-frame value, joints and metadata as JSON\n"
    "      --force            replace existing output files (by default they are kept)\n"
    "      --quiet            no progress bar\n"
    "\n"
    "  text2hoi inspect FILE\n"
    "      Prints the metadata and tensor table of a weight file (GGUF v3, see\n"
    "      weights_tools/FORMAT.md) after validating it, checksum included.\n"
    "\n"
    "  text2hoi --help        this text\n"
    "\n"
    "Exit status: 0 on success, 1 when the work failed (the message says why), 2 for a\n"
    "bad command line. Options are checked before any work (those the weight file bounds\n"
    "once it is open), and that the outputs can be written before the generation. Ctrl-C\n"
    "or SIGTERM stops at once (in the diffusion, at its next step), writes nothing and\n"
    "leaves no temporary file; the exit status is then the signal's.\n";

int bad_usage(const std::string& message) {
  std::fprintf(stderr, "text2hoi: %s\n(see text2hoi --help)\n", message.c_str());
  return 2;
}

int fail(const std::string& message) {
  std::fprintf(stderr, "text2hoi: %s\n", message.c_str());
  return 1;
}

// One metadata value on one line; long arrays show their first items and the count, long
// strings (a training manifest) their start and their length.
std::string describe(const t2h::MetaValue& v) {
  switch (v.type) {
    case t2h::MetaType::string:
      return v.s.size() <= 160 ? "\"" + v.s + "\"" : "\"" + v.s.substr(0, 120) + "...\" (" + std::to_string(v.s.size()) + " bytes)";
    case t2h::MetaType::boolean: return v.b ? "true" : "false";
    case t2h::MetaType::f32:
    case t2h::MetaType::f64: {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.9g", v.f);
      return buf;
    }
    case t2h::MetaType::array: {
      std::string s = "[";
      const size_t shown = v.items.size() < 8 ? v.items.size() : 8;
      for (size_t i = 0; i < shown; ++i) s += (i ? ", " : "") + describe(v.items[i]);
      if (shown < v.items.size()) s += ", ...";
      return s + "] (" + std::to_string(v.items.size()) + " " + t2h::meta_type_name(v.element_type) + ")";
    }
    default: return v.is_signed() ? std::to_string(v.i) : std::to_string(v.u);
  }
}

int inspect(const std::string& path) {
  t2h::Result<t2h::WeightFile> file = t2h::WeightFile::open(path);
  if (!file) return fail("inspect: " + file.status().message());
  std::printf("%s: %zu bytes, GGUF v3, crc32 %08x (verified)\n\n", path.c_str(), file->size_bytes(),
              static_cast<unsigned>(file->checksum()));
  std::printf("metadata (%zu):\n", file->metadata().size());
  for (const t2h::MetaEntry& e : file->metadata())
    std::printf("  %-40s %-7s %s\n", e.key.c_str(), t2h::meta_type_name(e.value.type), describe(e.value).c_str());
  std::printf("\ntensors (%zu):\n  %-56s %-5s %-22s %12s %12s\n", file->tensors().size(), "name", "dtype", "shape", "offset", "bytes");
  uint64_t total = 0;
  for (const t2h::TensorInfo& t : file->tensors()) {
    std::printf("  %-56s %-5s %-22s %12llu %12llu\n", t.name.c_str(), t2h::dtype_name(t.dtype), t.shape.str().c_str(),
                static_cast<unsigned long long>(t.offset), static_cast<unsigned long long>(t.nbytes));
    total += t.nbytes;
  }
  std::printf("  total tensor bytes: %llu\n", static_cast<unsigned long long>(total));
  return 0;
}

bool parse_u64(const char* text, uint64_t& out) {
  if (!*text || *text == '-') return false;
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(text, &end, 10);
  if (errno || *end) return false;
  out = v;
  return true;
}

bool has_extension(const std::string& path, const char* ext) {
  const size_t n = std::strlen(ext);
  if (path.size() < n) return false;
  for (size_t i = 0; i < n; ++i)
    if (std::tolower(static_cast<unsigned char>(path[path.size() - n + i])) != ext[i]) return false;
  return true;
}

// Ctrl-C, SIGTERM and SIGHUP. During the diffusion the first one stops the generation at
// its next step (the progress callback returns false) and generate() says where; anywhere
// else, and at a second one, the temporary files of a write in progress are removed and the
// program ends as the signal ends it. Async-signal-safe calls only.
volatile std::sig_atomic_t interrupted = 0;  // the signal that asked to stop the diffusion
volatile std::sig_atomic_t in_diffusion = 0;
t2h::detail::TemporaryFiles temporaries;

extern "C" void on_signal(int sig) {
  if (in_diffusion && !interrupted) {
    interrupted = sig;
    return;
  }
  temporaries.remove_all();
  static const char message[] = "\ntext2hoi: interrupted\n";
  const ssize_t written = ::write(STDERR_FILENO, message, sizeof message - 1);
  (void)written;  // nothing to do if stderr is gone
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

void handle_signals() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) ::sigaction(sig, &action, nullptr);
}

// Ends the program as the signal that interrupted it would have.
[[noreturn]] void end_by(int sig) {
  ::signal(sig, SIG_DFL);
  ::raise(sig);
  std::_Exit(128 + sig);
}

int generate(int argc, char** argv) {
  std::string text, weights, object, out = "text2hoi.glb", json, path_file, continue_file;
  uint64_t overlap = 10, resample = 0;  // --overlap, --resample (0 = not given)
  std::vector<std::string> then;        // --then, in order
  bool overlap_given = false;
  t2h::GenerateOptions options;
  bool force = false, quiet = false, have_text = false;
  uint64_t max_triangles = 0;  // --object-max-triangles; 0 = the whole mesh
  for (int i = 0; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (arg == "--weights" || arg == "--object" || arg == "--seed" || arg == "--frames" || arg == "--hand" || arg == "--out" ||
        arg == "--json" || arg == "--steps" || arg == "--sampler" || arg == "--eta" ||
        arg == "--threads" || arg == "--guidance" || arg == "--up" || arg == "--units" || arg == "--fit" ||
        arg == "--object-max-triangles" || arg == "--precision" || arg == "--object-path" || arg == "--continue" || arg == "--overlap" ||
        arg == "--resample" || arg == "--then") {
      const char* v = value();
      if (!v) return bad_usage(arg + " needs a value");
      if (arg == "--weights") weights = v;
      if (arg == "--object") object = v;
      if (arg == "--out") out = v;
      if (arg == "--json") json = v;
      if (arg == "--object-path") path_file = v;
      if (arg == "--continue") continue_file = v;
      if (arg == "--then") {
        if (t2h::Tokenizer::blank(v)) return bad_usage("--then needs a TEXT: say what the hands do next");
        then.push_back(v);
      }
      if (arg == "--overlap") {
        if (!parse_u64(v, overlap) || overlap < 1 || overlap > 100000)
          return bad_usage(std::string("--overlap must be a positive whole number of frames, got '") + v + "'");
        overlap_given = true;
      }
      if (arg == "--resample" && (!parse_u64(v, resample) || resample < 1 || resample > uint64_t(t2h::Imputation::max_passes)))
        return bad_usage("--resample must be a whole number 1 … " + std::to_string(t2h::Imputation::max_passes) + ", got '" + v + "'");
      if (arg == "--seed" && !parse_u64(v, options.seed)) return bad_usage(std::string("--seed must be a whole number 0 … 2^64-1, got '") + v + "'");
      if (arg == "--frames") {
        uint64_t frames = 0;
        if (!parse_u64(v, frames) || frames < 1 || frames > uint64_t(t2h::max_total_frames))
          return bad_usage("--frames must be a whole number 1 … " + std::to_string(t2h::max_total_frames) + ", got '" + v + "'");
        options.frames = static_cast<int64_t>(frames);
      }
      if (arg == "--steps") {
        uint64_t steps = 0;
        if (!parse_u64(v, steps) || steps < 2 || steps > 100000)
          return bad_usage(std::string("--steps must be a whole number 2 … the schedule's steps, got '") + v + "'");
        options.steps = static_cast<int64_t>(steps);
      }
      if (arg == "--sampler") {
        const std::string m = v;
        if (m == "ddpm") options.sampler = t2h::SamplerMethod::ddpm;
        else if (m == "ddim") options.sampler = t2h::SamplerMethod::ddim;
        else return bad_usage("--sampler must be ddpm or ddim, got '" + m + "'");
      }
      if (arg == "--precision") {
        const std::string p = v;
        if (p == "fp32") options.precision = t2h::Precision::fp32;
        else if (p == "bf16") options.precision = t2h::Precision::bf16;
        else return bad_usage("--precision must be fp32 or bf16, got '" + p + "'");
      }
      if (arg == "--eta") {
        char* end = nullptr;
        const double eta = std::strtod(v, &end);
        if (end == v || *end != '\0' || !(eta >= 0 && eta <= 1)) return bad_usage(std::string("--eta must be a number 0 … 1, got '") + v + "'");
        options.ddim_eta = static_cast<float>(eta);
      }
      if (arg == "--guidance") {
        char* end = nullptr;
        const double s = std::strtod(v, &end);
        if (end == v || *end != '\0' || !(s >= 0 && s <= t2h::Denoiser::max_guidance))
          return bad_usage(std::string("--guidance must be a number 0 … 20, got '") + v + "'");
        options.guidance = static_cast<float>(s);
      }
      if (arg == "--threads") {
        uint64_t threads = 0;
        if (!parse_u64(v, threads) || threads > uint64_t(t2h::Pipeline::max_threads))
          return bad_usage("--threads must be a whole number 0 … " + std::to_string(t2h::Pipeline::max_threads) + ", got '" + v + "'");
        options.threads = static_cast<int>(threads);
      }
      if (arg == "--up") {
        t2h::Result<t2h::Axis> up = t2h::parse_axis(v);
        if (!up) return bad_usage("--up: " + up.status().message());
        options.object.placement.up = *up;
      }
      if (arg == "--units") {
        t2h::Result<t2h::LengthUnit> units = t2h::parse_length_unit(v);
        if (!units) return bad_usage("--units: " + units.status().message());
        options.object.placement.units = *units;
      }
      if (arg == "--fit") {
        char* end = nullptr;
        const double size = std::strtod(v, &end);
        if (end == v || *end != '\0' || !(size >= t2h::min_fit && size <= t2h::max_fit))
          return bad_usage(std::string("--fit must be a size in metres, 0.005 … 2, got '") + v + "'");
        options.object.placement.fit = size;
      }
      if (arg == "--object-max-triangles" && (!parse_u64(v, max_triangles) || max_triangles < 1 || max_triangles > t2h::max_mesh_triangles))
        return bad_usage("--object-max-triangles must be a whole number 1 … " + std::to_string(t2h::max_mesh_triangles) + ", got '" + v + "'");
      if (arg == "--hand") {
        const std::string h = v;
        if (h == "left") options.hand = t2h::HandType::left;
        else if (h == "right") options.hand = t2h::HandType::right;
        else if (h == "both") options.hand = t2h::HandType::both;
        else return bad_usage("--hand must be left, right or both, got '" + h + "'");
      }
    } else if (arg == "--no-refine") {
      options.refine = false;
    } else if (arg == "--no-settle") {
      options.settle = false;
    } else if (arg == "--hand-by-clip") {
      options.hand_from_words = false;
    } else if (arg == "--keep-placement") {
      options.object.placement.keep = true;
    } else if (arg == "--force") {
      force = true;
    } else if (arg == "--quiet") {
      quiet = true;
    } else if (arg.size() > 1 && arg[0] == '-' && arg[1] == '-') {
      return bad_usage("unknown option '" + arg + "'");
    } else if (!have_text) {
      text = arg;
      have_text = true;
    } else {
      return bad_usage("generate takes one TEXT (quote it), got another: '" + arg + "'");
    }
  }
  if (!have_text) return bad_usage("generate needs a TEXT");
  if (t2h::Tokenizer::blank(text)) return bad_usage("TEXT is empty: say what the hands do, e.g. \"Pick up the mug with your right hand.\"");
  const t2h::PlacementOptions& placement = options.object.placement;
  const bool placement_asked = placement.keep || placement.up || placement.units || placement.fit != 0;
  if (placement.keep && (placement.up || placement.units || placement.fit != 0))
    return bad_usage("--keep-placement keeps the file's numbers: it excludes --up, --units and --fit");
  if (placement.units && placement.fit != 0) return bad_usage("give --units or --fit, not both");
  const bool object_is_file = has_extension(object, ".obj") || has_extension(object, ".ply") || has_extension(object, ".glb");
  if (placement_asked && !object_is_file)
    return bad_usage("--up, --units, --fit and --keep-placement apply to a mesh file given with --object");
  if (max_triangles && !object_is_file) return bad_usage("--object-max-triangles applies to a mesh file given with --object");
  if (resample && path_file.empty() && continue_file.empty()) return bad_usage("--resample applies to --object-path or --continue");
  if (!has_extension(out, ".glb")) return bad_usage("--out must name a .glb file, got '" + out + "'");
  if (!json.empty() && t2h::detail::same_file(out, json))
    return bad_usage("--out and --json name the same file ('" + out + "', '" + json + "'): give each its own");

  if (weights.empty()) {
    weights = t2h::detail::path_exists(T2H_DEFAULT_WEIGHTS) ? T2H_DEFAULT_WEIGHTS : T2H_SOURCE_WEIGHTS;
    if (!t2h::detail::path_exists(weights))
      return fail("no --weights given and the default model is not at '" T2H_DEFAULT_WEIGHTS "' or '" T2H_SOURCE_WEIGHTS "'");
  }
  t2h::Result<t2h::Model> model = t2h::Model::open(weights);
  if (!model) return fail(model.status().message());
  const t2h::Pipeline& pipeline = model->pipeline();

  // The options the weight file bounds, before any work.
  t2h::SequenceOptions sequence;
  sequence.then = then;
  sequence.overlap = static_cast<int64_t>(overlap);
  const bool windows = options.frames > pipeline.max_frames();  // a long motion: overlapping windows
  if (windows && !then.empty())
    return bad_usage("--frames is each prompt's length with --then: 1 … " + std::to_string(pipeline.max_frames()) + " for this model");
  if (overlap_given && continue_file.empty() && then.empty() && !windows)
    return bad_usage("--overlap applies to --continue PREV.json, --then or a --frames past the model's maximum");
  if ((!then.empty() || windows) && overlap >= uint64_t(pipeline.max_frames()))
    return bad_usage("--overlap must be 1 … " + std::to_string(pipeline.max_frames() - 1) + " for this model");
  if (options.steps > pipeline.schedule().steps())
    return bad_usage("--steps must be 2 … " + std::to_string(pipeline.schedule().steps()) + " for this model (its schedule's steps), got " +
                     std::to_string(options.steps));
  const auto& names = pipeline.object_names();
  const auto has_mesh = [&pipeline](const std::string& name) { return bool(pipeline.catalogue_object(name)); };
  if (!object_is_file && !object.empty()) {
    if (std::find(names.begin(), names.end(), object) == names.end()) {
      std::string known;
      for (const std::string& n : names) known += (known.empty() ? "" : ", ") + n;
      return bad_usage("unknown object '" + object + "' (the model's catalogue: " + (known.empty() ? "empty" : known) +
                       "; or pass a .obj / .ply / .glb mesh)");
    }
    if (!has_mesh(object)) return bad_usage("--object " + object + ": " + pipeline.catalogue_object(object).status().message());
    options.object.name = object;
  } else if (object.empty() && std::none_of(names.begin(), names.end(), has_mesh)) {
    return bad_usage(std::string("the weight file's catalogue has ") + (names.empty() ? "no objects" : "no meshes") +
                     ": pass the object's mesh with --object FILE");
  }

  // Constraints: the path file's, then a continuation's first frames (checked against the
  // model by the generation, before the diffusion).
  for (const auto& [file, doc, source] : {std::tuple{&path_file, &sequence.constraints_json, &sequence.constraints_source},
                                          std::tuple{&continue_file, &sequence.continue_json, &sequence.continue_source}}) {
    if (file->empty()) continue;
    t2h::Result<t2h::detail::Bytes> bytes = t2h::detail::read_file_bytes(*file);
    if (!bytes) return fail((file == &path_file ? "--object-path: " : "--continue: ") + bytes.status().message());
    doc->assign(reinterpret_cast<const char*>(bytes->data), bytes->size);
    *source = *file;
  }
  // The outputs can be written: checked now, not after the generation.
  handle_signals();
  for (const std::string* path : {&out, &json}) {
    if (path->empty()) continue;
    if (!force && t2h::detail::path_exists(*path)) return fail("'" + *path + "' exists: pass --force to replace it");
    if (t2h::Status s = t2h::detail::check_output_path(*path, true, &temporaries); !s) return fail(s.message());
  }

  t2h::TriangleMesh mesh, shown_mesh;  // the generation's; the GLB's, with --object-max-triangles
  if (object_is_file) {
    t2h::Result<t2h::TriangleMesh> loaded = t2h::load_mesh(object);
    if (!loaded) return fail(loaded.status().message());
    mesh = std::move(*loaded);
    options.object.mesh = &mesh;
    if (max_triangles && mesh.triangle_count() > max_triangles) {  // before the generation, so that a failure comes first
      t2h::Result<t2h::TriangleMesh> simplified = t2h::simplify_mesh(mesh, max_triangles);
      if (!simplified) return fail(simplified.status().message());
      std::fprintf(stderr, "text2hoi: note: the GLB shows the object simplified to %zu of its %zu triangles (--object-max-triangles)\n",
                   simplified->triangle_count(), mesh.triangle_count());
      shown_mesh = std::move(*simplified);
    }
  }
  options.text = text;
  int shown = -1;  // the percentage on screen
  int64_t steps_done = 0;
  options.progress = [&](int64_t done, int64_t total) {
    in_diffusion = done < total;
    steps_done = done;
    if (interrupted) return false;
    const int percent = static_cast<int>(100 * done / total);
    if (quiet || percent == shown) return true;  // redraw only when the bar changes
    shown = percent;
    const int width = 40, filled = percent * width / 100;
    std::fprintf(stderr, "\rdiffusion [%.*s%*s] %3d%% (%lld/%lld steps)", filled, "########################################",
                 width - filled, "", percent, static_cast<long long>(done), static_cast<long long>(total));
    if (done == total) std::fputc('\n', stderr);
    return true;
  };

  sequence.options = options;
  if (resample) {  // the file's constraints with this many passes
    t2h::Result<t2h::MotionConstraints> c = t2h::parse_constraints(sequence.constraints_json.empty() ? "{}" : sequence.constraints_json, path_file);
    if (!c) return fail(c.status().message());
    c->passes = static_cast<int>(resample);
    sequence.options.constraints = std::move(*c);
    sequence.constraints_json.clear();
  }
  t2h::Result<t2h::Generation> g = t2h::generate_sequence(pipeline, sequence);
  in_diffusion = 0;
  if (interrupted) {
    std::fprintf(stderr, "\ntext2hoi: interrupted: the generation stopped after %lld diffusion steps; nothing was written\n",
                 static_cast<long long>(steps_done));
    end_by(interrupted);
  }
  if (!g) return fail(g.status().message());
  for (const std::string& notice : g->notices) std::fprintf(stderr, "text2hoi: note: %s\n", notice.c_str());
  std::fprintf(stderr, "hand type: %s; object: %s; length: %lld frames (%.1f s); %.1f s in all\n", t2h::hand_type_name(g->hand_type),
               g->object_name.empty() ? object.c_str() : g->object_name.c_str(), static_cast<long long>(g->frames),
               double(g->frames) / pipeline.fps(), g->timings.total / 1000);

  if (object_is_file) {
    // The GLB's object: the simplified mesh, if any, as placed (in place: the generation is
    // done with the mesh, so no copy of it is made).
    if (!shown_mesh.triangles.empty()) mesh = std::move(shown_mesh);
    g->placement.apply(mesh.vertices.data(), mesh.vertices.data(), mesh.vertex_count());
  }
  t2h::Result<std::vector<uint8_t>> glb =
      object_is_file ? t2h::generation_glb(pipeline, *g, mesh, mesh.vertex_top.empty() ? nullptr : mesh.vertex_top.data(),
                                           pipeline.scene_frame().up == t2h::Axis::pos_z)
                     : t2h::generation_glb(*model, *g, options.object);
  if (!glb) return fail(glb.status().message());
  std::vector<t2h::detail::FileToWrite> files{{out, glb->data(), glb->size()}};
  std::string doc;
  if (!json.empty()) {
    std::string prompts = text;
    for (const std::string& next : then) prompts += " Then: " + next;
    t2h::GenerationInfo info{prompts, options.seed, model->file().get_string("general.name").value()};
    doc = t2h::generation_json(pipeline, *g, info);
    files.push_back({json, doc.data(), doc.size()});
  }
  // Both or neither: when either cannot be written, the files already there stay as they were.
  if (t2h::Status s = t2h::detail::write_files_atomically(files, force, &temporaries); !s) return fail(s.message());
  for (const t2h::detail::FileToWrite& file : files) std::fprintf(stderr, "wrote %s (%zu bytes)\n", file.path.c_str(), file.size);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fputs(usage, stderr);
    return 2;
  }
  const std::string command = argv[1];
  if (command == "--help" || command == "-h" || command == "help") {
    std::fputs(usage, stdout);
    return 0;
  }
  if (command == "inspect") {
    if (argc != 3) return bad_usage("inspect expects one FILE argument");
    return inspect(argv[2]);
  }
  if (command == "generate") return generate(argc - 2, argv + 2);
  return bad_usage("unknown command '" + command + "'");
}
