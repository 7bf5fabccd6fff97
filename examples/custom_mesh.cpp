// custom_mesh — your own object: a mesh file (OBJ, PLY or GLB, any units) in, an animated GLB out.
//   example_custom_mesh MODEL.t2h.gguf MESH.obj OUT.glb [FRAMES]
// The generation places the mesh the way the model's catalogue objects sit (placement.hpp):
// turned upright, scaled to a graspable size when its own is not, on the table.
#include <text2hoi.hpp>

#include <cstdio>
#include <cstdlib>

namespace {

int fail(const t2h::Status& status) {
  std::fprintf(stderr, "%s\n", status.message().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fputs("usage: example_custom_mesh MODEL.t2h.gguf MESH.obj OUT.glb [FRAMES]\n", stderr);
    return 2;
  }
  t2h::Result<t2h::Model> model = t2h::Model::open(argv[1]);
  if (!model) return fail(model.status());
  t2h::Result<t2h::TriangleMesh> mesh = t2h::load_mesh(argv[2]);
  if (!mesh) return fail(mesh.status());

  t2h::GenerateOptions options;
  options.text = "Lift the box with your left hand.";
  options.object.name = "box";      // a label only: the model sees the mesh
  options.object.mesh = &*mesh;     // must stay alive during generate()
  options.object.placement.up = t2h::Axis::pos_z;  // examples/data/box.obj is z-up (OBJ's default is +y)
  options.frames = argc > 4 ? std::atoi(argv[4]) : 0;
  t2h::Result<t2h::Generation> g = model->generate(options);
  if (!g) return fail(g.status());

  t2h::Result<std::vector<uint8_t>> glb = t2h::generation_glb(*model, *g, options.object);
  if (!glb) return fail(glb.status());
  std::FILE* out = std::fopen(argv[3], "wb");
  bool written = out && std::fwrite(glb->data(), 1, glb->size(), out) == glb->size();
  if (out) written = std::fclose(out) == 0 && written;
  if (!written) return fail(t2h::Status(t2h::StatusCode::io_error, std::string("cannot write '") + argv[3] + "'"));
  for (const std::string& notice : g->notices) std::printf("note: %s\n", notice.c_str());
  std::printf("%s: %lld frames of a %zu-vertex mesh, %zu bytes\n", argv[3], static_cast<long long>(g->frames), mesh->vertex_count(),
              glb->size());
  return 0;
}
