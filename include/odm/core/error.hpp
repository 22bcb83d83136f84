// Errors raised by odm. Every message names the operation and what was wrong, so a user can fix
// the call without reading odm's source.
#pragma once

#include <cstddef>
#include <sstream>
#include <stdexcept>
#include <string>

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
