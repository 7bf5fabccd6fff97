// text2hoi/detail/json_reader.hpp — a small, strict JSON parser (RFC 8259) for the glTF
// reader: the whole document into a tree of values, with limits on depth and size so
// hostile input cannot exhaust the stack or memory. Errors name the byte offset.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "../status.hpp"

namespace t2h {
namespace detail {

struct JsonValue {
  enum class Type { null, boolean, number, string, array, object };
  Type type = Type::null;
  bool boolean = false;
  double number = 0;
  std::string string;
  std::vector<JsonValue> items;                            // array
  std::vector<std::pair<std::string, JsonValue>> members;  // object, in document order

  bool is_object() const { return type == Type::object; }
  bool is_array() const { return type == Type::array; }
  bool is_number() const { return type == Type::number; }
  // The member `key` of an object (the first, if repeated), or null.
  const JsonValue* find(const std::string& key) const {
    for (const auto& m : members)
      if (m.first == key) return &m.second;
    return nullptr;
  }
};

constexpr int max_json_depth = 64;

class JsonParser {
 public:
  JsonParser(const char* data, size_t size) : p_(data), begin_(data), end_(data + size) {}

  Result<JsonValue> parse() {
    JsonValue v;
    if (Status s = value(v, 0); !s) return s;
    skip_space();
    if (p_ != end_) return error("unexpected characters after the document");
    return v;
  }

 private:
  Status error(const std::string& why) const {
    return Status(StatusCode::format_error, "JSON at byte " + std::to_string(p_ - begin_) + ": " + why);
  }
  void skip_space() {
    while (p_ != end_ && (*p_ == ' ' || *p_ == '\t' || *p_ == '\n' || *p_ == '\r')) ++p_;
  }
  bool literal(const char* word) {
    const char* q = p_;
    for (; *word; ++word, ++q)
      if (q == end_ || *q != *word) return false;
    p_ = q;
    return true;
  }

  Status value(JsonValue& out, int depth) {
    if (depth > max_json_depth) return error("nested deeper than " + std::to_string(max_json_depth) + " levels");
    skip_space();
    if (p_ == end_) return error("unexpected end of input");
    switch (*p_) {
      case '{': return object(out, depth);
      case '[': return array(out, depth);
      case '"': out.type = JsonValue::Type::string; return string(out.string);
      case 't':
      case 'f':
        out.type = JsonValue::Type::boolean;
        out.boolean = *p_ == 't';
        return literal(out.boolean ? "true" : "false") ? ok_status() : error("bad literal");
      case 'n': return literal("null") ? ok_status() : error("bad literal");
      default: out.type = JsonValue::Type::number; return number(out.number);
    }
  }

  Status object(JsonValue& out, int depth) {
    out.type = JsonValue::Type::object;
    ++p_;
    skip_space();
    if (p_ != end_ && *p_ == '}') return ++p_, ok_status();
    while (true) {
      skip_space();
      if (p_ == end_ || *p_ != '"') return error("expected a member name");
      std::pair<std::string, JsonValue> member;
      if (Status s = string(member.first); !s) return s;
      skip_space();
      if (p_ == end_ || *p_ != ':') return error("expected ':'");
      ++p_;
      if (Status s = value(member.second, depth + 1); !s) return s;
      out.members.push_back(std::move(member));
      skip_space();
      if (p_ != end_ && *p_ == ',') { ++p_; continue; }
      if (p_ != end_ && *p_ == '}') return ++p_, ok_status();
      return error("expected ',' or '}'");
    }
  }

  Status array(JsonValue& out, int depth) {
    out.type = JsonValue::Type::array;
    ++p_;
    skip_space();
    if (p_ != end_ && *p_ == ']') return ++p_, ok_status();
    while (true) {
      out.items.emplace_back();
      if (Status s = value(out.items.back(), depth + 1); !s) return s;
      skip_space();
      if (p_ != end_ && *p_ == ',') { ++p_; continue; }
      if (p_ != end_ && *p_ == ']') return ++p_, ok_status();
      return error("expected ',' or ']'");
    }
  }

  bool hex4(uint32_t& out) {
    out = 0;
    for (int i = 0; i < 4; ++i, ++p_) {
      if (p_ == end_) return false;
      const char c = *p_;
      const uint32_t d = c >= '0' && c <= '9' ? uint32_t(c - '0') : c >= 'a' && c <= 'f' ? uint32_t(c - 'a' + 10) : c >= 'A' && c <= 'F' ? uint32_t(c - 'A' + 10) : 16;
      if (d == 16) return false;
      out = out * 16 + d;
    }
    return true;
  }

  static void append_utf8(std::string& s, uint32_t c) {
    if (c < 0x80) {
      s += char(c);
    } else if (c < 0x800) {
      s += char(0xC0 | (c >> 6)), s += char(0x80 | (c & 0x3F));
    } else if (c < 0x10000) {
      s += char(0xE0 | (c >> 12)), s += char(0x80 | ((c >> 6) & 0x3F)), s += char(0x80 | (c & 0x3F));
    } else {
      s += char(0xF0 | (c >> 18)), s += char(0x80 | ((c >> 12) & 0x3F)), s += char(0x80 | ((c >> 6) & 0x3F)), s += char(0x80 | (c & 0x3F));
    }
  }

  Status string(std::string& out) {
    ++p_;  // the opening quote
    while (true) {
      if (p_ == end_) return error("unterminated string");
      const unsigned char c = static_cast<unsigned char>(*p_);
      if (c == '"') return ++p_, ok_status();
      if (c < 0x20) return error("control character in a string");
      if (c != '\\') {
        out += char(c), ++p_;
        continue;
      }
      if (++p_ == end_) return error("unterminated escape");
      const char e = *p_++;
      switch (e) {
        case '"': out += '"'; break;
        case '\\': out += '\\'; break;
        case '/': out += '/'; break;
        case 'b': out += '\b'; break;
        case 'f': out += '\f'; break;
        case 'n': out += '\n'; break;
        case 'r': out += '\r'; break;
        case 't': out += '\t'; break;
        case 'u': {
          uint32_t code = 0;
          if (!hex4(code)) return error("bad \\u escape");
          if (code >= 0xD800 && code < 0xDC00) {  // a surrogate pair
            uint32_t low = 0;
            if (end_ - p_ < 2 || p_[0] != '\\' || p_[1] != 'u') return error("unpaired surrogate");
            p_ += 2;
            if (!hex4(low) || low < 0xDC00 || low >= 0xE000) return error("unpaired surrogate");
            code = 0x10000 + ((code - 0xD800) << 10) + (low - 0xDC00);
          } else if (code >= 0xDC00 && code < 0xE000) {
            return error("unpaired surrogate");
          }
          append_utf8(out, code);
          break;
        }
        default: return error("bad escape");
      }
    }
  }

  Status number(double& out) {
    const char* start = p_;
    auto digits = [&]() {
      const char* d = p_;
      while (p_ != end_ && *p_ >= '0' && *p_ <= '9') ++p_;
      return p_ != d;
    };
    if (p_ != end_ && *p_ == '-') ++p_;
    if (p_ != end_ && *p_ == '0') {
      ++p_;
    } else if (!digits()) {
      return error("expected a value");
    }
    if (p_ != end_ && *p_ == '.') {
      ++p_;
      if (!digits()) return error("bad number");
    }
    if (p_ != end_ && (*p_ == 'e' || *p_ == 'E')) {
      ++p_;
      if (p_ != end_ && (*p_ == '+' || *p_ == '-')) ++p_;
      if (!digits()) return error("bad number");
    }
    if (p_ - start > 64) return error("number too long");
    const std::string token(start, p_);  // strtod needs a terminated string
    out = std::strtod(token.c_str(), nullptr);
    if (!std::isfinite(out)) return error("number out of range");
    return ok_status();
  }

  const char* p_;
  const char* begin_;
  const char* end_;
};

inline Result<JsonValue> parse_json(const char* data, size_t size) { return JsonParser(data, size).parse(); }

}  // namespace detail
}  // namespace t2h
