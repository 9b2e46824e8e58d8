#pragma once
// What a calibrated SRP scan (robot_agent/doa/doa_pipeline.h) reads for a
// point source near the robot. The agent's delay-and-sum beam is steered for
// far-field waves in the horizontal plane; a source a metre away and below
// the array (on a wall at the laser's height) reaches the microphones with
// curved wavefronts from below, so the steered sum adds them with phase
// errors and reads less than the source's mean square pressure at the
// array: several dB at 1 m for a 0.31 m array 0.6 m above the source, most
// at the top of the band. Mapping J as if it were the plane-wave power makes
// every source look quieter from near than from far, which bends its sector
// profile (and so its direction) towards the sectors seen from afar.
//
// Response(θ, ρ) is the band-averaged power gain
//   K(θ, ρ) = mean_f |(1/Q) Σ_q e^{-j 2π f (d_q + m_q·u(θ)) / c} / d_q|²
// for a source at horizontal range ρ from the robot's centre in the robot-
// frame direction u(θ), `rise` below the array's centre: d_q its distance
// from microphone q, m_q·u(θ) the steering's plane-wave delay (horizontal
// components). For a source whose mean square pressure at 1 m is p², the
// scan reads J = p² K (flat spectrum over the band assumed), so the
// radiated mean square at ρ0 is J / (K ρ0²); far away K → 1/d², the paper's
// (ρ/ρ0)² J. Tabulated once per geometry: 10° in azimuth, and ranges 2 %
// apart from 2 cm to 20 m (the loss changes fastest near the array, where
// the steps are smallest), linear in log range between them. Building a
// table costs O(azimuths × ranges × microphones) sines and cosines (the
// band's frequencies follow by one complex product each): about 1.3 ms of
// CPU per microphone (sonomap-bench-mapping, BM_ArrayResponseTable: 21 ms
// for 16, 0.33 s for 256), once per session and laser height.

#include <vector>

#include "sensor/array_geometry.h"

namespace sonomap::mapping {

class ArrayResponse {
 public:
  // `rise_m`: the array centre's height above the source plane; ranges up
  // to `max_range_m` (at most 20 m) are tabulated, relative to the far-field
  // law; beyond, the last row's loss holds.
  ArrayResponse(const sensor::ArrayGeometry& array, double band_min_hz, double band_max_hz, double speed_of_sound,
                double rise_m, double max_range_m);
  // K(θ, ρ), 1/m²; θ robot frame, radians.
  double Response(double azimuth, double range_m) const;

  double rise_m() const { return rise_m_; }
  size_t bytes() const { return table_.size() * sizeof(float); }
  double band_min_hz() const { return band_min_hz_; }
  double band_max_hz() const { return band_max_hz_; }

 private:
  static constexpr int kAzimuthBins = 36;
  static constexpr double kFirstRange = 0.02, kRangeRatio = 1.02;  // bin i at kFirstRange kRangeRatio^i
  static double RangeOfBin(int bin);
  double rise_m_, band_min_hz_, band_max_hz_;
  int range_bins_ = 0;
  std::vector<float> table_;  // [azimuth bin][range bin]: K (ρ² + rise²), the loss against the far field
};

}  // namespace sonomap::mapping
