// libFuzzer target: the OBJ, PLY and GLB parsers (the GLB one with its JSON reader) on
// arbitrary bytes; a mesh that parses must pass validation (indices in range, finite
// coordinates).
#include <text2hoi/mesh_io.hpp>

#include <cstddef>
#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  for (const auto& mesh : {t2h::parse_obj(reinterpret_cast<const char*>(data), size), t2h::parse_ply(data, size),
                           t2h::parse_glb(data, size)})
    if (mesh && !t2h::validate_mesh(*mesh)) std::abort();
  return 0;
}
