#pragma once
// One set of valid agent messages for the test binaries and benchmarks: a
// Hello of a small robot (an array, processing with one scan per method,
// lasers) and Frames that fit it. Each test changes what it is about.

#include <cmath>
#include <limits>
#include <string>

#include "proto/sonomap/v1/agent.pb.h"
#include "wire/sensor_conversions.h"

namespace sonomap::testing {

struct RobotShape {
  int microphones = 4;
  double sample_rate_hz = 16000;
  int azimuths = 72;
  std::vector<sensor::DoaMethod> methods = {sensor::DoaMethod::kSrp, sensor::DoaMethod::kMusic};
  std::vector<std::string> lasers = {"front"};
  int rays = 10;
};

inline v1::Hello TestHello(const RobotShape& shape = {}, const std::string& robot = "r1", const std::string& site = "lab") {
  v1::Hello h;
  h.set_robot_id(robot);
  h.set_site(site);
  sensor::ArrayGeometry array;
  for (int i = 0; i < shape.microphones; ++i)
    array.microphones.emplace_back(0.1 * std::cos(2 * M_PI * i / shape.microphones),
                                   0.1 * std::sin(2 * M_PI * i / shape.microphones), 0.5);
  array.sample_rate_hz = shape.sample_rate_hz;
  *h.mutable_array() = sensor::ToProto(array);
  sensor::ProcessingOptions processing;
  processing.methods = shape.methods;
  processing.azimuths = shape.azimuths;
  processing.band_max_hz = std::min(processing.band_max_hz, shape.sample_rate_hz / 2);
  *h.mutable_processing() = sensor::ToProto(processing);
  for (size_t i = 0; i < shape.lasers.size(); ++i) {
    sensor::LaserMounting l;
    l.name = shape.lasers[i];
    l.rays = shape.rays;
    l.pose = {i == 0 ? 0.2 : -0.2, 0.0, i == 0 ? 0.0 : M_PI};
    *h.add_lasers() = sensor::ToProto(l);
  }
  h.set_started_at_unix_ns(1'700'000'000'000'000'000);
  return h;
}

// Frame `seq` 100 ms after the previous one, as TestHello(shape)'s agent
// sends it (its band, its lasers' mountings); powers rise with the azimuth.
inline v1::Frame TestFrame(uint64_t seq, const RobotShape& shape = {}) {
  const v1::Hello hello = TestHello(shape);
  const double fs = shape.sample_rate_hz;
  sensor::ProcessingOptions processing;
  processing.band_max_hz = hello.processing().band_max_hz();
  const double bin_hz = fs / processing.WindowSamples(fs);
  v1::Frame f;
  f.set_seq(seq);
  f.set_time_unix_ns(1'700'000'000'000'000'000 + static_cast<int64_t>(seq) * 100'000'000);
  f.mutable_pose()->mutable_pose()->set_x(1.0 + 0.01 * static_cast<double>(seq));
  for (auto method : shape.methods) {
    auto& a = *f.add_audio_scans();
    a.set_method(sensor::ToProto(method));
    a.set_unit(v1::SCAN_POWER_UNIT_DIMENSIONLESS);
    a.set_band_min_hz(processing.BinMin(fs) * bin_hz);
    a.set_band_max_hz(processing.BinMax(fs) * bin_hz);
    for (int i = 0; i < shape.azimuths; ++i) a.add_powers(1e-4f * static_cast<float>(i + 1));
  }
  for (const auto& mounting : hello.lasers()) {
    auto& l = *f.add_lasers();
    l.set_name(mounting.name());
    *l.mutable_mounting() = mounting.pose();
    l.set_angle_min(mounting.angle_min());
    l.set_angle_increment(mounting.angle_increment());
    l.set_range_max(mounting.range_max());
    l.set_time_unix_ns(f.time_unix_ns());
    for (int i = 0; i < shape.rays; ++i) l.add_ranges(i == 3 ? std::numeric_limits<float>::infinity() : 2.0f);
  }
  return f;
}

}  // namespace sonomap::testing
