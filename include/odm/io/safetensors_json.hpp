// A strict JSON pull reader for safetensors headers (RFC 8259 tokens, nothing lenient).
//
// The caller drives it through the header's fixed schema (an object of objects with one array
// level), so nothing recurses and nesting beyond the schema is an error at its first bracket.
// Strings are validated UTF-8 with every escape decoded (\uXXXX surrogate pairs included);
// numbers are read only as non-negative integers with an overflow check. Errors throw
// CheckpointError naming the source file and the byte offset in the header.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

#include "odm/core/error.hpp"

namespace odm::io {

// A checkpoint file that cannot be read or written: the message names the file and the problem.
class CheckpointError : public ValueError {
 public:
  using ValueError::ValueError;
};

class JsonCursor {
 public:
  JsonCursor(std::string_view text, std::string source) : text_(text), source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw CheckpointError(source_ + ": header byte " + std::to_string(pos_) + ": " + what);
  }

  void skip_space() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t' ||
                                   text_[pos_] == '\n' || text_[pos_] == '\r'))
      ++pos_;
  }
  bool at_end() {
    skip_space();
    return pos_ == text_.size();
  }
  // The next significant character, or '\0' at the end.
  char peek() {
    skip_space();
    return pos_ < text_.size() ? text_[pos_] : '\0';
  }
  void expect(char c, const char* context) {
    if (peek() != c) fail(std::string("expected '") + c + "' " + context + ", found " + describe_next());
    ++pos_;
  }
  // After an element: true if another follows (a ',' was read), false at the closing bracket.
  bool next_element(char close, const char* context) {
    const char c = peek();
    if (c == ',') {
      ++pos_;
      return true;
    }
    if (c == close) {
      ++pos_;
      return false;
    }
    fail(std::string("expected ',' or '") + close + "' " + context + ", found " + describe_next());
  }
  // Consumes the opening bracket; true if the container is empty (and consumes its close too).
  bool open_empty(char open, char close, const char* context) {
    expect(open, context);
    if (peek() == close) {
      ++pos_;
      return true;
    }
    return false;
  }

  std::string read_string(const char* context) {
    if (peek() != '"') fail(std::string("expected a string ") + context + ", found " + describe_next());
    ++pos_;
    std::string out;
    while (true) {
      if (pos_ >= text_.size()) fail(std::string("unterminated string ") + context);
      const auto c = static_cast<unsigned char>(text_[pos_]);
      if (c == '"') {
        ++pos_;
        return out;
      }
      if (c < 0x20) fail(std::string("raw control character in a string ") + context);
      if (c == '\\') {
        read_escape(out, context);
      } else if (c < 0x80) {
        out.push_back(char(c));
        ++pos_;
      } else {
        read_utf8(out, context);
      }
    }
  }

  // A JSON integer (0 or [1-9][0-9]*) that fits in 64 bits; no sign, fraction or exponent.
  std::uint64_t read_uint64(const char* context) {
    const char first = peek();
    if (first < '0' || first > '9')
      fail(std::string("expected a non-negative integer ") + context + ", found " + describe_next());
    std::uint64_t v = 0;
    const std::size_t start = pos_;
    while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') {
      const auto d = std::uint64_t(text_[pos_] - '0');
      if (v > (UINT64_MAX - d) / 10) fail(std::string("integer ") + context + " overflows 64 bits");
      v = v * 10 + d;
      ++pos_;
    }
    if (first == '0' && pos_ - start > 1) fail(std::string("integer with a leading zero ") + context);
    if (pos_ < text_.size() && (text_[pos_] == '.' || text_[pos_] == 'e' || text_[pos_] == 'E'))
      fail(std::string("expected an integer ") + context + ", found a fraction or exponent");
    return v;
  }

  std::size_t position() const { return pos_; }

 private:
  std::string describe_next() {
    if (pos_ >= text_.size()) return "the end of the header";
    const auto c = static_cast<unsigned char>(text_[pos_]);
    if (c >= 0x20 && c < 0x7f) return std::string("'") + char(c) + "'";
    return "byte " + std::to_string(unsigned(c));
  }

  unsigned hex4(const char* context) {
    if (text_.size() - pos_ < 4) fail(std::string("truncated \\u escape in a string ") + context);
    unsigned v = 0;
    for (int i = 0; i < 4; ++i) {
      const char h = text_[pos_++];
      v <<= 4;
      if (h >= '0' && h <= '9') v |= unsigned(h - '0');
      else if (h >= 'a' && h <= 'f') v |= unsigned(h - 'a' + 10);
      else if (h >= 'A' && h <= 'F') v |= unsigned(h - 'A' + 10);
      else fail(std::string("bad hex digit in a \\u escape ") + context);
    }
    return v;
  }

  static void put_utf8(std::string& out, std::uint32_t cp) {
    if (cp < 0x80) {
      out.push_back(char(cp));
    } else if (cp < 0x800) {
      out.push_back(char(0xC0 | (cp >> 6)));
      out.push_back(char(0x80 | (cp & 0x3F)));
    } else if (cp < 0x10000) {
      out.push_back(char(0xE0 | (cp >> 12)));
      out.push_back(char(0x80 | ((cp >> 6) & 0x3F)));
      out.push_back(char(0x80 | (cp & 0x3F)));
    } else {
      out.push_back(char(0xF0 | (cp >> 18)));
      out.push_back(char(0x80 | ((cp >> 12) & 0x3F)));
      out.push_back(char(0x80 | ((cp >> 6) & 0x3F)));
      out.push_back(char(0x80 | (cp & 0x3F)));
    }
  }

  void read_escape(std::string& out, const char* context) {
    ++pos_;  // the backslash
    if (pos_ >= text_.size()) fail(std::string("unterminated escape in a string ") + context);
    const char e = text_[pos_++];
    switch (e) {
      case '"': out.push_back('"'); return;
      case '\\': out.push_back('\\'); return;
      case '/': out.push_back('/'); return;
      case 'b': out.push_back('\b'); return;
      case 'f': out.push_back('\f'); return;
      case 'n': out.push_back('\n'); return;
      case 'r': out.push_back('\r'); return;
      case 't': out.push_back('\t'); return;
      case 'u': break;
      default: fail(std::string("unknown escape in a string ") + context);
    }
    std::uint32_t cp = hex4(context);
    if (cp >= 0xDC00 && cp <= 0xDFFF) fail(std::string("lone low surrogate in a string ") + context);
    if (cp >= 0xD800 && cp <= 0xDBFF) {
      if (text_.size() - pos_ < 2 || text_[pos_] != '\\' || text_[pos_ + 1] != 'u')
        fail(std::string("high surrogate without its pair in a string ") + context);
      pos_ += 2;
      const std::uint32_t lo = hex4(context);
      if (lo < 0xDC00 || lo > 0xDFFF)
        fail(std::string("high surrogate without its pair in a string ") + context);
      cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
    }
    put_utf8(out, cp);
  }

  // One multi-byte UTF-8 sequence, checked (no overlong forms, surrogates or values > U+10FFFF).
  void read_utf8(std::string& out, const char* context) {
    const auto b0 = static_cast<unsigned char>(text_[pos_]);
    int n = 0;
    std::uint32_t cp = 0, min = 0;
    if ((b0 & 0xE0) == 0xC0) n = 1, cp = b0 & 0x1F, min = 0x80;
    else if ((b0 & 0xF0) == 0xE0) n = 2, cp = b0 & 0x0F, min = 0x800;
    else if ((b0 & 0xF8) == 0xF0) n = 3, cp = b0 & 0x07, min = 0x10000;
    else fail(std::string("invalid UTF-8 in a string ") + context);
    if (text_.size() - pos_ <= std::size_t(n)) fail(std::string("truncated UTF-8 in a string ") + context);
    for (int i = 1; i <= n; ++i) {
      const auto b = static_cast<unsigned char>(text_[pos_ + std::size_t(i)]);
      if ((b & 0xC0) != 0x80) fail(std::string("invalid UTF-8 in a string ") + context);
      cp = (cp << 6) | (b & 0x3F);
    }
    if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
      fail(std::string("invalid UTF-8 in a string ") + context);
    out.append(text_.substr(pos_, std::size_t(n) + 1));
    pos_ += std::size_t(n) + 1;
  }

  std::string_view text_;
  std::string source_;
  std::size_t pos_ = 0;
};

// JSON text for s, quoted and escaped. s must be valid UTF-8: the result is read back with the
// reader above, so the writer can never produce a header that the reader refuses.
inline std::string json_quote(std::string_view s, const std::string& what) {
  std::string out = "\"";
  static const char* hex = "0123456789abcdef";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"') out += "\\\"";
    else if (c == '\\') out += "\\\\";
    else if (c < 0x20) out += std::string("\\u00") + hex[c >> 4] + hex[c & 15];
    else out.push_back(ch);
  }
  out += '"';
  try {
    JsonCursor check(out, what);
    (void)check.read_string("");
  } catch (const CheckpointError&) {
    throw ValueError(what + ": is not valid UTF-8");
  }
  return out;
}

}  // namespace odm::io
