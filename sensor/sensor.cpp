#include <algorithm>
#include <cmath>

#include "common/json_reader.h"
#include "sensor/array_geometry.h"
#include "sensor/laser.h"

namespace sonomap::sensor {

void ReadMicrophones(JsonReader& r, const void* json_value, const std::string& path, ArrayGeometry& array) {
  const auto* mics = r.ArrayAt(static_cast<const JsonReader::Value*>(json_value), path);
  if (!mics) return;
  if (mics->size() > static_cast<size_t>(kMaxMicrophones))
    r.Fail(path, "expected at most " + std::to_string(kMaxMicrophones) + " microphones");
  for (size_t i = 0; i < mics->size() && !r.error(); ++i) {
    const auto v = r.Numbers(&(*mics)[i], JsonReader::Index(path, i), 3);
    array.microphones.emplace_back(v[0], v[1], v[2]);
  }
}

Status ArrayGeometry::Validate(const std::string& prefix) const {
  if (microphones.size() < 2 || microphones.size() > static_cast<size_t>(kMaxMicrophones))
    return Status::Error(prefix + "microphones: expected 2 to " + std::to_string(kMaxMicrophones) + ", got " +
                         std::to_string(microphones.size()));
  SONOMAP_RETURN_IF_ERROR(ValidateLayout(prefix));
  if (!(sample_rate_hz >= 1000 && sample_rate_hz <= 384000))
    return Status::Error(prefix + "fs: expected a sampling rate in [1000, 384000] Hz, got " + NumberText(sample_rate_hz));
  return OkStatus();
}

Status ArrayGeometry::ValidateLayout(const std::string& prefix) const {
  for (size_t i = 0; i < microphones.size(); ++i)
    if (!microphones[i].allFinite())
      return Status::Error(prefix + "microphones[" + std::to_string(i) + "]: expected finite coordinates");
  if (microphones.empty()) return OkStatus();
  // A robot's array: every microphone within kMaxArrayRadius of the
  // centroid, and no two at one point (the steering would count one twice
  // and the delays between them carry nothing).
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& m : microphones) centre += m;
  centre /= static_cast<double>(microphones.size());
  for (size_t i = 0; i < microphones.size(); ++i) {
    if ((microphones[i] - centre).norm() > kMaxArrayRadius)
      return Status::Error(prefix + "microphones[" + std::to_string(i) + "]: expected within " + NumberText(kMaxArrayRadius) +
                           " m of the array's centre, got " + NumberText((microphones[i] - centre).norm()) + " m");
    for (size_t j = 0; j < i; ++j)
      if ((microphones[i] - microphones[j]).norm() < kMinMicrophoneSpacing)
        return Status::Error(prefix + "microphones[" + std::to_string(i) + "]: at the same point as microphones[" +
                             std::to_string(j) + "] (expected at least " + NumberText(kMinMicrophoneSpacing * 1000) +
                             " mm apart)");
  }
  return OkStatus();
}

double LaserMounting::RangeResolution() const {
  const double millimetres = std::floor(0.49 * range_noise_std * 1000.0 + 1e-9);
  return std::max(1.0, millimetres) / 1000.0;
}

void LaserMounting::RoundRanges(std::vector<float>& ranges) const {
  const double step = RangeResolution();
  for (float& r : ranges) {
    if (!std::isfinite(r)) continue;
    const double rounded = std::round(r / step) * step;
    // Never past the laser's own maximum: a return stays a return.
    r = static_cast<float>(r <= max_range ? std::min(rounded, max_range) : rounded);
  }
}

Status LaserMounting::Validate(const std::string& prefix) const {
  const auto bad = [&](const char* field, const std::string& what, double v) {
    return Status::Error(prefix + field + ": expected " + what + ", got " + NumberText(v));
  };
  if (name.empty() || name.size() > 64 || name.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_-") != std::string::npos)
    return Status::Error(prefix + "name: expected 1-64 characters of [a-z0-9_-], got \"" + name + "\"");
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.theta))
    return Status::Error(prefix + "pose: expected finite numbers");
  if (!(height >= 0 && height < 100)) return bad("height", "a height in [0, 100) m", height);
  if (!(fov > 0 && fov <= kTwoPi + 1e-9)) return bad("fov_deg", "a field of view in (0, 360]", RadToDeg(fov));
  if (rays < 1 || rays > kMaxLaserRays) return bad("rays", "an integer in [1, " + std::to_string(kMaxLaserRays) + "]", rays);
  if (!(max_range > 0 && max_range <= kMaxLaserRange)) return bad("max_range", "a range in (0, 1000] m", max_range);
  if (!(range_noise_std >= 0 && range_noise_std < 10)) return bad("range_noise_std", "a std in [0, 10) m", range_noise_std);
  if (!(rate_hz > 0 && rate_hz <= 1000)) return bad("rate_hz", "a rate in (0, 1000] Hz", rate_hz);
  return OkStatus();
}

}  // namespace sonomap::sensor
