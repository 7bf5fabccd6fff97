// batch — many prompts on one model. A Model is immutable after open() and generate() is
// const, so threads share one: here one thread per prompt, each generation on its own
// thread only (options.threads = 1; one generation on all CPUs is options.threads = 0).
// For long lists use hardware_concurrency() such threads.
//   example_batch MODEL.t2h.gguf [FRAMES]
#include <text2hoi.hpp>

#include <cstdio>
#include <cstdlib>
#include <future>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fputs("usage: example_batch MODEL.t2h.gguf [FRAMES]\n", stderr);
    return 2;
  }
  const t2h::Result<t2h::Model> model = t2h::Model::open(argv[1]);
  if (!model) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  const char* prompts[] = {"Pick up the mug with your right hand.", "Pass the mug from the left hand to the right hand.",
                           "Drink from the mug with your left hand.", "Put the mug down with both hands."};
  std::vector<std::future<t2h::Result<t2h::Generation>>> jobs;
  for (const char* prompt : prompts) {
    t2h::GenerateOptions options;
    options.text = prompt;
    options.seed = jobs.size();  // each prompt its own seed; the same seeds give the same batch
    options.frames = argc > 2 ? std::atoi(argv[2]) : 0;
    options.threads = 1;
    jobs.push_back(std::async(std::launch::async, [&model, options] { return model->generate(options); }));
  }
  int failures = 0;
  for (size_t i = 0; i < jobs.size(); ++i) {
    const t2h::Result<t2h::Generation> g = jobs[i].get();
    if (!g) {
      std::fprintf(stderr, "'%s': %s\n", prompts[i], g.status().message().c_str());
      failures += 1;
      continue;
    }
    std::printf("%-52s %-5s %3lld frames %6.0f ms\n", prompts[i], t2h::hand_type_name(g->hand_type), static_cast<long long>(g->frames),
                g->timings.total);
  }
  return failures ? 1 : 0;
}
