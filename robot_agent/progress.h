#pragma once
// Progress of a long job on stderr: on a terminal one line rewritten in
// place; otherwise a line every 10 %. With a known total, each line ends in
// the estimated time left at the rate so far.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <unistd.h>

namespace sonomap::agent {

class Progress {
 public:
  Progress(std::string label, double total_s, bool quiet)
      : label_(std::move(label)), total_s_(total_s), quiet_(quiet), tty_(isatty(fileno(stderr))),
        start_(std::chrono::steady_clock::now()) {}

  // `done_s`: simulated or processed seconds so far.
  void Update(double done_s) {
    if (quiet_) return;
    const double wall = Elapsed();
    const int percent = total_s_ > 0 ? static_cast<int>(std::min(99.0, 100.0 * done_s / total_s_)) : 0;
    if (tty_) {
      if (wall - last_print_ < 0.2) return;
      std::fprintf(stderr, "\r%s %3d%%  %7.1f s  %5.1fx real time%s ", label_.c_str(), percent, done_s,
                   wall > 0 ? done_s / wall : 0.0, Eta(done_s, wall).c_str());
    } else {
      if (percent < next_percent_) return;
      std::fprintf(stderr, "%s %3d%%  %7.1f s  %5.1fx real time%s\n", label_.c_str(), percent, done_s,
                   wall > 0 ? done_s / wall : 0.0, Eta(done_s, wall).c_str());
      next_percent_ = percent / 10 * 10 + 10;
    }
    last_print_ = wall;
  }
  void Finish(double done_s) {
    if (quiet_) return;
    const double wall = Elapsed();
    std::fprintf(stderr, "%s%s 100%%  %7.1f s  %5.1fx real time\n", tty_ ? "\r" : "", label_.c_str(), done_s,
                 wall > 0 ? done_s / wall : 0.0);
  }
  double Elapsed() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::string Eta(double done_s, double wall_s) const {
    if (!(total_s_ > 0) || !(done_s > 0) || wall_s < 0.5) return "";
    const long left = std::lround(std::max(0.0, wall_s * (total_s_ - done_s) / done_s));
    char buf[48];
    if (left >= 3600) std::snprintf(buf, sizeof buf, "  ETA %ldh%02ldm", left / 3600, left / 60 % 60);
    else if (left >= 60) std::snprintf(buf, sizeof buf, "  ETA %ldm%02lds", left / 60, left % 60);
    else std::snprintf(buf, sizeof buf, "  ETA %lds", left);
    return buf;
  }

  std::string label_;
  double total_s_;
  bool quiet_, tty_;
  std::chrono::steady_clock::time_point start_;
  double last_print_ = -1;
  int next_percent_ = 0;
};

}  // namespace sonomap::agent
