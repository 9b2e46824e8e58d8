#pragma once
// Renders the microphone signals of a moving array, block by block.
//
// Sound: every image source (image_sources.h) is a delayed, attenuated copy
// of its source's signal: gain = reflections * directivity * ref_distance / r,
// delay = r / c, with r the exact distance from the image to each microphone.
// The path geometry is evaluated at every block boundary (block_s, 10 ms by
// default) and the delay and gain of each path are interpolated linearly in
// between, so a moving array gives continuous signals (Doppler included) and a
// path that appears or disappears fades over one block instead of clicking.
// Fractional delays: each source's signal is upsampled 4x once (polyphase
// Kaiser-windowed sinc, 129 taps, delay-compensated), then read with 4-point
// (3rd-order) Lagrange interpolation on the fine grid: the response is flat
// within 0.05 dB up to 0.38 fs whatever the delay (cubic Lagrange at the base
// rate alone loses up to 0.6 dB of broadband noise, varying as the robot
// moves); above that it rolls off like an anti-aliasing filter.
// Sound passes around nothing: no diffraction, no transmission through walls,
// source bodies do not reflect.
// Beyond the images' order, a closed room (floor_ceiling given) adds the
// statistical late tail of late_reverberation.h, decaying with the room's
// Eyring T60 (acoustics.late_reverberation: false leaves it out). Every
// source starts long enough before t = 0 (its longest path, or the tail's
// length) that the field is stationary when the recording starts.
//
// Noise: a diffuse background field at background_noise_db, spatially
// uncorrelated across the microphones, and the robot's self-noise (also
// uncorrelated, pink) at self_noise_db scaled by |v| / nominal speed.
//
// Output: pascals, float32, interleaved [sample][microphone]. Deterministic
// for a given scenario and seed.

#include <array>
#include <memory>
#include <vector>

#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/sim/image_sources.h"
#include "robot_agent/sim/late_reverberation.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/signals.h"
#include "robot_agent/sim/world.h"

namespace sonomap::sim {

inline double DbSplToPascal(double level_db) { return 20e-6 * std::pow(10.0, level_db / 20.0); }

class AcousticSimulator {
 public:
  // The bounds on a world's image model that Create enforces: images in
  // all (about 400 bytes each with their paths) and image-wall checks per
  // simulated second (about 1.6e9 per CPU second on one core of 2024, so
  // the bound is about 10 CPU seconds per simulated second).
  static constexpr double kMaxImageSources = 250000;
  static constexpr double kMaxPathChecksPerSecond = 1.6e10;
  // The late tail's memory (microphones times its length, LateReverberation::BytesNeeded).
  static constexpr double kMaxTailBytes = 1024.0 * 1024 * 1024;

  // Refuses (naming the order and the counts) a world over those bounds.
  // `scenario` and `world` must outlive the simulator.
  static Result<std::unique_ptr<AcousticSimulator>> Create(const Scenario& scenario, const World& world,
                                                          uint64_t seed, size_t block_samples);

  size_t block_samples() const { return block_samples_; }
  size_t channels() const { return mics_.size(); }
  double fs() const { return fs_; }
  const ImageSourceModel& model() const { return model_; }
  // The late tail, or null (an open-topped world, or late_reverberation off).
  const LateReverberation* late_reverberation() const { return tail_.get(); }

  // Renders the next block: the array moves from `start` to `end` (robot
  // poses at the block's first sample and one past its last) at speeds
  // `speed_start`..`speed_end` (m/s, for self-noise). `out` receives
  // block_samples * channels floats.
  void RenderBlock(const Pose2& start, const Pose2& end, double speed_start, double speed_end, float* out);

  // Samples rendered so far.
  int64_t samples_rendered() const { return sample_; }

 private:
  AcousticSimulator(const Scenario& scenario, const World& world, size_t block_samples);
  // Delays (samples) and gains of every image/mic pair for the array at `pose`,
  // at sample time `at_sample` (for the sources' activity).
  void EvaluatePaths(const Pose2& pose, int64_t at_sample, std::vector<float>& delays, std::vector<float>& gains) const;
  void FillSignals(int64_t up_to_sample);
  void DesignUpsampler();

  const Scenario& scenario_;
  ImageSourceModel model_;
  double fs_;
  size_t block_samples_;
  std::vector<Eigen::Vector3d> mics_;
  std::vector<double> source_pascal_;  // RMS pressure at ref_distance on axis

  // Per source: its signal at base rate (a short history for the upsampler)
  // and the 4x upsampled delay line in polyphase layout: lines_[s][r] holds
  // the signal at times i + r/4, indexed by absolute sample i & mask, each
  // value written twice (at p and p + size) so runs read contiguously.
  static constexpr int kOversample = 4;
  static constexpr int kTapsPerPhase = 33;  // 4 * 32 + 1 taps, centred: 16 samples of delay
  std::vector<SourceSignal> signals_;
  std::vector<std::vector<float>> history_;  // per source: the last kTapsPerPhase + chunk samples
  std::vector<std::array<std::vector<float>, kOversample>> lines_;
  std::array<std::array<float, kTapsPerPhase>, kOversample> upsampler_{};
  size_t line_mask_ = 0;
  int64_t filled_up_to_ = 0;  // the upsampled lines exist for base samples < this

  int64_t first_sample_ = 0;  // where the sources start (negative: before t = 0)
  std::unique_ptr<LateReverberation> tail_;
  std::vector<double> tail_gain_;  // per source: LateReverberation::SourceGain
  std::vector<float> tail_input_;  // scratch

  std::vector<ColouredNoise> background_, self_noise_;
  double background_pascal_ = 0, self_noise_pascal_ = 0;

  std::vector<float> planar_;  // scratch: [microphone][sample]
  std::vector<float> delays_start_, gains_start_, delays_end_, gains_end_;
  bool have_start_ = false;
  int64_t sample_ = 0;
};

}  // namespace sonomap::sim
