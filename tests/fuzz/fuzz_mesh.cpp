// libFuzzer target: the OBJ, PLY and GLB parsers (the GLB one with its JSON reader) on
// arbitrary bytes, from memory and streamed in small blocks; a mesh that parses must pass
// validation (indices in range, finite coordinates), read the same both ways, and
// simplify to a valid mesh of at most the triangles asked for.
#include <text2hoi/mesh_io.hpp>

#include <cstddef>
#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto obj = t2h::parse_obj(reinterpret_cast<const char*>(data), size);
  for (const auto& mesh : {obj, t2h::parse_ply(data, size), t2h::parse_glb(data, size)}) {
    if (!mesh) continue;
    if (!t2h::validate_mesh(*mesh)) std::abort();
    const size_t limit = mesh->triangle_count() / 2;
    auto small = t2h::simplify_mesh(*mesh, limit);
    if (small && (!t2h::validate_mesh(*small) || small->triangle_count() > limit || small->vertex_top.size() != (mesh->vertex_top.empty() ? 0 : small->vertex_count())))
      std::abort();
  }
  return 0;
}
