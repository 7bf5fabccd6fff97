// t2h_bench — how long each stage of the library takes on this machine (issue #6).
//
//   t2h_bench MODEL.t2h.gguf [--threads N] [--repeats R] [--steps K] [--object NAME|MESH]
//                            [--json FILE]
//
// Rows (keys as in the JSON; weights_tools/bench_reference.py times the same rows on the
// PyTorch reference, bench/compare.py puts them side by side):
//   clip_encode           tokenizer + CLIP text tower of PROMPT
//   denoiser_step_100     one Denoiser::denoise, 100 valid frames, both hands (prepared once)
//   denoiser_step_150     the same at 150 frames (max_frames when the model has fewer)
//   denoiser_step_150_bf16  the same in bf16 (Precision::bf16), on CPUs with AVX512-BF16 only
//   stage_step_150        one step of t2h::sample at 150 frames, both hands, through the
//                         stage classes alone (WeightFile, Denoiser::load, Schedule::load;
//                         no Model), timed first in the process (the per-step times of
//                         one R+1-step run, its first step left out)
//   generation            Model::generate: both hands, 150 frames, K diffusion steps
//                         (default: all of the schedule's, 1000), refiner on
//   refiner               Refiner::refine, both hands, 150 frames (the network only)
//   hand_layer            HandLayer::forward of one hand over 150 frames
//   gemm_512x2048x512     t2h::linear, x[512, 512] · W[2048, 512]ᵀ: the path of every Linear
//   gemm_1024x1024x1024   the same, square
// Each row is the median (and minimum) of R timed runs after one untimed warm-up; the
// generation runs once (--generation-repeats G for more), without a warm-up.
//
// FLOPs (2 per multiply-add, matrix products only; softmax, LayerNorm, GELU and adds are
// not counted) of what the library computes — the valid tokens only:
//   encoder of n tokens, width D, FFN width F, per layer:
//     QKV 6nD² + out projection 2nD² + QKᵀ 2n²D + AV 2n²D + FFN 4nDF = 8nD² + 4n²D + 4nDF
//   denoiser step, L frames, h hands (hand vector H, object vector O):
//     encoder of n = 1 + L(h + 1) tokens + input projections 2LD(hH + O) + time MLP 4D²
//     + heads 2L(h·2D·H + D·O)   (the text and object projections run once per generation)
//   refiner, L frames, h hands: encoder of n = hL tokens + 2hL(I·D + D·H) (I input features)
//   CLIP: encoder of n = position of the end-of-text token + 1 tokens + projection 2·W·E
//   GEMM m×n×k: 2mnk
// GFLOP/s = FLOPs / median time; the GEMM peak is the larger of the two GEMM rows, so
// "fraction of the GEMM peak" compares the model with its own kernel on this machine.
//
// Threads: every row runs on one t2h::ThreadPool of N threads (parallel.hpp); a WebAssembly
// build without pthreads has 1, which the report says.
// Peak RSS: VmHWM of /proc/self/status (getrusage's ru_maxrss where /proc is missing),
// over the whole run including the model file.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include <text2hoi.hpp>
#include <text2hoi/detail/json_writer.hpp>

namespace {

constexpr const char* kPrompt = "Pass the mug from the left hand to the right hand.";
#ifdef __EMSCRIPTEN__
constexpr const char* kImplementation = "WASM";
#else
constexpr const char* kImplementation = "C++";
#endif

struct Options {
  std::string model, object, json;
  int threads = 0;  // 0 = the machine's logical CPUs
  int repeats = 5, generation_repeats = 1;
  int64_t steps = 0;  // 0 = the schedule's
};

struct Row {
  std::string key, label;
  std::vector<double> ms;
  double flops = 0;  // 0 = not counted
  double median() const {
    std::vector<double> s = ms;
    std::sort(s.begin(), s.end());
    const size_t n = s.size();
    return n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
  }
  double min() const { return *std::min_element(ms.begin(), ms.end()); }
  double gflops() const { return flops > 0 ? flops / median() * 1e-6 : 0; }
};

int usage(const char* why) {
  std::fprintf(stderr,
               "t2h_bench: %s\n"
               "usage: t2h_bench MODEL.t2h.gguf [--threads N] [--repeats R] [--generation-repeats G] [--steps K]\n"
               "                 [--object NAME|MESH.obj] [--json FILE]\n",
               why);
  return 2;
}

// Runs f `warmup` times untimed, then `repeats` times timed (milliseconds); stops at the
// first failure.
t2h::Status time_runs(Row& row, int warmup, int repeats, const std::function<t2h::Status()>& f) {
  for (int i = 0; i < warmup + repeats; ++i) {
    const auto start = std::chrono::steady_clock::now();
    if (t2h::Status s = f(); !s) return s.with_context(row.label);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (i >= warmup) row.ms.push_back(ms);
  }
  return t2h::ok_status();
}

double encoder_flops(double n, double d, double ffn, double layers) {
  return layers * (8 * n * d * d + 4 * n * n * d + 4 * n * d * ffn);
}

double denoiser_step_flops(const t2h::DenoiserSizes& s, int64_t frames, int hands) {
  const double L = double(frames), D = double(s.d_model), H = double(s.hand_features), O = double(s.object_features);
  return encoder_flops(1 + L * (hands + 1), D, double(s.ffn), double(s.layers)) + 2 * L * D * (hands * H + O) + 4 * D * D +
         2 * L * (hands * 2 * D * H + D * O);
}

double refiner_flops(const t2h::RefinerConfig& c, int64_t frames, int hands) {
  const double n = double(hands * frames), D = double(c.d_model);
  return encoder_flops(n, D, double(c.ffn), double(c.layers)) + 2 * n * (double(c.input_features) * D + D * double(c.hand_features));
}

std::vector<float> normal_values(uint64_t seed, size_t count, float scale) {
  std::vector<float> v(count);
  t2h::Rng(seed).normal(t2h::RngStream::initial_motion, 0, v.data(), count);
  for (float& x : v) x *= scale;
  return v;
}

// The CPU model and the count of logical CPUs from /proc/cpuinfo (readable under node too,
// where std::thread::hardware_concurrency says 1 without pthreads).
std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}
// The instruction sets of /proc/cpuinfo's flags that the kernels use, and whether the
// bf16 kernels run here (bf16.hpp asks CPUID itself).
std::string cpu_features() {
  std::ifstream in("/proc/cpuinfo");
  std::string flags;
  for (std::string line; std::getline(in, line);)
    if (line.rfind("flags", 0) == 0) {
      flags = " " + line.substr(line.find(':') + 1) + " ";
      break;
    }
  std::string out;
  for (const char* f : {"avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16"})
    if (flags.find(std::string(" ") + f + " ") != std::string::npos) out += (out.empty() ? "" : " ") + std::string(f);
  return (out.empty() ? "none of avx2 fma avx512f avx512_bf16 amx_bf16" : out) + (t2h::bf16_supported() ? "; bf16 kernels on" : "; bf16 kernels off");
}
int logical_cpus() {
  std::ifstream in("/proc/cpuinfo");
  int n = 0;
  for (std::string line; std::getline(in, line);) n += line.rfind("processor", 0) == 0;
  return n > 0 ? n : int(std::max(1u, std::thread::hardware_concurrency()));
}

double peak_rss_mib() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmHWM:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;  // kB
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return double(usage.ru_maxrss) / 1024.0;  // kB on Linux
}

bool is_mesh_path(const std::string& s) {
  for (const char* ext : {".obj", ".ply", ".glb"}) {
    const size_t n = std::char_traits<char>::length(ext);
    if (s.size() > n && s.compare(s.size() - n, n, ext) == 0) return true;
  }
  return false;
}

int run(const Options& opt) {
  auto fail = [](const t2h::Status& s) {
    std::fprintf(stderr, "t2h_bench: %s\n", s.message().c_str());
    return 1;
  };
  // Every stage below runs on one pool of N threads (1 in a WebAssembly build without
  // pthreads), the generation too.
  const int requested = opt.threads > 0 ? opt.threads : logical_cpus();
  t2h::ThreadPool pool(requested);
  const t2h::ParallelScope parallel(pool);

  // The sampler through the stage classes, before anything else has run in this process
  // (nothing the other rows leave behind, a grown heap or warm buffers, helps it).
  Row stage_step{"stage_step_150", "", {}, 0};
  {
    t2h::Result<t2h::WeightFile> file = t2h::WeightFile::open(opt.model);
    if (!file) return fail(file.status());
    t2h::Result<t2h::Denoiser> denoiser = t2h::Denoiser::load(*file);
    if (!denoiser) return fail(denoiser.status());
    t2h::Result<t2h::Schedule> schedule = t2h::Schedule::load(*file);
    if (!schedule) return fail(schedule.status());
    const t2h::DenoiserSizes& s = denoiser->sizes();
    const int64_t L = std::min<int64_t>(150, s.max_frames);
    stage_step.label = "sampler step, " + std::to_string(L) + " frames, stage classes";
    const std::vector<float> text = normal_values(8, size_t(s.text_features), 0.1f), object = normal_values(9, size_t(s.object_condition), 0.1f);
    std::vector<float> motion(size_t(s.motion_size()));
    t2h::SamplerOptions sampling;
    sampling.steps = std::max(2, opt.repeats + 1);
    auto last = std::chrono::steady_clock::now();
    sampling.progress = [&](int64_t done, int64_t) {
      const auto now = std::chrono::steady_clock::now();
      if (done > 1) stage_step.ms.push_back(std::chrono::duration<double, std::milli>(now - last).count());
      last = now;
      return true;
    };
    if (t2h::Status s = t2h::sample(*denoiser, *schedule, {text.data(), object.data(), L, true, true}, sampling, motion.data()); !s)
      return fail(s.with_context(stage_step.label));
    stage_step.flops = denoiser_step_flops(s, L, 2);
  }

  t2h::Result<t2h::Model> model = t2h::Model::open(opt.model);
  if (!model) return fail(model.status());
  const t2h::Pipeline& p = model->pipeline();
  const t2h::DenoiserSizes& sizes = p.denoiser().sizes();
  const t2h::RefinerConfig& rc = p.refiner().config();
  const int64_t frames = std::min<int64_t>(150, sizes.max_frames);
  const int64_t L100 = std::min<int64_t>(100, sizes.max_frames);

  // The object of the generation: a mesh file, a catalogue name, or the first catalogue
  // object with a mesh.
  t2h::GenerateOptions gen;
  gen.pool = &pool;
  t2h::TriangleMesh mesh;
  if (is_mesh_path(opt.object)) {
    t2h::Result<t2h::TriangleMesh> loaded = t2h::load_mesh(opt.object);
    if (!loaded) return fail(loaded.status());
    mesh = std::move(*loaded);
    gen.object.mesh = &mesh;
  } else if (!opt.object.empty()) {
    gen.object.name = opt.object;
  } else {
    for (const std::string& name : p.object_names())
      if (p.catalogue_object(name)) {
        gen.object.name = name;
        break;
      }
    if (gen.object.name.empty()) return fail(t2h::Status(t2h::StatusCode::invalid_argument, "the weight file has no catalogue mesh: pass --object MESH.obj"));
  }
  gen.text = kPrompt;
  gen.seed = 1;
  gen.hand = t2h::HandType::both;
  gen.frames = frames;
  gen.steps = opt.steps == p.schedule().steps() ? 0 : opt.steps;
  const int64_t steps = gen.steps == 0 ? p.schedule().steps() : gen.steps;

  std::vector<Row> rows;
  rows.reserve(16);  // references to rows stay valid while the next one is added
  auto add = [&](const char* key, const std::string& label) -> Row& {
    rows.push_back(Row{key, label, {}, 0});
    return rows.back();
  };
  t2h::Status status;

  // CLIP.
  t2h::Result<std::vector<int32_t>> ids = p.tokenizer().tokenize(kPrompt, p.text_encoder().token_context(), p.text_encoder().context_length());
  if (!ids) return fail(ids.status());
  std::vector<float> text(size_t(p.text_encoder().embed_dim()));
  {
    Row& r = add("clip_encode", "CLIP text encode");
    status = time_runs(r, 1, opt.repeats, [&] {
      t2h::Result<std::vector<int32_t>> t = p.tokenizer().tokenize(kPrompt, p.text_encoder().token_context(), p.text_encoder().context_length());
      if (!t) return t.status();
      return p.text_encoder().encode(t->data(), int64_t(t->size()), text.data());
    });
    if (!status) return fail(status);
    const int64_t eot = std::max_element(ids->begin(), ids->end()) - ids->begin();
    const double w = double(p.text_encoder().width());
    r.flops = encoder_flops(double(eot + 1), w, 4 * w, double(p.text_encoder().layers())) + 2 * w * double(p.text_encoder().embed_dim());
  }

  // One diffusion step.
  const std::vector<float> object = normal_values(2, size_t(sizes.object_condition), 0.1f);
  const std::vector<float> x_t = normal_values(3, size_t(sizes.motion_size()), 1.f);
  std::vector<float> x0(size_t(sizes.motion_size()));
  // One denoiser call at L frames, both hands, prepared once.
  auto time_step = [&](const std::string& key, const std::string& label, int64_t L, t2h::Precision precision) {
    Row& r = add(key.c_str(), label);
    t2h::DenoiserWorkspace ws;
    t2h::DenoiserCondition c{text.data(), object.data(), L, true, true};
    c.precision = precision;
    if (t2h::Status s = p.denoiser().prepare(c, ws); !s) return s;
    r.flops = denoiser_step_flops(sizes, L, 2);
    return time_runs(r, 1, opt.repeats, [&] { return p.denoiser().denoise(x_t.data(), p.schedule().steps() / 2, ws, x0.data()); });
  };
  for (int64_t L : {L100, frames})
    if (status = time_step("denoiser_step_" + std::to_string(L == L100 ? 100 : 150), "denoiser step, " + std::to_string(L) + " frames, both hands",
                           L, t2h::Precision::fp32);
        !status)
      return fail(status);
  if (t2h::bf16_supported())  // the opt-in bf16 path (bf16.hpp), where the CPU has it
    if (status = time_step("denoiser_step_150_bf16", "denoiser step, " + std::to_string(frames) + " frames, bf16", frames, t2h::Precision::bf16);
        !status)
      return fail(status);
  rows.push_back(stage_step);

  // The whole generation.
  {
    Row& r = add("generation", "generation, " + std::to_string(steps) + " steps, " + std::to_string(frames) + " frames");
    status = time_runs(r, 0, opt.generation_repeats, [&] {
      t2h::Result<t2h::Generation> g = model->generate(gen);
      return g ? t2h::ok_status() : g.status();
    });
    if (!status) return fail(status);
    r.flops = double(steps) * denoiser_step_flops(sizes, frames, 2) + refiner_flops(rc, frames, 2) + rows[0].flops;
  }

  // Refiner network and hand layer.
  {
    Row& r = add("refiner", "refiner, " + std::to_string(frames) + " frames, both hands");
    const std::vector<float> in = normal_values(4, size_t(frames * rc.input_features), 0.1f);
    std::vector<float> left(size_t(frames * rc.hand_features)), right(left.size());
    status = time_runs(r, 1, opt.repeats, [&] { return p.refiner().refine(in.data(), in.data(), frames, left.data(), right.data()); });
    if (!status) return fail(status);
    r.flops = refiner_flops(rc, frames, 2);
  }
  {
    Row& r = add("hand_layer", "hand layer, " + std::to_string(frames) + " frames");
    const t2h::HandLayer& hand = p.hand_layer(true);
    std::vector<float> x = normal_values(5, size_t(frames * hand.network_features()), 0.1f);
    for (int64_t f = 0; f < frames; ++f)  // near the identity: rot6d (1, 0; 0, 1; 0, 0) + noise
      for (int64_t j = 0; j < hand.num_joints(); ++j) {
        float* r6 = x.data() + f * hand.network_features() + 3 + 6 * j;
        r6[0] += 1.f;
        r6[3] += 1.f;
      }
    std::vector<float> verts(size_t(frames * hand.num_vertices() * 3)), joints(size_t(frames * hand.num_output_joints() * 3));
    status = time_runs(r, 1, opt.repeats, [&] { return hand.forward(hand.network_input(x.data(), frames), verts.data(), joints.data()); });
    if (!status) return fail(status);
  }

  // The GEMM kernel alone, through t2h::linear as every Linear layer calls it.
  const int64_t shapes[2][3] = {{512, 2048, 512}, {1024, 1024, 1024}};
  double gemm_peak = 0;
  for (const auto& s : shapes) {
    const int64_t m = s[0], n = s[1], k = s[2];
    const std::string name = std::to_string(m) + "x" + std::to_string(n) + "x" + std::to_string(k);
    Row& r = add(("gemm_" + name).c_str(), "GEMM " + name + ", as a Linear layer");
    t2h::Tensor a(t2h::Shape{m, k}, normal_values(6, size_t(m * k), 1.f).data());
    t2h::Tensor w(t2h::Shape{n, k}, normal_values(7, size_t(n * k), 1.f).data());
    t2h::Tensor y(t2h::Shape{m, n});
    status = time_runs(r, 1, opt.repeats, [&] {
      t2h::linear(a.data(), m, w, nullptr, y.data());
      return t2h::ok_status();
    });
    if (!status) return fail(status);
    r.flops = 2.0 * double(m) * double(n) * double(k);
    gemm_peak = std::max(gemm_peak, r.gflops());
  }

  // Report.
  const double rss = peak_rss_mib();
  const t2h::Result<std::string> general = model->file().get_string("general.name");
  const std::string name = general ? *general : "";
  std::printf("t2h_bench (%s): %s%s%s\n", kImplementation, opt.model.c_str(), name.empty() ? "" : " — ", name.c_str());
  std::printf("  denoiser D=%lld, %lld layers, %lld heads, FFN %lld; CLIP width %lld, %lld layers; refiner D=%lld, %lld layers\n",
              (long long)sizes.d_model, (long long)sizes.layers, (long long)sizes.heads, (long long)sizes.ffn,
              (long long)p.text_encoder().width(), (long long)p.text_encoder().layers(), (long long)rc.d_model, (long long)rc.layers);
  std::printf("  %s, %d logical CPUs (%s); threads: %d requested, %d used\n", cpu_model().c_str(), logical_cpus(),
              cpu_features().c_str(), requested, pool.threads());
  std::printf("\n  %-44s %12s %12s %5s %9s %8s\n", "stage", "median ms", "min ms", "runs", "GFLOP/s", "of peak");
  for (const Row& r : rows) {
    std::printf("  %-44s %12.3f %12.3f %5zu", r.label.c_str(), r.median(), r.min(), r.ms.size());
    if (r.flops > 0)
      std::printf(" %9.2f %7.0f%%\n", r.gflops(), 100 * r.gflops() / gemm_peak);
    else
      std::printf(" %9s %8s\n", "-", "-");
  }
  std::printf("\n  GEMM peak %.2f GFLOP/s; peak RSS %.1f MiB\n", gemm_peak, rss);

  if (!opt.json.empty()) {
    t2h::detail::JsonWriter j;
    j.begin_object();
    j.key("implementation").value(kImplementation);
    j.key("model").begin_object();
    j.key("path").value(opt.model).key("name").value(name);
    j.key("d_model").value(sizes.d_model).key("layers").value(sizes.layers).key("heads").value(sizes.heads).key("ffn").value(sizes.ffn);
    j.key("clip_width").value(p.text_encoder().width()).key("clip_layers").value(p.text_encoder().layers());
    j.key("refiner_d_model").value(rc.d_model).key("refiner_layers").value(rc.layers).key("max_frames").value(sizes.max_frames);
    j.end_object();
    j.key("threads_requested").value(requested).key("threads_used").value(pool.threads());
    j.key("repeats").value(opt.repeats).key("steps").value(steps).key("frames").value(frames).key("prompt").value(kPrompt);
    j.key("rows").begin_array();
    for (const Row& r : rows) {
      j.begin_object().key("key").value(r.key).key("label").value(r.label);
      j.key("median_ms").value(r.median()).key("min_ms").value(r.min()).key("runs").value(r.ms.size());
      j.key("flops").value(r.flops > 0 ? r.flops : std::nan(""));
      j.end_object();
    }
    j.end_array();
    j.key("gemm_peak_gflops").value(gemm_peak).key("peak_rss_mib").value(rss);
    j.key("cpu").value(cpu_model()).key("cpu_features").value(cpu_features()).key("logical_cpus").value(logical_cpus());
    j.end_object();
    const std::string text = j.str() + "\n";
    if (t2h::Status s = t2h::detail::write_file_atomically(opt.json, text.data(), text.size(), true); !s) return fail(s);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      usage("times each stage of the library (bench/README.md)");
      return 0;
    }
    if (arg.rfind("--", 0) == 0) {
      if (i + 1 >= argc) return usage((arg + " needs a value").c_str());
      const std::string v = argv[++i];
      const int n = std::atoi(v.c_str());
      if (arg == "--object") opt.object = v;
      else if (arg == "--json") opt.json = v;
      else if (arg == "--threads" && n >= 1) opt.threads = n;
      else if (arg == "--repeats" && n >= 1) opt.repeats = n;
      else if (arg == "--generation-repeats" && n >= 1) opt.generation_repeats = n;
      else if (arg == "--steps" && n >= 2) opt.steps = n;
      else return usage(("bad option " + arg + " " + v).c_str());
    } else if (opt.model.empty()) {
      opt.model = arg;
    } else {
      return usage(("unexpected argument " + arg).c_str());
    }
  }
  if (opt.model.empty()) return usage("the weight file is missing");
  return run(opt);
}
