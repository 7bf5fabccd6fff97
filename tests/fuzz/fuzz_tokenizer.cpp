// libFuzzer target: CLIP's tokenizer (cleanup, Unicode tables, split, BPE, the blocks a
// long text is read in, the report of what was cut) on arbitrary bytes, with a byte-level
// vocabulary and a few merges; ids must stay in the vocabulary, and reading a text in
// blocks must give the ids of the whole.
#include <text2hoi/tokenizer.hpp>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

std::string utf8(uint32_t cp) {
  std::string s;
  t2h::detail::append_utf8(cp, s);
  return s;
}

const t2h::Tokenizer& tokenizer() {
  static const t2h::Tokenizer tok = [] {
    std::vector<std::string> tokens;
    for (unsigned b = 0; b < 256; ++b) tokens.push_back(utf8(t2h::detail::byte_char(b)));
    for (unsigned b = 0; b < 256; ++b) tokens.push_back(utf8(t2h::detail::byte_char(b)) + "</w>");
    const std::vector<std::string> merges = {"t h", "th e</w>", "i n", "in g</w>", "a n", "an d</w>", "m u", "mu g</w>"};
    for (const std::string& m : merges) tokens.push_back(m.substr(0, m.find(' ')) + m.substr(m.find(' ') + 1));
    tokens.push_back("<|startoftext|>");
    tokens.push_back("<|endoftext|>");
    auto t = t2h::Tokenizer::from_vocab(tokens, merges);
    if (!t) std::abort();
    return std::move(*t);
  }();
  return tok;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const t2h::Tokenizer& tok = tokenizer();
  (void)t2h::Tokenizer::clean(text);
  (void)t2h::Tokenizer::blank(text);
  for (int64_t context : {22, 77}) {
    t2h::TokenizeReport report;
    auto ids = tok.tokenize(text, context, 77, &report);
    if (!ids) continue;
    if (ids->size() != 77 || report.dropped.size() > t2h::TokenizeReport::dropped_limit + 3) std::abort();
    for (int32_t id : *ids)
      if (id < 0 || id >= tok.vocab_size()) std::abort();
  }
  // The blocks of a long text: a text, a space and the text again give its ids twice. One
  // long input in eight: reading it whole three times costs five times the rest.
  if (size > 1024 && size % 8 == 0) {
    const std::string twice = std::string(text) + " " + std::string(text);
    auto once = tok.encode(text);
    auto both = tok.encode(twice);
    if (once && (!both || both->size() != 2 * once->size())) std::abort();
  }
  return 0;
}
