#include "wire/sensor_conversions.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "wire/map_conversions.h"

namespace sonomap::sensor {

namespace {
// Values as differences of their codes, `order` times over (1: steps from
// one code to the next, the first from 0; 2: each step's change from the
// step before, the first from 0); false, and nothing written, when a value
// has no code or a difference passes int32 (then the floats go instead).
template <typename Code>
bool Differences(const std::vector<float>& values, Code code, int order, google::protobuf::RepeatedField<int32_t>& out) {
  out.Reserve(static_cast<int>(values.size()));
  int64_t previous_code = 0, previous_step = 0;
  for (float v : values) {
    const auto c = code(v);
    const int64_t step = c ? *c - previous_code : 0;
    const int64_t difference = order == 1 ? step : step - previous_step;
    if (!c || difference < std::numeric_limits<int32_t>::min() || difference > std::numeric_limits<int32_t>::max()) {
      out.Clear();
      return false;
    }
    out.Add(static_cast<int32_t>(difference));
    previous_code = *c, previous_step = step;
  }
  return true;
}

std::optional<int32_t> MilliDb(float power) {
  if (!std::isfinite(power) || power < 0) return std::nullopt;
  if (power < 1e-30f) return kSilentMilliDb;
  return static_cast<int32_t>(std::lround(10000 * std::log10(static_cast<double>(power))));
}

std::optional<int32_t> Millimetres(float range) {
  if (std::isinf(range) && range > 0) return kNoReturnMm;
  if (!(range >= 0) || range > 2e6f) return std::nullopt;
  return static_cast<int32_t>(std::lround(1000 * static_cast<double>(range)));
}

// The differences summed back into codes, `order` times over (as
// Differences wrote them), each given to `use`.
template <typename Use>
void ForEachCode(const google::protobuf::RepeatedField<int32_t>& differences, int order, Use use) {
  // Held within 2^40 (past any code an agent sends, which then reads as
  // NaN and validation refuses): a message of 10^5 changes of 2^31 would
  // otherwise run the sums past int64.
  constexpr int64_t kBound = int64_t{1} << 40;
  int64_t code = 0, step = 0;
  for (int32_t difference : differences) {
    step = order == 1 ? difference : std::clamp<int64_t>(step + difference, -kBound, kBound);
    code = std::clamp<int64_t>(code + step, -kBound, kBound);
    use(code);
  }
}

// The codes, each decoded.
template <typename Decode>
std::vector<float> Summed(const google::protobuf::RepeatedField<int32_t>& differences, int order, Decode decode) {
  std::vector<float> out;
  out.reserve(static_cast<size_t>(differences.size()));
  ForEachCode(differences, order, [&](int64_t code) { out.push_back(decode(code)); });
  return out;
}

// A level code no agent sends (below silence, or past a float's range)
// reads as NaN; every other is a finite power >= 0.
bool PowerCodeValid(int64_t c) { return c >= kSilentMilliDb && c <= 385000; }

// A scan's levels in their compact form, and how many times over they are
// differences (sensors.proto); none when the scan holds floats.
struct CompactLevels {
  const google::protobuf::RepeatedField<int32_t>& differences;
  int order;
};
std::optional<CompactLevels> CompactLevelsOf(const v1::AudioScan& scan) {
  if (scan.power_milli_db_step_changes_size() > 0) return CompactLevels{scan.power_milli_db_step_changes(), 2};
  if (scan.power_milli_db_steps_size() > 0) return CompactLevels{scan.power_milli_db_steps(), 1};
  return std::nullopt;
}
}  // namespace

std::vector<float> ScanPowers(const v1::AudioScan& scan) {
  const auto compact = CompactLevelsOf(scan);
  if (!compact) return {scan.powers().begin(), scan.powers().end()};
  return Summed(compact->differences, compact->order, [](int64_t c) {
    if (c == kSilentMilliDb) return 0.0f;
    if (!PowerCodeValid(c)) return std::numeric_limits<float>::quiet_NaN();
    return static_cast<float>(std::pow(10.0, static_cast<double>(c) / 10000));
  });
}

std::optional<std::pair<size_t, float>> FirstBadScanPower(const v1::AudioScan& scan) {
  const auto compact = CompactLevelsOf(scan);
  if (!compact) {
    for (int i = 0; i < scan.powers_size(); ++i)
      if (!std::isfinite(scan.powers(i)) || scan.powers(i) < 0) return std::pair{static_cast<size_t>(i), scan.powers(i)};
    return std::nullopt;
  }
  std::optional<size_t> bad;
  size_t i = 0;
  ForEachCode(compact->differences, compact->order, [&](int64_t c) {
    if (!bad && !PowerCodeValid(c)) bad = i;
    ++i;
  });
  if (!bad) return std::nullopt;
  return std::pair{*bad, std::numeric_limits<float>::quiet_NaN()};
}

size_t ScanPowerCount(const v1::AudioScan& scan) {
  return static_cast<size_t>(scan.powers_size() + scan.power_milli_db_steps_size() + scan.power_milli_db_step_changes_size());
}

std::vector<float> LaserRanges(const v1::LaserScan& scan) {
  if (scan.range_mm_steps_size() == 0) return {scan.ranges().begin(), scan.ranges().end()};
  return Summed(scan.range_mm_steps(), 1, [](int64_t mm) {
    if (mm == kNoReturnMm) return std::numeric_limits<float>::infinity();
    if (mm < 0 || mm > 2'000'000'000) return std::numeric_limits<float>::quiet_NaN();
    return static_cast<float>(static_cast<double>(mm) / 1000);
  });
}

v1::DoaMethod ToProto(DoaMethod m) {
  switch (m) {
    case DoaMethod::kSrp: return v1::DOA_METHOD_SRP;
    case DoaMethod::kSrpPhat: return v1::DOA_METHOD_SRP_PHAT;
    case DoaMethod::kMusic: return v1::DOA_METHOD_MUSIC;
  }
  return v1::DOA_METHOD_UNSPECIFIED;
}

Result<DoaMethod> FromProto(v1::DoaMethod m) {
  switch (m) {
    case v1::DOA_METHOD_SRP: return DoaMethod::kSrp;
    case v1::DOA_METHOD_SRP_PHAT: return DoaMethod::kSrpPhat;
    case v1::DOA_METHOD_MUSIC: return DoaMethod::kMusic;
    default: return Status::Error("expected a DoA method (srp, srp_phat, music), got " + std::to_string(static_cast<int>(m)));
  }
}

v1::ArrayGeometry ToProto(const ArrayGeometry& array) {
  v1::ArrayGeometry p;
  for (const auto& m : array.microphones) {
    auto& v = *p.add_microphones();
    v.set_x(m.x());
    v.set_y(m.y());
    v.set_z(m.z());
  }
  p.set_sample_rate_hz(array.sample_rate_hz);
  return p;
}

Result<ArrayGeometry> FromProto(const v1::ArrayGeometry& p) {
  if (p.microphones_size() > kMaxMicrophones)
    return Status::Error("hello.array.microphones: expected at most " + std::to_string(kMaxMicrophones) + ", got " +
                         std::to_string(p.microphones_size()));
  ArrayGeometry a;
  for (const auto& m : p.microphones()) a.microphones.emplace_back(m.x(), m.y(), m.z());
  a.sample_rate_hz = p.sample_rate_hz();
  SONOMAP_RETURN_IF_ERROR(a.Validate("hello.array."));
  return a;
}

v1::ProcessingParameters ToProto(const ProcessingOptions& o) {
  v1::ProcessingParameters p;
  for (DoaMethod m : o.methods) p.add_methods(ToProto(m));
  p.set_window_s(o.window_s);
  p.set_hop_s(o.hop_s);
  p.set_frames_per_scan(static_cast<uint32_t>(o.frames_per_scan));
  p.set_band_min_hz(o.band_min_hz);
  p.set_band_max_hz(o.band_max_hz);
  p.set_azimuths(static_cast<uint32_t>(o.azimuths));
  p.set_music_sources(static_cast<uint32_t>(o.music_sources));
  p.set_speed_of_sound(o.speed_of_sound);
  return p;
}

Result<ProcessingOptions> FromProto(const v1::ProcessingParameters& p, const ArrayGeometry& array) {
  ProcessingOptions o;
  o.methods.clear();
  if (p.methods_size() > 3)
    return Status::Error("hello.processing.methods: expected at most 3, got " + std::to_string(p.methods_size()));
  for (int i = 0; i < p.methods_size(); ++i) {
    auto m = FromProto(p.methods(i));
    if (!m.ok()) return m.status().WithContext("hello.processing.methods[" + std::to_string(i) + "]");
    o.methods.push_back(*m);
  }
  o.window_s = p.window_s();
  o.hop_s = p.hop_s();
  // uint32 on the wire: clamp before narrowing, so a huge value reads as out of range.
  const auto narrow = [](uint32_t v) { return static_cast<int>(std::min<uint32_t>(v, 1u << 30)); };
  o.frames_per_scan = narrow(p.frames_per_scan());
  o.band_min_hz = p.band_min_hz();
  o.band_max_hz = p.band_max_hz();
  o.azimuths = narrow(p.azimuths());
  o.music_sources = narrow(p.music_sources());
  o.speed_of_sound = p.speed_of_sound();
  SONOMAP_RETURN_IF_ERROR(o.Validate(array, "hello.processing."));
  return o;
}

v1::LaserMounting ToProto(const LaserMounting& l) {
  v1::LaserMounting m;
  m.set_name(l.name);
  *m.mutable_pose() = sonomap::ToProto(l.pose);
  m.set_height(l.height);
  m.set_angle_min(l.RayAngle(0));
  m.set_angle_increment(l.AngleIncrement());
  m.set_rays(static_cast<uint32_t>(l.rays));
  m.set_range_max(l.max_range);
  m.set_rate_hz(l.rate_hz);
  m.set_range_noise_std(l.range_noise_std);
  return m;
}

Result<LaserMounting> FromProto(const v1::LaserMounting& m) {
  LaserMounting l;
  l.name = m.name();
  l.pose = sonomap::FromProto(m.pose());
  l.height = m.height();
  l.fov = -2 * m.angle_min();
  l.rays = static_cast<int>(std::min<uint32_t>(m.rays(), 1u << 30));
  l.max_range = m.range_max();
  l.rate_hz = m.rate_hz();
  l.range_noise_std = m.range_noise_std();
  SONOMAP_RETURN_IF_ERROR(l.Validate());
  if (l.rays > 1 && std::abs(l.AngleIncrement() - m.angle_increment()) > 1e-9)
    return Status::Error("angle_increment: expected fov / (rays - 1) = " + std::to_string(l.AngleIncrement()) + ", got " +
                         std::to_string(m.angle_increment()));
  return l;
}

v1::AudioScan ToProto(const AudioScan& s) {
  v1::AudioScan a;
  a.set_method(ToProto(s.method));
  a.set_unit(s.calibrated ? v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2 : v1::SCAN_POWER_UNIT_DIMENSIONLESS);
  a.set_band_min_hz(s.band_min_hz);
  a.set_band_max_hz(s.band_max_hz);
  a.set_azimuth_start(s.azimuth_start);
  if (!Differences(s.powers, MilliDb, 2, *a.mutable_power_milli_db_step_changes()))
    a.mutable_powers()->Assign(s.powers.begin(), s.powers.end());
  for (const auto& p : s.peaks) {
    auto& peak = *a.add_peaks();
    peak.set_azimuth(p.azimuth);
    peak.set_power(p.power);
    peak.set_width(p.width);
  }
  a.set_window_start_unix_ns(ToUnixNanos(s.window_start));
  a.set_window_end_unix_ns(ToUnixNanos(s.window_end));
  return a;
}

AudioScan FromProto(const v1::AudioScan& a) {
  AudioScan s;
  s.method = FromProto(a.method()).ok() ? *FromProto(a.method()) : DoaMethod::kSrp;
  s.calibrated = a.unit() == v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2;
  s.band_min_hz = a.band_min_hz();
  s.band_max_hz = a.band_max_hz();
  s.azimuth_start = a.azimuth_start();
  s.powers = ScanPowers(a);
  for (const auto& p : a.peaks()) s.peaks.push_back({p.azimuth(), p.power(), p.width()});
  s.window_start = FromUnixNanos(a.window_start_unix_ns());
  s.window_end = FromUnixNanos(a.window_end_unix_ns());
  return s;
}

v1::LaserScan ToProto(const LaserScan& s) {
  v1::LaserScan l;
  l.set_name(s.name);
  *l.mutable_mounting() = sonomap::ToProto(s.mounting);
  l.set_angle_min(s.angle_min);
  l.set_angle_increment(s.angle_increment);
  if (!Differences(s.ranges, Millimetres, 1, *l.mutable_range_mm_steps())) l.mutable_ranges()->Assign(s.ranges.begin(), s.ranges.end());
  l.set_time_unix_ns(ToUnixNanos(s.time));
  l.set_range_max(s.range_max);
  return l;
}

LaserScan FromProto(const v1::LaserScan& l) {
  LaserScan s;
  s.name = l.name();
  s.mounting = sonomap::FromProto(l.mounting());
  s.angle_min = l.angle_min();
  s.angle_increment = l.angle_increment();
  s.range_max = l.range_max();
  s.time = FromUnixNanos(l.time_unix_ns());
  s.ranges = LaserRanges(l);
  return s;
}

v1::Frame ToProto(const Frame& f) {
  v1::Frame p;
  p.set_seq(f.seq);
  p.set_time_unix_ns(ToUnixNanos(f.time));
  *p.mutable_pose()->mutable_pose() = sonomap::ToProto(f.pose);
  if (f.covariance)
    for (int i = 0; i < 9; ++i) p.mutable_pose()->add_covariance((*f.covariance)(i / 3, i % 3));
  for (const auto& s : f.audio_scans) *p.add_audio_scans() = ToProto(s);
  for (const auto& l : f.lasers) *p.add_lasers() = ToProto(l);
  if (f.true_pose) *p.mutable_true_pose() = sonomap::ToProto(*f.true_pose);
  return p;
}

Frame FromProto(const v1::Frame& p) {
  Frame f;
  f.seq = p.seq();
  f.time = FromUnixNanos(p.time_unix_ns());
  f.pose = sonomap::FromProto(p.pose().pose());
  if (p.pose().covariance_size() == 9) {
    Eigen::Matrix3d c;
    for (int i = 0; i < 9; ++i) c(i / 3, i % 3) = p.pose().covariance(i);
    f.covariance = c;
  }
  for (const auto& s : p.audio_scans()) f.audio_scans.push_back(FromProto(s));
  for (const auto& l : p.lasers()) f.lasers.push_back(FromProto(l));
  if (p.has_true_pose()) f.true_pose = sonomap::FromProto(p.true_pose());
  return f;
}

}  // namespace sonomap::sensor
