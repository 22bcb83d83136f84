// Progress: a report of step, rate and time left, for any long loop. On a terminal the report
// rewrites one line in place (\r); into a file or a pipe (a log) it writes one line per report.
// `done` and `total` are the loop's real counts, so the rate is steps per second actually made.
//
//   Progress progress(total_steps, "train");
//   for (...) { ...; progress.update(step + 1, {{"loss", loss}}); }
#pragma once

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <string>
#include <utility>

namespace odm::io {

class Progress {
 public:
  using Clock = std::chrono::steady_clock;

  // unit names what `done` counts in the rate ("steps/s", "samples/s").
  Progress(long total, std::string label, double every_seconds = 1.0, std::FILE* out = stdout,
           std::string unit = "steps")
      : total_(total), label_(std::move(label)), unit_(std::move(unit)), every_(every_seconds), out_(out),
        start_(Clock::now()), last_(start_), in_place_(::isatty(::fileno(out)) == 1) {}
  ~Progress() {
    if (in_place_ && open_line_) std::fputc('\n', out_);  // leave the cursor on a fresh line
  }
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Reports when `every_seconds` have passed since the last report, and always at the end.
  void update(long done, std::initializer_list<std::pair<const char*, double>> values = {}) {
    const auto now = Clock::now();
    if (done < total_ && seconds(last_, now) < every_) return;
    last_ = now;
    const double elapsed = seconds(start_, now);
    const double rate = elapsed > 0 ? double(done) / elapsed : 0.0;
    std::string line = label_ + " " + std::to_string(done) + "/" + std::to_string(total_);
    char buf[96];
    for (const auto& [name, v] : values) {
      if (!std::isfinite(v)) continue;  // nothing to say yet (no episode ended, no evaluation)
      std::snprintf(buf, sizeof buf, "  %s %.4g", name, v);
      line += buf;
    }
    const double left = rate > 0 ? double(total_ - done) / rate : 0.0;
    std::snprintf(buf, sizeof buf, "  | %.0f %s/s  elapsed %s  ETA %s", rate, unit_.c_str(),
                  clock_string(elapsed).c_str(), clock_string(left).c_str());
    line += buf;
    if (in_place_) {
      std::fprintf(out_, "\r%s\033[K", line.c_str());  // \033[K: clear what a longer line left
      open_line_ = done < total_;
      if (!open_line_) std::fputc('\n', out_);
    } else {
      std::fprintf(out_, "%s\n", line.c_str());
    }
    std::fflush(out_);
  }

  double elapsed_seconds() const { return seconds(start_, Clock::now()); }

  static std::string clock_string(double s) {
    char buf[32];
    const long t = long(s + 0.5);
    if (t >= 3600)
      std::snprintf(buf, sizeof buf, "%ldh%02ldm", t / 3600, (t % 3600) / 60);
    else if (t >= 60)
      std::snprintf(buf, sizeof buf, "%ldm%02lds", t / 60, t % 60);
    else
      std::snprintf(buf, sizeof buf, "%.1fs", s);
    return buf;
  }

 private:
  static double seconds(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double>(b - a).count();
  }
  long total_;
  std::string label_, unit_;
  double every_;
  std::FILE* out_;
  Clock::time_point start_, last_;
  bool in_place_ = false, open_line_ = false;
};

}  // namespace odm::io
