// Errors raised by odm. Every message names the operation and what was wrong, so a user can fix
// the call without reading odm's source.
#pragma once

#include <cstddef>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace odm {

using Index = std::ptrdiff_t;

// Operands whose shapes do not fit the operation (thrown while a graph is built).
class ShapeError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// A value that cannot be used: an index out of range, a NaN where a number is required, ...
class ValueError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// A graph used in a way its life cycle forbids (backward from a non-scalar without a seed, ...).
class UsageError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

// A file that cannot be read or written: missing, unreadable, a directory where a file belongs, a
// full disk, a file-size limit. The message names the path and the system's reason.
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Text from a file or a user, made safe to print inside a message: control and non-ASCII bytes
// as \xNN, cut at max_chars with "..." (a binary file's bytes must not reach the terminal).
inline std::string printable(std::string_view text, std::size_t max_chars = 80) {
  static constexpr char hex[] = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (out.size() >= max_chars) return out + "...";
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f && c != '\\') {
      out.push_back(char(c));
    } else {
      out += "\\x";
      out.push_back(hex[c >> 4]);
      out.push_back(hex[c & 15]);
    }
  }
  return out;
}

inline std::string shape_string(Index rows, Index cols) {
  return std::to_string(rows) + "x" + std::to_string(cols);
}

[[noreturn]] inline void throw_shape_mismatch(const char* op, const char* what, Index r1, Index c1,
                                              Index r2, Index c2) {
  std::ostringstream os;
  os << op << ": " << what << " (" << shape_string(r1, c1) << " and " << shape_string(r2, c2)
     << ")";
  throw ShapeError(os.str());
}

[[noreturn]] inline void throw_shape(const char* op, const std::string& what) {
  throw ShapeError(std::string(op) + ": " + what);
}

}  // namespace odm
