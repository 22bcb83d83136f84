// MuJoCo's error and warning handlers, installed once per process.
//
// MuJoCo 2.2.2's default error handler prints, waits for Enter and calls exit(); its default
// warning handler prints and appends to MUJOCO_LOG.TXT in the working directory. We replace both:
// an error becomes a C++ exception (SimulatorError) thrown from the handler. Debian's libmujoco is
// built with unwind tables (.eh_frame), so the exception unwinds through MuJoCo's C frames; the
// mjData it was working on is left in an unknown state, so the environment demands a reset after
// one (docs/design/0015-mujoco-errors-and-divergence.md). Warnings are only counted by MuJoCo in
// mjData::warning, which is what the environment reads; the handler just keeps the last text.
#pragma once

#include <mujoco/mujoco.h>

#include <cstring>
#include <mutex>
#include <stdexcept>
#include <string>

// The adapter relies on 2.2's API and behaviour (mjVFS, the silent reset on divergence, warning
// counters); MuJoCo 2.3+ changed several of them.
#if !defined(mjVERSION_HEADER) || mjVERSION_HEADER < 220 || mjVERSION_HEADER >= 230
#error "odm_mujoco is written for MuJoCo 2.2.x (Debian bookworm's libmujoco-dev 2.2.2)"
#endif

namespace odm::mujoco {

// MuJoCo reported an error (mju_error) while simulating; the message is MuJoCo's.
class SimulatorError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace detail {
inline thread_local char last_warning[512] = "";

[[noreturn]] inline void throw_on_error(const char* message) {
  throw SimulatorError(std::string("MuJoCo error: ") + message);
}
inline void keep_warning(const char* message) {
  // No allocation and no output: a warning can fire on every step of a diverging run.
  std::strncpy(last_warning, message, sizeof last_warning - 1);
  last_warning[sizeof last_warning - 1] = '\0';
}
}  // namespace detail

// Installs the handlers (idempotent, thread-safe). Every entry point of the adapter calls it.
inline void install_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (mj_version() != mjVERSION_HEADER)
      throw SimulatorError("odm::mujoco: libmujoco is version " + std::to_string(mj_version()) +
                           " but its headers say " + std::to_string(mjVERSION_HEADER));
    mju_user_error = +[](const char* message) { detail::throw_on_error(message); };
    mju_user_warning = detail::keep_warning;
  });
}

// The text of the last MuJoCo warning on this thread ("" if none).
inline const char* last_warning() { return detail::last_warning; }

}  // namespace odm::mujoco
