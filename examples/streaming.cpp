// streaming — a generation shown as a viewer would: progress while the diffusion runs (it
// denoises all frames together), then the frames one by one at the model's frame rate.
// The "viewer" here writes each frame's hands and posed object as PREFIX_000.obj, ...
//   example_streaming MODEL.t2h.gguf PREFIX [FRAMES]
#include <text2hoi.hpp>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

// One frame as an OBJ file: meshes appended one after another, vertices in metres.
class ObjFrame {
 public:
  explicit ObjFrame(const std::string& path) : file_(std::fopen(path.c_str(), "w")) {}
  ~ObjFrame() {
    if (file_) std::fclose(file_);
  }
  bool ok() const { return file_ != nullptr; }
  template <class Index>
  void mesh(const float* vertices, size_t count, const std::vector<Index>& triangles) {
    for (size_t i = 0; i < count; ++i) std::fprintf(file_, "v %g %g %g\n", vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]);
    for (size_t t = 0; t + 2 < triangles.size(); t += 3)  // OBJ counts vertices from 1
      std::fprintf(file_, "f %zu %zu %zu\n", base_ + size_t(triangles[t]), base_ + size_t(triangles[t + 1]), base_ + size_t(triangles[t + 2]));
    base_ += count;
  }

 private:
  std::FILE* file_;
  size_t base_ = 1;
};

int fail(const t2h::Status& status) {
  std::fprintf(stderr, "%s\n", status.message().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fputs("usage: example_streaming MODEL.t2h.gguf PREFIX [FRAMES]\n", stderr);
    return 2;
  }
  t2h::Result<t2h::Model> model = t2h::Model::open(argv[1]);
  if (!model) return fail(model.status());
  const t2h::Pipeline& pipeline = model->pipeline();

  t2h::GenerateOptions options;
  options.text = "Pass the mug from the left hand to the right hand.";
  options.object.name = "mug";  // the catalogue's mesh
  options.hand = t2h::HandType::both;
  options.frames = argc > 3 ? std::atoi(argv[3]) : 0;
  options.progress = [](int64_t done, int64_t total) {  // after every diffusion step
    if (done % 100 == 0 || done == total) std::fprintf(stderr, "\rdiffusion %4lld/%lld", static_cast<long long>(done), static_cast<long long>(total));
    return true;  // false would cancel
  };
  t2h::Result<t2h::Generation> g = model->generate(options);
  std::fputc('\n', stderr);
  if (!g) return fail(g.status());
  t2h::Result<t2h::Pipeline::ObjectGeometry> object = pipeline.object_geometry(options.object, g->object_name);
  if (!object) return fail(object.status());
  const t2h::TriangleMesh& mesh = *object->mesh;  // the mesh the generation used

  const auto V = static_cast<size_t>(pipeline.hand_layer(true).num_vertices());
  std::vector<float> posed(mesh.vertices.size());
  for (int64_t f = 0; f < g->frames; ++f) {  // a real viewer draws frame f at f / fps() seconds
    char path[4096];
    std::snprintf(path, sizeof path, "%s_%03lld.obj", argv[2], static_cast<long long>(f));
    ObjFrame frame(path);
    if (!frame.ok()) return fail(t2h::Status(t2h::StatusCode::io_error, std::string("cannot write '") + path + "'"));
    for (const t2h::HandMotion* hand : {&g->left, &g->right})
      if (hand->present) frame.mesh(hand->vertices.data() + f * V * 3, V, pipeline.hand_layer(hand == &g->right).faces());
    t2h::pose_object_points(pipeline.object_convention(), g->object_params.row(f), mesh.vertices.data(),
                            static_cast<int64_t>(mesh.vertex_count()), object->vertex_top, posed.data());
    frame.mesh(posed.data(), mesh.vertex_count(), mesh.triangles);
  }
  std::printf("%lld frames at %g fps: %s_000.obj ... %s_%03lld.obj\n", static_cast<long long>(g->frames), pipeline.fps(), argv[2], argv[2],
              static_cast<long long>(g->frames - 1));
  return 0;
}
