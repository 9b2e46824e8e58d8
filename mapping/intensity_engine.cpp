// Paper 1's intensity engine in one file (about 800 lines): the cells'
// per-sector Kalman filters, the marking of each frame's rays, the source
// extraction and the stored cell format all read the same cell layout and
// parameters, and split apart each part would need the engine's private state.
#include "mapping/intensity_engine.h"

#include <algorithm>
#include <charconv>
#include <limits>
#include <cmath>
#include <cstring>

#include "common/json_reader.h"
#include "sensor/processing_options.h"

namespace sonomap::mapping {
namespace {

constexpr double kReferencePressureSquared = 20e-6 * 20e-6;  // (20 µPa)², Pa²
constexpr double kMinPowerPa2 = 1e-20;                       // below any real scan: keeps log10 finite

// A stored cell's header: "CINS" (little-endian) and the format version.
constexpr uint32_t kCellMagic = 0x534E4943;
constexpr uint32_t kCellVersion = 1;

void PutU32(std::string& out, uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); }
void PutF32(std::string& out, float v) { out.append(reinterpret_cast<const char*>(&v), 4); }
uint32_t GetU32(const char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
float GetF32(const char* p) {
  float v;
  std::memcpy(&v, p, 4);
  return v;
}

// atan2 to about 1e-5 rad (a minimax polynomial for atan on [0, 1]): the
// association bins are a degree wide, and this is the inner loop over every
// laser ray of every frame.
double FastAtan2(double y, double x) {
  const double ax = std::abs(x), ay = std::abs(y);
  const double big = std::max(ax, ay), small = std::min(ax, ay);
  if (big == 0) return 0;
  const double t = small / big, t2 = t * t;
  double r = ((((((-0.0046496475 * t2 + 0.0242186654) * t2 - 0.0596313808) * t2 + 0.1003977309) * t2 -
                0.1420652847) * t2 + 0.1999173611) * t2 - 0.3333284627) * t2 * t + t;
  if (ay > ax) r = kPi / 2 - r;
  if (x < 0) r = kPi - r;
  return y < 0 ? -r : r;
}

}  // namespace

const char* SectorProfileName(SectorProfile profile) {
  switch (profile) {
    case SectorProfile::kLoudest: return "loudest";
    case SectorProfile::kCountWeighted: return "count_weighted";
    case SectorProfile::kInverseVariance: return "inverse_variance";
  }
  return "?";
}

std::optional<SectorProfile> ParseSectorProfile(std::string_view name) {
  for (const SectorProfile p : {SectorProfile::kLoudest, SectorProfile::kCountWeighted, SectorProfile::kInverseVariance})
    if (name == SectorProfileName(p)) return p;
  return std::nullopt;
}

Result<IntensityParameters> IntensityParameters::FromJson(std::string_view json_object) {
  IntensityParameters p;
  if (json_object.empty()) return p;
  auto parsed = ParseJson(std::string(json_object));
  if (!parsed.ok()) return parsed.status().WithContext("intensity parameters");
  JsonReader r;
  const auto* o = r.ObjectAt(&*parsed, "intensity",
                             {"sectors", "d_min_m", "d_max_m", "delta_m", "rho0_m", "process_noise_db2",
                              "measurement_noise_db2", "initial_level_db", "initial_variance_db2", "min_updates",
                              "source_separation_m", "source_extent_m", "method", "peak_halfwidth_steps",
                              "subtract_scan_floor", "use_heights", "correct_array_response",
                              "peak_prominence_db", "min_updates_over_extent", "sector_profile",
                              "noise_grows_with_range"});
  p.sectors = static_cast<int>(r.Integer(o, "intensity", "sectors", p.sectors, 1, 72));
  p.d_min_m = r.Number(o, "intensity", "d_min_m", p.d_min_m);
  p.d_max_m = r.Number(o, "intensity", "d_max_m", p.d_max_m);
  p.delta_m = r.Number(o, "intensity", "delta_m", p.delta_m);
  p.rho0_m = r.Number(o, "intensity", "rho0_m", p.rho0_m);
  p.process_noise_db2 = r.Number(o, "intensity", "process_noise_db2", p.process_noise_db2);
  p.measurement_noise_db2 = r.Number(o, "intensity", "measurement_noise_db2", p.measurement_noise_db2);
  p.initial_level_db = r.Number(o, "intensity", "initial_level_db", p.initial_level_db);
  p.initial_variance_db2 = r.Number(o, "intensity", "initial_variance_db2", p.initial_variance_db2);
  p.min_updates = static_cast<int>(r.Integer(o, "intensity", "min_updates", p.min_updates, 0, 1'000'000'000));
  p.source_separation_m = r.Number(o, "intensity", "source_separation_m", p.source_separation_m);
  p.source_extent_m = r.Number(o, "intensity", "source_extent_m", p.source_extent_m);
  p.peak_halfwidth_steps = r.Number(o, "intensity", "peak_halfwidth_steps", p.peak_halfwidth_steps);
  p.subtract_scan_floor = r.Bool(o, "intensity", "subtract_scan_floor", p.subtract_scan_floor);
  p.use_heights = r.Bool(o, "intensity", "use_heights", p.use_heights);
  p.correct_array_response = r.Bool(o, "intensity", "correct_array_response", p.correct_array_response);
  p.peak_prominence_db = r.Number(o, "intensity", "peak_prominence_db", p.peak_prominence_db);
  p.min_updates_over_extent = r.Bool(o, "intensity", "min_updates_over_extent", p.min_updates_over_extent);
  const std::string profile = r.String(o, "intensity", "sector_profile", SectorProfileName(p.sector_profile));
  p.noise_grows_with_range = r.Bool(o, "intensity", "noise_grows_with_range", p.noise_grows_with_range);
  const std::string method = r.String(o, "intensity", "method", sensor::MethodName(p.method));
  if (!r.error()) {
    auto m = sensor::ParseMethod(method);
    if (!m.ok()) r.Fail("intensity.method", m.message());
    else p.method = *m;
  }
  if (!r.error()) {
    auto sp = ParseSectorProfile(profile);
    if (!sp) r.Fail("intensity.sector_profile", "expected loudest, count_weighted or inverse_variance, got \"" + profile + "\"");
    else p.sector_profile = *sp;
  }
  if (r.error()) return r.status();
  SONOMAP_RETURN_IF_ERROR(p.Validate());
  return p;
}

Status IntensityParameters::Validate() const {
  const auto bad = [](const char* key, const std::string& what, double v) {
    return Status::Error(std::string("intensity.") + key + ": expected " + what + ", got " + NumberText(v));
  };
  // The ranges bound what a frame can cost (cells touched per frame grow
  // with δ², d_max and the sectors), so that no parameter within them can
  // stall a site's mapping or its rebuild: 72 sectors are 5° each, finer
  // than any robot's array resolves a directivity; a DoA peak 1° wide
  // spans 1.7 m at 100 m, past any cell a map can place; a hit's
  // neighbourhood of 1 m is already wider than a machine on a wall.
  if (sectors < 1 || sectors > 72) return bad("sectors", "an integer in [1, 72]", sectors);
  if (!(d_min_m >= 0)) return bad("d_min_m", "a distance >= 0", d_min_m);
  if (!(d_max_m > d_min_m && d_max_m <= 100)) return bad("d_max_m", "a distance in (d_min_m, 100]", d_max_m);
  if (!(delta_m >= 0 && delta_m <= 1)) return bad("delta_m", "a distance in [0, 1] m", delta_m);
  if (!(rho0_m > 0 && rho0_m <= 100)) return bad("rho0_m", "a distance in (0, 100] m", rho0_m);
  if (!(process_noise_db2 >= 0 && std::isfinite(process_noise_db2))) return bad("process_noise_db2", "a variance >= 0", process_noise_db2);
  if (!(measurement_noise_db2 > 0 && std::isfinite(measurement_noise_db2)))
    return bad("measurement_noise_db2", "a variance > 0", measurement_noise_db2);
  if (!std::isfinite(initial_level_db)) return bad("initial_level_db", "a finite level", initial_level_db);
  if (!(initial_variance_db2 > 0 && std::isfinite(initial_variance_db2)))
    return bad("initial_variance_db2", "a variance > 0", initial_variance_db2);
  if (min_updates < 0) return bad("min_updates", "an integer >= 0", min_updates);
  if (!(source_separation_m >= 0 && source_separation_m <= 100))
    return bad("source_separation_m", "a distance in [0, 100] m", source_separation_m);
  if (!(source_extent_m >= 0 && source_extent_m <= 10))
    return bad("source_extent_m", "a distance in [0, 10] m", source_extent_m);
  if (!(peak_prominence_db >= 0 && peak_prominence_db <= 60))
    return bad("peak_prominence_db", "a level in [0, 60] dB", peak_prominence_db);
  if (!(peak_halfwidth_steps >= 0 && peak_halfwidth_steps <= 180))
    return bad("peak_halfwidth_steps", "a number of steering steps in [0, 180]", peak_halfwidth_steps);
  if (method == sensor::DoaMethod::kMusic)
    return Status::Error("intensity.method: expected srp or srp_phat (MUSIC has no power to map), got music");
  return OkStatus();
}

Result<std::unique_ptr<IntensityEngine>> IntensityEngine::Create(const SiteContext& site) {
  auto mine = EngineParameters(site, "intensity");
  if (!mine.ok()) return mine.status();
  auto params = IntensityParameters::FromJson(*mine);
  if (!params.ok()) return params.status();
  return std::unique_ptr<IntensityEngine>(new IntensityEngine(*params, site.prior_map));
}

IntensityEngine::IntensityEngine(IntensityParameters params, const OccupancyGrid& grid)
    : params_(params), resolution_(grid.resolution()), origin_(grid.origin()), width_(grid.width()), height_(grid.height()) {
  const int reach = static_cast<int>(std::floor(params_.delta_m / resolution_ + 1e-9));
  neighbourhood_.push_back({0, 0});
  for (int dy = -reach; dy <= reach; ++dy)
    for (int dx = -reach; dx <= reach; ++dx)
      if ((dx || dy) && std::hypot(dx, dy) * resolution_ <= params_.delta_m + 1e-9) neighbourhood_.push_back({dx, dy});
}

Eigen::Vector2d IntensityEngine::CellCentre(CellKey key) const {
  return origin_ + resolution_ * Eigen::Vector2d(key.x + 0.5, key.y + 0.5);
}

CellKey IntensityEngine::KeyOf(const Eigen::Vector2d& world) const {
  const Eigen::Vector2d u = (world - origin_) / resolution_;
  return {static_cast<int32_t>(std::floor(u.x())), static_cast<int32_t>(std::floor(u.y()))};
}

void IntensityEngine::Update(CellKey key, int sector, float level_db, float observed_from_rad, double noise_db2,
                             int64_t session, ChangeSet& changed) {
  Cell& cell = cells_[key];
  if (cell.sectors.empty())
    cell.sectors.assign(static_cast<size_t>(params_.sectors),
                        {static_cast<float>(params_.initial_level_db), static_cast<float>(params_.initial_variance_db2), 0,
                         0, 0});
  SectorEstimate& s = cell.sectors[static_cast<size_t>(sector)];
  // Predict, then update (paper 1's scalar Kalman filter): σ ← σ + q; K = σ/(σ + r); P ← P + K(z − P); σ ← (1 − K)σ.
  // The prior is as uncertain against the first observation as Table I's is
  // against one made at ρ0: scaled by r / r0, so that a range-scaled r does
  // not let P(α, 0) outweigh a far first observation.
  double sigma = s.variance_db2 + params_.process_noise_db2;
  if (s.count == 0) sigma *= noise_db2 / params_.measurement_noise_db2;
  const double gain = sigma / (sigma + noise_db2);
  s.level_db = static_cast<float>(s.level_db + gain * (level_db - s.level_db));
  s.observed_from_rad = static_cast<float>(s.count == 0 ? observed_from_rad
                                                        : s.observed_from_rad + gain * (observed_from_rad - s.observed_from_rad));
  s.variance_db2 = static_cast<float>((1 - gain) * sigma);
  ++s.count;
  s.last_session = session;
  ++cell.updates;
  auto open = std::find_if(cell.open_sessions.begin(), cell.open_sessions.end(), [&](const auto& e) { return e.first == session; });
  if (open == cell.open_sessions.end()) {
    open_session_cells_[session].push_back(key);
    open = cell.open_sessions.insert(cell.open_sessions.end(), {session, 0});
  }
  cell.best_session_updates = std::max(cell.best_session_updates, ++open->second);
  changed.Touch(key);
}

void IntensityEngine::ScanPeaks(const sensor::AudioScan& scan, std::vector<double>& azimuths) {
  azimuths.clear();
  if (params_.peak_prominence_db <= 0) {  // the agent's peaks
    for (const sensor::DoaPeak& p : scan.peaks) azimuths.push_back(p.azimuth);
    return;
  }
  for (const size_t k : peak_finder_.Find(scan.powers, params_.peak_prominence_db)) azimuths.push_back(scan.Azimuth(k));
}

double IntensityEngine::HeightAboveHit(const FrameOrigin& origin, const std::string& laser) const {
  if (!origin.shape || origin.shape->array.microphones.empty()) return 0.0;
  double array_height = 0;
  for (const auto& mic : origin.shape->array.microphones) array_height += mic.z();
  array_height /= static_cast<double>(origin.shape->array.microphones.size());
  for (const auto& mounting : origin.shape->lasers)
    if (mounting.name == laser) return array_height - mounting.height;
  return 0.0;
}

const ArrayResponse* IntensityEngine::ResponseFor(const FrameOrigin& origin, const sensor::AudioScan& scan, double rise) {
  if (!origin.shape || origin.shape->array.microphones.empty()) return nullptr;
  const auto& mics = origin.shape->array.microphones;
  const double c = origin.shape->processing.speed_of_sound;
  const auto same = [&](const CachedResponse& cached) {
    return cached.microphones == mics && cached.speed_of_sound == c && cached.response->rise_m() == rise &&
           cached.response->band_min_hz() == scan.band_min_hz && cached.response->band_max_hz() == scan.band_max_hz;
  };
  auto& mine = session_responses_[origin.session_id];
  for (const auto& cached : mine)
    if (same(cached)) return cached.response.get();
  for (const auto& [session, theirs] : session_responses_)
    for (const auto& cached : theirs)
      if (session != origin.session_id && same(cached)) {
        mine.push_back(cached);
        return cached.response.get();
      }
  const double reach = params_.d_max_m + 2.0;  // the lasers' offsets from the centre, with room
  mine.push_back({mics, c, std::make_shared<const ArrayResponse>(origin.shape->array, scan.band_min_hz, scan.band_max_hz, c, rise, reach)});
  return mine.back().response.get();
}

Status IntensityEngine::AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) {
  const sensor::AudioScan* scan = frame.Scan(params_.method);
  if (!scan || (params_.method == sensor::DoaMethod::kSrp && !scan->calibrated)) {
    ++frames_without_scan_;
    missing_scan_ = !scan ? std::string("no ") + sensor::MethodName(params_.method) + " scan"
                          : "an srp scan that is not calibrated (Pa²)";
    return Status::Error("frame " + std::to_string(frame.seq) + ": " + missing_scan_ + " (the intensity map needs it)");
  }
  ++frames_mapped_;
  const LevelBand band{scan->band_min_hz, scan->band_max_hz};
  if (!band_) band_ = band;
  else if (band_->min_hz != band.min_hz || band_->max_hz != band.max_hz)
    band_ = LevelBand{std::min(band_->min_hz, band.min_hz), std::max(band_->max_hz, band.max_hz), true};
  const size_t n = scan->powers.size();
  if (n == 0) return OkStatus();
  const double step = kTwoPi / static_cast<double>(n);

  // The azimuths within peak_halfwidth_steps of a peak, marked once per frame.
  const bool gate = params_.peak_halfwidth_steps > 0;
  if (gate) {
    near_peak_.assign(n, 0);
    const double reach = params_.peak_halfwidth_steps * step + 1e-9;
    const auto span = static_cast<long>(std::ceil(params_.peak_halfwidth_steps)) + 1;
    ScanPeaks(*scan, peak_azimuths_);
    for (const double azimuth : peak_azimuths_) {
      const double centre = (azimuth - scan->azimuth_start) / step;
      const long c = std::lround(centre);
      for (long d = -span; d <= span; ++d)
        if (std::abs(static_cast<double>(c + d) - centre) * step <= reach)
          near_peak_[static_cast<size_t>(((c + d) % static_cast<long>(n) + static_cast<long>(n)) % static_cast<long>(n))] = 1;
    }
    // Circular prefix sums of the mask: "is any azimuth in [a, b] marked" in O(1).
    marked_prefix_.assign(3 * n + 1, 0);
    for (size_t i = 0; i < 3 * n; ++i) marked_prefix_[i + 1] = marked_prefix_[i] + near_peak_[i % n];
  }
  const auto any_marked = [&](long first, long last) {  // bins, may be negative or past n
    const long count = static_cast<long>(n), length = last - first + 1;
    if (length >= count) return true;
    const long start = ((first % count) + count) % count;  // start + length < 2n: inside the prefix sums
    return marked_prefix_[static_cast<size_t>(start + length)] - marked_prefix_[static_cast<size_t>(start)] > 0;
  };
  // For each azimuth, the laser return seen from the robot's centre at the
  // nearest bearing: one pass over the rays (O(rays + azimuths)).
  best_gap_.assign(n, std::numeric_limits<double>::infinity());
  best_range_.assign(n, 0.0);
  best_laser_.assign(n, 0);
  laser_rise_.clear();
  laser_response_.clear();
  for (const sensor::LaserScan& laser : frame.lasers) {
    const double rise = params_.use_heights ? HeightAboveHit(origin, laser.name) : 0.0;
    laser_rise_.push_back(rise);
    laser_response_.push_back(params_.correct_array_response ? ResponseFor(origin, *scan, rise) : nullptr);
    const auto laser_index = static_cast<uint8_t>(std::min<size_t>(laser_rise_.size() - 1, 255));
    // The rays' directions in the robot frame: one rotation per ray (the
    // increment), no trigonometry inside the loop.
    const double c_step = std::cos(laser.angle_increment), s_step = std::sin(laser.angle_increment);
    double c = std::cos(laser.mounting.theta + laser.angle_min), s = std::sin(laser.mounting.theta + laser.angle_min);
    const Eigen::Vector2d origin = laser.mounting.translation();
    const double offset = origin.norm();
    for (size_t i = 0; i < laser.ranges.size(); ++i) {
      if (i > 0) {
        const double c_next = c * c_step - s * s_step;
        s = s * c_step + c * s_step;
        c = c_next;
        if ((i & 255) == 0) {  // keep the rotation exact over a long scan
          const double a = laser.mounting.theta + laser.angle_min + laser.angle_increment * static_cast<double>(i);
          c = std::cos(a);
          s = std::sin(a);
        }
      }
      const double r = laser.ranges[i];
      if (!std::isfinite(r)) continue;  // no return
      // The hit's distance from the centre is within |origin| of r: rays
      // that cannot pass the range gate are skipped before any arithmetic.
      if (r + offset < params_.d_min_m || r - offset > params_.d_max_m) continue;
      if (gate) {
        // The hit's bearing is within asin(|origin| / r) of the ray's own
        // direction: skip the ray when no marked azimuth is that near.
        const double ray = laser.mounting.theta + laser.angle_min + laser.angle_increment * static_cast<double>(i) -
                           scan->azimuth_start;
        const double slack = (offset >= r ? kPi : std::asin(offset / r)) / step + 1.0;
        const double centre = ray / step;
        if (!any_marked(static_cast<long>(std::floor(centre - slack)), static_cast<long>(std::ceil(centre + slack)))) continue;
      }
      const Eigen::Vector2d hit = origin + r * Eigen::Vector2d(c, s);  // robot frame
      // In [0, 2π) without fmod: the atan2 is in [-π, π], azimuth_start in [0, 2π).
      double bearing = FastAtan2(hit.y(), hit.x()) - scan->azimuth_start;
      while (bearing < 0) bearing += kTwoPi;
      while (bearing >= kTwoPi) bearing -= kTwoPi;
      const auto nearest = static_cast<size_t>(bearing / step + 0.5);  // may be n: azimuth 0 from above
      const double gap = std::abs(bearing - static_cast<double>(nearest) * step);
      const size_t k = nearest % n;
      if (gap < best_gap_[k]) {
        best_gap_[k] = gap;
        best_range_[k] = hit.norm();
        best_laser_[k] = laser_index;
      }
    }
  }
  // The scan's diffuse floor: its median power. What every direction
  // receives (diffuse noise, reverberation, other sources' sidelobes) does
  // not fall off with the range, so scaling it by (ρ/ρ0)² would credit far
  // surfaces with sound they do not radiate; only the excess over the floor
  // is the direct sound from the hit surface.
  double floor_pa2 = 0;
  if (params_.subtract_scan_floor) {
    floor_scratch_.assign(scan->powers.begin(), scan->powers.end());
    const auto middle = floor_scratch_.begin() + static_cast<long>(n / 2);
    std::nth_element(floor_scratch_.begin(), middle, floor_scratch_.end());
    floor_pa2 = *middle;
  }
  const Eigen::Vector2d robot = frame.pose.translation();
  const double sector_width = kTwoPi / params_.sectors;
  for (size_t k = 0; k < n; ++k) {
    // A ray more than half a steering step away belongs to no azimuth of ours.
    if (!(best_gap_[k] <= step / 2 + 1e-12)) continue;
    if (gate && !near_peak_[k]) continue;
    const double rho = best_range_[k];
    if (rho < params_.d_min_m || rho > params_.d_max_m) continue;
    const double azimuth = frame.pose.theta + scan->azimuth_start + step * static_cast<double>(k);
    const Eigen::Vector2d hit = robot + rho * Eigen::Vector2d(std::cos(azimuth), std::sin(azimuth));
    const CellKey key = KeyOf(hit);
    const Eigen::Vector2d centre = CellCentre(key);
    const double beta = WrapAnglePositive(std::atan2(robot.y() - centre.y(), robot.x() - centre.x()));
    const int sector = std::min(params_.sectors - 1, static_cast<int>(beta / sector_width));
    const double direct_pa2 = static_cast<double>(scan->powers[k]) - floor_pa2;
    if (params_.subtract_scan_floor && !(direct_pa2 > 0)) continue;  // nothing above the floor from here
    // What the hit point radiates at ρ0: the scan over the array's response
    // to a source there (array_response.h), or, without the session's
    // geometry, the paper's (ρ/ρ0)² J with the slant distance from the hit
    // point, at its laser's height, to the array.
    const ArrayResponse* response = laser_response_[best_laser_[k]];
    const double rise = laser_rise_[best_laser_[k]];
    const double spreading = response ? 1.0 / response->Response(step * static_cast<double>(k) + scan->azimuth_start, rho)
                                      : rho * rho + rise * rise;
    const double z = spreading / (params_.rho0_m * params_.rho0_m) * std::max(direct_pa2, kMinPowerPa2);
    const auto level = static_cast<float>(10.0 * std::log10(z / kReferencePressureSquared));
    // r of Table I is the noise of an observation made at ρ0; made at ρ, the
    // direct sound is (ρ/ρ0)² weaker against the same reverberation and
    // noise, and so is the observation's weight (`noise_grows_with_range`).
    const double noise_db2 = params_.noise_grows_with_range
                                 ? params_.measurement_noise_db2 * spreading / (params_.rho0_m * params_.rho0_m)
                                 : params_.measurement_noise_db2;
    const auto observed_from = static_cast<float>(beta - sector_width * sector);
    for (const CellKey& d : neighbourhood_)
      Update({key.x + d.x, key.y + d.y}, sector, level, observed_from, noise_db2, origin.session_id, changed);
  }
  return OkStatus();
}

Status IntensityEngine::EndSession(int64_t session_id, ChangeSet& changed) {
  session_responses_.erase(session_id);
  // Its counts are folded into each cell's best; the entries go.
  if (const auto it = open_session_cells_.find(session_id); it != open_session_cells_.end()) {
    for (const CellKey& key : it->second) {
      auto& open = cells_[key].open_sessions;
      open.erase(std::remove_if(open.begin(), open.end(), [&](const auto& e) { return e.first == session_id; }), open.end());
      changed.Touch(key);
    }
    open_session_cells_.erase(it);
  }
  return OkStatus();
}

// The state's layout since the levels' band is kept: kStateMagic, the two
// counters (8 bytes each), the band (two doubles, a byte: 0 none, 1 one
// band, 2 mixed), then what the last refused frame lacked. Before it: the
// two counters and that text. An older state cannot begin with the magic:
// its first 8 bytes are frames_mapped_, and "SMI2" as its low half would be
// a count of 8.4e8 frames (2.7 robot-years at 10 Hz on one site).
constexpr char kStateMagic[4] = {'S', 'M', 'I', '2'};

std::string IntensityEngine::StateBytes() const {
  std::string out(kStateMagic, 4);
  out.append(reinterpret_cast<const char*>(&frames_mapped_), 8);
  out.append(reinterpret_cast<const char*>(&frames_without_scan_), 8);
  const double band[2] = {band_ ? band_->min_hz : 0.0, band_ ? band_->max_hz : 0.0};
  out.append(reinterpret_cast<const char*>(band), 16);
  out += static_cast<char>(!band_ ? 0 : band_->mixed ? 2 : 1);
  out += missing_scan_;
  return out;
}

Status IntensityEngine::LoadState(std::string_view bytes) {
  if (bytes.empty()) return OkStatus();  // stored before the counters were
  const bool v2 = bytes.size() >= 4 && std::memcmp(bytes.data(), kStateMagic, 4) == 0;
  const size_t fixed = v2 ? 4 + 16 + 16 + 1 : 16;
  if (bytes.size() < fixed)
    return Status::Error("intensity state: " + std::to_string(bytes.size()) + " bytes, expected " + std::to_string(fixed) + " or more");
  const char* at = bytes.data() + (v2 ? 4 : 0);
  std::memcpy(&frames_mapped_, at, 8);
  std::memcpy(&frames_without_scan_, at + 8, 8);
  band_.reset();
  if (v2) {
    double band[2];
    std::memcpy(band, at + 16, 16);
    const auto kind = static_cast<uint8_t>(at[32]);
    if (kind > 2) return Status::Error("intensity state: band kind " + std::to_string(kind) + ", expected 0, 1 or 2");
    if (kind) band_ = LevelBand{band[0], band[1], kind == 2};
  }
  missing_scan_ = std::string(bytes.substr(fixed));
  return OkStatus();
}

std::string IntensityEngine::Note() const {
  if (frames_mapped_ > 0 || frames_without_scan_ == 0) return "";
  return "no intensity map: none of the site's " + std::to_string(frames_without_scan_) + " frames has a calibrated " +
         sensor::MethodName(params_.method) + " scan (the last had " + missing_scan_ +
         "); stream with --methods srp (or srp,music)";
}

std::string IntensityEngine::EmptyReason() const {
  if (!frames_mapped_ || !MapSources().empty()) return "";
  if (cells_.empty())
    return "intensity: no source: " + std::to_string(frames_mapped_) + " frames, and no scan's sound fell on a surface the lasers saw";
  return "intensity: no source: " + std::to_string(cells_.size()) + " cells heard in " + std::to_string(frames_mapped_) +
         " frames, none more than K_min = " + std::to_string(params_.min_updates) + " times in one session";
}

std::string IntensityEngine::CellBytes(CellKey key) const {
  const auto it = cells_.find(key);
  if (it == cells_.end()) return "";
  std::string out;
  out.reserve(28 + 24 * it->second.sectors.size());
  PutU32(out, kCellMagic);
  PutU32(out, kCellVersion << 16 | static_cast<uint32_t>(it->second.sectors.size()));
  PutU32(out, it->second.updates);
  for (const SectorEstimate& s : it->second.sectors) {
    PutF32(out, s.level_db);
    PutF32(out, s.variance_db2);
    PutU32(out, s.count);
    PutF32(out, s.observed_from_rad);
    out.append(reinterpret_cast<const char*>(&s.last_session), 8);
  }
  PutU32(out, it->second.best_session_updates);
  PutU32(out, static_cast<uint32_t>(it->second.open_sessions.size()));
  for (const auto& [session, count] : it->second.open_sessions) {
    out.append(reinterpret_cast<const char*>(&session), 8);
    PutU32(out, count);
  }
  return out;
}

Status IntensityEngine::LoadCell(CellKey key, std::string_view bytes) {
  const auto t_count = static_cast<size_t>(params_.sectors);
  const auto where = [&] { return "intensity cell (" + std::to_string(key.x) + ", " + std::to_string(key.y) + "): "; };
  // After the updates: T records of `stride` bytes; with session counts,
  // the best session's updates and the open sessions' (8 + 12 each).
  const size_t records = 4 + 24 * t_count;
  size_t stride = 0, open_count = 0;
  bool session_counts = false;
  if (bytes.size() >= 8 && GetU32(bytes.data()) == kCellMagic) {
    // The header (CellBytes), then the body of 24-byte records with counts.
    const uint32_t word = GetU32(bytes.data() + 4);
    const uint32_t version = word >> 16, sectors = word & 0xffff;
    if (version != kCellVersion)
      return Status::Error(where() + "format version " + std::to_string(version) + ", this server reads " +
                           std::to_string(kCellVersion) + " (stored by a newer server?)");
    if (sectors != t_count)
      return Status::Error(where() + "stored with " + std::to_string(sectors) + " sectors, the site's engine has " +
                           std::to_string(t_count) + " (intensity.sectors changed: rebuild the site)");
    bytes.remove_prefix(8);
    open_count = bytes.size() >= records + 8 ? GetU32(bytes.data() + records + 4) : 0;
    if (bytes.size() < records + 8 || bytes.size() != records + 8 + 12 * open_count)
      return Status::Error(where() + std::to_string(bytes.size() + 8) + " bytes, expected " +
                           std::to_string(8 + records + 8) + " and 12 per open session");
    stride = 24, session_counts = true;
  } else {
    // The unversioned layouts, stored before the header, told apart by
    // size. Maps stored before sessions were counted (their best session
    // taken as all updates), before sectors kept where they were observed
    // from (20 bytes: taken as the sector's middle) or their last session
    // (12 bytes) still load; a rebuild recomputes them. (An unversioned
    // cell cannot begin with kCellMagic: that would be its update count,
    // some 1.4e9.)
    if (bytes.size() >= records + 8) {
      open_count = GetU32(bytes.data() + records + 4);
      session_counts = open_count <= 1024 && bytes.size() == records + 8 + 12 * open_count;
      if (session_counts) stride = 24;
    }
    for (const size_t candidate : {24, 20, 12})
      if (bytes.size() == 4 + candidate * t_count) stride = candidate;
    if (stride == 0)
      return Status::Error(where() + std::to_string(bytes.size()) + " bytes, expected " + std::to_string(records + 8) +
                           " and 12 per open session (the site's sector count changed?)");
  }
  const auto middle = static_cast<float>(kPi / params_.sectors);
  Cell cell;
  cell.updates = GetU32(bytes.data());
  cell.best_session_updates = cell.updates;
  if (session_counts) {
    const char* p = bytes.data() + records;
    cell.best_session_updates = GetU32(p);
    for (size_t i = 0; i < open_count; ++i) {
      int64_t session = 0;
      std::memcpy(&session, p + 8 + 12 * i, 8);
      cell.open_sessions.emplace_back(session, GetU32(p + 16 + 12 * i));
    }
  }
  cell.sectors.resize(t_count);
  for (size_t t = 0; t < t_count; ++t) {
    const char* p = bytes.data() + 4 + stride * t;
    cell.sectors[t] = {GetF32(p), GetF32(p + 4), GetU32(p + 8), stride == 24 ? GetF32(p + 12) : middle, 0};
    if (stride >= 20) std::memcpy(&cell.sectors[t].last_session, p + (stride == 24 ? 16 : 12), 8);
  }
  // Loaded again over itself: the open sessions' lists must not hold it twice.
  if (const auto previous = cells_.find(key); previous != cells_.end())
    for (const auto& [session, count] : previous->second.open_sessions) {
      auto& list = open_session_cells_[session];
      list.erase(std::remove(list.begin(), list.end(), key), list.end());
    }
  for (const auto& [session, count] : cell.open_sessions) open_session_cells_[session].push_back(key);
  cells_[key] = std::move(cell);
  return OkStatus();
}

uint32_t IntensityEngine::Evidence(CellKey key) const {
  const auto it = cells_.find(key);
  return it == cells_.end() ? 0 : it->second.best_session_updates;
}

std::vector<std::string> IntensityEngine::LayerNames() const {
  std::vector<std::string> out{"max"};
  for (int t = 1; t <= params_.sectors; ++t) out.push_back(std::to_string(t));
  return out;
}

Result<LayerGrid> IntensityEngine::Layer(const std::string& name) const {
  int sector = -1;  // -1: max
  if (name != "max") {
    int t = 0;
    const auto [end, ec] = std::from_chars(name.data(), name.data() + name.size(), t);
    if (ec != std::errc() || end != name.data() + name.size() || t < 1 || t > params_.sectors)
      return Status::Error("sector: expected max or 1.." + std::to_string(params_.sectors) + ", got \"" + name + "\"");
    sector = t - 1;
  }
  LayerGrid layer;
  layer.unit = LevelUnit(band_);
  const double width_deg = 360.0 / params_.sectors;
  char text[128];
  if (sector < 0) std::snprintf(text, sizeof text, "intensity, max over %d sectors", params_.sectors);
  else std::snprintf(text, sizeof text, "intensity, sector %d (%.0f-%.0f deg)", sector + 1, width_deg * sector, width_deg * (sector + 1));
  layer.description = text;
  layer.values.assign(static_cast<size_t>(width_) * static_cast<size_t>(height_), std::numeric_limits<float>::quiet_NaN());
  const double re_1m = 20.0 * std::log10(params_.rho0_m);
  for (const auto& [key, cell] : cells_) {
    if (key.x < 0 || key.y < 0 || key.x >= width_ || key.y >= height_) continue;  // beyond the prior map
    if (cell.best_session_updates <= static_cast<uint32_t>(params_.min_updates)) continue;
    std::optional<double> level;
    if (sector < 0) level = MaxLevel(key);
    else if (cell.sectors[static_cast<size_t>(sector)].count > 0) level = cell.sectors[static_cast<size_t>(sector)].level_db;
    if (level)
      layer.values[static_cast<size_t>(key.y) * static_cast<size_t>(width_) + static_cast<size_t>(key.x)] =
          static_cast<float>(*level + re_1m);
  }
  return layer;
}

std::optional<double> IntensityEngine::MaxLevel(CellKey key, std::optional<int64_t> session) const {
  const auto it = cells_.find(key);
  if (it == cells_.end()) return std::nullopt;
  std::optional<double> best;
  for (const SectorEstimate& s : it->second.sectors)
    if (s.count > 0 && (!session || s.last_session == *session) && (!best || s.level_db > *best)) best = s.level_db;
  return best;
}

void IntensityEngine::SeenCells(const FrameOrigin&, const sensor::Frame& frame, SeenLevels& seen) const {
  const sensor::AudioScan* scan = frame.Scan(params_.method);
  const bool levels = scan && scan->calibrated && !scan->powers.empty();
  const Eigen::Vector2d robot = frame.pose.translation();
  const size_t n = levels ? scan->powers.size() : 0;
  const double step = levels ? kTwoPi / static_cast<double>(n) : 0.0;
  // What each azimuth holds, dB re (20 µPa)²: one logarithm per azimuth, not per place.
  std::vector<float> azimuth_db(n);
  for (size_t k = 0; k < n; ++k)
    azimuth_db[k] = static_cast<float>(
        10.0 * std::log10(std::max(static_cast<double>(scan->powers[k]), kMinPowerPa2) / kReferencePressureSquared));
  const auto observe = [&](const Eigen::Vector2d& point) {
    if (!levels) return seen.Observe(KeyOf(point), kHeardAnything);
    const Eigen::Vector2d d = point - robot;
    double bearing = FastAtan2(d.y(), d.x()) - frame.pose.theta - scan->azimuth_start;
    bearing -= kTwoPi * std::floor(bearing / kTwoPi);
    const size_t k = static_cast<size_t>(bearing / step + 0.5) % n;
    const double spreading = std::max(d.squaredNorm(), params_.d_min_m * params_.d_min_m);  // (ρ / 1 m)²
    seen.Observe(KeyOf(point), azimuth_db[k] + static_cast<float>(10.0 * std::log10(spreading)));
  };
  // The open floor too, a change block apart along rays a block apart at
  // d_max: a source standing there in the open would have been heard.
  const double block_m = SeenBlockCells(resolution_) * resolution_;
  const double ray_step = block_m / params_.d_max_m;
  for (const sensor::LaserScan& laser : frame.lasers) {
    const Pose2 mounting = frame.pose * laser.mounting;  // the laser in the world
    double last_open = -std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < laser.ranges.size(); ++i) {
      const double r = laser.ranges[i];
      const double a = mounting.theta + laser.angle_min + laser.angle_increment * static_cast<double>(i);
      const Eigen::Vector2d direction(std::cos(a), std::sin(a));
      if (std::isfinite(r)) {
        const Eigen::Vector2d hit = mounting.translation() + r * direction;
        const double rho = (hit - robot).norm();
        if (rho >= params_.d_min_m && rho <= params_.d_max_m) observe(hit);
      }
      if (a - last_open < ray_step) continue;
      last_open = a;
      const double reach = std::min(std::isfinite(r) ? r : params_.d_max_m, params_.d_max_m);  // no return: open to d_max
      for (double s = params_.d_min_m; s < reach; s += block_m) observe(mounting.translation() + s * direction);
    }
  }
}

std::vector<IntensitySource> IntensityEngine::Sources(std::optional<int64_t> session) const {
  struct Candidate {
    CellKey key;
    double level;
  };
  std::vector<Candidate> candidates;
  const auto usable = [&](const SectorEstimate& e) { return e.count > 0 && (!session || e.last_session == *session); };
  const bool per_cell = !params_.min_updates_over_extent;
  for (const auto& [key, cell] : cells_) {
    if (per_cell && cell.best_session_updates <= static_cast<uint32_t>(params_.min_updates)) continue;
    if (const auto level = MaxLevel(key, session)) candidates.push_back({key, *level});
  }
  // Strongest first; ties by key, so the result does not depend on the hash map's order.
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.level != b.level) return a.level > b.level;
    return a.key.Pack() < b.key.Pack();
  });
  std::vector<IntensitySource> out;
  const double separation2 = params_.source_separation_m * params_.source_separation_m;
  const double extent = params_.source_extent_m;
  const auto reach = static_cast<int>(std::floor(extent / resolution_ + 1e-9));
  for (const Candidate& c : candidates) {
    const Eigen::Vector2d peak = CellCentre(c.key);
    if (std::any_of(out.begin(), out.end(), [&](const IntensitySource& s) {
          return (CellCentre(s.cell) - peak).squaredNorm() < separation2;
        }))
      continue;
    // The source's extent: the observed cells within source_extent_m of the
    // maximum. Each cell is hit from the robot positions whose DoA ray
    // reaches it, so a single cell's sectors show where it was hit from
    // (often one side), not how the source radiates; pooled over the
    // extent they do. Its position is the centroid of the extent weighted by
    // updates × linear max level: where the hits concentrate, not the cell
    // whose last observation was the loudest.
    // Per sector: the loudest cell's estimate, or the sums of a weighted
    // mean (weights: counts over linear power, or the filters' information).
    struct Pool {
      double weight = 0, level = 0, observed_from = 0, variance = 0;
      const SectorEstimate* loudest = nullptr;
      uint32_t count = 0;
    };
    std::vector<Pool> pools(static_cast<size_t>(params_.sectors));
    Eigen::Vector2d weighted = Eigen::Vector2d::Zero();
    double weight_sum = 0;
    uint32_t updates = 0;
    for (int dy = -reach; dy <= reach; ++dy)
      for (int dx = -reach; dx <= reach; ++dx) {
        if (std::hypot(dx, dy) * resolution_ > extent + 1e-9) continue;
        const CellKey key{c.key.x + dx, c.key.y + dy};
        const auto it = cells_.find(key);
        if (it == cells_.end()) continue;
        const auto level = MaxLevel(key, session);
        if (!level) continue;
        const double w = static_cast<double>(it->second.updates) * std::pow(10.0, (*level - c.level) / 10.0);
        weighted += w * CellCentre(key);
        weight_sum += w;
        updates += it->second.best_session_updates;
        for (size_t t = 0; t < pools.size(); ++t) {
          const SectorEstimate& e = it->second.sectors[t];
          if (!usable(e)) continue;
          Pool& pool = pools[t];
          pool.count += e.count;
          if (!pool.loudest || e.level_db > pool.loudest->level_db) pool.loudest = &e;
          switch (params_.sector_profile) {
            case SectorProfile::kLoudest: break;
            case SectorProfile::kCountWeighted: {
              const double w = e.count;
              pool.weight += w;
              pool.level += w * std::pow(10.0, (e.level_db - c.level) / 10.0);
              pool.variance += w * static_cast<double>(e.variance_db2);
              pool.observed_from += w * e.observed_from_rad;
              break;
            }
            case SectorProfile::kInverseVariance: {
              const double w = 1.0 / std::max(static_cast<double>(e.variance_db2), 1e-6);
              pool.weight += w;
              pool.level += w * e.level_db;  // in dB, as the filters run
              pool.variance += 1;            // the pooled variance is 1 / Σ w
              pool.observed_from += w * e.observed_from_rad;
              break;
            }
          }
        }
      }
    IntensitySource s;
    const Eigen::Vector2d at = weight_sum > 0 ? Eigen::Vector2d(weighted / weight_sum) : peak;
    s.x = at.x();
    s.y = at.y();
    s.cell = c.key;
    if (!per_cell && updates <= static_cast<uint32_t>(params_.min_updates)) continue;
    s.level_db = c.level;
    s.level_db_re_1m = c.level + 20.0 * std::log10(params_.rho0_m / 1.0);
    s.updates = updates;
    s.sectors.resize(pools.size());
    for (size_t t = 0; t < pools.size(); ++t) {
      const Pool& pool = pools[t];
      if (pool.count == 0) continue;
      SectorEstimate& e = s.sectors[t];
      e.count = pool.count;
      switch (params_.sector_profile) {
        case SectorProfile::kLoudest:
          e.level_db = pool.loudest->level_db;
          e.variance_db2 = pool.loudest->variance_db2;
          e.observed_from_rad = pool.loudest->observed_from_rad;
          break;
        case SectorProfile::kCountWeighted:
          e.level_db = static_cast<float>(c.level + 10.0 * std::log10(pool.level / pool.weight));
          e.variance_db2 = static_cast<float>(pool.variance / pool.weight);
          e.observed_from_rad = static_cast<float>(pool.observed_from / pool.weight);
          break;
        case SectorProfile::kInverseVariance:
          e.level_db = static_cast<float>(pool.level / pool.weight);
          e.variance_db2 = static_cast<float>(1.0 / pool.weight);
          e.observed_from_rad = static_cast<float>(pool.observed_from / pool.weight);
          break;
      }
    }
    s.direction = MainDirection(s.sectors);
    out.push_back(std::move(s));
  }
  return out;
}

std::optional<double> IntensityEngine::MainDirection(const std::vector<SectorEstimate>& sectors) const {
  // The strongest observed sector, refined by a parabola (in dB, as a
  // spectral peak is interpolated) through its level and its two
  // neighbours' when both were observed, else by the power-weighted circular
  // mean with the one that was. Each sector's level stands at the angle it
  // was observed from, not at its middle: a sector seen only near one edge
  // reads that edge's level, and placing it at the middle would bend the
  // direction towards it by up to half a sector.
  const int t_count = params_.sectors;
  const double width = kTwoPi / t_count;
  int best = -1;
  for (int t = 0; t < t_count; ++t) {
    const auto& e = sectors[static_cast<size_t>(t)];
    if (e.count > 0 && (best < 0 || e.level_db > sectors[static_cast<size_t>(best)].level_db)) best = t;
  }
  if (best < 0) return std::nullopt;
  const auto angle_of = [&](int t) { return width * t + sectors[static_cast<size_t>(t)].observed_from_rad; };
  const SectorEstimate& b = sectors[static_cast<size_t>(best)];
  const double centre = angle_of(best);
  if (t_count < 3) return WrapAngle(centre);  // the neighbours are the sector itself
  const int lower_t = (best + t_count - 1) % t_count, upper_t = (best + 1) % t_count;
  const SectorEstimate& lower = sectors[static_cast<size_t>(lower_t)];
  const SectorEstimate& upper = sectors[static_cast<size_t>(upper_t)];
  const double x0 = angle_of(lower_t) - (lower_t > best ? kTwoPi : 0.0);  // unwrapped beside `centre`
  const double x2 = angle_of(upper_t) + (upper_t < best ? kTwoPi : 0.0);
  if (lower.count > 0 && upper.count > 0 && x0 < centre && centre < x2) {
    // The vertex of the parabola through (x0, y0), (x1, y1), (x2, y2), kept
    // between the outer two.
    const double y0 = lower.level_db, y1 = b.level_db, y2 = upper.level_db;
    const double d01 = (y1 - y0) / (centre - x0), d12 = (y2 - y1) / (x2 - centre);
    const double a = (d12 - d01) / (x2 - x0);
    if (!(a < 0)) return WrapAngle(centre);  // not a peak: the strongest sector stands
    const double vertex = 0.5 * (x0 + centre) - d01 / (2 * a);
    return WrapAngle(std::clamp(vertex, x0, x2));
  }
  Eigen::Vector2d sum(std::cos(centre), std::sin(centre));
  for (const auto& [e, t] : {std::pair{&lower, lower_t}, std::pair{&upper, upper_t}}) {
    if (e->count == 0) continue;
    const double w = std::pow(10.0, (e->level_db - b.level_db) / 10.0), a = angle_of(t);
    sum += w * Eigen::Vector2d(std::cos(a), std::sin(a));
  }
  return std::atan2(sum.y(), sum.x());
}

std::vector<MapSource> IntensityEngine::MapSources() const { return ToMapSources(Sources()); }

std::vector<MapSource> IntensityEngine::SessionSources(int64_t session_id) const {
  return ToMapSources(Sources(session_id));
}

std::vector<MapSource> IntensityEngine::ToMapSources(const std::vector<IntensitySource>& sources) const {
  std::vector<MapSource> out;
  const double width = kTwoPi / params_.sectors;
  for (const IntensitySource& s : sources) {
    MapSource m;
    m.x = s.x;
    m.y = s.y;
    m.level_db = s.level_db_re_1m;
    m.level_band = band_;
    m.direction = s.direction;
    uint32_t observed = 0;
    for (size_t t = 0; t < s.sectors.size(); ++t) {
      const SectorEstimate& e = s.sectors[t];
      // Levels re 1 m, like the source's; an unobserved sector keeps count 0.
      m.sectors.push_back({width * static_cast<double>(t), width * static_cast<double>(t + 1),
                           e.level_db + 20.0 * std::log10(params_.rho0_m), e.variance_db2, e.count});
      observed += e.count > 0 ? 1 : 0;
    }
    // The share of sectors observed, and of the update threshold reached.
    m.confidence = std::min(1.0, static_cast<double>(s.updates) / (2.0 * std::max(1, params_.min_updates))) *
                   static_cast<double>(observed) / static_cast<double>(params_.sectors);
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace sonomap::mapping
