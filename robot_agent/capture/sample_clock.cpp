#include "robot_agent/capture/sample_clock.h"

#include <cmath>

namespace sonomap::capture {

void SampleClock::Restart(uint64_t samples, Time time) {
  if (started_ && c_nn_ > 0 && last_n_ - first_n_ >= nominal_rate_hz_) kept_period_s_ = period_s();
  started_ = false;
  Observe(samples, time);
}

void SampleClock::Observe(uint64_t samples, Time time) {
  const double n = static_cast<double>(samples);
  if (!started_) {
    started_ = true;
    origin_ = time;
    weight_ = 0;
    mean_n_ = mean_t_ = c_nn_ = c_nt_ = 0;
    first_n_ = n;
  }
  const double t = ToSeconds(time - origin_);
  // Forget by the time since the last pair, then add this one (weighted
  // Welford updates: the co-moments stay exact however large the count).
  const double decay = weight_ > 0 ? std::exp(-(t - last_t_) / kMemoryS) : 1.0;
  weight_ *= decay;
  c_nn_ *= decay;
  c_nt_ *= decay;
  weight_ += 1;
  const double dn = n - mean_n_;
  mean_n_ += dn / weight_;
  const double dt = t - mean_t_;
  mean_t_ += dt / weight_;
  c_nn_ += dn * (n - mean_n_);
  c_nt_ += dn * (t - mean_t_);
  last_n_ = n;
  last_t_ = t;
  // A file read through ALSA comes in a burst: told after a fifth of a
  // second of samples, before the fit is trusted; a device off by more than
  // kRealTimeTolerance once it is.
  const double span_s = (n - first_n_) / nominal_rate_hz_;
  if (real_time_ && span_s >= 0.2 && t < 0.5 * span_s) real_time_ = false;
  if (real_time_ && FitTrusted() && !(std::abs(c_nt_ / c_nn_ * nominal_rate_hz_ - 1) <= kRealTimeTolerance))
    real_time_ = false;
}

bool SampleClock::FitTrusted() const { return started_ && c_nn_ > 0 && last_n_ - first_n_ >= nominal_rate_hz_; }

double SampleClock::period_s() const {
  if (!real_time_) return 1.0 / nominal_rate_hz_;
  if (FitTrusted()) return c_nt_ / c_nn_;
  return kept_period_s_ > 0 ? kept_period_s_ : 1.0 / nominal_rate_hz_;
}

Time SampleClock::TimeOf(uint64_t sample) const {
  if (!started_) return Time{};
  const double n = static_cast<double>(sample);
  if (real_time_ && FitTrusted()) return origin_ + FromSeconds(mean_t_ + period_s() * (n - mean_n_));
  // Until then (and for a source that is not real time): counted from the
  // first observation, at the rate known so far.
  return origin_ + FromSeconds((n - first_n_) * period_s());
}

}  // namespace sonomap::capture
