#pragma once
// The late reverberant tail beyond the image model's order, as hybrid room
// simulators add it (Vorländer, "Auralization", ch. 11): a diffuse field
// that decays with the room's reverberation time.
//
// Physics. In a closed room of volume V, surface S and mean absorption ā,
// a sound ray meets a surface every mean free path 4V/S (Kuttruff, "Room
// Acoustics", ch. 5) and keeps (1 - ā) of its energy each time, so the
// reverberant energy of an impulse decays as exp(-t / tau) with
// 1 / tau = -c S ln(1 - ā) / (4 V): Eyring's reverberation time
// T60 = 13.8 tau = 0.161 V / (-S ln(1 - ā)) (Sabine's 0.161 V / (S ā) for
// small ā). The steady reverberant pressure of a source of sound power W is
// p² = 4 rho c W (1 - ā) / (-S ln(1 - ā)) (the room constant form; Sabine's
// 4 rho c W / (S ā) for small ā). The image sources up to order k already
// carry the paths of at most k reflections; taking the reflections along a
// path as a Poisson process of rate c / (4V/S), the energy still missing at
// time t is the share of paths with more than k reflections,
// P(N > k | mean c t S / 4V). The tail's energy envelope (its pressure
// squared per second, for a source of power W) is therefore
//   e(t) = rho c² W (1 - ā) / V * exp(-t / tau) * P(N > k | c t S / 4V),
// whose integral is the steady p² above. It is zero at t = 0, takes over from the images around k mean free
// paths and decays with the room's T60 after: the two parts add up to the
// statistical room's response without counting any path twice. The response
// is cut where exp(-t / tau) is 70 dB down, and at 4 s at most (a room with
// T60 over 3.4 s loses the rest of its tail).
//
// Signal. Each microphone's tail is the sum of plane waves from D = 32
// directions spread evenly over the sphere (fixed in the array's frame: the
// field is isotropic), each an independent Gaussian noise shaped by e(t):
// the microphones are uncorrelated at high frequencies and coherent as
// sin(kd)/(kd) at low ones, as in a diffuse field. The tail carries no
// source position, so one response serves every source: the input is the
// sum of the sources' pressures, each weighted by its sound power
// (SourceGain), and the output is that sum convolved with each
// microphone's response (uniformly partitioned overlap-save, kPartition
// samples per FFT block). A source switched off leaves its tail decaying.
// Absorption is one broadband value: the tail is white where the source is.

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/world.h"

namespace sonomap::sim {

// The statistical room the robot drives in: the free floor it can reach
// from its start (the prior map's free cells) under the ceiling, bounded by
// the acoustic walls' faces that look into it.
struct RoomAcoustics {
  double volume_m3 = 0;
  double surface_m2 = 0;
  double absorption_area_m2 = 0;  // sum of surface times absorption
  double mean_absorption() const { return absorption_area_m2 / surface_m2; }
  double mean_free_path_m() const { return 4 * volume_m3 / surface_m2; }
  double Rt60Sabine() const { return 0.161 * volume_m3 / absorption_area_m2; }
  double Rt60Eyring() const;  // +0 when nothing reflects
  // Eyring's decay rate of the energy, 1 / tau = -c S ln(1 - a) / (4 V), 1/s;
  // 0 when nothing absorbs.
  double DecayRate(double speed_of_sound) const;
};

// None when the world has no floor and ceiling (an open-topped world has no
// statistical reverberant field), when the free floor reaches the world's
// bounds (the walls do not close the room), or when there is none.
std::optional<RoomAcoustics> EstimateRoom(const Scenario& scenario, const World& world);

class LateReverberation {
 public:
  static constexpr size_t kPartition = 2048;  // samples per overlap-save block
  static constexpr int kDirections = 32;

  // `microphones`: positions in the array's frame, metres. `image_order`:
  // the order the image model covers. Deterministic for a given seed.
  LateReverberation(const RoomAcoustics& room, const std::vector<Eigen::Vector3d>& microphones, double fs,
                    double speed_of_sound, int image_order, uint64_t seed);
  ~LateReverberation();
  LateReverberation(const LateReverberation&) = delete;
  LateReverberation& operator=(const LateReverberation&) = delete;

  // The factor on a source's on-axis pressure (Pa, at ref_distance) that
  // gives the input whose tail has that source's reverberant level:
  // sqrt(4 pi r_ref² / Q), metres, with Q the directivity factor (1 / the
  // mean squared gain over all directions), so that rho c W = input². The
  // responses carry the rest of e(t).
  static double SourceGain(double ref_distance, const Directivity& directivity);

  // The response's length for these inputs, and the bytes the tail holds
  // while it is built and run (about 24 per microphone and tap): for
  // bounding a world before anything is allocated.
  static size_t ResponseTaps(const RoomAcoustics& room, double fs, double speed_of_sound, int image_order);
  static double BytesNeeded(size_t taps, size_t microphones) { return 24.0 * static_cast<double>(taps) * static_cast<double>(microphones); }

  size_t response_samples() const { return response_samples_; }
  double rt60_s() const { return rt60_s_; }

  // Feeds the next n input samples. Output exists for every whole
  // partition fed: samples_ready() of them, counted from the first fed.
  void Feed(const float* input, size_t n);
  int64_t samples_ready() const { return produced_; }

  // Adds the next n output samples to `out`, interleaved [sample][microphone]
  // (out may be null: the samples are dropped). Requires
  // samples_taken() + n <= samples_ready().
  void Take(float* out, size_t n);
  int64_t samples_taken() const { return taken_; }

  // Microphone `m`'s response (for tests): response_samples() taps.
  std::vector<float> ImpulseResponse(size_t m) const { return responses_[m]; }

 private:
  void ProcessPartition();

  size_t mics_ = 0;
  double rt60_s_ = 0;
  size_t response_samples_ = 0;
  size_t partitions_ = 0;
  std::vector<std::vector<float>> responses_;  // per microphone, time domain

  // Per microphone and partition, the response's spectrum (kPartition + 1
  // bins, real and imaginary parts apart so the products vectorise).
  std::vector<float> spectra_re_, spectra_im_;  // [mic][partition][bin]
  // The input's last spectra, newest at slot head_: [partition][bin].
  std::vector<float> history_re_, history_im_;
  size_t head_ = 0;
  std::vector<float> window_;   // the last 2 * kPartition input samples
  size_t pending_ = 0;          // input samples of the partition being filled
  std::vector<float> ready_;    // output not yet taken, [sample][mic], from ready_offset_
  size_t ready_offset_ = 0;
  int64_t produced_ = 0, taken_ = 0;

  // FFTW buffers and plans (2 * kPartition real <-> kPartition + 1 complex).
  float* fft_real_ = nullptr;
  void* fft_complex_ = nullptr;
  void* forward_ = nullptr;
  void* inverse_ = nullptr;
};

}  // namespace sonomap::sim
