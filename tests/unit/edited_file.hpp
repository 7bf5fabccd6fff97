// Test helper: what a stage's load() says about a copy of a weight file with one tensor
// left out or rewritten and/or some metadata removed or replaced (the bad-input tests of
// the stages).
#pragma once

#include <doctest/doctest.h>

#include <text2hoi/weights.hpp>

#include <functional>
#include <string>
#include <vector>

namespace t2h_test {

struct FileEdit {
  std::string drop_tensor;                // "" keeps every tensor
  std::vector<std::string> drop_meta;     // keys to leave out
  std::vector<t2h::MetaEntry> set_meta;   // keys to add or replace
  // A tensor whose bytes replace the named one's (same dtype and shape): changed(bytes).
  std::string change_tensor = {};
  std::function<void(std::vector<uint8_t>&)> changed = {};
};

inline std::vector<uint8_t> edited_bytes(const t2h::WeightFile& src, const FileEdit& edit) {
  t2h::WeightWriter out("test", "edited copy");
  auto listed = [](const std::vector<std::string>& keys, const std::string& k) {
    for (const std::string& x : keys)
      if (x == k) return true;
    return false;
  };
  std::vector<std::string> replaced;
  for (const t2h::MetaEntry& e : edit.set_meta) replaced.push_back(e.key);
  for (const t2h::MetaEntry& e : src.metadata()) {
    const bool owned = e.key.rfind("general.", 0) == 0 || e.key.rfind("text2hoi.provenance.", 0) == 0 ||
                       e.key == "text2hoi.format_version" || e.key == "text2hoi.model_kind" || e.key == "text2hoi.checksum.crc32";
    if (!owned && !listed(edit.drop_meta, e.key) && !listed(replaced, e.key)) REQUIRE(out.set(e.key, e.value));
  }
  for (const t2h::MetaEntry& e : edit.set_meta) REQUIRE(out.set(e.key, e.value));
  for (const t2h::TensorInfo& t : src.tensors()) {
    if (t.name == edit.drop_tensor) continue;
    std::vector<uint8_t> data(t.data, t.data + t.nbytes);
    if (t.name == edit.change_tensor) edit.changed(data);
    REQUIRE(out.add_tensor_raw(t.name, t.dtype, t.shape, data.data(), data.size()));
  }
  return out.to_bytes();
}

// load(file) returns a Result<Stage>; this returns its Status.
template <class Load>
t2h::Status load_edited(const t2h::WeightFile& src, const FileEdit& edit, Load load) {
  const std::vector<uint8_t> bytes = edited_bytes(src, edit);
  t2h::Result<t2h::WeightFile> file = t2h::WeightFile::from_bytes(bytes.data(), bytes.size());
  REQUIRE_MESSAGE(file, file.status().message());
  return load(*file).status();
}

}  // namespace t2h_test
