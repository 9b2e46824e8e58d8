#include "wire/validation.h"

#include <cctype>
#include <cmath>
#include <limits>

#include "common/names.h"
#include "wire/map_conversions.h"
#include "wire/sensor_conversions.h"

namespace sonomap::sensor {
namespace {

Status Bad(const std::string& field, const std::string& what) { return Status::Error(field + ": " + what); }

// `value` is what the Hello declared (`declared`), to within rounding: 1e-6
// relative, or absolute for magnitudes under 1. NaN is never near.
bool Near(double value, double declared) { return std::abs(value - declared) <= 1e-6 * std::max(1.0, std::abs(declared)); }

// Coordinates beyond this (metres) are not a building's.
constexpr double kMaxCoordinate = 1e6;

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

Result<SessionShape> ValidateHello(const v1::Hello& h) {
  if (!IsValidName(h.robot_id())) return Bad("hello.robot_id", std::string("expected ") + kNameRule + ", got \"" + h.robot_id() + "\"");
  if (!IsValidName(h.site())) return Bad("hello.site", std::string("expected ") + kNameRule + ", got \"" + h.site() + "\"");
  auto array = sensor::FromProto(h.array());
  if (!array.ok()) return array.status();
  auto processing = sensor::FromProto(h.processing(), *array);
  if (!processing.ok()) return processing.status();
  if (h.has_prior_map())
    if (Status s = ValidateGridProto(h.prior_map()); !s.ok()) return std::move(s).WithContext("hello");
  SessionShape shape;
  shape.array = *array;
  shape.processing = *processing;
  shape.azimuths = static_cast<uint32_t>(processing->azimuths);
  if (h.lasers_size() > 16) return Bad("hello.lasers", "expected at most 16 lasers, got " + std::to_string(h.lasers_size()));
  for (int i = 0; i < h.lasers_size(); ++i) {
    const std::string field = "hello.lasers[" + std::to_string(i) + "]";
    auto l = sensor::FromProto(h.lasers(i));
    if (!l.ok()) return l.status().WithContext(field);
    for (const auto& n : shape.laser_names)
      if (n == l->name) return Bad(field + ".name", "duplicate \"" + l->name + "\"");
    shape.laser_names.push_back(l->name);
    shape.laser_rays.push_back(static_cast<uint32_t>(l->rays));
    shape.lasers.push_back(*l);
  }
  return shape;
}

Status ValidateFrame(const v1::Frame& f, const SessionShape& shape, int64_t previous_time_unix_ns) {
  if (f.seq() == 0) return Bad("frame.seq", "expected 1 or more, got 0");
  const std::string at = "frame " + std::to_string(f.seq());
  if (f.time_unix_ns() <= previous_time_unix_ns)
    return Bad(at + ": time_unix_ns", std::to_string(f.time_unix_ns()) + " is not after the previous frame's " +
                                          std::to_string(previous_time_unix_ns));
  const auto& pose = f.pose().pose();
  for (auto [name, v] : {std::pair{"x", pose.x()}, {"y", pose.y()}, {"theta", pose.theta()}})
    if (!std::isfinite(v)) return Bad(at + ": pose." + name, "expected a finite number, got " + Num(v));
  if (std::abs(pose.theta()) > 4 * M_PI) return Bad(at + ": pose.theta", "expected radians, got " + Num(pose.theta()));
  if (f.pose().covariance_size() != 0 && f.pose().covariance_size() != 9)
    return Bad(at + ": pose.covariance", "expected 0 or 9 values, got " + std::to_string(f.pose().covariance_size()));
  for (double c : f.pose().covariance())
    if (!std::isfinite(c)) return Bad(at + ": pose.covariance", "expected finite numbers, got " + Num(c));

  const std::vector<DoaMethod>& methods = shape.processing.methods;
  if (f.audio_scans_size() != static_cast<int>(methods.size()))
    return Bad(at + ": audio_scans", "expected " + std::to_string(methods.size()) +
                                         " scans (one per method of the Hello), got " + std::to_string(f.audio_scans_size()));
  if (f.has_true_pose())
    for (auto [name, v] : {std::pair{"x", f.true_pose().x()}, {"y", f.true_pose().y()}, {"theta", f.true_pose().theta()}})
      if (!std::isfinite(v) || std::abs(v) > kMaxCoordinate)
        return Bad(at + ": true_pose." + name, "expected a finite number within 1e6, got " + Num(v));
  for (auto [name, v] : {std::pair{"x", pose.x()}, {"y", pose.y()}})
    if (std::abs(v) > kMaxCoordinate) return Bad(at + ": pose." + name, "expected metres within 1e6, got " + Num(v));

  // Every scan is what the Hello's processing gives: its method, its
  // azimuths, its band (the STFT bins the session's window and rate select;
  // a band that changed frame by frame would make the engines recompute
  // the array's response for every frame), a unit its method can have.
  const double fs = shape.array.sample_rate_hz;
  const double bin_hz = fs / shape.processing.WindowSamples(fs);
  const double band_min = shape.processing.BinMin(fs) * bin_hz, band_max = shape.processing.BinMax(fs) * bin_hz;
  for (int k = 0; k < f.audio_scans_size(); ++k) {
    const auto& a = f.audio_scans(k);
    const std::string scan = at + ": audio_scans[" + std::to_string(k) + "]";
    if (const v1::DoaMethod declared = ToProto(methods[static_cast<size_t>(k)]); a.method() != declared)
      return Bad(scan + ".method", "expected " + v1::DoaMethod_Name(declared) + " (the Hello's order), got " +
                                       v1::DoaMethod_Name(a.method()));
    const bool pa2 = a.unit() == v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2;
    if (!(a.unit() == v1::SCAN_POWER_UNIT_DIMENSIONLESS || (pa2 && a.method() == v1::DOA_METHOD_SRP)))
      return Bad(scan + ".unit", "expected " + std::string(a.method() == v1::DOA_METHOD_SRP ? "MEAN_SQUARE_PA2 or " : "") +
                                     "DIMENSIONLESS for " + v1::DoaMethod_Name(a.method()) + ", got " + v1::ScanPowerUnit_Name(a.unit()));
    if (!Near(a.band_min_hz(), band_min) || !Near(a.band_max_hz(), band_max))
      return Bad(scan + ".band_hz", "expected [" + Num(band_min) + ", " + Num(band_max) +
                                        "] (the bins of the Hello's band, window and rate), got [" + Num(a.band_min_hz()) + ", " +
                                        Num(a.band_max_hz()) + "]");
    if (a.window_start_unix_ns() != 0 || a.window_end_unix_ns() != 0) {
      // The scan's window holds the frame's time (its centre), within the
      // longest window a scan can have.
      const int64_t slack = 60'000'000'000;
      if (!(a.window_start_unix_ns() <= a.window_end_unix_ns() && a.window_start_unix_ns() >= f.time_unix_ns() - slack &&
            a.window_end_unix_ns() <= f.time_unix_ns() + slack))
        return Bad(scan + ".window_unix_ns", "expected start <= end around the frame's time " + std::to_string(f.time_unix_ns()) +
                                                 ", got [" + std::to_string(a.window_start_unix_ns()) + ", " +
                                                 std::to_string(a.window_end_unix_ns()) + "]");
    }
    // One form (sensors.proto), never two.
    if ((a.powers_size() > 0) + (a.power_milli_db_steps_size() > 0) + (a.power_milli_db_step_changes_size() > 0) > 1)
      return Bad(scan + ".powers", "expected one form of the powers (the floats, power_milli_db_steps or power_milli_db_step_changes), got " +
                                       std::to_string(a.powers_size()) + ", " + std::to_string(a.power_milli_db_steps_size()) + " and " +
                                       std::to_string(a.power_milli_db_step_changes_size()) + " values");
    if (const size_t count = ScanPowerCount(a); count != shape.azimuths)
      return Bad(scan + ".powers", "expected " + std::to_string(shape.azimuths) + " values (the session's azimuths), got " +
                                       std::to_string(count));
    if (const auto bad = FirstBadScanPower(a))
      return Bad(scan + ".powers[" + std::to_string(bad->first) + "]", "expected a finite power >= 0, got " + Num(bad->second));
    if (!(a.azimuth_start() >= 0 && a.azimuth_start() < 2 * M_PI))
      return Bad(scan + ".azimuth_start", "expected radians in [0, 2 pi), got " + Num(a.azimuth_start()));
    if (a.peaks_size() > static_cast<int>(shape.azimuths))
      return Bad(scan + ".peaks", "expected at most one peak per azimuth, got " + std::to_string(a.peaks_size()));
    for (int i = 0; i < a.peaks_size(); ++i) {
      const auto& p = a.peaks(i);
      if (!(p.azimuth() >= 0 && p.azimuth() < 2 * M_PI + 1e-9) || !(std::isfinite(p.power()) && p.power() >= 0) ||
          !(p.width() >= 0 && p.width() <= 2 * M_PI + 1e-9))
        return Bad(scan + ".peaks[" + std::to_string(i) + "]",
                   "expected an azimuth in [0, 2 pi), a finite power >= 0 and a width in [0, 2 pi], got " + Num(p.azimuth()) +
                       ", " + Num(p.power()) + ", " + Num(p.width()));
    }
  }

  for (int i = 0; i < f.lasers_size(); ++i) {
    const auto& l = f.lasers(i);
    const std::string field = at + ": lasers[" + std::to_string(i) + "]";
    size_t k = 0;
    while (k < shape.laser_names.size() && shape.laser_names[k] != l.name()) ++k;
    if (k == shape.laser_names.size()) return Bad(field + ".name", "\"" + l.name() + "\" was not declared in the Hello");
    // A sweep is of the laser the Hello declared: where it is mounted, its
    // angles and its range (what the engines trace it with).
    const sensor::LaserMounting& mounting = shape.lasers[k];
    if (!Near(l.mounting().x(), mounting.pose.x) || !Near(l.mounting().y(), mounting.pose.y) ||
        !Near(l.mounting().theta(), mounting.pose.theta))
      return Bad(field + ".mounting", "expected the Hello's (" + Num(mounting.pose.x) + ", " + Num(mounting.pose.y) + ", " +
                                          Num(mounting.pose.theta) + "), got (" + Num(l.mounting().x()) + ", " +
                                          Num(l.mounting().y()) + ", " + Num(l.mounting().theta()) + ")");
    if (!Near(l.angle_min(), mounting.RayAngle(0)) || (mounting.rays > 1 && !Near(l.angle_increment(), mounting.AngleIncrement())))
      return Bad(field + ".angles", "expected angle_min " + Num(mounting.RayAngle(0)) + " and angle_increment " +
                                        Num(mounting.AngleIncrement()) + " (the Hello's), got " + Num(l.angle_min()) + " and " +
                                        Num(l.angle_increment()));
    if (!Near(l.range_max(), mounting.max_range))
      return Bad(field + ".range_max", "expected the Hello's " + Num(mounting.max_range) + ", got " + Num(l.range_max()));
    // A sweep is matched to the frame by time: within a minute of it.
    if (l.time_unix_ns() < f.time_unix_ns() - 60'000'000'000 || l.time_unix_ns() > f.time_unix_ns() + 60'000'000'000)
      return Bad(field + ".time_unix_ns", "expected within 60 s of the frame's " + std::to_string(f.time_unix_ns()) + ", got " +
                                              std::to_string(l.time_unix_ns()));
    if (l.ranges_size() && l.range_mm_steps_size())
      return Bad(field + ".ranges", "expected the floats or the compact range_mm_steps, got both");
    const std::vector<float> ranges = LaserRanges(l);
    if (ranges.size() != shape.laser_rays[k])
      return Bad(field + ".ranges", "expected " + std::to_string(shape.laser_rays[k]) + " values, got " +
                                        std::to_string(ranges.size()));
    for (size_t r = 0; r < ranges.size(); ++r) {
      const float v = ranges[r];
      if (std::isnan(v) || v < 0 || (std::isinf(v) && v < 0))
        return Bad(field + ".ranges[" + std::to_string(r) + "]", "expected a range >= 0 or +inf, got " + Num(v));
    }
  }
  return OkStatus();
}

}  // namespace sonomap::sensor
