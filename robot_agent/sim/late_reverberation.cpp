#include "robot_agent/sim/late_reverberation.h"

#include <fftw3.h>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <complex>
#include <limits>
#include <mutex>

#include "common/fftw_planner.h"
#include "robot_agent/sim/signals.h"

namespace sonomap::sim {

double RoomAcoustics::Rt60Eyring() const {
  const double a = mean_absorption();
  if (a >= 1) return 0;
  if (a <= 0) return std::numeric_limits<double>::infinity();
  return 0.161 * volume_m3 / (-surface_m2 * std::log(1 - a));
}

double RoomAcoustics::DecayRate(double speed_of_sound) const {
  const double a = std::clamp(mean_absorption(), 0.0, 1.0);
  return a < 1 ? -speed_of_sound * surface_m2 * std::log1p(-a) / (4 * volume_m3) : 0;
}

std::optional<RoomAcoustics> EstimateRoom(const Scenario& scenario, const World& world) {
  if (!scenario.acoustics.floor_ceiling) return std::nullopt;
  const FloorCeiling& fc = *scenario.acoustics.floor_ceiling;
  const OccupancyGrid& map = world.prior_map();
  const double res = map.resolution();
  size_t free_cells = 0;
  for (Cell c : map.cells()) free_cells += c == Cell::kFree;
  const double floor_area = static_cast<double>(free_cells) * res * res;
  if (floor_area <= 0) return std::nullopt;
  // Free floor at the map's edge: the walls do not close the room.
  for (int x = 0; x < map.width(); ++x)
    if (map.at({x, 0}) == Cell::kFree || map.at({x, map.height() - 1}) == Cell::kFree) return std::nullopt;
  for (int y = 0; y < map.height(); ++y)
    if (map.at({0, y}) == Cell::kFree || map.at({map.width() - 1, y}) == Cell::kFree) return std::nullopt;
  RoomAcoustics room;
  room.volume_m3 = floor_area * fc.ceiling_height;
  room.surface_m2 = 2 * floor_area;
  room.absorption_area_m2 = floor_area * (fc.floor_absorption + fc.ceiling_absorption);
  // A wall face counts where the floor in front of it is free: sampled
  // every half cell along it, just beyond the face.
  for (const AcousticWall& wall : world.acoustic_walls()) {
    const double length = (wall.b - wall.a).norm();
    const double height = std::min(wall.top.value_or(fc.ceiling_height), fc.ceiling_height);
    const double absorption = 1 - wall.reflection_gain * wall.reflection_gain;
    const int steps = std::max(1, static_cast<int>(std::ceil(length / (0.5 * res))));
    for (const double side : {1.0, -1.0}) {
      int exposed = 0;
      for (int i = 0; i < steps; ++i) {
        const Eigen::Vector2d along = wall.a + (wall.b - wall.a) * ((i + 0.5) / steps);
        const Eigen::Vector2d front = along + side * (wall.half_thickness + 1.5 * res) * wall.normal;
        const CellIndex cell = map.WorldToCell(front);
        exposed += map.Contains(cell) && map.at(cell) == Cell::kFree;
      }
      const double area = length * exposed / steps * height;
      room.surface_m2 += area;
      room.absorption_area_m2 += area * absorption;
    }
  }
  return room;
}

double LateReverberation::SourceGain(double ref_distance, const Directivity& directivity) {
  return std::sqrt(4 * kPi * ref_distance * ref_distance * std::pow(10.0, -directivity.IndexDb() / 10));
}

size_t LateReverberation::ResponseTaps(const RoomAcoustics& room, double fs, double speed_of_sound, int image_order) {
  const double decay_rate = room.DecayRate(speed_of_sound);
  const double reflection_rate = speed_of_sound / room.mean_free_path_m();
  const double cut_s = std::min(4.0, decay_rate > 0 ? std::log(1e7) / decay_rate + (image_order + 1) / reflection_rate : 4.0);
  return static_cast<size_t>(std::ceil(cut_s * fs));
}

LateReverberation::LateReverberation(const RoomAcoustics& room, const std::vector<Eigen::Vector3d>& microphones,
                                     double fs, double speed_of_sound, int image_order, uint64_t seed)
    : mics_(microphones.size()) {
  const double c = speed_of_sound, a = std::clamp(room.mean_absorption(), 0.0, 1.0);
  const double decay_rate = room.DecayRate(c);  // 1 / tau
  rt60_s_ = decay_rate > 0 ? std::log(1e6) / decay_rate : std::numeric_limits<double>::infinity();
  const double reflection_rate = c / room.mean_free_path_m();  // reflections per second along a path
  const double density = c * (1 - a) / room.volume_m3;          // e(t) / (rho c W) at t = 0, 1 / (m² s)
  const size_t taps = ResponseTaps(room, fs, c, image_order);

  // Each direction's noise, shaped by sqrt(e(t) / (fs D)), its spectrum
  // delayed per microphone by the plane wave's arrival there, summed.
  double reach_m = 0;
  for (const auto& m : microphones) reach_m = std::max(reach_m, m.norm());
  const double bulk = std::ceil(reach_m / c * fs) + 1;  // keeps every delay positive
  response_samples_ = taps + 2 * static_cast<size_t>(bulk);
  size_t n = 1;
  while (n < response_samples_ + 16) n <<= 1;
  const size_t bins = n / 2 + 1;
  std::vector<float> envelope(taps);
  for (size_t k = 0; k < taps; ++k) {
    const double t = static_cast<double>(k) / fs, lambda = reflection_rate * t;
    double term = std::exp(-lambda), at_most_k = term;  // P(N <= k) for a Poisson mean lambda
    for (int i = 1; i <= image_order; ++i) at_most_k += (term *= lambda / i);
    const double e = density * std::exp(-decay_rate * t) * std::max(0.0, 1 - at_most_k);
    envelope[k] = static_cast<float>(std::sqrt(e / (fs * kDirections)));
  }
  std::vector<std::complex<float>> accumulated(mics_ * bins);
  {
    std::vector<float> time(n);
    std::vector<std::complex<float>> spectrum(bins);
    fftwf_plan forward, inverse;
    {
      std::lock_guard<std::mutex> lock(FftwPlannerMutex());
      forward = fftwf_plan_dft_r2c_1d(static_cast<int>(n), time.data(), reinterpret_cast<fftwf_complex*>(spectrum.data()),
                                      FFTW_ESTIMATE);
      inverse = fftwf_plan_dft_c2r_1d(static_cast<int>(n), reinterpret_cast<fftwf_complex*>(spectrum.data()), time.data(),
                                      FFTW_ESTIMATE);
    }
    const double golden = kPi * (3 - std::sqrt(5.0));
    for (int d = 0; d < kDirections; ++d) {
      // Fibonacci points: even over the sphere.
      const double z = 1 - (2 * d + 1.0) / kDirections, r = std::sqrt(1 - z * z);
      const Eigen::Vector3d towards_source(r * std::cos(golden * d), r * std::sin(golden * d), z);
      GaussianNoise noise(seed * 1000 + 900 + static_cast<uint64_t>(d));
      std::fill(time.begin(), time.end(), 0.0f);
      for (size_t k = 0; k < taps; ++k) time[k] = envelope[k] * static_cast<float>(noise.Next());
      fftwf_execute(forward);
      for (size_t m = 0; m < mics_; ++m) {
        // A plane wave from `towards_source` reaches a microphone at p
        // earlier than the origin by (u . p) / c.
        const double delay = bulk - towards_source.dot(microphones[m]) / c * fs;
        const std::complex<double> step = std::polar(1.0, -2 * kPi * delay / static_cast<double>(n));
        std::complex<double> phase = 1;
        std::complex<float>* out = accumulated.data() + m * bins;
        for (size_t b = 0; b < bins; ++b) {
          // By hand: std::complex's operator* checks for NaNs (__mulsc3).
          const float pr = static_cast<float>(phase.real()), pi = static_cast<float>(phase.imag());
          const float sr = spectrum[b].real(), si = spectrum[b].imag();
          out[b] += std::complex<float>(sr * pr - si * pi, sr * pi + si * pr);
          phase = std::complex<double>(phase.real() * step.real() - phase.imag() * step.imag(),
                                       phase.real() * step.imag() + phase.imag() * step.real());
          if ((b & 1023) == 1023) phase /= std::abs(phase);
        }
      }
    }
    responses_.resize(mics_);
    for (size_t m = 0; m < mics_; ++m) {
      std::copy_n(accumulated.data() + m * bins, bins, spectrum.data());
      fftwf_execute(inverse);
      responses_[m].assign(time.begin(), time.begin() + static_cast<long>(response_samples_));
      for (float& v : responses_[m]) v /= static_cast<float>(n);
    }
    std::lock_guard<std::mutex> lock(FftwPlannerMutex());
    fftwf_destroy_plan(forward);
    fftwf_destroy_plan(inverse);
  }

  // The partitions' spectra, scaled by 1 / (2 B) so the inverse needs none.
  constexpr size_t kB = kPartition, kBins = kPartition + 1;
  partitions_ = (response_samples_ + kB - 1) / kB;
  {
    std::lock_guard<std::mutex> lock(FftwPlannerMutex());
    fft_real_ = fftwf_alloc_real(2 * kB);
    fftwf_complex* complex = fftwf_alloc_complex(kBins);
    fft_complex_ = complex;
    forward_ = fftwf_plan_dft_r2c_1d(2 * kB, fft_real_, complex, FFTW_ESTIMATE);
    inverse_ = fftwf_plan_dft_c2r_1d(2 * kB, complex, fft_real_, FFTW_ESTIMATE);
  }
  auto* complex = static_cast<fftwf_complex*>(fft_complex_);
  spectra_re_.assign(mics_ * partitions_ * kBins, 0.0f);
  spectra_im_.assign(mics_ * partitions_ * kBins, 0.0f);
  for (size_t m = 0; m < mics_; ++m) {
    for (size_t p = 0; p < partitions_; ++p) {
      std::fill(fft_real_, fft_real_ + 2 * kB, 0.0f);
      const size_t from = p * kB, count = std::min(kB, response_samples_ - from);
      std::copy_n(responses_[m].data() + from, count, fft_real_);
      fftwf_execute(static_cast<fftwf_plan>(forward_));
      const size_t at = (m * partitions_ + p) * kBins;
      for (size_t b = 0; b < kBins; ++b) {
        spectra_re_[at + b] = complex[b][0] / (2 * kB);
        spectra_im_[at + b] = complex[b][1] / (2 * kB);
      }
    }
  }
  history_re_.assign(partitions_ * kBins, 0.0f);
  history_im_.assign(partitions_ * kBins, 0.0f);
  window_.assign(2 * kB, 0.0f);
}

LateReverberation::~LateReverberation() {
  std::lock_guard<std::mutex> lock(FftwPlannerMutex());
  fftwf_destroy_plan(static_cast<fftwf_plan>(forward_));
  fftwf_destroy_plan(static_cast<fftwf_plan>(inverse_));
  fftwf_free(fft_real_);
  fftwf_free(fft_complex_);
}

void LateReverberation::Feed(const float* input, size_t n) {
  while (n > 0) {
    const size_t count = std::min(n, kPartition - pending_);
    std::copy_n(input, count, window_.data() + kPartition + pending_);
    pending_ += count;
    input += count;
    n -= count;
    if (pending_ == kPartition) ProcessPartition();
  }
}

void LateReverberation::ProcessPartition() {
  constexpr size_t kB = kPartition, kBins = kPartition + 1;
  auto* complex = static_cast<fftwf_complex*>(fft_complex_);
  std::copy(window_.begin(), window_.end(), fft_real_);
  fftwf_execute(static_cast<fftwf_plan>(forward_));
  head_ = (head_ + partitions_ - 1) % partitions_;  // the newest spectrum's slot
  float* __restrict newest_re = history_re_.data() + head_ * kBins;
  float* __restrict newest_im = history_im_.data() + head_ * kBins;
  for (size_t b = 0; b < kBins; ++b) newest_re[b] = complex[b][0], newest_im[b] = complex[b][1];

  // Output partition = sum over p of input spectrum (newest - p) times the
  // response's partition p; the last B samples of its inverse are valid.
  const size_t base = ready_.size();
  ready_.resize(base + kB * mics_);
  std::vector<float> sum_re(kBins), sum_im(kBins);
  for (size_t m = 0; m < mics_; ++m) {
    std::fill(sum_re.begin(), sum_re.end(), 0.0f);
    std::fill(sum_im.begin(), sum_im.end(), 0.0f);
    float* __restrict acc_re = sum_re.data();
    float* __restrict acc_im = sum_im.data();
    for (size_t p = 0; p < partitions_; ++p) {
      const size_t slot = (head_ + p) % partitions_;
      const float* __restrict xr = history_re_.data() + slot * kBins;
      const float* __restrict xi = history_im_.data() + slot * kBins;
      const float* __restrict hr = spectra_re_.data() + (m * partitions_ + p) * kBins;
      const float* __restrict hi = spectra_im_.data() + (m * partitions_ + p) * kBins;
      for (size_t b = 0; b < kBins; ++b) {
        acc_re[b] += xr[b] * hr[b] - xi[b] * hi[b];
        acc_im[b] += xr[b] * hi[b] + xi[b] * hr[b];
      }
    }
    for (size_t b = 0; b < kBins; ++b) complex[b][0] = acc_re[b], complex[b][1] = acc_im[b];
    fftwf_execute(static_cast<fftwf_plan>(inverse_));
    for (size_t j = 0; j < kB; ++j) ready_[base + j * mics_ + m] = fft_real_[kB + j];
  }
  std::copy(window_.begin() + kB, window_.end(), window_.begin());
  pending_ = 0;
  produced_ += static_cast<int64_t>(kB);
}

void LateReverberation::Take(float* out, size_t n) {
  assert(taken_ + static_cast<int64_t>(n) <= produced_);
  const size_t values = n * mics_;
  if (out) {
    const float* from = ready_.data() + ready_offset_;
    for (size_t i = 0; i < values; ++i) out[i] += from[i];
  }
  ready_offset_ += values;
  taken_ += static_cast<int64_t>(n);
  if (2 * ready_offset_ >= ready_.size()) {
    ready_.erase(ready_.begin(), ready_.begin() + static_cast<long>(ready_offset_));
    ready_offset_ = 0;
  }
}

}  // namespace sonomap::sim
