// The weight file: a valid file reads back exactly; every kind of damage is rejected
// with a message naming what is wrong; the cross-language round trip (suite
// "roundtrip", run by ctest between the two Python steps).
#include <doctest/doctest.h>

#include <text2hoi/weights.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

using t2h::DType;
using t2h::MetaType;
using t2h::MetaValue;
using t2h::Shape;
using t2h::StatusCode;
using t2h::WeightFile;
using t2h::WeightWriter;

namespace {

// A GGUF file put together field by field, so tests can write what no correct writer
// would. finish() fills in the CRC when a checksum entry was added with checksum().
struct RawGguf {
  t2h::detail::ByteSink out;
  size_t crc_pos = 0;

  RawGguf(uint64_t n_tensors, uint64_t n_kv, uint32_t version = 3, uint32_t magic = 0x46554747u) {
    out.put<uint32_t>(magic);
    out.put<uint32_t>(version);
    out.put<uint64_t>(n_tensors);
    out.put<uint64_t>(n_kv);
  }
  RawGguf& str(const std::string& key, const std::string& v) {
    out.put_string(key);
    out.put<uint32_t>(8);
    out.put_string(v);
    return *this;
  }
  RawGguf& u32(const std::string& key, uint32_t v, uint32_t type = 4) {
    out.put_string(key);
    out.put<uint32_t>(type);
    out.put<uint32_t>(v);
    return *this;
  }
  RawGguf& checksum() {
    out.put_string("text2hoi.checksum.crc32");
    out.put<uint32_t>(4);
    crc_pos = out.bytes.size();
    out.put<uint32_t>(0);
    return *this;
  }
  // The six required entries (counted in n_kv by the caller).
  RawGguf& required(uint32_t format_version = 1, const std::string& arch = "text2hoi", uint32_t alignment = 64) {
    str("general.architecture", arch).u32("general.alignment", alignment).str("general.name", "raw");
    return u32("text2hoi.format_version", format_version).checksum().str("text2hoi.model_kind", "test");
  }
  RawGguf& tensor(const std::string& name, std::vector<uint64_t> ggml_dims, uint32_t dtype, uint64_t offset) {
    out.put_string(name);
    out.put<uint32_t>(static_cast<uint32_t>(ggml_dims.size()));
    for (uint64_t d : ggml_dims) out.put<uint64_t>(d);
    out.put<uint32_t>(dtype);
    out.put<uint64_t>(offset);
    return *this;
  }
  RawGguf& data(size_t nbytes, uint8_t fill = 0) {
    out.pad_to(64);
    out.bytes.insert(out.bytes.end(), nbytes, fill);
    return *this;
  }
  std::vector<uint8_t> finish() {
    if (crc_pos) {
      const uint32_t crc = t2h::detail::crc32_update(0, out.bytes.data(), out.bytes.size());
      for (int k = 0; k < 4; ++k) out.bytes[crc_pos + k] = uint8_t(crc >> (8 * k));
    }
    return out.bytes;
  }
};

t2h::Status load_status(const std::vector<uint8_t>& bytes, bool verify = true) {
  t2h::LoadOptions options;
  options.verify_checksum = verify;
  auto file = WeightFile::from_bytes(bytes.data(), bytes.size(), options);
  return file.status();
}

bool contains(const t2h::Status& s, const std::string& text) { return s.message().find(text) != std::string::npos; }

std::vector<uint8_t> sample_file() {
  WeightWriter w("test", "sample");
  REQUIRE(w.set("text2hoi.texthom.d_model", MetaValue::u32(512)));
  REQUIRE(w.set("text2hoi.dataset.flat_hand_mean", MetaValue::boolean(true)));
  REQUIRE(w.set("text2hoi.dataset.object_rotation", MetaValue::string("row")));
  REQUIRE(w.set("tokenizer.ggml.merges", MetaValue::array(MetaType::string, {MetaValue::string("t h"), MetaValue::string("th e</w>")})));
  REQUIRE(w.set("text2hoi.scale", MetaValue::f32(0.5f)));
  std::vector<float> a(6), b(99 * 5);
  for (size_t i = 0; i < a.size(); ++i) a[i] = float(i) - 2.5f;
  for (size_t i = 0; i < b.size(); ++i) b[i] = float(i) * 0.125f - 7.f;
  REQUIRE(w.add_tensor_f32("texthom.a", {2, 3}, a.data()));
  REQUIRE(w.add_tensor_f32("texthom.b", {5, 99}, b.data()));
  const uint16_t halves[3] = {0x3C00, 0xC000, 0x3800};  // 1, -2, 0.5
  REQUIRE(w.add_tensor_raw("clip.h", DType::f16, {3}, halves, sizeof halves));
  const int32_t faces[6] = {0, 1, 2, 2, 1, -3};
  REQUIRE(w.add_tensor_raw("hand.right.faces", DType::i32, {2, 3}, faces, sizeof faces));
  return w.to_bytes();
}

}  // namespace

TEST_CASE("a file written by WeightWriter reads back exactly, f32 in place") {
  const std::vector<uint8_t> bytes = sample_file();
  auto file = WeightFile::from_bytes(bytes.data(), bytes.size());
  REQUIRE_MESSAGE(file, file.status().message());
  CHECK(*file->get_string("general.architecture") == "text2hoi");
  CHECK(*file->get_int("text2hoi.texthom.d_model") == 512);
  CHECK(*file->get_bool("text2hoi.dataset.flat_hand_mean"));
  CHECK(*file->get_float("text2hoi.scale") == 0.5);
  CHECK(*file->get_float("text2hoi.texthom.d_model") == 512.0);
  CHECK(*file->get_strings("tokenizer.ggml.merges") == std::vector<std::string>{"t h", "th e</w>"});
  CHECK(file->has_stage("texthom"));
  CHECK(file->has_stage("hand.right"));
  CHECK_FALSE(file->has_stage("refiner"));
  CHECK_FALSE(file->has_stage("text"));  // a prefix of a stage name is not a stage

  auto a = file->tensor("texthom.a", {2, 3});
  REQUIRE(a);
  CHECK(a->data == reinterpret_cast<const float*>(file->find_tensor("texthom.a")->data));  // zero copy
  CHECK(a->data[5] == 2.5f);
  CHECK(file->find_tensor("texthom.b")->offset % 64 == 0);
  CHECK(file->tensor("texthom.b", {5, 99})->data[98] == 98 * 0.125f - 7.f);
  auto h = file->tensor("clip.h", {3});
  REQUIRE(h);
  CHECK(h->data[0] == 1.f);
  CHECK(h->data[1] == -2.f);
  CHECK(h->data[2] == 0.5f);
  CHECK(file->tensor("clip.h")->data == h->data);  // decoded once, then kept
  auto faces = file->int_tensor("hand.right.faces", {2, 3});
  REQUIRE(faces);
  CHECK((*faces)[5] == -3);
}

TEST_CASE("asking for the wrong thing names it") {
  const std::vector<uint8_t> bytes = sample_file();
  auto file = WeightFile::from_bytes(bytes.data(), bytes.size());
  REQUIRE(file);
  auto shape = file->tensor("texthom.a", {3, 2});
  CHECK(shape.status().message() == "tensor 'texthom.a' has shape [2, 3], expected [3, 2]");
  auto missing = file->tensor("texthom.nope", {1});
  CHECK(missing.status().code() == StatusCode::not_found);
  CHECK(contains(missing.status(), "'texthom.nope' is missing"));
  CHECK(contains(file->tensor("hand.right.faces").status(), "is I32, expected a float type"));
  CHECK(contains(file->int_tensor("texthom.a", {2, 3}).status(), "is F32, expected an integer type"));
  CHECK(contains(file->get_int("text2hoi.dataset.object_rotation").status(), "is string, expected an integer"));
  CHECK(contains(file->get_string("text2hoi.texthom.d_model").status(), "is u32, expected a string"));
  CHECK(file->get_bool("no.such.key").status().message() == "metadata key 'no.such.key' is missing");
  CHECK(contains(file->get_strings("text2hoi.scale").status(), "expected an array"));
}

TEST_CASE("the checksum catches every single-bit flip; structure checks alone never crash") {
  std::vector<uint8_t> bytes = sample_file();
  for (size_t pos = 0; pos < bytes.size(); ++pos) {
    for (int bit : {0, 7}) {
      bytes[pos] ^= uint8_t(1u << bit);
      REQUIRE_MESSAGE(!load_status(bytes).ok(), "flip at byte " << pos << " not detected");
      (void)load_status(bytes, /*verify=*/false);  // may or may not pass; must not crash
      bytes[pos] ^= uint8_t(1u << bit);
    }
  }
  CHECK(load_status(bytes).ok());
}

TEST_CASE("a file truncated at any offset is rejected, with or without the checksum") {
  const std::vector<uint8_t> bytes = sample_file();
  for (size_t len = 1; len < bytes.size(); ++len) {
    const std::vector<uint8_t> cut(bytes.begin(), bytes.begin() + long(len));
    const t2h::Status s = load_status(cut, /*verify=*/false);
    REQUIRE_MESSAGE(!s.ok(), "truncation to " << len << " bytes accepted");
    REQUIRE(!load_status(cut).ok());
  }
  CHECK(contains(load_status({0x47, 0x47}), "shorter than a GGUF header"));
  CHECK(WeightFile::from_bytes(nullptr, 0).status().code() == StatusCode::invalid_argument);
}

TEST_CASE("header damage: magic, GGUF version, declared counts") {
  CHECK(contains(load_status(RawGguf(0, 6, 3, 0x12345678u).required().finish()), "wrong magic"));
  auto v2 = load_status(RawGguf(0, 6, 2).required().finish());
  CHECK(contains(v2, "GGUF version 2 is not supported"));
  auto v4 = load_status(RawGguf(0, 6, 4).required().finish());
  CHECK(v4.code() == StatusCode::unsupported);
  CHECK(contains(load_status(RawGguf(0, uint64_t(1) << 60).required().finish()), "more than the file can hold"));
  CHECK(contains(load_status(RawGguf(uint64_t(1) << 40, 6).required().finish()), "more than the file can hold"));
}

TEST_CASE("metadata damage: required keys, types, sizes, duplicates") {
  auto newer = load_status(RawGguf(0, 6).required(2).finish());
  CHECK(newer.code() == StatusCode::unsupported);
  CHECK(contains(newer, "format version 2, newer than this library's version 1"));
  CHECK(contains(load_status(RawGguf(0, 6).required(1, "llama").finish()), "'llama', not 'text2hoi'"));
  CHECK(contains(load_status(RawGguf(0, 6).required(1, "text2hoi", 32).finish()), "general.alignment is 32"));
  CHECK(contains(load_status(RawGguf(0, 5).str("general.architecture", "text2hoi").u32("general.alignment", 64)
                                 .str("general.name", "x").checksum().str("text2hoi.model_kind", "t").finish()),
                 "'text2hoi.format_version' is missing"));
  CHECK(contains(load_status(RawGguf(0, 7).required().str("general.name", "again").finish()), "'general.name' appears twice"));
  CHECK(contains(load_status(RawGguf(0, 7).required().u32("x.bad", 0, 99).finish()), "unknown value type 99"));
  CHECK(contains(load_status(RawGguf(0, 7).required().u32("x.bool", 2, 7).finish()), "bool value 2"));

  RawGguf huge_string(0, 7);
  huge_string.required();
  huge_string.out.put_string("x.s");
  huge_string.out.put<uint32_t>(8);
  huge_string.out.put<uint64_t>(uint64_t(1) << 62);
  CHECK(contains(load_status(huge_string.finish()), "runs past the end"));

  RawGguf huge_array(0, 7);
  huge_array.required();
  huge_array.out.put_string("x.a");
  huge_array.out.put<uint32_t>(9);
  huge_array.out.put<uint32_t>(8);
  huge_array.out.put<uint64_t>(uint64_t(1) << 50);
  CHECK(contains(load_status(huge_array.finish()), "declares 1125899906842624 elements"));

  RawGguf nested(0, 7);
  nested.required();
  nested.out.put_string("x.nested");
  nested.out.put<uint32_t>(9);
  nested.out.put<uint32_t>(9);
  nested.out.put<uint64_t>(1);
  CHECK(contains(load_status(nested.finish()), "arrays of arrays"));
}

TEST_CASE("tensor table damage: dims, dtypes, offsets, overlaps") {
  auto one = [](std::vector<uint64_t> dims, uint32_t dtype, uint64_t offset, size_t data_bytes) {
    return load_status(RawGguf(1, 6).required().tensor("t.x", std::move(dims), dtype, offset).data(data_bytes).finish());
  };
  CHECK(one({4}, 0, 0, 16).ok());
  CHECK(contains(one({4}, 0, 0, 15), "runs past the end"));
  CHECK(contains(one({4}, 0, 8, 64), "offset 8 is not a multiple of 64"));
  CHECK(contains(one({4}, 0, uint64_t(1) << 62, 16), "runs past the end"));
  CHECK(contains(one({4}, 77, 0, 16), "unknown dtype 77"));
  CHECK(contains(one({4, 0}, 0, 0, 16), "impossible dimension 0"));
  CHECK(contains(one({1, 1, 1, 1, 1}, 0, 0, 16), "has 5 dimensions"));
  CHECK(contains(one({}, 0, 0, 16), "has 0 dimensions"));
  CHECK(contains(one({uint64_t(1) << 32, uint64_t(1) << 32}, 0, 0, 16), "impossible dimension"));
  CHECK(contains(one({16}, 8, 0, 64), "not a multiple of 32"));
  CHECK(one({32}, 8, 0, 34).ok());

  auto two = [](uint64_t second_offset) {
    return load_status(RawGguf(2, 6).required().tensor("t.a", {32}, 0, 0).tensor("t.b", {4}, 0, second_offset).data(256).finish());
  };
  CHECK(two(128).ok());
  CHECK(contains(two(64), "tensor 't.b': overlaps tensor 't.a'"));
  CHECK(contains(two(0), "overlaps"));
  CHECK(contains(load_status(RawGguf(2, 6).required().tensor("t.a", {4}, 0, 0).tensor("t.a", {4}, 0, 64).data(128).finish()),
                 "'t.a' appears twice"));
}

TEST_CASE("the writer refuses bad input and never leaves a half-written file") {
  WeightWriter w("test", "w");
  CHECK(contains(w.set("general.alignment", MetaValue::u32(32)), "written by the writer itself"));
  CHECK(w.set("a.b", MetaValue::u32(1)));
  CHECK(contains(w.set("a.b", MetaValue::u32(2)), "set twice"));
  const float v[4] = {1, 2, 3, 4};
  CHECK(contains(w.add_tensor_f32("t.z", {0, 4}, v), "non-positive dimension"));
  CHECK(contains(w.add_tensor_raw("t.q", DType::q8_0, {4}, v, 16), "multiple of 32"));
  CHECK(contains(w.add_tensor_raw("t.r", DType::f16, {4}, v, 16), "16 bytes do not match F16 [4]"));
  CHECK(w.add_tensor_f32("t.ok", {4}, v));
  CHECK(contains(w.add_tensor_f32("t.ok", {4}, v), "added twice"));

  const std::string path = std::string(T2H_FIXTURE_DIR) + "/writer_test.t2h.gguf";
  std::remove(path.c_str());
  REQUIRE(w.write(path, false));
  auto file = WeightFile::open(path);
  REQUIRE_MESSAGE(file, file.status().message());
  CHECK(file->tensor("t.ok", {4})->data[3] == 4.f);
  const auto refused = w.write(path, false);
  CHECK(contains(refused, "exists"));
  CHECK(w.write(path, true));
  CHECK(contains(WeightFile::open(path + ".missing").status(), "cannot open"));
  CHECK(contains(WeightFile::open(T2H_FIXTURE_DIR).status(), "not a regular file"));
  CHECK(contains(WeightFile::open(std::string(T2H_SOURCE_DIR) + "/CMakeLists.txt").status(), "CMakeLists.txt': not a GGUF weight file"));
}

TEST_CASE("a format version of 0, an empty file, a buffer at an odd address") {
  CHECK(contains(load_status(RawGguf(0, 6).required(0).finish()), "is not valid"));
  const std::string empty = std::string(T2H_FIXTURE_DIR) + "/empty.t2h.gguf";
  { std::ofstream(empty, std::ios::binary | std::ios::trunc); }
  CHECK(contains(WeightFile::open(empty).status(), "is empty"));
  // A caller's buffer need not be aligned: tensors read through it give the same values.
  const std::vector<uint8_t> bytes = sample_file();
  std::vector<uint8_t> shifted(bytes.size() + 1);
  std::copy(bytes.begin(), bytes.end(), shifted.begin() + 1);
  auto aligned = WeightFile::from_bytes(bytes.data(), bytes.size());
  auto odd = WeightFile::from_bytes(shifted.data() + 1, bytes.size());
  REQUIRE_MESSAGE(odd, odd.status().message());
  REQUIRE(aligned);
  for (const char* name : {"texthom.a", "texthom.b", "clip.h"}) {
    auto x = aligned->tensor(name), y = odd->tensor(name);
    REQUIRE_MESSAGE(y, y.status().message());
    CHECK(std::vector<float>(x->data, x->data + x->numel()) == std::vector<float>(y->data, y->data + y->numel()));
  }
}

TEST_CASE("a write that fails leaves what was at the path, and no temporary file") {
  // The target is a directory: the rename fails after the temporary file was written.
  const std::string dir = std::string(T2H_FIXTURE_DIR) + "/write_fails";
  const std::string target = dir + "/model.t2h.gguf";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(target + "/inside");
  WeightWriter w("test", "w");
  const float v[4] = {1, 2, 3, 4};
  REQUIRE(w.add_tensor_f32("t.ok", {4}, v));
  CHECK_FALSE(w.write(target, /*overwrite=*/true));
  CHECK(std::filesystem::is_directory(target + "/inside"));
  size_t entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) entries += e.path().filename() != "model.t2h.gguf";
  CHECK_MESSAGE(entries == 0, "a temporary file was left in " << dir);
}

TEST_SUITE("roundtrip") {
  // The fixture formula is documented in weights_tools/tests/roundtrip.py.
  TEST_CASE("C++ reads the Python-written file bit-exactly, then writes it back for Python to check") {
    const std::string dir = T2H_FIXTURE_DIR;
    auto a = WeightFile::open(dir + "/roundtrip_a.t2h.gguf");
    REQUIRE_MESSAGE(a, a.status().message());
    CHECK(*a->get_int("test.u8") == 200);
    CHECK(*a->get_int("test.i8") == -100);
    CHECK(*a->get_int("test.u16") == 60000);
    CHECK(*a->get_int("test.i16") == -30000);
    CHECK(*a->get_int("test.u32") == 4000000000LL);
    CHECK(*a->get_int("test.i32") == -2000000000LL);
    CHECK(a->find_meta("test.u64")->u == (uint64_t(1) << 63) + 5);
    CHECK(contains(a->get_int("test.u64").status(), "out of range"));
    CHECK(*a->get_int("test.i64") == -(int64_t(1) << 62));
    CHECK(*a->get_float("test.f32") == double(0.1f));
    CHECK(*a->get_float("test.f64") == 0.1);
    CHECK(*a->get_bool("test.bool"));
    CHECK(*a->get_string("test.string") == "h\xc3\xa9llo \xe2\x9c\x8b text2hoi");
    CHECK(*a->get_strings("test.strings") == std::vector<std::string>{"a b", "</w>", "", "\xc3\xbc"});
    CHECK(*a->get_ints("test.ints") == std::vector<int64_t>{1, -2, 3});
    CHECK(*a->get_floats("test.floats") == std::vector<double>{0.5, -1.25});

    auto formula = [](const t2h::TensorView& t) {
      for (int64_t i = 0; i < t.numel(); ++i)
        if (t.data[i] != float(i) * 0.25f - 1.f) return false;
      return true;
    };
    CHECK(formula(*a->tensor("t.f32", {3, 5})));
    CHECK(formula(*a->tensor("t.f16", {2, 3, 4})));
    CHECK(formula(*a->tensor("t.bf16", {7})));
    auto q = a->tensor("t.q8_0", {2, 64});
    REQUIRE(q);
    // Half a quantisation step (max|x|/127 / 2) plus the f16 rounding of the scale
    // (2^-11 relative, times |q| <= 127 steps).
    const double q8_tolerance = 0.5 / 127 + std::ldexp(1.0, -11);
    for (int64_t i = 0; i < 128; ++i) CHECK(std::fabs(q->data[i] - std::sin(double(i) * 0.1)) <= q8_tolerance);
    CHECK(*a->int_tensor("t.i32", {4}) == std::vector<int64_t>{0, -1, 2, -3});
    CHECK(a->tensor("t.scalar1", {1})->data[0] == 42.f);

    // Write everything back through the C++ writer.
    WeightWriter b(*a->get_string("text2hoi.model_kind"), *a->get_string("general.name"));
    const std::vector<std::string> writer_owned = {
        "general.architecture", "general.alignment", "general.name", "text2hoi.format_version", "text2hoi.checksum.crc32",
        "text2hoi.model_kind", "text2hoi.provenance.tool", "text2hoi.provenance.tool_version", "text2hoi.provenance.date"};
    for (const t2h::MetaEntry& e : a->metadata())
      if (std::find(writer_owned.begin(), writer_owned.end(), e.key) == writer_owned.end()) REQUIRE(b.set(e.key, e.value));
    for (const t2h::TensorInfo& t : a->tensors()) REQUIRE(b.add_tensor_raw(t.name, t.dtype, t.shape, t.data, t.nbytes));
    REQUIRE(b.write(dir + "/roundtrip_b.t2h.gguf", /*overwrite=*/true));
  }
}
