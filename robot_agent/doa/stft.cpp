#include "robot_agent/doa/stft.h"

#include <algorithm>
#include <cmath>
#include <mutex>

#include "common/fftw_planner.h"

namespace sonomap::doa {

Stft::Stft(const DoaOptions& options)
    : q_(static_cast<int>(options.array.microphones.size())),
      n_(options.window_samples()),
      hop_(options.hop_samples()),
      bin_min_(options.bin_min()),
      bins_(options.bins()),
      window_(static_cast<size_t>(n_)),
      capacity_(n_ + kChunk),
      buffer_(static_cast<size_t>(q_) * static_cast<size_t>(capacity_), 0.0f),
      spectra_(q_, bins_) {
  for (int i = 0; i < n_; ++i) {
    window_[static_cast<size_t>(i)] = static_cast<float>(0.5 - 0.5 * std::cos(2.0 * M_PI * i / n_));
    window_energy_ += double{window_[static_cast<size_t>(i)]} * window_[static_cast<size_t>(i)];
  }
  std::lock_guard<std::mutex> lock(FftwPlannerMutex());
  fft_in_ = fftwf_alloc_real(static_cast<size_t>(n_));
  fft_out_ = fftwf_alloc_complex(static_cast<size_t>(n_ / 2 + 1));
  // FFTW_ESTIMATE: the same plan, hence the same numbers, on every run.
  plan_ = fftwf_plan_dft_r2c_1d(n_, fft_in_, fft_out_, FFTW_ESTIMATE);
}

Stft::~Stft() {
  std::lock_guard<std::mutex> lock(FftwPlannerMutex());
  fftwf_destroy_plan(plan_);
  fftwf_free(fft_in_);
  fftwf_free(fft_out_);
}

void Stft::Push(const float* interleaved, size_t frames, const FrameCallback& on_frame) {
  size_t done = 0;
  while (done < frames) {
    // Deinterleave a chunk behind what is buffered.
    const int count = static_cast<int>(std::min<size_t>(frames - done, static_cast<size_t>(capacity_ - filled_)));
    // Frame by frame: the interleaved input is read once, in order (a pass
    // per channel read each cache line Q times).
    const float* in = interleaved + done * static_cast<size_t>(q_);
    float* channels = buffer_.data() + filled_;
    for (int i = 0; i < count; ++i, in += q_)
      for (int q = 0; q < q_; ++q) channels[static_cast<size_t>(q) * static_cast<size_t>(capacity_) + static_cast<size_t>(i)] = in[q];
    filled_ += count;
    done += static_cast<size_t>(count);
    // Every complete frame is contiguous in each channel's buffer.
    while (next_frame_start_ + n_ <= buffer_start_ + filled_) {
      const size_t offset = static_cast<size_t>(next_frame_start_ - buffer_start_);
      for (int q = 0; q < q_; ++q) {
        const float* x = buffer_.data() + static_cast<size_t>(q) * static_cast<size_t>(capacity_) + offset;
        for (int k = 0; k < n_; ++k) fft_in_[k] = x[k] * window_[static_cast<size_t>(k)];
        fftwf_execute(plan_);
        for (int b = 0; b < bins_; ++b) spectra_(q, b) = {fft_out_[bin_min_ + b][0], fft_out_[bin_min_ + b][1]};
      }
      on_frame(spectra_, next_frame_start_);
      next_frame_start_ += hop_;
    }
    // Drop what no future frame needs.
    const int keep_from = static_cast<int>(std::min<int64_t>(next_frame_start_ - buffer_start_, filled_));
    if (keep_from > 0) {
      for (int q = 0; q < q_; ++q) {
        float* channel = buffer_.data() + static_cast<size_t>(q) * static_cast<size_t>(capacity_);
        std::copy(channel + keep_from, channel + filled_, channel);
      }
      filled_ -= keep_from;
      buffer_start_ += keep_from;
    }
  }
}

}  // namespace sonomap::doa
