// tokenizer.hpp against the Python reference (weights_tools/reference/clip_tokenizer.py,
// via weights_tools/tests/parity_tokenizer.py): identical ids on the corpus with CLIP's real
// vocabulary and with a synthetic one, plus bad input and load errors.
#include <doctest/doctest.h>

#include <text2hoi/tokenizer.hpp>
#include <text2hoi/weights.hpp>

#include <chrono>
#include <cstdio>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace {

const t2h::WeightFile& fixture(const char* name) {
  static t2h::Result<t2h::WeightFile> real = t2h::WeightFile::open(std::string(T2H_FIXTURE_DIR) + "/tokenizer.t2h.gguf");
  static t2h::Result<t2h::WeightFile> synth = t2h::WeightFile::open(std::string(T2H_FIXTURE_DIR) + "/tokenizer_synthetic.t2h.gguf");
  const t2h::Result<t2h::WeightFile>& f = std::string(name) == "real" ? real : synth;
  REQUIRE_MESSAGE(f, f.status().message());
  return *f;
}

std::vector<std::string> strings(const t2h::WeightFile& f, const std::string& key) {
  auto v = f.get_strings(key);
  REQUIRE_MESSAGE(v, v.status().message());
  return *v;
}

// Row i of a ragged "<name>.ids" / "<name>.offsets" pair.
struct Ragged {
  std::vector<int64_t> ids, offsets;
  Ragged(const t2h::WeightFile& f, const std::string& name) {
    const t2h::TensorInfo* o = f.find_tensor(name + ".offsets");
    const t2h::TensorInfo* i = f.find_tensor(name + ".ids");
    REQUIRE((o && i));
    offsets = *f.int_tensor(name + ".offsets", o->shape);
    ids = *f.int_tensor(name + ".ids", i->shape);
  }
  std::vector<int32_t> row(size_t r) const { return std::vector<int32_t>(ids.begin() + offsets[r], ids.begin() + offsets[r + 1]); }
};

std::string shown(const std::string& s) {
  std::string out;
  for (unsigned char c : s.substr(0, 60)) {
    char buf[8];
    if (c >= 0x20 && c < 0x7F) out += char(c); else { std::snprintf(buf, sizeof buf, "\\x%02X", c); out += buf; }
  }
  return out;
}

// Every text of a fixture: encode, tokenize(77) and the release layout match Python.
void check_corpus(const char* name, bool raw) {
  const t2h::WeightFile& f = fixture(name);
  auto tok = t2h::Tokenizer::load(f);
  REQUIRE_MESSAGE(tok, tok.status().message());
  t2h::TokenizerOptions no_ftfy;
  no_ftfy.ftfy_subset = false;
  auto tok_raw = t2h::Tokenizer::load(f, no_ftfy);
  REQUIRE(tok_raw);
  const std::vector<std::string> texts = strings(f, "case.texts");
  const Ragged enc(f, "case.encode");
  std::vector<std::string> clean;
  if (raw) clean = strings(f, "case.clean");
  std::optional<Ragged> enc_raw;
  if (raw) enc_raw.emplace(f, "case.encode_raw");
  const std::vector<int64_t> t77 = *f.int_tensor("case.tokenize77", {int64_t(texts.size()), 77});
  const std::vector<int64_t> rel = *f.int_tensor("case.release", {int64_t(texts.size()), 77});
  size_t mismatches = 0, ids = 0;
  for (size_t i = 0; i < texts.size(); ++i) {
    auto e = tok->encode(texts[i]);
    REQUIRE_MESSAGE(e, e.status().message());
    ids += e->size();
    bool same = *e == enc.row(i);
    auto a = tok->tokenize(texts[i], 77);
    auto b = tok->tokenize(texts[i], 22, 77);
    REQUIRE((a && b));
    same = same && std::vector<int64_t>(a->begin(), a->end()) == std::vector<int64_t>(t77.begin() + int64_t(i) * 77, t77.begin() + int64_t(i + 1) * 77);
    same = same && std::vector<int64_t>(b->begin(), b->end()) == std::vector<int64_t>(rel.begin() + int64_t(i) * 77, rel.begin() + int64_t(i + 1) * 77);
    if (raw) {
      auto c = t2h::Tokenizer::clean(texts[i]);
      REQUIRE(c);
      same = same && *c == clean[i] && *tok_raw->encode(texts[i]) == enc_raw->row(i);
    }
    if (!same && mismatches++ < 10) FAIL_CHECK("text " << i << " '" << shown(texts[i]) << "' differs from the Python reference");
  }
  std::printf("  %s vocabulary (%lld tokens): %zu texts, %zu ids, %zu mismatches\n", name, static_cast<long long>(tok->vocab_size()),
              texts.size(), ids, mismatches);
  CHECK(mismatches == 0);
}

// A vocabulary over the byte alphabet alone (no merges): each byte is one token.
t2h::Tokenizer bytes_only(std::vector<std::string> extra_merges = {}) {
  std::vector<std::string> tokens;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<std::string> printable, rest;
    for (unsigned b = 0; b < 256; ++b) {
      std::string s;
      t2h::detail::append_utf8(t2h::detail::byte_char(b), s);
      if (pass) s += "</w>";
      (t2h::detail::byte_char(b) == b ? printable : rest).push_back(s);
    }
    tokens.insert(tokens.end(), printable.begin(), printable.end());
    tokens.insert(tokens.end(), rest.begin(), rest.end());
  }
  for (const std::string& m : extra_merges) tokens.push_back(m.substr(0, m.find(' ')) + m.substr(m.find(' ') + 1));
  tokens.push_back("<|startoftext|>");
  tokens.push_back("<|endoftext|>");
  auto t = t2h::Tokenizer::from_vocab(tokens, extra_merges);
  REQUIRE_MESSAGE(t, t.status().message());
  return *t;
}

}  // namespace

TEST_CASE("tokenizer: CLIP's vocabulary, identical ids to the Python reference") { check_corpus("real", true); }

TEST_CASE("tokenizer: synthetic vocabulary (rank inversions, repeated merges), identical ids") { check_corpus("synthetic", false); }

TEST_CASE("tokenizer: known CLIP ids and the release layout") {
  auto tok = t2h::Tokenizer::load(fixture("real"));
  REQUIRE(tok);
  CHECK(tok->vocab_size() == 49408);
  CHECK(tok->start_id() == 49406);
  CHECK(tok->end_id() == 49407);
  const std::vector<int32_t> dog = {49406, 320, 1125, 539, 320, 1929, 49407};
  auto ids = tok->tokenize("a photo of a dog", 7);
  REQUIRE(ids);
  CHECK(*ids == dog);
  // Empty text: start, end, zeros.
  auto empty = tok->tokenize("", 22, 77);
  REQUIRE(empty);
  CHECK(empty->size() == 77);
  CHECK((*empty)[0] == 49406);
  CHECK((*empty)[1] == 49407);
  CHECK((*empty)[2] == 0);
  // Truncation keeps 20 text tokens and forces the last of 22 to the end token.
  auto longer = tok->tokenize("one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen "
                              "sixteen seventeen eighteen nineteen twenty twentyone twentytwo", 22, 77);
  REQUIRE(longer);
  CHECK((*longer)[21] == 49407);
  CHECK((*longer)[22] == 0);
}

TEST_CASE("tokenizer: bad input gives a Status, never a crash") {
  const t2h::Tokenizer tok = bytes_only();
  for (const char* bad : {"\xC0\x80", "\xED\xA0\x80", "\xF4\x90\x80\x80", "ok \xE2\x82", "\x80", "\xFF", "a\xC3"}) {
    auto r = tok.encode(bad);
    REQUIRE_FALSE(r);
    CHECK(r.status().code() == t2h::StatusCode::invalid_argument);
    CHECK(r.status().message().find("not valid UTF-8") != std::string::npos);
  }
  CHECK_FALSE(tok.tokenize("x", 1));
  CHECK_FALSE(tok.tokenize("x", 5, -1));
  // Embedded NUL and other controls are defined: ftfy's subset removes them.
  auto nul = tok.encode(std::string("a\0b", 3));
  REQUIRE(nul);
  CHECK(nul->size() == 2);
}

TEST_CASE("tokenizer: huge inputs take near-linear time and decode back to their bytes") {
  const t2h::Tokenizer tok = bytes_only({"a b", "ab ab", "abab abab", "c d</w>"});
  std::mt19937 rng(5);
  std::string word;
  for (int i = 0; i < 1000000; ++i) word += "abcd"[rng() % 4];
  const auto t0 = std::chrono::steady_clock::now();
  auto ids = tok.encode(word);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  REQUIRE(ids);
  std::string back;
  for (int32_t id : *ids) back += tok.token(id);
  CHECK(back == word + "</w>");
  std::printf("  1M-letter word: %zu tokens in %.3f s\n", ids->size(), seconds);
  CHECK(seconds < 10);
  // encode's limit stops early and tokenize cuts there.
  auto few = tok.encode(word + " x y z", 3);
  REQUIRE(few);
  CHECK(few->size() == 3);
  std::string emoji;
  for (int i = 0; i < 100000; ++i) emoji += "\xF0\x9F\x8D\x8E";
  auto e = tok.encode(emoji);
  REQUIRE(e);
  CHECK(e->size() == 400000);

  // Worst cases of the cleanup steps: long runs of marks (NFC ordering), nested and
  // unterminated entities, sigma next to case-ignorable characters.
  std::string marks = "a", amps = "&", sigmas, names = "&";
  for (int i = 0; i < 50000; ++i) marks += "\xCC\x81\xCC\xA3";
  for (int i = 0; i < 25000; ++i) amps += "amp;";
  for (int i = 0; i < 50000; ++i) sigmas += "\xCE\xA3'";
  names += std::string(100000, 'a');
  for (const std::string* text : {&marks, &amps, &sigmas, &names}) {
    const auto start = std::chrono::steady_clock::now();
    auto r = tok.encode(*text);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    REQUIRE(r);
    CHECK(s < 5);
  }
}

TEST_CASE("tokenizer: load errors name what is wrong") {
  std::vector<std::string> tokens = {"a", "b"};
  auto r = t2h::Tokenizer::from_vocab(tokens, {});
  REQUIRE_FALSE(r);
  CHECK(r.status().message().find("byte-alphabet") != std::string::npos);

  const t2h::Tokenizer ok = bytes_only();
  std::vector<std::string> vocab;
  for (int32_t i = 0; i < ok.vocab_size(); ++i) vocab.push_back(ok.token(i));
  for (const char* merge : {"ab", " a", "a ", "a b c"}) {
    auto m = t2h::Tokenizer::from_vocab(vocab, {merge});
    REQUIRE_FALSE(m);
    CHECK(m.status().message().find("is not of the form") != std::string::npos);
  }
  auto unknown = t2h::Tokenizer::from_vocab(vocab, {"a b"});  // "ab" is not a token
  REQUIRE_FALSE(unknown);
  CHECK(unknown.status().message().find("not a token") != std::string::npos);
  std::vector<std::string> no_special(vocab.begin(), vocab.end() - 2);
  auto special = t2h::Tokenizer::from_vocab(no_special, {});
  REQUIRE_FALSE(special);
  CHECK(special.status().message().find("special tokens") != std::string::npos);

  t2h::WeightWriter w("test", "tokenizer errors");
  REQUIRE(w.set("tokenizer.ggml.model", t2h::MetaValue::string("gpt2")));
  auto bytes = w.to_bytes();
  auto file = t2h::WeightFile::from_bytes(bytes.data(), bytes.size());
  REQUIRE(file);
  auto wrong = t2h::Tokenizer::load(*file);
  REQUIRE_FALSE(wrong);
  CHECK(wrong.status().code() == t2h::StatusCode::unsupported);
  t2h::WeightWriter empty("test", "no tokenizer");
  auto bytes2 = empty.to_bytes();
  auto file2 = t2h::WeightFile::from_bytes(bytes2.data(), bytes2.size());
  REQUIRE(file2);
  auto missing = t2h::Tokenizer::load(*file2);
  REQUIRE_FALSE(missing);
  CHECK(missing.status().message().find("tokenizer.ggml.model") != std::string::npos);
}

TEST_CASE("tokenizer: a long text is read in pieces with the ids of the whole, and a 100 k character prompt is fast") {
  auto tok = t2h::Tokenizer::load(fixture("real"));
  REQUIRE(tok);
  // The corpus texts joined by spaces, many times over (pieces end at spaces inside the
  // texts too): the ids are those of the texts one by one.
  const std::vector<std::string> texts = strings(fixture("real"), "case.texts");
  std::string joined;
  std::vector<int32_t> expected;
  for (int round = 0; round < 4; ++round)
    for (const std::string& text : texts) {
      joined += text + " ";
      auto e = tok->encode(text);
      REQUIRE(e);
      expected.insert(expected.end(), e->begin(), e->end());
    }
  REQUIRE(joined.size() > 20000);
  auto all = tok->encode(joined);
  REQUIRE_MESSAGE(all, all.status().message());
  CHECK(*all == expected);
  auto first = tok->encode(joined, 1000);
  REQUIRE(first);
  CHECK(*first == std::vector<int32_t>(expected.begin(), expected.begin() + 1000));

  // 100 k characters of words, of one word, of emoji, of entities: well under a second
  // each (a 100 k input took 19 s in the fuzzer's build before), invalid UTF-8 at the end
  // still found.
  std::string words, emoji, entities;
  while (words.size() < 100000) words += "pick up the mug and pour the water ";
  while (emoji.size() < 100000) emoji += "\xF0\x9F\xAB\x96 ";
  while (entities.size() < 100000) entities += "&amp;lt;&#x41; ";
  for (const std::string& text : {words, std::string(100000, 'a'), emoji, entities}) {
    const auto start = std::chrono::steady_clock::now();
    auto ids = tok->tokenize(text, 22, 77);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    REQUIRE(ids);
    CHECK(s < 1.0);
    CHECK_FALSE(tok->tokenize(text + "\xFF", 22, 77));
  }
}

TEST_CASE("tokenizer: the report names the words cut at the context and counts the known ones") {
  auto tok = t2h::Tokenizer::load(fixture("real"));
  REQUIRE(tok);
  const std::string head = "Pick up the mug with your right hand, lift it to your mouth, drink from it, and then";
  t2h::TokenizeReport a, b, c;
  auto ia = tok->tokenize(head + " put it down.", 22, 77, &a);
  auto ib = tok->tokenize(head + " pass it to the left hand with both hands.", 22, 77, &b);
  REQUIRE((ia && ib));
  CHECK(*ia == *ib);  // the release's context: the ends never reach the model
  CHECK(a.dropped.find("put it down.") != std::string::npos);
  CHECK(b.dropped.find("pass it to the left hand with both hands.") != std::string::npos);
  CHECK(a.known_words >= 10);
  auto ic = tok->tokenize("Pick up the mug.", 22, 77, &c);
  REQUIRE(ic);
  CHECK(c.dropped.empty());
  CHECK(c.known_words == 4);
  // A long tail is shortened; a text of 20 tokens exactly drops nothing.
  t2h::TokenizeReport d;
  REQUIRE(tok->tokenize(head + " " + std::string(5000, 'x') + " y", 22, 77, &d));
  CHECK(d.dropped.size() <= t2h::TokenizeReport::dropped_limit + 3);
  CHECK(d.dropped.substr(d.dropped.size() - 3) == "\xE2\x80\xA6");
  std::string twenty;
  for (int i = 0; i < 20; ++i) twenty += "mug ";
  REQUIRE(tok->tokenize(twenty, 22, 77, &d));
  CHECK(d.dropped.empty());
  REQUIRE(tok->tokenize(twenty + "cup", 22, 77, &d));
  CHECK(d.dropped == "cup");
  // No word the vocabulary knows: emoji, symbols, control characters.
  for (const char* text : {"\xF0\x9F\xAB\x96 \xE2\x98\x95 \xF0\x9F\x99\x8C", "!!! ???", "\x01\x02\x1b[1m", "123"}) {
    t2h::TokenizeReport r;
    REQUIRE(tok->tokenize(text, 22, 77, &r));
    CHECK_MESSAGE(r.known_words == 0, shown(text));
  }
  CHECK(t2h::Tokenizer::blank(""));
  CHECK(t2h::Tokenizer::blank(" \t\n\xE3\x80\x80"));  // U+3000 is whitespace too
  CHECK_FALSE(t2h::Tokenizer::blank("\x01"));
  CHECK_FALSE(t2h::Tokenizer::blank(" a "));
  CHECK_FALSE(t2h::Tokenizer::blank("\xFF"));
}
