#pragma once
// The one time type of Sonomap: nanoseconds since the Unix epoch, int64.
// Sensor clocks of simulations and recordings are mapped onto it by adding the
// session's start time, so every Frame carries an absolute time.

#include <chrono>
#include <cmath>
#include <cstdint>

namespace sonomap {

struct UnixClock {
  using rep = int64_t;
  using period = std::nano;
  using duration = std::chrono::duration<rep, period>;
  using time_point = std::chrono::time_point<UnixClock>;
  static constexpr bool is_steady = false;
  static time_point now() {
    return time_point(std::chrono::duration_cast<duration>(
        std::chrono::system_clock::now().time_since_epoch()));
  }
};

using Duration = UnixClock::duration;
using Time = UnixClock::time_point;

inline constexpr Duration FromSeconds(double seconds) {
  return Duration(static_cast<int64_t>(std::llround(seconds * 1e9)));
}
inline constexpr double ToSeconds(Duration d) { return static_cast<double>(d.count()) * 1e-9; }
inline constexpr Time FromUnixNanos(int64_t ns) { return Time(Duration(ns)); }
inline constexpr int64_t ToUnixNanos(Time t) { return t.time_since_epoch().count(); }

}  // namespace sonomap
