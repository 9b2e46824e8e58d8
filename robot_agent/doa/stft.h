#pragma once
// Short-time Fourier transform of Q channels with FFTW (real-to-complex,
// single precision, one plan made once and reused). Keeps only the band's
// bins. Window: periodic Hann of window_samples; hop: hop_samples.
//
// Streaming: Push() takes any number of interleaved samples and calls back
// once per complete frame with the frame's band spectra (Q x bins, row q =
// channel, column k = bin bin_min + k) and the index of the frame's first
// sample. Nothing is allocated per frame.

#include <fftw3.h>

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <vector>

#include "robot_agent/doa/doa_options.h"

namespace sonomap::doa {

using SpectraMatrix = Eigen::Matrix<std::complex<float>, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class Stft {
 public:
  explicit Stft(const DoaOptions& options);
  ~Stft();
  Stft(const Stft&) = delete;
  Stft& operator=(const Stft&) = delete;

  using FrameCallback = std::function<void(const SpectraMatrix& spectra, int64_t first_sample)>;
  void Push(const float* interleaved, size_t frames, const FrameCallback& on_frame);

  const std::vector<float>& window() const { return window_; }
  // Sum of the window's squares (for calibrating powers).
  double window_energy() const { return window_energy_; }

 private:
  const int q_, n_, hop_, bin_min_, bins_;
  std::vector<float> window_;
  double window_energy_ = 0;
  // Per channel, contiguous samples [buffer_start_, buffer_start_ + filled_):
  // [channel][capacity_]; consumed samples are dropped by moving the tail.
  static constexpr int kChunk = 2048;
  const int capacity_;
  std::vector<float> buffer_;
  int64_t buffer_start_ = 0;
  int filled_ = 0;
  int64_t next_frame_start_ = 0;
  float* fft_in_ = nullptr;
  fftwf_complex* fft_out_ = nullptr;
  fftwf_plan plan_ = nullptr;
  SpectraMatrix spectra_;
};

}  // namespace sonomap::doa
