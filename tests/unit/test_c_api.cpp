// The C API (text2hoi/c_api.h) on the untrained demo model (T2H_FIXTURE_DIR/demo.t2h.gguf:
// random small networks, the open hand, a catalogue with one mesh, "mug"): its results are
// the C++ API's bit for bit, and every failure is a status code with a message.
#define T2H_C_API_IMPLEMENTATION
#include <text2hoi/c_api.h>

#include "edited_file.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <new>
#include <thread>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace {

const std::string demo_path = std::string(T2H_FIXTURE_DIR) + "/demo.t2h.gguf";

struct Fixture {
  t2h_model* c = nullptr;
  t2h::Model cpp;
  t2h::TriangleMesh box;
};

Fixture& fixture() {
  static Fixture* f = [] {
    t2h_error err;
    t2h_model* c = nullptr;
    REQUIRE_MESSAGE(t2h_model_open(demo_path.c_str(), &c, &err) == T2H_OK, err.message);
    auto cpp = t2h::Model::open(demo_path);
    REQUIRE_MESSAGE(cpp, cpp.status().message());
    auto box = t2h::load_mesh(std::string(T2H_SOURCE_DIR) + "/examples/data/box.obj");
    REQUIRE_MESSAGE(box, box.status().message());
    return new Fixture{c, std::move(*cpp), std::move(*box)};
  }();
  return *f;
}

t2h_generate_options short_run(const char* text) {
  t2h_generate_options o = {};
  o.text = text;
  o.seed = 11;
  o.frames = 4;
  return o;
}

// Generates or fails the test with the message.
t2h_generation* generate(const t2h_model* model, const t2h_generate_options& o) {
  t2h_error err;
  t2h_generation* g = nullptr;
  REQUIRE_MESSAGE(t2h_generate(model, &o, &g, &err) == T2H_OK, err.message);
  CHECK(err.code == T2H_OK);
  CHECK(err.message[0] == '\0');
  return g;
}

// Every array, the info, the GLB and the JSON of `c` against the C++ generation `cpp` made
// from the same options: equal to the bit.
void check_same(const t2h_generation* c, t2h::Generation cpp, const t2h::ObjectInput& object, const t2h_generate_options& o) {
  t2h_generation_info info;
  REQUIRE(t2h_generation_get_info(c, &info, nullptr) == T2H_OK);
  const t2h_hand_type hand = cpp.hand_type == t2h::HandType::right ? T2H_HAND_RIGHT
                             : cpp.hand_type == t2h::HandType::left ? T2H_HAND_LEFT
                                                                     : T2H_HAND_BOTH;
  CHECK(info.hand_type == hand);
  CHECK(info.object_name == cpp.object_name);
  CHECK(info.frames == cpp.frames);
  CHECK(info.fps == 30);
  CHECK(info.timings.total >= info.timings.diffusion);
  const std::tuple<t2h_array, t2h_array, const t2h::HandMotion*> hands[] = {
      {T2H_ARRAY_RIGHT_PARAMS, T2H_ARRAY_RIGHT_REFINED, &cpp.right}, {T2H_ARRAY_LEFT_PARAMS, T2H_ARRAY_LEFT_REFINED, &cpp.left}};
  std::vector<std::pair<int, const t2h::Tensor*>> arrays = {{T2H_ARRAY_OBJECT_PARAMS, &cpp.object_params},
                                                            {T2H_ARRAY_OBJECT_COARSE, &cpp.object_coarse},
                                                            {T2H_ARRAY_OBJECT_POINTS, &cpp.object_points},
                                                            {T2H_ARRAY_CONTACT_PROBABILITY, &cpp.contact_probability},
                                                            {T2H_ARRAY_CONTACT, &cpp.contact},
                                                            {T2H_ARRAY_CONTACT_TOUCH, &cpp.contact_touch},
                                                            {T2H_ARRAY_TEXT_FEATURE, &cpp.text_feature}};
  for (const auto& [first, refined, motion] : hands) {
    if (!motion->present) {
      for (int k = 0; k < 4; ++k) CHECK(t2h_generation_array(c, t2h_array(first + k), nullptr, nullptr, nullptr) == T2H_NOT_FOUND);
      CHECK(t2h_generation_array(c, refined, nullptr, nullptr, nullptr) == T2H_NOT_FOUND);
      continue;
    }
    const t2h::Tensor* parts[4] = {&motion->params, &motion->coarse, &motion->vertices, &motion->joints};
    for (int k = 0; k < 4; ++k) arrays.emplace_back(first + k, parts[k]);
    arrays.emplace_back(refined, &motion->refined);
  }
  for (const auto& array : arrays) {
    const int which = array.first;
    const t2h::Tensor* expected = array.second;
    CAPTURE(which);
    t2h_shape shape;
    const float* data = nullptr;
    REQUIRE(t2h_generation_array(c, t2h_array(which), &shape, &data, nullptr) == T2H_OK);
    REQUIRE(shape.rank == expected->shape().rank());
    for (int i = 0; i < 3; ++i) CHECK(shape.dims[i] == (i < shape.rank ? expected->shape()[i] : 1));
    const size_t n = expected->values().size();
    CHECK(std::memcmp(data, expected->data(), n * sizeof(float)) == 0);
    std::vector<float> copy(n + 1, -7.f);
    size_t count = 0;
    REQUIRE(t2h_generation_copy(c, t2h_array(which), copy.data(), copy.size(), &count, nullptr) == T2H_OK);
    CHECK(count == n);
    CHECK(std::memcmp(copy.data(), expected->data(), n * sizeof(float)) == 0);
    CHECK(copy[n] == -7.f);
  }

  size_t size = 0;
  REQUIRE(t2h_generation_glb(c, nullptr, 0, &size, nullptr) == T2H_OK);
  std::vector<uint8_t> glb(size);
  REQUIRE(t2h_generation_glb(c, glb.data(), glb.size(), &size, nullptr) == T2H_OK);
  auto expected_glb = t2h::generation_glb(fixture().cpp, cpp, object);
  REQUIRE_MESSAGE(expected_glb, expected_glb.status().message());
  CHECK(glb == *expected_glb);

  REQUIRE(t2h_generation_json(c, nullptr, 0, &size, nullptr) == T2H_OK);
  std::vector<char> json(size);
  REQUIRE(t2h_generation_json(c, json.data(), json.size(), &size, nullptr) == T2H_OK);
  CHECK(std::strlen(json.data()) == size - 1);
  cpp.timings = c->result.timings;  // the only values two runs do not share
  CHECK(json.data() == t2h::generation_json(fixture().cpp.pipeline(), cpp, t2h::GenerationInfo{o.text, o.seed, "untrained demo (small)"}));
}

}  // namespace

TEST_CASE("C results are the C++ API's, bit for bit") {
  Fixture& f = fixture();
  // The C++ options of short_run(text).
  auto cpp_short_run = [](const char* text) {
    t2h::GenerateOptions options;
    options.text = text;
    options.seed = 11;
    options.frames = 4;
    return options;
  };
  // Generates with both APIs, compares.
  auto compare = [&](const t2h_generate_options& o, const t2h::GenerateOptions& options) {
    t2h_generation* g = generate(f.c, o);
    auto cpp = f.cpp.generate(options);
    REQUIRE_MESSAGE(cpp, cpp.status().message());
    check_same(g, std::move(*cpp), options.object, o);
    t2h_generation_free(g);
  };
  SUBCASE("everything chosen from the text: hand type, catalogue object, length") {
    t2h_generate_options o = {};
    o.text = "Pick up the mug with your right hand.";
    o.seed = 3;
    o.steps = 100;  // the predicted length is long: fewer steps keep the sanitizer run short
    t2h::GenerateOptions options;
    options.text = o.text;
    options.seed = 3;
    options.steps = 100;
    compare(o, options);
  }
  SUBCASE("a caller's mesh with top labels, both hands, no refiner, a few frames") {
    t2h::TriangleMesh box = f.box;
    box.vertex_top = {0, 0, 0, 0, 1, 1, 1, 1};
    t2h_generate_options o = short_run("Hold the box with both hands.");
    o.object_name = "box";
    o.object_vertices = box.vertices.data();
    o.object_vertex_count = box.vertex_count();
    o.object_triangles = box.triangles.data();
    o.object_triangle_count = box.triangle_count();
    o.object_vertex_top = box.vertex_top.data();
    o.hand = T2H_HAND_BOTH;
    o.skip_refiner = 1;
    t2h::GenerateOptions options = cpp_short_run(o.text);
    options.hand = t2h::HandType::both;
    options.refine = false;
    options.object.name = "box";
    options.object.mesh = &box;
    compare(o, options);
  }
  SUBCASE("fewer steps, DDIM") {
    t2h_generate_options o = short_run("Pick up the mug with your left hand.");
    o.steps = 20;
    o.sampler = T2H_SAMPLER_DDIM;
    o.ddim_eta = 0.5f;
    t2h::GenerateOptions options = cpp_short_run(o.text);
    options.steps = 20;
    options.sampler = t2h::SamplerMethod::ddim;
    options.ddim_eta = 0.5f;
    compare(o, options);
  }
  SUBCASE("a model from the caller's bytes is the model from the path") {
    auto bytes = t2h::detail::read_file_bytes(demo_path);
    REQUIRE(bytes);
    t2h_model* from_bytes = nullptr;
    REQUIRE(t2h_model_from_bytes(bytes->data, bytes->size, &from_bytes, nullptr) == T2H_OK);
    const t2h_generate_options o = short_run("Lift the mug with your left hand.");
    t2h_generation* a = generate(from_bytes, o);
    t2h_generation* b = generate(f.c, o);
    const float *pa = nullptr, *pb = nullptr;
    t2h_shape shape;
    REQUIRE(t2h_generation_array(a, T2H_ARRAY_OBJECT_PARAMS, &shape, &pa, nullptr) == T2H_OK);
    REQUIRE(t2h_generation_array(b, T2H_ARRAY_OBJECT_PARAMS, nullptr, &pb, nullptr) == T2H_OK);
    CHECK(std::memcmp(pa, pb, size_t(shape.dims[0] * shape.dims[1]) * sizeof(float)) == 0);
    t2h_generation_free(a);
    t2h_generation_free(b);
    t2h_model_free(from_bytes);
  }
}

TEST_CASE("model info, catalogue and hand faces") {
  Fixture& f = fixture();
  t2h_model_info info;
  REQUIRE(t2h_model_get_info(f.c, &info, nullptr) == T2H_OK);
  CHECK(std::string(info.name) == "untrained demo (small)");
  CHECK(info.max_frames == 150);
  CHECK(info.fps == 30);
  REQUIRE(info.object_count == 1);
  CHECK(std::string(t2h_model_object_name(f.c, 0)) == "mug");
  CHECK(t2h_model_object_name(f.c, 1) == nullptr);
  CHECK(t2h_model_object_name(nullptr, 0) == nullptr);
  for (t2h_hand_type side : {T2H_HAND_RIGHT, T2H_HAND_LEFT}) {
    const std::vector<int64_t>& expected = f.cpp.pipeline().hand_layer(side == T2H_HAND_RIGHT).faces();
    size_t count = 0;
    REQUIRE(t2h_model_hand_faces(f.c, side, nullptr, 0, &count, nullptr) == T2H_OK);
    REQUIRE(count == expected.size());
    std::vector<uint32_t> faces(count);
    REQUIRE(t2h_model_hand_faces(f.c, side, faces.data(), faces.size(), nullptr, nullptr) == T2H_OK);
    CHECK(std::equal(faces.begin(), faces.end(), expected.begin()));
  }
}

TEST_CASE("loading fails with a code and a message") {
  t2h_error err;
  t2h_model* m = reinterpret_cast<t2h_model*>(&err);  // overwritten with NULL on failure
  CHECK(t2h_model_open("/nonexistent/model.t2h.gguf", &m, &err) == T2H_IO_ERROR);
  CHECK(m == nullptr);
  CHECK(err.code == T2H_IO_ERROR);
  CHECK(std::string(err.message).find("cannot open '/nonexistent/model.t2h.gguf': No such file or directory") != std::string::npos);

  auto file = t2h::detail::read_file_bytes(demo_path);
  REQUIRE(file);
  std::vector<uint8_t> bytes(file->data, file->data + file->size);
  bytes[bytes.size() / 2] ^= 0x40;
  CHECK(t2h_model_from_bytes(bytes.data(), bytes.size(), &m, &err) == T2H_FORMAT_ERROR);
  CHECK(std::string(err.message).find("checksum") != std::string::npos);
  CHECK(t2h_model_from_bytes(file->data, 1000, &m, &err) == T2H_FORMAT_ERROR);
  const char text[] = "this is not a weight file at all";
  CHECK(t2h_model_from_bytes(text, sizeof text, &m, &err) == T2H_FORMAT_ERROR);
  CHECK(std::string(err.message).find("not a GGUF") != std::string::npos);
  CHECK(m == nullptr);
  CHECK(t2h_model_from_bytes(text, sizeof text, &m, nullptr) == T2H_FORMAT_ERROR);  // no error struct: the code only

  SUBCASE("a long message is cut at a character boundary") {
    std::string path = "/";
    for (int i = 0; i < 300; ++i) path += "\xc3\xa9";  // é, two bytes
    CHECK(t2h_model_open(path.c_str(), &m, &err) == T2H_IO_ERROR);
    const std::string full = t2h::Model::open(path).status().message();
    const size_t n = std::strlen(err.message);
    CHECK(n < T2H_ERROR_MESSAGE_SIZE);
    CHECK(n > T2H_ERROR_MESSAGE_SIZE - 4);
    CHECK(full.compare(0, n, err.message) == 0);
    CHECK((static_cast<unsigned char>(full[n]) & 0xC0) != 0x80);
  }
}

TEST_CASE("NULL handles and out-pointers are errors, never crashes") {
  Fixture& f = fixture();
  t2h_error err;
  t2h_model* m = nullptr;
  t2h_generation* g = nullptr;
  const t2h_generate_options o = short_run("Pick up the mug.");
  auto null = [&](t2h_status_code code, const char* message) {
    CHECK(code == T2H_INVALID_ARGUMENT);
    CHECK(err.code == T2H_INVALID_ARGUMENT);
    CHECK(std::string(err.message) == message);
  };
  null(t2h_model_open(nullptr, &m, &err), "t2h_model_open: path is NULL");
  null(t2h_model_open(demo_path.c_str(), nullptr, &err), "t2h_model_open: model is NULL");
  null(t2h_model_from_bytes(nullptr, 10, &m, &err), "t2h_model_from_bytes: data is NULL");
  null(t2h_model_from_bytes("x", 1, nullptr, &err), "t2h_model_from_bytes: model is NULL");
  t2h_model_info model_info;
  null(t2h_model_get_info(nullptr, &model_info, &err), "t2h_model_get_info: model is NULL");
  null(t2h_model_get_info(f.c, nullptr, &err), "t2h_model_get_info: info is NULL");
  null(t2h_model_hand_faces(nullptr, T2H_HAND_RIGHT, nullptr, 0, nullptr, &err), "t2h_model_hand_faces: model is NULL");
  null(t2h_generate(nullptr, &o, &g, &err), "t2h_generate: model is NULL");
  null(t2h_generate(f.c, nullptr, &g, &err), "t2h_generate: options is NULL");
  null(t2h_generate(f.c, &o, nullptr, &err), "t2h_generate: generation is NULL");
  t2h_generate_options no_text = o;
  no_text.text = nullptr;
  null(t2h_generate(f.c, &no_text, &g, &err), "t2h_generate: options->text is NULL");
  CHECK(g == nullptr);
  t2h_generation_info info;
  null(t2h_generation_get_info(nullptr, &info, &err), "t2h_generation_get_info: generation is NULL");
  null(t2h_generation_array(nullptr, T2H_ARRAY_CONTACT, nullptr, nullptr, &err), "t2h_generation_array: generation is NULL");
  null(t2h_generation_copy(nullptr, T2H_ARRAY_CONTACT, nullptr, 0, nullptr, &err), "t2h_generation_copy: generation is NULL");
  null(t2h_generation_glb(nullptr, nullptr, 0, nullptr, &err), "t2h_generation_glb: generation is NULL");
  null(t2h_generation_json(nullptr, nullptr, 0, nullptr, &err), "t2h_generation_json: generation is NULL");
  g = generate(f.c, o);
  null(t2h_generation_get_info(g, nullptr, &err), "t2h_generation_get_info: info is NULL");
  t2h_generation_free(g);
  t2h_generation_free(nullptr);
  t2h_model_free(nullptr);
}

TEST_CASE("bad options, unknown objects and absent hands") {
  Fixture& f = fixture();
  t2h_error err;
  t2h_generation* g = nullptr;
  auto fails = [&](const t2h_generate_options& o, t2h_status_code code, const std::string& message) {
    CHECK(t2h_generate(f.c, &o, &g, &err) == code);
    CHECK(g == nullptr);
    CHECK(std::string(err.message) == message);
  };
  t2h_generate_options o = short_run("Pick up the spaceship.");
  o.object_name = "spaceship";
  fails(o, T2H_NOT_FOUND, "object 'spaceship' is not in the weight file's catalogue");
  o = short_run("Pick up the mug.");
  o.frames = 100001;
  fails(o, T2H_INVALID_ARGUMENT, "sequence: 100001 frames; at most 100000");
  o = short_run("Pick up the mug.");
  o.precision = static_cast<t2h_precision>(7);
  fails(o, T2H_INVALID_ARGUMENT, "t2h_generate: options->precision must be T2H_PRECISION_FP32 or _BF16, got 7");
  o = short_run("Pick up the box.");
  o.object_vertices = f.box.vertices.data();
  o.object_vertex_count = f.box.vertex_count();
  fails(o, T2H_INVALID_ARGUMENT, "t2h_generate: give options->object_vertices and object_triangles together, or neither");
  const uint8_t top[8] = {};
  o = short_run("Pick up the mug.");
  o.object_vertex_top = top;
  fails(o, T2H_INVALID_ARGUMENT, "t2h_generate: options->object_vertex_top needs object_vertices");
  o.object_vertex_top = nullptr;
  const uint32_t bad_triangle[3] = {0, 1, 8};
  o.object_vertices = f.box.vertices.data();
  o.object_vertex_count = f.box.vertex_count();
  o.object_triangles = bad_triangle;
  o.object_triangle_count = 1;
  fails(o, T2H_INVALID_ARGUMENT, "object mesh: mesh triangle 0 uses vertex 8 of 8");

  size_t count = 0;
  CHECK(t2h_model_hand_faces(f.c, T2H_HAND_BOTH, nullptr, 0, &count, &err) == T2H_INVALID_ARGUMENT);
  CHECK(std::string(err.message) == "t2h_model_hand_faces: side must be T2H_HAND_RIGHT or T2H_HAND_LEFT");

  o = short_run("Pick up the mug.");
  o.hand = T2H_HAND_RIGHT;
  g = generate(f.c, o);
  CHECK(t2h_generation_copy(g, T2H_ARRAY_LEFT_JOINTS, nullptr, 0, &count, &err) == T2H_NOT_FOUND);
  CHECK(std::string(err.message) ==
        "t2h_generation_copy: T2H_ARRAY_LEFT_JOINTS: the generation has no left hand (its hand type is right)");
  CHECK(t2h_generation_array(g, t2h_array(17), nullptr, nullptr, &err) == T2H_INVALID_ARGUMENT);
  CHECK(std::string(err.message) == "t2h_generation_array: there is no array 17");
  t2h_generation_free(g);
}

// Stores an int in an enum field as a C caller may (C++ could not hold 7 in t2h_sampler).
template <class E>
void as_c_caller(E& field, int value) {
  static_assert(sizeof(E) == sizeof(int), "C enums are int-sized here");
  std::memcpy(&field, &value, sizeof value);
}

TEST_CASE("options out of range and bad text are refused with their message") {
  Fixture& f = fixture();
  t2h_error err;
  t2h_generation* g = nullptr;
  auto refuses = [&](const t2h_generate_options& o, const std::string& message) {
    CHECK(t2h_generate(f.c, &o, &g, &err) == T2H_INVALID_ARGUMENT);
    CHECK(g == nullptr);
    CHECK_MESSAGE(std::string(err.message).find(message) != std::string::npos, err.message);
  };
  t2h_generate_options o = short_run("Pick up the mug.");
  as_c_caller(o.sampler, 7);
  refuses(o, "options->sampler must be T2H_SAMPLER_DDPM or _DDIM, got 7");
  o = short_run("Pick up the mug.");
  as_c_caller(o.hand, 9);
  refuses(o, "options->hand must be T2H_HAND_AUTO, _RIGHT, _LEFT or _BOTH, got 9");
  o = short_run("Pick up the mug.");
  o.steps = 1;
  refuses(o, "1 steps requested; the schedule allows 2 to");
  o.steps = 20;
  o.sampler = T2H_SAMPLER_DDIM;
  o.ddim_eta = 2;
  refuses(o, "eta");
  o = short_run("Pick up the mug.");
  o.guidance = 25;
  refuses(o, "guidance");
  o = short_run("Pick up the mug.");
  o.threads = 257;
  refuses(o, "threads");
  o = short_run("\xff\xfe");
  refuses(o, "text is not valid UTF-8: byte 0xFF at offset 0");
}

TEST_CASE("empty and blank text are refused; 100 k-character and emoji text generate, with notices") {
  Fixture& f = fixture();
  for (const char* text : {"", " \t\n "}) {
    const t2h_generate_options o = short_run(text);
    t2h_generation* g = nullptr;
    t2h_error err;
    CHECK(t2h_generate(f.c, &o, &g, &err) == T2H_INVALID_ARGUMENT);
    CHECK(g == nullptr);
    CHECK(std::string(err.message).find("the prompt is empty") != std::string::npos);
  }
  const std::string long_text(100000, 'a');  // one word, cut: no known word is left either
  struct Case {
    const char* text;
    bool cut, unknown;
  };
  for (const Case& c : {Case{long_text.c_str(), true, true}, Case{"\xF0\x9F\xAB\x96 pick up the mug \xF0\x9F\x99\x8C", false, false},
                        Case{"\xF0\x9F\xAB\x96 \xF0\x9F\x99\x8C", false, true}}) {
    t2h_generation* g = generate(f.c, short_run(c.text));
    t2h_generation_info info;
    t2h_error err;
    REQUIRE(t2h_generation_get_info(g, &info, &err) == T2H_OK);
    CHECK(info.frames == 4);
    std::string notices;
    for (size_t i = 0; i < t2h_generation_notice_count(g); ++i) notices += t2h_generation_notice(g, i);
    CHECK((notices.find("was left out") != std::string::npos) == c.cut);
    CHECK((notices.find("no word the model's vocabulary knows") != std::string::npos) == c.unknown);
    t2h_generation_free(g);
  }
}

TEST_CASE("one t2h_model used from two threads at once gives what it gives used in turn") {
  Fixture& f = fixture();
  auto joints = [&](uint64_t seed) {
    t2h_generate_options o = short_run("Using both hands, hand over the mug.");
    o.seed = seed;
    o.hand = T2H_HAND_BOTH;
    o.threads = 1;
    t2h_generation* g = generate(f.c, o);
    size_t n = 0;
    t2h_error err;
    std::vector<float> out;
    if (t2h_generation_copy(g, T2H_ARRAY_RIGHT_JOINTS, nullptr, 0, &n, &err) == T2H_OK) {
      out.resize(n);
      t2h_generation_copy(g, T2H_ARRAY_RIGHT_JOINTS, out.data(), n, &n, &err);
    }
    t2h_generation_free(g);
    return out;
  };
  const std::vector<float> first = joints(1), second = joints(2);
  REQUIRE(!first.empty());
  std::vector<float> a, b;
  std::thread other([&] { b = joints(2); });
  a = joints(1);
  other.join();
  CHECK(a == first);
  CHECK(b == second);
}

TEST_CASE("a file whose stages disagree on a size is refused, naming it") {
  const auto edited = [](const char* key, uint32_t value) {
    return t2h_test::edited_bytes(fixture().cpp.file(), {"", {}, {t2h::MetaEntry{key, t2h::MetaValue::u32(value)}}});
  };
  const std::vector<uint8_t> frames = edited("text2hoi.seq_cvae.max_frames", 100);
  auto m = t2h::Model::from_bytes(frames.data(), frames.size());
  REQUIRE_FALSE(m);
  CHECK(m.status().code() == t2h::StatusCode::format_error);
  CHECK(m.status().message() == "the stages disagree: the maximum number of frames of seq_cvae, texthom and refiner");
}

TEST_CASE("a catalogue mesh with an index out of range or a NaN vertex is refused at load") {
  const t2h::WeightFile& file = fixture().cpp.file();
  auto load = [&](const char* tensor, std::function<void(std::vector<uint8_t>&)> change) {
    const std::vector<uint8_t> bytes = t2h_test::edited_bytes(file, {"", {}, {}, tensor, std::move(change)});
    return t2h::Model::from_bytes(bytes.data(), bytes.size()).status().message();
  };
  const t2h::TensorInfo* triangles = file.find_tensor("objects.mug.triangles");
  const t2h::TensorInfo* vertices = file.find_tensor("objects.mug.vertices");
  REQUIRE(triangles);
  REQUIRE(vertices);
  REQUIRE(triangles->dtype == t2h::DType::i32);
  CHECK(load("objects.mug.triangles", [](std::vector<uint8_t>& b) {
          const int32_t far = 1 << 30;
          std::memcpy(b.data(), &far, 4);
        }) == "object 'mug': a triangle index is out of range");
  const bool f16 = vertices->dtype == t2h::DType::f16;
  CHECK(load("objects.mug.vertices", [f16](std::vector<uint8_t>& b) {
          const float nan = NAN;
          const uint16_t half_nan = 0x7E00;
          std::memcpy(b.data() + (f16 ? 2 : 4), f16 ? static_cast<const void*>(&half_nan) : &nan, f16 ? 2 : 4);
        }) == "object 'mug': mesh vertex 0 has a NaN or infinite coordinate");
}

TEST_CASE("a buffer too small is reported and left untouched") {
  Fixture& f = fixture();
  t2h_error err;
  t2h_generation* g = generate(f.c, short_run("Pick up the mug with your right hand."));
  size_t count = 0;
  REQUIRE(t2h_generation_copy(g, T2H_ARRAY_OBJECT_PARAMS, nullptr, 0, &count, &err) == T2H_OK);
  CHECK(count == 4 * 9);
  std::vector<float> small(count - 1, -1.f);
  CHECK(t2h_generation_copy(g, T2H_ARRAY_OBJECT_PARAMS, small.data(), small.size(), &count, &err) == T2H_BUFFER_TOO_SMALL);
  CHECK(count == 4 * 9);
  CHECK(std::string(err.message) == "T2H_ARRAY_OBJECT_PARAMS has 36 elements, the buffer holds 35: nothing was copied");
  CHECK(small == std::vector<float>(35, -1.f));
  uint8_t byte = 0;
  CHECK(t2h_generation_glb(g, &byte, 1, &count, &err) == T2H_BUFFER_TOO_SMALL);
  CHECK(count > 1000);
  CHECK(byte == 0);
  char text[8] = "";
  CHECK(t2h_generation_json(g, text, sizeof text, &count, &err) == T2H_BUFFER_TOO_SMALL);
  CHECK(text[0] == '\0');
  uint32_t face = 0;
  CHECK(t2h_model_hand_faces(f.c, T2H_HAND_LEFT, &face, 1, &count, &err) == T2H_BUFFER_TOO_SMALL);
  CHECK(std::string(err.message).find("the hand's faces has") == 0);
  CHECK(std::string(t2h_status_code_name(err.code)) == "buffer too small");
  t2h_generation_free(g);
}

TEST_CASE("the progress callback sees every step and can cancel") {
  Fixture& f = fixture();
  struct Seen {
    int64_t calls = 0, last_done = 0, total = 0, cancel_after = 0;
  } seen;
  t2h_generate_options o = short_run("Pick up the mug.");
  o.progress = [](void* user, int64_t done, int64_t total) {
    Seen& s = *static_cast<Seen*>(user);
    s.calls += 1;
    s.last_done = done;
    s.total = total;
    return s.calls == s.cancel_after ? 1 : 0;
  };
  o.progress_user = &seen;
  t2h_generation_free(generate(f.c, o));
  const int64_t steps = f.cpp.pipeline().schedule().steps();
  CHECK(seen.calls == steps);
  CHECK(seen.last_done == steps);
  CHECK(seen.total == steps);
  seen = Seen{};
  o.steps = 20;  // a respaced run reports its own steps
  t2h_generation_free(generate(f.c, o));
  CHECK(seen.calls == 20);
  CHECK(seen.total == 20);

  seen = Seen{};
  seen.cancel_after = 3;
  t2h_error err;
  t2h_generation* g = nullptr;
  CHECK(t2h_generate(f.c, &o, &g, &err) == T2H_CANCELLED);
  CHECK(g == nullptr);
  CHECK(seen.calls == 3);
  CHECK(std::string(err.message) == "sampler: cancelled by the progress callback after step 3 of 20");
}

TEST_CASE("no exception crosses the boundary; every code has a name") {
  t2h_error err;
  CHECK(t2h::detail::c_call(&err, []() -> t2h::detail::CStatus { throw std::bad_alloc(); }) == T2H_OUT_OF_MEMORY);
  CHECK(std::string(err.message) == "out of memory");
  CHECK(t2h::detail::c_call(&err, []() -> t2h::detail::CStatus { throw 1; }) == T2H_INTERNAL_ERROR);
  CHECK(std::string(err.message).find("an unexpected C++ exception") == 0);
  const char* names[] = {"ok", "invalid argument", "I/O error", "format error", "unsupported", "not found", "cancelled",
                         "buffer too small", "out of memory", "internal error"};
  for (int code = T2H_OK; code <= T2H_INTERNAL_ERROR; ++code) CHECK(std::string(t2h_status_code_name(t2h_status_code(code))) == names[code]);
  CHECK(std::string(t2h_status_code_name(t2h_status_code(15))) == "unknown");
}

TEST_CASE("the mesh's placement options reach the generation, which reports what was applied") {
  Fixture& f = fixture();
  t2h_generate_options o = short_run("Pick up the box.");
  o.object_vertices = f.box.vertices.data();
  o.object_vertex_count = f.box.vertex_count();
  o.object_triangles = f.box.triangles.data();
  o.object_triangle_count = f.box.triangle_count();
  o.object_up = "-x";
  o.object_units = "cm";
  t2h_generation* g = generate(f.c, o);
  t2h::GenerateOptions cpp;
  cpp.text = o.text;
  cpp.seed = o.seed;
  cpp.frames = o.frames;
  t2h::TriangleMesh box = f.box;
  box.format = t2h::MeshFormat::memory;  // the C API's arrays are a mesh built in memory
  cpp.object.mesh = &box;
  cpp.object.placement.up = t2h::Axis::neg_x;
  cpp.object.placement.units = t2h::LengthUnit::cm;
  t2h::Result<t2h::Generation> expected = f.cpp.generate(cpp);
  REQUIRE_MESSAGE(expected, expected.status().message());
  check_same(g, *expected, cpp.object, o);
  t2h_placement p;
  REQUIRE(t2h_generation_placement(g, &p, nullptr) == T2H_OK);
  CHECK(p.scale == 0.01);
  CHECK(std::vector<double>(p.rotation, p.rotation + 9) == std::vector<double>(expected->placement.rotation.begin(), expected->placement.rotation.end()));
  CHECK(std::string(p.notice).find("turned -x up (as given)") != std::string::npos);
  REQUIRE(t2h_generation_notice_count(g) == 1);
  CHECK(std::string(t2h_generation_notice(g, 0)) == p.notice);
  CHECK(t2h_generation_notice(g, 1) == nullptr);
  t2h_generation_free(g);

  t2h_error err;
  o.object_up = "sideways";
  CHECK(t2h_generate(f.c, &o, &g, &err) == T2H_INVALID_ARGUMENT);
  CHECK(std::string(err.message) == "t2h_generate: options->object_up: an up axis is x, y, z, -x, -y or -z, got 'sideways'");
  o.object_up = nullptr;
  o.keep_placement = 1;
  CHECK(t2h_generate(f.c, &o, &g, &err) == T2H_INVALID_ARGUMENT);
  CHECK(std::string(err.message) == "object placement: keeping the mesh's placement excludes an up axis, units or a fit size");
}

TEST_CASE("constraints, a continuation and a sequence of prompts through the C API: the C++ API's results") {
  const std::string path = R"({"object": [{"frame": 3, "position": [0.01, -0.02, 0.15]}]})";
  t2h_generate_options o = short_run("Lift the mug.");
  o.frames = 6;
  o.constraints_json = path.c_str();
  t2h_generation* g = generate(fixture().c, o);
  t2h::SequenceOptions cpp;
  cpp.options.text = o.text, cpp.options.seed = o.seed, cpp.options.frames = o.frames;
  cpp.constraints_json = path;
  t2h::Result<t2h::Generation> expected = t2h::generate_sequence(fixture().cpp.pipeline(), cpp);
  REQUIRE_MESSAGE(expected, expected.status().message());
  const float* object = nullptr;
  t2h_shape shape;
  REQUIRE(t2h_generation_array(g, T2H_ARRAY_OBJECT_PARAMS, &shape, &object, nullptr) == T2H_OK);
  CHECK(std::memcmp(object, expected->object_params.data(), expected->object_params.values().size() * sizeof(float)) == 0);
  CHECK(object[3 * shape.dims[1] + 2] == doctest::Approx(0.15f).epsilon(1e-6));

  // Continue it: the first 2 frames of the next are its last 2.
  size_t size = 0;
  REQUIRE(t2h_generation_json(g, nullptr, 0, &size, nullptr) == T2H_OK);
  std::vector<char> json(size);
  REQUIRE(t2h_generation_json(g, json.data(), json.size(), &size, nullptr) == T2H_OK);
  t2h_generate_options next = short_run("Shake the mug.");
  next.frames = 5;
  next.continue_json = json.data();
  next.overlap = 2;
  t2h_generation* g2 = generate(fixture().c, next);
  const float* object2 = nullptr;
  REQUIRE(t2h_generation_array(g2, T2H_ARRAY_OBJECT_PARAMS, &shape, &object2, nullptr) == T2H_OK);
  const int64_t width = shape.dims[1];
  for (int64_t i = 0; i < 2 * width; ++i) CHECK(object2[i] == doctest::Approx(object[4 * width + i]).epsilon(1e-6));

  // Two prompts in one sequence.
  const char* then[] = {"Put the mug down."};
  t2h_generate_options seq = short_run("Lift the mug.");
  seq.frames = 6;
  seq.then = then;
  seq.then_count = 1;
  seq.overlap = 2;
  t2h_generation* g3 = generate(fixture().c, seq);
  t2h_generation_info info;
  REQUIRE(t2h_generation_get_info(g3, &info, nullptr) == T2H_OK);
  CHECK(info.frames == 10);
  t2h::SequenceOptions cpp_seq;
  cpp_seq.options.text = seq.text, cpp_seq.options.seed = seq.seed, cpp_seq.options.frames = 6;
  cpp_seq.then = {then[0]};
  cpp_seq.overlap = 2;
  t2h::Result<t2h::Generation> expected_seq = t2h::generate_sequence(fixture().cpp.pipeline(), cpp_seq);
  REQUIRE_MESSAGE(expected_seq, expected_seq.status().message());
  REQUIRE(t2h_generation_array(g3, T2H_ARRAY_OBJECT_PARAMS, &shape, &object, nullptr) == T2H_OK);
  CHECK(std::memcmp(object, expected_seq->object_params.data(), expected_seq->object_params.values().size() * sizeof(float)) == 0);
  for (t2h_generation* x : {g, g2, g3}) t2h_generation_free(x);

  // Bad ones: a message naming the field.
  auto refused = [](const t2h_generate_options& bad, const std::string& words) {
    t2h_error err;
    t2h_generation* none = nullptr;
    CHECK(t2h_generate(fixture().c, &bad, &none, &err) == T2H_INVALID_ARGUMENT);
    CHECK(none == nullptr);
    CHECK_MESSAGE(std::string(err.message).find(words) != std::string::npos, err.message);
  };
  t2h_generate_options bad = seq;
  bad.then = nullptr;
  refused(bad, "options->then (then_count is 1) is NULL");
  const char* null_then[] = {nullptr};
  bad.then = null_then;
  refused(bad, "options->then[0] is NULL");
  bad = seq;
  bad.overlap = -1;
  refused(bad, "options->overlap = -1 is negative");
  bad = o;
  bad.constraints_json = R"({"object": [{"frame": 9, "position": [0, 0, 0]}]})";
  refused(bad, "names frame 9, but the motion has frames 0 … 5");
  bad.constraints_json = "{";
  refused(bad, "options->constraints_json: JSON at byte");
  bad = next;
  bad.continue_json = "[]";
  refused(bad, "options->continue_json: the document is not a generation's JSON");
}
