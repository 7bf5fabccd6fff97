// text2hoi/c_api.h — text2hoi from C, or from any language with a C FFI: opaque handles,
// status codes with messages, caller-sized buffers.
//
// Building. The declarations below are plain C (C99). Their implementation is C++17 and
// sits at the end of this header behind T2H_C_API_IMPLEMENTATION: exactly one C++ file
// of the program compiles it, and the C program links that file (and the C++ runtime):
//
//   // t2h_c_api.cpp — the whole file
//   #define T2H_C_API_IMPLEMENTATION
//   #include <text2hoi/c_api.h>
//
//   # CMake: C and C++ in one target
//   add_executable(app main.c t2h_c_api.cpp)
//   target_link_libraries(app PRIVATE text2hoi::text2hoi)
//
// Quick start (examples/c_api_example.c is the whole program):
//
//   t2h_error err;
//   t2h_model* model = NULL;
//   if (t2h_model_open("model.t2h.gguf", &model, &err) != T2H_OK) { puts(err.message); return 1; }
//   t2h_generate_options options = {0};               // all zero = every default
//   options.text = "Pick up the mug with your right hand.";
//   options.seed = 7;                                 // same seed, same result
//   t2h_generation* g = NULL;
//   if (t2h_generate(model, &options, &g, &err) != T2H_OK) { puts(err.message); return 1; }
//   size_t n = 0;                                     // size once ...
//   t2h_generation_copy(g, T2H_ARRAY_RIGHT_JOINTS, NULL, 0, &n, &err);
//   float* joints = malloc(n * sizeof *joints);       // ... copy once
//   t2h_generation_copy(g, T2H_ARRAY_RIGHT_JOINTS, joints, n, &n, &err);
//   free(joints);
//   t2h_generation_free(g);
//   t2h_model_free(model);
//
// Errors. Every call that can fail returns a t2h_status_code and takes a last argument
// `t2h_error* error` (may be NULL): on failure it receives the code and a UTF-8 message
// that names what is wrong (the same text as the C++ Status; longer messages are cut at
// a character boundary); on success its code is T2H_OK and its message "". There is no
// process-wide "last error", and no C++ exception ever leaves these functions (an
// allocation failure is T2H_OUT_OF_MEMORY). A NULL handle or out-pointer is
// T2H_INVALID_ARGUMENT, never a crash.
//
// Buffers (cgltf style). Functions that hand out arrays take (out, capacity, count):
// `*count` (count may be NULL) receives the number of elements the result has; with
// out == NULL that is all they do; with a buffer of `capacity` elements they copy into it,
// or return T2H_BUFFER_TOO_SMALL and write nothing when it is smaller than `*count`.
// t2h_generation_array gives a pointer into the generation instead (no copy).
//
// Lifetimes and threads. A t2h_model is immutable after loading: any number of threads
// may call t2h_generate on it at once. A t2h_generation is immutable too (its accessors may
// run on several threads) and refers to its model: free the model after its generations.
// Strings and pointers handed out live as long as the handle they came from.
//
// Data. Exactly the C++ API's (include/text2hoi/pipeline.hpp; docs/conventions.md):
// metres in the model's frame, frames first, row-major float32; hand vectors
// [t (3) | rot6d × 16], object vectors [t (3) | rot6d (6) | angle (articulated only)].
#ifndef TEXT2HOI_C_API_H
#define TEXT2HOI_C_API_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum t2h_status_code {
  T2H_OK = 0,
  T2H_INVALID_ARGUMENT = 1,  // an option or input out of range, or a NULL where a pointer is needed
  T2H_IO_ERROR = 2,          // a file could not be opened or read
  T2H_FORMAT_ERROR = 3,      // a weight file is corrupt, truncated or inconsistent
  T2H_UNSUPPORTED = 4,       // a valid request this build cannot handle (e.g. a newer file version)
  T2H_NOT_FOUND = 5,         // an unknown object, or an array of a hand the generation does not have
  T2H_CANCELLED = 6,         // the progress callback returned nonzero
  T2H_BUFFER_TOO_SMALL = 7,  // the caller's buffer is smaller than the count reported; nothing written
  T2H_OUT_OF_MEMORY = 8,
  T2H_INTERNAL_ERROR = 9     // an unexpected C++ exception: a bug in text2hoi, please report it
} t2h_status_code;

#define T2H_ERROR_MESSAGE_SIZE 512

typedef struct t2h_error {
  t2h_status_code code;
  char message[T2H_ERROR_MESSAGE_SIZE];  // NUL-terminated UTF-8; "" when code is T2H_OK
} t2h_error;

// "ok", "invalid argument", "buffer too small", ... ("unknown" for other values).
const char* t2h_status_code_name(t2h_status_code code);

typedef enum t2h_hand_type {
  T2H_HAND_AUTO = 0,  // options only: chosen from the text
  T2H_HAND_RIGHT = 1,
  T2H_HAND_LEFT = 2,
  T2H_HAND_BOTH = 3
} t2h_hand_type;

typedef enum t2h_sampler {
  T2H_SAMPLER_DDPM = 0,  // the release's
  T2H_SAMPLER_DDIM = 1   // for few steps
} t2h_sampler;

typedef enum t2h_precision {  // the denoiser's arithmetic (include/text2hoi/bf16.hpp)
  T2H_PRECISION_FP32 = 0,     // the release's numbers
  T2H_PRECISION_BF16 = 1      // its transformer products in bfloat16: faster where the CPU has
                              //   AVX512-BF16 (elsewhere fp32, with a notice)
} t2h_precision;

typedef struct t2h_model t2h_model;
typedef struct t2h_generation t2h_generation;

// --- the model --------------------------------------------------------------------

// Opens and validates a weight file (checksum included) and loads every stage.
t2h_status_code t2h_model_open(const char* path, t2h_model** model, t2h_error* error);
// The same from the caller's bytes, read in place: they must outlive the model.
t2h_status_code t2h_model_from_bytes(const void* data, size_t size, t2h_model** model, t2h_error* error);
void t2h_model_free(t2h_model* model);  // NULL is fine

typedef struct t2h_model_info {
  const char* name;     // the file's general.name
  int64_t max_frames;   // the longest motion the model makes
  double fps;           // frames per second of its motions (30 unless the file says otherwise)
  size_t object_count;  // names in the file's object catalogue, see t2h_model_object_name
} t2h_model_info;

t2h_status_code t2h_model_get_info(const t2h_model* model, t2h_model_info* info, t2h_error* error);
// Catalogue name `index` (0 … object_count − 1); NULL when out of range or model is NULL.
const char* t2h_model_object_name(const t2h_model* model, size_t index);
// The triangles [F, 3] of the T2H_HAND_RIGHT or T2H_HAND_LEFT hand mesh (indices into the
// hand's vertices of T2H_ARRAY_*_VERTICES); `count` is 3F.
t2h_status_code t2h_model_hand_faces(const t2h_model* model, t2h_hand_type side, uint32_t* out, size_t capacity, size_t* count,
                                     t2h_error* error);

// --- generating -------------------------------------------------------------------

// Called after every diffusion step with (steps done, total steps); nonzero cancels.
typedef int (*t2h_progress_fn)(void* user, int64_t done, int64_t total);

// All zero (`= {0}`) is every default; only `text` is needed.
typedef struct t2h_generate_options {
  const char* text;                  // the prompt, UTF-8
  const char* object_name;           // a catalogue name; NULL or "" = chosen from the text
                                     // (with a mesh below: just its name, may stay NULL)
  const float* object_vertices;      // the object's mesh [vertex_count, 3], placed into the
  size_t object_vertex_count;        //   model's frame by the object_up … keep_placement fields
                                     //   below; NULL = the catalogue's mesh of object_name
  const uint32_t* object_triangles;  // [triangle_count, 3] indices into the vertices (with vertices)
  size_t object_triangle_count;
  const uint8_t* object_vertex_top;  // articulated models: [vertex_count], nonzero on the top part
  uint64_t seed;                     // same seed, same result on every platform
  int64_t frames;                    // 0 = predicted from the text; else 1 … max_frames, or
                                     //   up to 100000 in overlapping windows (sequence.hpp)
  t2h_hand_type hand;                // T2H_HAND_AUTO = predicted from the text
  int64_t steps;                     // diffusion steps: 0 = the whole schedule (the release's 1000);
                                     //   2 … T run the respaced process (sampler.hpp)
  t2h_sampler sampler;               // T2H_SAMPLER_DDPM or T2H_SAMPLER_DDIM
  float ddim_eta;                    // DDIM's noise η: 0 (deterministic) … 1
  float guidance;                    // classifier-free guidance scale 0 … 20; 0 here means
                                     //   1 = none (the release), so that all-zero = defaults
  int skip_refiner;                  // nonzero: the sampler's hands as they are
  int skip_settling;                 // nonzero: no holding or settling: the refined hands and the
                                     //   sampler's object as they are, the release's output
                                     //   (hold.hpp, settle.hpp; with hand_by_clip)
  int threads;                       // 0 = one per CPU; 1 = the calling thread only; the
                                     //   result is the same for any count
  t2h_progress_fn progress;          // may be NULL
  void* progress_user;               // passed to progress
  // How the mesh is placed (include/text2hoi/placement.hpp; all zero = the defaults):
  const char* object_up;             // its up axis "x", "y", "z", "-x", "-y", "-z"; NULL = the model's
  const char* object_units;          // "m", "cm", "mm" or "in"; NULL = automatic
  double object_fit;                 // > 0: its longest side scaled to this many metres
  int keep_placement;                // nonzero: its numbers exactly as given
  int hand_by_clip;                  // nonzero: the hand type by CLIP similarity alone (the
                                     //   release's), not the hands the text names first
  t2h_precision precision;           // T2H_PRECISION_FP32 (0) or T2H_PRECISION_BF16
  // Constrained and composed generation (include/text2hoi/constraints.hpp, sequence.hpp;
  // all zero = none):
  const char* constraints_json;      // what the motion must do, as JSON (docs/constraints.md):
                                     //   object keyframes or a whole path, hand frames
  const char* continue_json;         // an earlier generation's t2h_generation_json text: this
                                     //   one starts where it ended (its hands and object
                                     //   unless hand / object_* say else)
  const char* const* then;           // [then_count] prompts after `text`: one sequence, each
  size_t then_count;                 //   continuing the one before; `frames` is each one's
  int64_t overlap;                   // frames shared with continue_json, between the prompts,
                                     //   or between the windows of a `frames` past the
                                     //   model's maximum (one prompt); 0 = 10
} t2h_generate_options;

// Runs the whole generation. The caller's arrays are copied: they may go once it returns.
t2h_status_code t2h_generate(const t2h_model* model, const t2h_generate_options* options, t2h_generation** generation,
                             t2h_error* error);
void t2h_generation_free(t2h_generation* generation);  // NULL is fine

typedef struct t2h_timings {  // milliseconds
  double text, object, diffusion, refiner, hands, total;
} t2h_timings;

typedef struct t2h_generation_info {
  t2h_hand_type hand_type;  // RIGHT, LEFT or BOTH: which hands the arrays have
  const char* object_name;  // the catalogue name used; "" for a mesh given without a name
  int64_t frames;           // the motion's length
  double fps;
  t2h_timings timings;
} t2h_generation_info;

t2h_status_code t2h_generation_get_info(const t2h_generation* generation, t2h_generation_info* info, t2h_error* error);

// What was applied to the caller's mesh: placed = scale · rotation · v + translation
// (rotation row-major); the identity and "" for a catalogue object.
typedef struct t2h_placement {
  double scale;
  double rotation[9];
  double translation[3];
  const char* notice;  // what was done, one sentence; "" when nothing
} t2h_placement;
t2h_status_code t2h_generation_placement(const t2h_generation* generation, t2h_placement* placement, t2h_error* error);
// The generation's notices (what it did that was not asked for), index 0 … count − 1;
// NULL past the end.
size_t t2h_generation_notice_count(const t2h_generation* generation);
const char* t2h_generation_notice(const t2h_generation* generation, size_t index);

// The arrays of a generation (float32, row-major, frames first). V = hand vertices,
// J = hand joints (MANO 16 + 5 fingertips = 21), N = object points (1024).
typedef enum t2h_array {
  T2H_ARRAY_RIGHT_PARAMS = 0,     // [frames, 3 + 6·16] the output's hand vectors (settled, settle.hpp)
  T2H_ARRAY_RIGHT_COARSE = 1,     // [frames, 3 + 6·16] the sampler's, before the refiner
  T2H_ARRAY_RIGHT_VERTICES = 2,   // [frames, V, 3] metres
  T2H_ARRAY_RIGHT_JOINTS = 3,     // [frames, J, 3] metres
  T2H_ARRAY_LEFT_PARAMS = 4,      // the same four for the left hand
  T2H_ARRAY_LEFT_COARSE = 5,
  T2H_ARRAY_LEFT_VERTICES = 6,
  T2H_ARRAY_LEFT_JOINTS = 7,
  T2H_ARRAY_OBJECT_PARAMS = 8,    // [frames, 9 | 10] object vectors
  T2H_ARRAY_OBJECT_POINTS = 9,    // [N, 3] the sampled object points, object frame, metres
  T2H_ARRAY_CONTACT_PROBABILITY = 10,  // [N]
  T2H_ARRAY_CONTACT = 11,         // [N] 1 = contact, 0 = none
  T2H_ARRAY_TEXT_FEATURE = 12,    // [embed_dim] CLIP's text feature c_text
  T2H_ARRAY_RIGHT_REFINED = 13,   // [frames, 3 + 6·16] the refiner's, before settling
  T2H_ARRAY_LEFT_REFINED = 14,
  T2H_ARRAY_OBJECT_COARSE = 15,   // [frames, 9 | 10] the sampler's object vectors, before holding (hold.hpp)
  T2H_ARRAY_CONTACT_TOUCH = 16    // [N] where the final hands touch each point (touch.hpp): 1 touching … 0 none
} t2h_array;

typedef struct t2h_shape {
  int rank;         // 1, 2 or 3
  int64_t dims[3];  // dims[rank …] are 1, so dims[0]·dims[1]·dims[2] is the element count
} t2h_shape;

// An array's shape and a pointer to its values inside the generation (either may be NULL).
// The arrays of a hand the generation does not have are T2H_NOT_FOUND.
t2h_status_code t2h_generation_array(const t2h_generation* generation, t2h_array which, t2h_shape* shape, const float** data,
                                     t2h_error* error);
// The same values copied into the caller's buffer of `capacity` floats.
t2h_status_code t2h_generation_copy(const t2h_generation* generation, t2h_array which, float* out, size_t capacity, size_t* count,
                                    t2h_error* error);

// --- export -----------------------------------------------------------------------

// The animated GLB (both hands, the object, where the hands touch it as heat colours) in bytes,
// and the JSON of every per-frame value (`count` includes the terminating NUL, which is
// written too): exactly the files of `text2hoi generate --out … --json …`
// (include/text2hoi/export.hpp). Each call encodes anew (milliseconds).
t2h_status_code t2h_generation_glb(const t2h_generation* generation, uint8_t* out, size_t capacity, size_t* count, t2h_error* error);
t2h_status_code t2h_generation_json(const t2h_generation* generation, char* out, size_t capacity, size_t* count, t2h_error* error);

#ifdef __cplusplus
}  // extern "C"
#endif

#endif  // TEXT2HOI_C_API_H

// ----------------------------------------------------------------------------------
// Implementation (C++17): one C++ file defines T2H_C_API_IMPLEMENTATION and includes this.
// ----------------------------------------------------------------------------------

#if defined(T2H_C_API_IMPLEMENTATION) && !defined(T2H_C_API_IMPLEMENTED)
#define T2H_C_API_IMPLEMENTED
#ifndef __cplusplus
#error "T2H_C_API_IMPLEMENTATION needs a C++17 file: see the top of text2hoi/c_api.h"
#endif

#include <algorithm>
#include <cstring>
#include <type_traits>
#include <memory>
#include <new>
#include <optional>
#include <string>
#include <vector>

#include "export.hpp"
#include "pipeline.hpp"
#include "sequence.hpp"

struct t2h_model {
  t2h::Model model;
  std::string name;
};

struct t2h_generation {
  const t2h_model* model = nullptr;
  t2h::Generation result;
  std::string prompt;
  uint64_t seed = 0;
  t2h::TriangleMesh mesh;  // the caller's mesh and top labels, copied; empty = the catalogue's

  t2h::ObjectInput object() const {
    t2h::ObjectInput o;
    o.name = result.object_name;
    if (!mesh.vertices.empty()) o.mesh = &mesh;
    return o;
  }
};

namespace t2h {
namespace detail {

static_assert(int(T2H_INVALID_ARGUMENT) == int(StatusCode::invalid_argument) && int(T2H_IO_ERROR) == int(StatusCode::io_error) &&
                  int(T2H_FORMAT_ERROR) == int(StatusCode::format_error) && int(T2H_UNSUPPORTED) == int(StatusCode::unsupported) &&
                  int(T2H_NOT_FOUND) == int(StatusCode::not_found) && int(T2H_CANCELLED) == int(StatusCode::cancelled),
              "the C status codes extend StatusCode");

// What a C call returns: a Status, or one of the codes only the C boundary has.
struct CStatus {
  t2h_status_code code = T2H_OK;
  std::string message;
  CStatus() = default;
  CStatus(t2h_status_code c, std::string m) : code(c), message(std::move(m)) {}
  CStatus(const Status& s) : code(static_cast<t2h_status_code>(s.code())), message(s.message()) {}  // NOLINT: implicit by design
};

// Writes code and message into *error (if any), the message cut at a UTF-8 character
// boundary to fit; allocates nothing.
inline t2h_status_code c_report(t2h_error* error, t2h_status_code code, const char* message, size_t size) {
  if (!error) return code;
  size_t n = std::min(size, sizeof error->message - 1);
  if (n < size)
    while (n > 0 && (static_cast<unsigned char>(message[n]) & 0xC0) == 0x80) --n;
  std::memcpy(error->message, message, n);
  error->message[n] = '\0';
  error->code = code;
  return code;
}

// Runs `body` (returning CStatus) so that no exception crosses into C.
template <class F>
t2h_status_code c_call(t2h_error* error, F&& body) noexcept {
  try {
    const CStatus s = body();
    return c_report(error, s.code, s.message.data(), s.message.size());
  } catch (const std::bad_alloc&) {
    static const char message[] = "out of memory";
    return c_report(error, T2H_OUT_OF_MEMORY, message, sizeof message - 1);
  } catch (...) {
    static const char message[] = "an unexpected C++ exception (a bug in text2hoi: please report it)";
    return c_report(error, T2H_INTERNAL_ERROR, message, sizeof message - 1);
  }
}

// The integer a C caller put in an enum (C allows any int there; C++'s enum type may not
// hold it, so the value is read as the enum's underlying integer, never as the enum).
template <class E>
long long c_enum_value(const E& field) {
  std::underlying_type_t<E> v;
  std::memcpy(&v, &field, sizeof v);
  return static_cast<long long>(v);
}

inline CStatus c_null(const char* function, const std::string& argument) {
  return CStatus(T2H_INVALID_ARGUMENT, std::string(function) + ": " + argument + " is NULL");
}

// The (out, capacity, count) protocol of the header, converting each value to Out.
template <class Out, class In>
CStatus c_copy_out(const char* what, const In* values, size_t n, Out* out, size_t capacity, size_t* count) {
  if (count) *count = n;
  if (!out) return {};
  if (capacity < n)
    return CStatus(T2H_BUFFER_TOO_SMALL, std::string(what) + " has " + std::to_string(n) + " elements, the buffer holds " +
                                             std::to_string(capacity) + ": nothing was copied");
  std::transform(values, values + n, out, [](In v) { return static_cast<Out>(v); });
  return {};
}

inline CStatus c_adopt_model(Result<Model> loaded, t2h_model** out) {
  if (!loaded) return loaded.status();
  Result<std::string> name = loaded->file().get_string("general.name");
  if (!name) return name.status();
  *out = new t2h_model{std::move(*loaded), std::move(*name)};
  return {};
}

inline CStatus c_hand_type(const t2h_hand_type& field, std::optional<HandType>& out) {
  const long long h = c_enum_value(field);
  switch (h) {
    case T2H_HAND_AUTO: out.reset(); return {};
    case T2H_HAND_RIGHT: out = HandType::right; return {};
    case T2H_HAND_LEFT: out = HandType::left; return {};
    case T2H_HAND_BOTH: out = HandType::both; return {};
  }
  return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->hand must be T2H_HAND_AUTO, _RIGHT, _LEFT or _BOTH, got " +
                                           std::to_string(h));
}

// The C++ options of `c`; the object's arrays are copied into `g`, which keeps them.
inline CStatus c_generate_options(const t2h_generate_options& c, t2h_generation& g, SequenceOptions& sequence) {
  GenerateOptions& o = sequence.options;
  if (!c.text) return c_null("t2h_generate", "options->text");
  if (c.then_count && !c.then) return c_null("t2h_generate", "options->then (then_count is " + std::to_string(c.then_count) + ")");
  for (size_t i = 0; i < c.then_count; ++i) {
    if (!c.then[i]) return c_null("t2h_generate", "options->then[" + std::to_string(i) + "]");
    sequence.then.push_back(c.then[i]);
  }
  if (c.overlap < 0) return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->overlap = " + std::to_string(c.overlap) + " is negative");
  if (c.overlap) sequence.overlap = c.overlap;
  if (c.constraints_json) sequence.constraints_json = c.constraints_json, sequence.constraints_source = "options->constraints_json";
  if (c.continue_json) sequence.continue_json = c.continue_json, sequence.continue_source = "options->continue_json";
  if (!c.object_vertices != !c.object_triangles)
    return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: give options->object_vertices and object_triangles together, or neither");
  if (c.object_vertex_top && !c.object_vertices)
    return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->object_vertex_top needs object_vertices");
  if (CStatus s = c_hand_type(c.hand, o.hand); s.code != T2H_OK) return s;
  const long long sampler = c_enum_value(c.sampler);
  if (sampler != T2H_SAMPLER_DDPM && sampler != T2H_SAMPLER_DDIM)
    return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->sampler must be T2H_SAMPLER_DDPM or _DDIM, got " +
                                             std::to_string(sampler));
  o.sampler = sampler == T2H_SAMPLER_DDIM ? SamplerMethod::ddim : SamplerMethod::ddpm;
  const long long precision = c_enum_value(c.precision);
  if (precision != T2H_PRECISION_FP32 && precision != T2H_PRECISION_BF16)
    return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->precision must be T2H_PRECISION_FP32 or _BF16, got " +
                                             std::to_string(precision));
  o.precision = precision == T2H_PRECISION_BF16 ? Precision::bf16 : Precision::fp32;
  o.steps = c.steps;
  o.ddim_eta = c.ddim_eta;
  o.guidance = c.guidance == 0.f ? 1.f : c.guidance;
  o.text = c.text;
  o.object.name = c.object_name ? c.object_name : "";
  if (c.object_up) {
    Result<Axis> up = parse_axis(c.object_up);
    if (!up) return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->object_up: " + up.status().message());
    o.object.placement.up = *up;
  }
  if (c.object_units) {
    Result<LengthUnit> units = parse_length_unit(c.object_units);
    if (!units) return CStatus(T2H_INVALID_ARGUMENT, "t2h_generate: options->object_units: " + units.status().message());
    o.object.placement.units = *units;
  }
  o.object.placement.fit = c.object_fit;
  o.object.placement.keep = c.keep_placement != 0;
  o.hand_from_words = c.hand_by_clip == 0;
  if (c.object_vertices) {
    g.mesh.vertices.assign(c.object_vertices, c.object_vertices + 3 * c.object_vertex_count);
    g.mesh.triangles.assign(c.object_triangles, c.object_triangles + 3 * c.object_triangle_count);
    if (c.object_vertex_top) g.mesh.vertex_top.assign(c.object_vertex_top, c.object_vertex_top + c.object_vertex_count);
    o.object.mesh = &g.mesh;
  }
  o.seed = c.seed;
  o.frames = c.frames;
  o.refine = c.skip_refiner == 0;
  o.settle = c.skip_settling == 0;
  o.threads = c.threads;
  if (c.progress) o.progress = [fn = c.progress, user = c.progress_user](int64_t done, int64_t total) { return fn(user, done, total) == 0; };
  g.prompt = o.text;
  for (const std::string& next : sequence.then) g.prompt += " Then: " + next;
  g.seed = o.seed;
  return {};
}

constexpr const char* c_array_names[] = {
    "T2H_ARRAY_RIGHT_PARAMS", "T2H_ARRAY_RIGHT_COARSE", "T2H_ARRAY_RIGHT_VERTICES", "T2H_ARRAY_RIGHT_JOINTS",
    "T2H_ARRAY_LEFT_PARAMS",  "T2H_ARRAY_LEFT_COARSE",  "T2H_ARRAY_LEFT_VERTICES",  "T2H_ARRAY_LEFT_JOINTS",
    "T2H_ARRAY_OBJECT_PARAMS", "T2H_ARRAY_OBJECT_POINTS", "T2H_ARRAY_CONTACT_PROBABILITY", "T2H_ARRAY_CONTACT",
    "T2H_ARRAY_TEXT_FEATURE", "T2H_ARRAY_RIGHT_REFINED", "T2H_ARRAY_LEFT_REFINED", "T2H_ARRAY_OBJECT_COARSE",
    "T2H_ARRAY_CONTACT_TOUCH"};

// The tensor behind `which`, or why there is none.
inline CStatus c_array(const char* function, const t2h_generation* generation, const t2h_array& field, const Tensor*& out) {
  if (!generation) return c_null(function, "generation");
  const long long index = c_enum_value(field);
  if (index < 0 || index > T2H_ARRAY_CONTACT_TOUCH)
    return CStatus(T2H_INVALID_ARGUMENT, std::string(function) + ": there is no array " + std::to_string(index));
  const t2h_array which = static_cast<t2h_array>(index);
  const Generation& g = generation->result;
  if (which == T2H_ARRAY_OBJECT_COARSE || which == T2H_ARRAY_CONTACT_TOUCH) {
    out = which == T2H_ARRAY_OBJECT_COARSE ? &g.object_coarse : &g.contact_touch;
    return {};
  }
  const bool refined = which >= T2H_ARRAY_RIGHT_REFINED;
  if (which <= T2H_ARRAY_LEFT_JOINTS || refined) {
    const bool right = refined ? which == T2H_ARRAY_RIGHT_REFINED : which <= T2H_ARRAY_RIGHT_JOINTS;
    const HandMotion& hand = right ? g.right : g.left;
    if (!hand.present)
      return CStatus(T2H_NOT_FOUND, std::string(function) + ": " + c_array_names[which] + ": the generation has no " +
                                        (right ? "right" : "left") + " hand (its hand type is " + hand_type_name(g.hand_type) + ")");
    const Tensor* parts[4] = {&hand.params, &hand.coarse, &hand.vertices, &hand.joints};
    out = refined ? &hand.refined : parts[index % 4];
    return {};
  }
  const Tensor* rest[] = {&g.object_params, &g.object_points, &g.contact_probability, &g.contact, &g.text_feature};
  out = rest[index - T2H_ARRAY_OBJECT_PARAMS];
  return {};
}

}  // namespace detail
}  // namespace t2h

extern "C" {

const char* t2h_status_code_name(t2h_status_code code) {
  const long long c = t2h::detail::c_enum_value(code);
  if (c >= T2H_OK && c <= T2H_CANCELLED) return t2h::status_code_name(static_cast<t2h::StatusCode>(c));
  switch (c) {
    case T2H_BUFFER_TOO_SMALL: return "buffer too small";
    case T2H_OUT_OF_MEMORY: return "out of memory";
    case T2H_INTERNAL_ERROR: return "internal error";
    default: return "unknown";
  }
}

t2h_status_code t2h_model_open(const char* path, t2h_model** model, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!model) return t2h::detail::c_null("t2h_model_open", "model");
    *model = nullptr;
    if (!path) return t2h::detail::c_null("t2h_model_open", "path");
    return t2h::detail::c_adopt_model(t2h::Model::open(path), model);
  });
}

t2h_status_code t2h_model_from_bytes(const void* data, size_t size, t2h_model** model, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!model) return t2h::detail::c_null("t2h_model_from_bytes", "model");
    *model = nullptr;
    if (!data) return t2h::detail::c_null("t2h_model_from_bytes", "data");
    return t2h::detail::c_adopt_model(t2h::Model::from_bytes(data, size), model);
  });
}

void t2h_model_free(t2h_model* model) { delete model; }

t2h_status_code t2h_model_get_info(const t2h_model* model, t2h_model_info* info, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!model) return t2h::detail::c_null("t2h_model_get_info", "model");
    if (!info) return t2h::detail::c_null("t2h_model_get_info", "info");
    const t2h::Pipeline& p = model->model.pipeline();
    *info = t2h_model_info{model->name.c_str(), p.max_frames(), p.fps(), p.object_names().size()};
    return {};
  });
}

const char* t2h_model_object_name(const t2h_model* model, size_t index) {
  if (!model || index >= model->model.pipeline().object_names().size()) return nullptr;
  return model->model.pipeline().object_names()[index].c_str();
}

t2h_status_code t2h_model_hand_faces(const t2h_model* model, t2h_hand_type side, uint32_t* out, size_t capacity, size_t* count,
                                     t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!model) return t2h::detail::c_null("t2h_model_hand_faces", "model");
    const long long hand = t2h::detail::c_enum_value(side);
    if (hand != T2H_HAND_RIGHT && hand != T2H_HAND_LEFT)
      return t2h::detail::CStatus(T2H_INVALID_ARGUMENT, "t2h_model_hand_faces: side must be T2H_HAND_RIGHT or T2H_HAND_LEFT");
    const std::vector<int64_t>& faces = model->model.pipeline().hand_layer(hand == T2H_HAND_RIGHT).faces();
    return t2h::detail::c_copy_out("the hand's faces", faces.data(), faces.size(), out, capacity, count);
  });
}

t2h_status_code t2h_generate(const t2h_model* model, const t2h_generate_options* options, t2h_generation** generation,
                             t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!generation) return t2h::detail::c_null("t2h_generate", "generation");
    *generation = nullptr;
    if (!model) return t2h::detail::c_null("t2h_generate", "model");
    if (!options) return t2h::detail::c_null("t2h_generate", "options");
    auto g = std::make_unique<t2h_generation>();
    t2h::SequenceOptions o;
    if (t2h::detail::CStatus s = t2h::detail::c_generate_options(*options, *g, o); s.code != T2H_OK) return s;
    t2h::Result<t2h::Generation> result = t2h::generate_sequence(model->model.pipeline(), o);
    if (!result) return result.status();
    g->model = model;
    g->result = std::move(*result);
    *generation = g.release();
    return {};
  });
}

void t2h_generation_free(t2h_generation* generation) { delete generation; }

t2h_status_code t2h_generation_get_info(const t2h_generation* generation, t2h_generation_info* info, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!generation) return t2h::detail::c_null("t2h_generation_get_info", "generation");
    if (!info) return t2h::detail::c_null("t2h_generation_get_info", "info");
    const t2h::Generation& g = generation->result;
    const t2h::Generation::Timings& t = g.timings;
    const t2h_hand_type hand = g.hand_type == t2h::HandType::right ? T2H_HAND_RIGHT
                               : g.hand_type == t2h::HandType::left ? T2H_HAND_LEFT
                                                                     : T2H_HAND_BOTH;
    *info = t2h_generation_info{hand, g.object_name.c_str(), g.frames, generation->model->model.pipeline().fps(),
                                t2h_timings{t.text, t.object, t.diffusion, t.refiner, t.hands, t.total}};
    return {};
  });
}

t2h_status_code t2h_generation_placement(const t2h_generation* generation, t2h_placement* placement, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!generation) return t2h::detail::c_null("t2h_generation_placement", "generation");
    if (!placement) return t2h::detail::c_null("t2h_generation_placement", "placement");
    const t2h::Placement& p = generation->result.placement;
    placement->scale = p.scale;
    std::copy(p.rotation.begin(), p.rotation.end(), placement->rotation);
    std::copy(p.translation.begin(), p.translation.end(), placement->translation);
    placement->notice = p.notice.c_str();
    return {};
  });
}

size_t t2h_generation_notice_count(const t2h_generation* generation) { return generation ? generation->result.notices.size() : 0; }

const char* t2h_generation_notice(const t2h_generation* generation, size_t index) {
  if (!generation || index >= generation->result.notices.size()) return nullptr;
  return generation->result.notices[index].c_str();
}

t2h_status_code t2h_generation_array(const t2h_generation* generation, t2h_array which, t2h_shape* shape, const float** data,
                                     t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    const t2h::Tensor* tensor = nullptr;
    if (t2h::detail::CStatus s = t2h::detail::c_array("t2h_generation_array", generation, which, tensor); s.code != T2H_OK) return s;
    if (shape) {
      *shape = t2h_shape{tensor->shape().rank(), {1, 1, 1}};
      for (int i = 0; i < tensor->shape().rank(); ++i) shape->dims[i] = tensor->shape()[i];
    }
    if (data) *data = tensor->data();
    return {};
  });
}

t2h_status_code t2h_generation_copy(const t2h_generation* generation, t2h_array which, float* out, size_t capacity, size_t* count,
                                    t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    const t2h::Tensor* tensor = nullptr;
    if (t2h::detail::CStatus s = t2h::detail::c_array("t2h_generation_copy", generation, which, tensor); s.code != T2H_OK) return s;
    return t2h::detail::c_copy_out(t2h::detail::c_array_names[which], tensor->data(), tensor->values().size(), out, capacity, count);
  });
}

t2h_status_code t2h_generation_glb(const t2h_generation* generation, uint8_t* out, size_t capacity, size_t* count, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!generation) return t2h::detail::c_null("t2h_generation_glb", "generation");
    t2h::Result<std::vector<uint8_t>> glb = t2h::generation_glb(generation->model->model, generation->result, generation->object());
    if (!glb) return glb.status();
    return t2h::detail::c_copy_out("the GLB", glb->data(), glb->size(), out, capacity, count);
  });
}

t2h_status_code t2h_generation_json(const t2h_generation* generation, char* out, size_t capacity, size_t* count, t2h_error* error) {
  return t2h::detail::c_call(error, [&]() -> t2h::detail::CStatus {
    if (!generation) return t2h::detail::c_null("t2h_generation_json", "generation");
    const t2h_model& model = *generation->model;
    const std::string json = t2h::generation_json(model.model.pipeline(), generation->result,
                                                  t2h::GenerationInfo{generation->prompt, generation->seed, model.name});
    return t2h::detail::c_copy_out("the JSON", json.c_str(), json.size() + 1, out, capacity, count);
  });
}

}  // extern "C"

#endif  // T2H_C_API_IMPLEMENTATION
