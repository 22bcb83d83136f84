// error_of<E>(f): the message of the E that f throws, or kNoError when f returns normally (an
// exception of another type propagates and fails the test). One helper for every test that
// asserts on error messages.
#pragma once

#include <exception>
#include <string>

namespace odm::test {

inline constexpr const char* kNoError = "(no error was thrown)";

template <class E = std::exception, class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return kNoError;
}

}  // namespace odm::test
