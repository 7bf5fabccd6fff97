// minimal — load a model, generate one interaction, print what came out.
//   example_minimal MODEL.t2h.gguf [FRAMES]
#include <text2hoi.hpp>

#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fputs("usage: example_minimal MODEL.t2h.gguf [FRAMES]\n", stderr);
    return 2;
  }
  t2h::Result<t2h::Model> model = t2h::Model::open(argv[1]);
  if (!model) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());  // says what is wrong
    return 1;
  }
  t2h::GenerateOptions options;
  options.text = "Pick up the mug with your right hand.";
  options.seed = 7;                                     // same seed, same result
  options.frames = argc > 2 ? std::atoi(argv[2]) : 0;  // 0: the model predicts the length
  t2h::Result<t2h::Generation> g = model->generate(options);
  if (!g) {
    std::fprintf(stderr, "%s\n", g.status().message().c_str());
    return 1;
  }
  std::printf("hand type: %s, object: %s, %lld frames\n", t2h::hand_type_name(g->hand_type), g->object_name.c_str(),
              static_cast<long long>(g->frames));
  // g->right.vertices [frames, V, 3] and g->right.joints [frames, 21, 3] in metres,
  // g->object_params [frames, 9], g->contact [1024]: docs/conventions.md
  return 0;
}
