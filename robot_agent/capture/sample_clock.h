#pragma once
// A capture device's sample count mapped to system time. A sound card's
// clock is not the system's: a nominal 48 kHz runs tens of ppm fast or slow,
// which is 0.1-0.4 s an hour, enough to put a sound in the wrong place when
// the lasers are stamped by the system clock. Each read gives a pair (samples
// the device had captured, the system time it had them: ALSA's
// snd_pcm_htimestamp), and the clock fits a line through them, weighted
// towards the last minute so that a card's drift, which follows its
// temperature, is followed too. Pure: no ALSA here.

#include <cstdint>

#include "common/time.h"

namespace sonomap::capture {

class SampleClock {
 public:
  // The fit's memory: pairs this old weigh 1/e of a new one. Long enough to
  // average the timestamps' jitter (a period, ~10 ms, over ~6000 pairs:
  // under 0.1 ms), short enough that a drift changing by 100 ppm an hour
  // (a card warming up) bends the line by under 0.1 ms (half the change
  // over the memory, times the memory: 0.5 * 2.8e-8/s * (60 s)^2).
  static constexpr double kMemoryS = 60;
  // A device whose samples come more than this far from its nominal rate
  // (over its first second) is not a clock that drifts but a source that is
  // not real time (a file through ALSA's file plugin): its samples are then
  // timed by their count. A sound card's crystal is within 0.01 %.
  static constexpr double kRealTimeTolerance = 0.01;

  explicit SampleClock(double nominal_rate_hz) : nominal_rate_hz_(nominal_rate_hz) {}

  // The device had captured `samples` (counted from the clock's first
  // observation or its last Restart) at system time `time`.
  void Observe(uint64_t samples, Time time);
  // Samples were lost: the count goes on from `samples` at `time`, and the
  // fit starts again, keeping the rate it had found.
  void Restart(uint64_t samples, Time time);
  // The system time at which sample `sample` was captured.
  Time TimeOf(uint64_t sample) const;

  // The device's rate against the system clock, samples per second, and its
  // difference from the nominal rate in parts per million.
  double rate_hz() const { return 1.0 / period_s(); }
  double drift_ppm() const { return (rate_hz() / nominal_rate_hz_ - 1) * 1e6; }
  // False once the samples have come far faster or slower than real time.
  bool real_time() const { return real_time_; }

 private:
  double period_s() const;
  // A second of samples since the (re)start: the fit is used from then on.
  bool FitTrusted() const;

  double nominal_rate_hz_;
  bool started_ = false, real_time_ = true;
  Time origin_;                   // time of the first observation since (re)start
  double weight_ = 0;             // sum of the pairs' weights
  double mean_n_ = 0, mean_t_ = 0;  // weighted means: samples, seconds since origin_
  double c_nn_ = 0, c_nt_ = 0;    // weighted co-moments about the means
  double first_n_ = 0, last_n_ = 0, last_t_ = 0;
  double kept_period_s_ = 0;      // the rate found before a Restart, until the new fit has a second of data
};

}  // namespace sonomap::capture
