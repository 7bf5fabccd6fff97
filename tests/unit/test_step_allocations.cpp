// No heap allocation inside the diffusion step loop, whichever documented entry point
// runs it (issue #35): the stage classes on a WeightFile (Denoiser + sample; fp32, and
// bf16 where the CPU has it), Pipeline, Model and the C API, on one thread and on a pool
// of three. The first step may make its
// buffers; every later one must allocate nothing (an allocation there was an mmap and its
// page faults on every GEMM: the per-stage path ran at half the speed of the CLI).
//
// Allocations are counted by replacing malloc and its relatives in this executable
// (glibc's __libc_* do the work), so every allocator above them is seen: operator new,
// Eigen's aligned_malloc, std::vector, on any thread. Not built under the sanitizers,
// which bring allocators of their own.
#define T2H_C_API_IMPLEMENTATION
#include <text2hoi/c_api.h>

#include <doctest/doctest.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

extern "C" {
void* __libc_malloc(size_t size);
void* __libc_calloc(size_t count, size_t size);
void* __libc_realloc(void* p, size_t size);
void* __libc_memalign(size_t alignment, size_t size);
void __libc_free(void* p);
}

namespace {
std::atomic<int64_t> allocations{0};
}

extern "C" {
void* malloc(size_t size) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(size);
}
void* calloc(size_t count, size_t size) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(count, size);
}
void* realloc(void* p, size_t size) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, size);
}
void* memalign(size_t alignment, size_t size) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(size_t alignment, size_t size) { return memalign(alignment, size); }
int posix_memalign(void** out, size_t alignment, size_t size) {
  *out = memalign(alignment, size);
  return *out ? 0 : 12;  // ENOMEM
}
void free(void* p) { __libc_free(p); }
}

namespace {

const std::string model_path = std::string(T2H_SOURCE_DIR) + "/models/text2hoi-default.t2h.gguf";
constexpr int64_t steps = 6;

// Counts the allocations between the first step's progress call and the last one's.
struct StepCounter {
  int64_t at_first = -1, after = -1, calls = 0;
  bool on_step(int64_t done, int64_t total) {
    const int64_t now = allocations.load();
    ++calls;
    if (done == 1) at_first = now;
    if (done == total) after = now;
    return true;
  }
  void check(const std::string& entry) const {
    INFO(entry);
    REQUIRE(calls == steps);
    REQUIRE(at_first >= 0);
    const int64_t in_later_steps = after - at_first;
    const std::string what = std::to_string(in_later_steps) + " allocations in steps 2 … " + std::to_string(steps);
    CHECK_MESSAGE(in_later_steps == 0, what);
  }
};

std::function<bool(int64_t, int64_t)> counting(StepCounter& counter) {
  return [&counter](int64_t done, int64_t total) { return counter.on_step(done, total); };
}

}  // namespace

TEST_CASE("the counter sees allocations") {
  const int64_t before = allocations.load();
  std::vector<float>* v = new std::vector<float>(1000);
  CHECK(allocations.load() - before >= 2);
  delete v;
}

TEST_CASE("the per-stage path: Denoiser and sample on a WeightFile") {
  auto file = t2h::WeightFile::open(model_path);
  REQUIRE_MESSAGE(file, file.status().message());
  auto denoiser = t2h::Denoiser::load(*file);
  auto schedule = t2h::Schedule::load(*file);
  REQUIRE_MESSAGE(denoiser, denoiser.status().message());
  REQUIRE_MESSAGE(schedule, schedule.status().message());
  const t2h::DenoiserSizes& s = denoiser->sizes();
  std::vector<float> text(size_t(s.text_features), 0.1f), object(size_t(s.object_condition), 0.2f), motion(size_t(s.motion_size()));
  std::vector<t2h::Precision> precisions{t2h::Precision::fp32};
  if (t2h::bf16_supported()) precisions.push_back(t2h::Precision::bf16);
  for (int threads : {1, 3}) {
    for (float guidance : {1.f, 2.f}) for (t2h::Precision precision : precisions) {
      t2h::ThreadPool pool(threads);
      t2h::ParallelScope use(pool);
      t2h::DenoiserCondition condition{text.data(), object.data(), s.max_frames, true, true, guidance, precision};
      StepCounter counter;
      t2h::SamplerOptions options;
      options.steps = steps;
      options.method = t2h::SamplerMethod::ddim;
      options.progress = counting(counter);
      const t2h::Status status = t2h::sample(*denoiser, *schedule, condition, options, motion.data());
      REQUIRE_MESSAGE(status, status.message());
      counter.check(("Denoiser + sample, " + std::to_string(threads) + " threads, guidance " + std::to_string(guidance)));
    }
  }
}

TEST_CASE("Pipeline and Model") {
  auto file = t2h::WeightFile::open(model_path);
  REQUIRE_MESSAGE(file, file.status().message());
  auto pipeline = t2h::Pipeline::load(*file);
  REQUIRE_MESSAGE(pipeline, pipeline.status().message());
  auto model = t2h::Model::open(model_path);
  REQUIRE_MESSAGE(model, model.status().message());
  for (int threads : {1, 3}) {
    t2h::GenerateOptions options;
    options.text = "Pour water from the bottle with your right hand.";
    options.steps = steps;
    options.threads = threads;
    StepCounter through_pipeline, through_model;
    options.progress = counting(through_pipeline);
    auto g = pipeline->generate(options);
    REQUIRE_MESSAGE(g, g.status().message());
    through_pipeline.check("Pipeline, " + std::to_string(threads) + " threads");
    options.progress = counting(through_model);
    options.sampler = t2h::SamplerMethod::ddim;
    options.guidance = 2.f;
    g = model->generate(options);
    REQUIRE_MESSAGE(g, g.status().message());
    through_model.check("Model, DDIM, guidance 2, " + std::to_string(threads) + " threads");
  }
}

TEST_CASE("the C API") {
  t2h_error error;
  t2h_model* model = nullptr;
  REQUIRE_MESSAGE(t2h_model_open(model_path.c_str(), &model, &error) == T2H_OK, error.message);
  for (int threads : {1, 3}) {
    t2h_generate_options options = {};
    options.text = "Pass the mug from the left hand to the right hand.";
    options.steps = steps;
    options.threads = threads;
    StepCounter counter;
    options.progress = [](void* user, int64_t done, int64_t total) { return static_cast<StepCounter*>(user)->on_step(done, total) ? 0 : 1; };
    options.progress_user = &counter;
    t2h_generation* g = nullptr;
    REQUIRE_MESSAGE(t2h_generate(model, &options, &g, &error) == T2H_OK, error.message);
    counter.check("t2h_generate, " + std::to_string(threads) + " threads");
    t2h_generation_free(g);
  }
  t2h_model_free(model);
}
