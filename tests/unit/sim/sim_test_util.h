#pragma once
// Builders for small test worlds, as JSON so that each test states only what
// it changes; and signal measurements shared by the simulator tests.

#include <boost/json.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <string>
#include <vector>

#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/simulator.h"

namespace sonomap::sim::testing {

namespace json = boost::json;

// A 20 m x 20 m free field (no walls), one omni white-noise source at the
// origin, a still robot with a one-microphone array, no noise, 48 kHz.
inline json::object FreeField() {
  return json::parse(R"({
    "format": "sonomap-scenario/1", "name": "test", "seed": 7, "duration_s": 1.0,
    "world": {"resolution": 0.05, "bounds": [[-10, -10], [10, 10]], "walls": []},
    "acoustics": {"speed_of_sound": 343.0, "reflection_order": 0, "floor_ceiling": null,
                  "background_noise_db": null, "background_noise": "white"},
    "sources": [{"id": "S", "position": [0, 0], "height": 1.0, "orientation_deg": 0,
                 "directivity": "omni", "signal": "white", "level_db": 80, "ref_distance": 1.0,
                 "body": null}],
    "robot": {"start": [1, 0, 0], "speed": 0.5, "path": [[1, 0]], "loops": 1, "self_noise_db": 0,
              "array": {"type": "positions", "positions": [[0, 0, 1.0]], "fs": 48000},
              "lasers": []},
    "processing": {"method": "srp", "band_hz": [1000, 5000]}
  })").as_object();
}

inline Scenario Parse(const json::object& o) {
  auto s = ParseScenario(json::serialize(o));
  EXPECT_TRUE(s.ok()) << s.message();
  return s.ok() ? *s : Scenario{};
}

// Simulates the whole run; returns [microphone][sample].
inline std::vector<std::vector<float>> Simulate(const Scenario& scenario, SimulatorOptions options = {}) {
  auto sim = Simulator::Create(scenario, options);
  EXPECT_TRUE(sim.ok()) << sim.message();
  std::vector<std::vector<float>> out((*sim)->channels());
  SimBlock block;
  while ((*sim)->Next(block))
    for (size_t j = 0; j < block.samples; ++j)
      for (size_t m = 0; m < out.size(); ++m) out[m].push_back(block.audio[j * out.size() + m]);
  return out;
}

inline double Rms(const std::vector<float>& x, size_t skip = 0) {
  double e = 0;
  for (size_t i = skip; i < x.size(); ++i) e += double{x[i]} * x[i];
  return std::sqrt(e / static_cast<double>(x.size() - skip));
}

inline double Db(double pascal_rms) { return 20.0 * std::log10(pascal_rms / 20e-6); }

// Complex amplitude of a tone at `hz` (lock-in over the whole signal).
inline std::complex<double> ToneAmplitude(const std::vector<float>& x, double hz, double fs) {
  std::complex<double> acc = 0;
  for (size_t i = 0; i < x.size(); ++i)
    acc += double{x[i]} * std::polar(1.0, -2.0 * M_PI * hz * static_cast<double>(i) / fs);
  return 2.0 * acc / static_cast<double>(x.size());
}

}  // namespace sonomap::sim::testing
