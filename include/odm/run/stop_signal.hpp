// StopSignal: SIGINT, SIGTERM, SIGHUP and SIGUSR1 ask a run to stop at its next safe point (an
// iteration's end, where it saves a checkpoint); a second signal ends the process at once.
//
//   run::StopSignal stop;                       // installs the handlers; the destructor restores them
//   while (... && !stop.requested()) iterate();
//   if (stop.requested()) save_checkpoint(), std::printf("stopped by %s\n", stop.name());
//
// Ctrl-C, `kill`, a closed terminal and a batch scheduler's SIGTERM all get the same orderly stop.
// SIGUSR1 is for MPI jobs: Open MPI's mpirun forwards it to every rank, while its own SIGINT and
// SIGTERM kill the ranks after a short grace (docs/scaling.md); a scheduler can send it ahead of a
// job's end (Slurm: --signal=USR1@120).
// A signal the process inherited as ignored (nohup's SIGHUP, a shell's background SIGINT) stays
// ignored, as POSIX programs are expected to keep it. The second signal exits with 128 + signal,
// the shell's convention, after writing one line with async-signal-safe write().
#pragma once

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstring>

namespace odm::run {

class StopSignal {
 public:
  StopSignal() {
    signal_number().store(0);
    for (int i = 0; i < kCount; ++i) {
      struct sigaction old {};
      ::sigaction(kSignals[i], nullptr, &old);
      saved_[i] = old;
      if (old.sa_handler == SIG_IGN) continue;  // inherited as ignored: keep it
      struct sigaction sa {};
      sa.sa_handler = &StopSignal::on_signal;
      sigemptyset(&sa.sa_mask);
      sa.sa_flags = 0;  // no SA_RESTART: a blocking read returns EINTR and the loop checks the flag
      ::sigaction(kSignals[i], &sa, nullptr);
    }
  }
  ~StopSignal() {
    for (int i = 0; i < kCount; ++i) ::sigaction(kSignals[i], &saved_[i], nullptr);
  }
  StopSignal(const StopSignal&) = delete;
  StopSignal& operator=(const StopSignal&) = delete;

  bool requested() const { return signal_number().load() != 0; }
  int signal() const { return signal_number().load(); }
  // "SIGINT", "SIGTERM", "SIGHUP", "SIGUSR1", or "" when none arrived.
  const char* name() const { return signal_name(signal()); }

  // The process-wide flag, for a test that wants to simulate a signal.
  static void request(int sig) { signal_number().store(sig); }

 private:
  static constexpr int kCount = 4;
  static constexpr int kSignals[kCount] = {SIGINT, SIGTERM, SIGHUP, SIGUSR1};

  static std::atomic<int>& signal_number() {
    static std::atomic<int> n{0};
    return n;
  }
  static const char* signal_name(int sig) {
    switch (sig) {
      case SIGINT: return "SIGINT";
      case SIGTERM: return "SIGTERM";
      case SIGHUP: return "SIGHUP";
      case SIGUSR1: return "SIGUSR1";
      default: return "";
    }
  }
  static void on_signal(int sig) {
    if (signal_number().exchange(sig) != 0) {  // the second one: the user means now
      static constexpr char msg[] = "\nodm: second signal, exiting at once (no checkpoint)\n";
      [[maybe_unused]] const auto w = ::write(STDERR_FILENO, msg, sizeof msg - 1);
      ::_exit(128 + sig);
    }
  }

  struct sigaction saved_[kCount] {};
};
static_assert(std::atomic<int>::is_always_lock_free, "StopSignal needs a lock-free atomic int");

}  // namespace odm::run
