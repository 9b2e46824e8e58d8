#include "server/mapping/intensity_engine.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/json_reader.h"
#include "sensor/processing_options.h"

namespace sonomap::mapping {
namespace {

constexpr double kReferencePressureSquared = 20e-6 * 20e-6;  // (20 µPa)², Pa²
constexpr double kMinPowerPa2 = 1e-20;                       // below any real scan: keeps log10 finite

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

Result<IntensityParameters> IntensityParameters::FromJson(std::string_view json_object) {
  IntensityParameters p;
  if (json_object.empty()) return p;
  auto parsed = ParseJson(std::string(json_object));
  if (!parsed.ok()) return parsed.status().WithContext("intensity parameters");
  JsonReader r;
  const auto* o = r.ObjectAt(&*parsed, "intensity",
                             {"sectors", "d_min_m", "d_max_m", "delta_m", "rho0_m", "process_noise_db2",
                              "measurement_noise_db2", "initial_level_db", "initial_variance_db2", "min_updates",
                              "source_separation_m", "method", "peak_halfwidth_steps"});
  p.sectors = static_cast<int>(r.Integer(o, "intensity", "sectors", p.sectors, 1, 360));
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
  p.peak_halfwidth_steps = r.Number(o, "intensity", "peak_halfwidth_steps", p.peak_halfwidth_steps);
  const std::string method = r.String(o, "intensity", "method", sensor::MethodName(p.method));
  if (!r.error()) {
    auto m = sensor::ParseMethod(method);
    if (!m.ok()) r.Fail("intensity.method", m.message());
    else p.method = *m;
  }
  if (r.error()) return r.status();
  SONOMAP_RETURN_IF_ERROR(p.Validate());
  return p;
}

Status IntensityParameters::Validate() const {
  const auto bad = [](const char* key, const std::string& what, double v) {
    return Status::Error(std::string("intensity.") + key + ": expected " + what + ", got " + NumberText(v));
  };
  if (sectors < 1 || sectors > 360) return bad("sectors", "an integer in [1, 360]", sectors);
  if (!(d_min_m >= 0)) return bad("d_min_m", "a distance >= 0", d_min_m);
  if (!(d_max_m > d_min_m && d_max_m <= 1000)) return bad("d_max_m", "a distance in (d_min_m, 1000]", d_max_m);
  if (!(delta_m >= 0 && delta_m <= 10)) return bad("delta_m", "a distance in [0, 10] m", delta_m);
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
  if (!(peak_halfwidth_steps >= 0 && peak_halfwidth_steps <= 180))
    return bad("peak_halfwidth_steps", "a number of steering steps in [0, 180]", peak_halfwidth_steps);
  if (method == sensor::DoaMethod::kMusic)
    return Status::Error("intensity.method: expected srp or srp_phat (MUSIC has no power to map), got music");
  return OkStatus();
}

Result<std::unique_ptr<IntensityEngine>> IntensityEngine::Create(const SiteContext& site) {
  // The site's parameters are a JSON object keyed by engine name.
  std::string mine;
  if (!site.parameters.empty() && site.parameters != "{}") {
    auto parsed = ParseJson(site.parameters);
    if (!parsed.ok()) return parsed.status().WithContext("site parameters");
    if (const auto* o = parsed->if_object(); o && o->contains("intensity"))
      mine = boost::json::serialize(o->at("intensity"));
  }
  auto params = IntensityParameters::FromJson(mine);
  if (!params.ok()) return params.status();
  return std::unique_ptr<IntensityEngine>(new IntensityEngine(*params, site.prior_map));
}

IntensityEngine::IntensityEngine(IntensityParameters params, const OccupancyGrid& grid)
    : params_(params), resolution_(grid.resolution()), origin_(grid.origin()) {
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

void IntensityEngine::Update(CellKey key, int sector, float level_db, ChangeSet& changed) {
  Cell& cell = cells_[key];
  if (cell.sectors.empty())
    cell.sectors.assign(static_cast<size_t>(params_.sectors),
                        {static_cast<float>(params_.initial_level_db), static_cast<float>(params_.initial_variance_db2), 0});
  SectorEstimate& s = cell.sectors[static_cast<size_t>(sector)];
  // Predict, then update (NOTES.md): σ ← σ + q; K = σ/(σ + r); P ← P + K(z − P); σ ← (1 − K)σ.
  const double sigma = s.variance_db2 + params_.process_noise_db2;
  const double gain = sigma / (sigma + params_.measurement_noise_db2);
  s.level_db = static_cast<float>(s.level_db + gain * (level_db - s.level_db));
  s.variance_db2 = static_cast<float>((1 - gain) * sigma);
  ++s.count;
  ++cell.updates;
  changed.Touch(key);
}

Status IntensityEngine::AddFrame(const FrameOrigin&, const sensor::Frame& frame, ChangeSet& changed) {
  const sensor::AudioScan* scan = frame.Scan(params_.method);
  if (!scan) return Status::Error(std::string("frame ") + std::to_string(frame.seq) + ": no " +
                                  sensor::MethodName(params_.method) + " scan (the intensity map needs it)");
  if (params_.method == sensor::DoaMethod::kSrp && !scan->calibrated)
    return Status::Error("frame " + std::to_string(frame.seq) + ": the srp scan is not calibrated (Pa²)");
  const size_t n = scan->powers.size();
  if (n == 0) return OkStatus();
  const double step = kTwoPi / static_cast<double>(n);

  // The azimuths within peak_halfwidth_steps of a peak, marked once per frame.
  const bool gate = params_.peak_halfwidth_steps > 0;
  if (gate) {
    near_peak_.assign(n, 0);
    const double reach = params_.peak_halfwidth_steps * step + 1e-9;
    const auto span = static_cast<long>(std::ceil(params_.peak_halfwidth_steps)) + 1;
    for (const sensor::DoaPeak& p : scan->peaks) {
      const double centre = (p.azimuth - scan->azimuth_start) / step;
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
  for (const sensor::LaserScan& laser : frame.lasers) {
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
      }
    }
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
    const double z = (rho / params_.rho0_m) * (rho / params_.rho0_m) * std::max<double>(scan->powers[k], kMinPowerPa2);
    const auto level = static_cast<float>(10.0 * std::log10(z / kReferencePressureSquared));
    for (const CellKey& d : neighbourhood_) Update({key.x + d.x, key.y + d.y}, sector, level, changed);
  }
  return OkStatus();
}

Status IntensityEngine::EndSession(int64_t, ChangeSet&) { return OkStatus(); }

std::string IntensityEngine::CellBytes(CellKey key) const {
  const auto it = cells_.find(key);
  if (it == cells_.end()) return "";
  std::string out;
  out.reserve(4 + 12 * it->second.sectors.size());
  PutU32(out, it->second.updates);
  for (const SectorEstimate& s : it->second.sectors) {
    PutF32(out, s.level_db);
    PutF32(out, s.variance_db2);
    PutU32(out, s.count);
  }
  return out;
}

Status IntensityEngine::LoadCell(CellKey key, std::string_view bytes) {
  const size_t expected = 4 + 12 * static_cast<size_t>(params_.sectors);
  if (bytes.size() != expected)
    return Status::Error("intensity cell (" + std::to_string(key.x) + ", " + std::to_string(key.y) + "): " +
                         std::to_string(bytes.size()) + " bytes, expected " + std::to_string(expected) +
                         " (the site's sector count changed?)");
  Cell cell;
  cell.updates = GetU32(bytes.data());
  cell.sectors.resize(static_cast<size_t>(params_.sectors));
  for (size_t t = 0; t < cell.sectors.size(); ++t) {
    const char* p = bytes.data() + 4 + 12 * t;
    cell.sectors[t] = {GetF32(p), GetF32(p + 4), GetU32(p + 8)};
  }
  cells_[key] = std::move(cell);
  return OkStatus();
}

std::optional<double> IntensityEngine::MaxLevel(CellKey key) const {
  const auto it = cells_.find(key);
  if (it == cells_.end()) return std::nullopt;
  std::optional<double> best;
  for (const SectorEstimate& s : it->second.sectors)
    if (s.count > 0 && (!best || s.level_db > *best)) best = s.level_db;
  return best;
}

std::vector<IntensitySource> IntensityEngine::Sources() const {
  struct Candidate {
    CellKey key;
    double level;
  };
  std::vector<Candidate> candidates;
  for (const auto& [key, cell] : cells_) {
    if (cell.updates <= static_cast<uint32_t>(params_.min_updates)) continue;
    if (const auto level = MaxLevel(key)) candidates.push_back({key, *level});
  }
  // Strongest first; ties by key, so the result does not depend on the hash map's order.
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.level != b.level) return a.level > b.level;
    return a.key.Pack() < b.key.Pack();
  });
  std::vector<IntensitySource> out;
  const double separation2 = params_.source_separation_m * params_.source_separation_m;
  const double sector_width = kTwoPi / params_.sectors;
  for (const Candidate& c : candidates) {
    const Eigen::Vector2d at = CellCentre(c.key);
    if (std::any_of(out.begin(), out.end(),
                    [&](const IntensitySource& s) { return (Eigen::Vector2d(s.x, s.y) - at).squaredNorm() < separation2; }))
      continue;
    const Cell& cell = cells_.at(c.key);
    IntensitySource s;
    s.x = at.x();
    s.y = at.y();
    s.cell = c.key;
    s.level_db = c.level;
    s.level_db_re_1m = c.level + 20.0 * std::log10(params_.rho0_m / 1.0);
    s.sectors = cell.sectors;
    s.updates = cell.updates;
    // Direction: the power-weighted circular mean of the strongest observed
    // sector and its observed neighbours, so that a source seen across a
    // sector boundary points between the two, and a strongly directional
    // one points into its strongest sector.
    const int t_count = params_.sectors;
    int best = -1;
    for (int t = 0; t < t_count; ++t) {
      const auto& e = cell.sectors[static_cast<size_t>(t)];
      if (e.count > 0 && (best < 0 || e.level_db > cell.sectors[static_cast<size_t>(best)].level_db)) best = t;
    }
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int used = 0;
    for (int d = -1; d <= 1 && best >= 0; ++d) {
      if (t_count < 3 && d != 0) continue;  // with one or two sectors the neighbours are the sector itself
      const int t = (best + d + t_count) % t_count;
      const auto& e = cell.sectors[static_cast<size_t>(t)];
      if (e.count == 0) continue;
      const double w = std::pow(10.0, (e.level_db - cell.sectors[static_cast<size_t>(best)].level_db) / 10.0);
      const double centre = (t + 0.5) * sector_width;
      sum += w * Eigen::Vector2d(std::cos(centre), std::sin(centre));
      ++used;
    }
    if (used > 0) s.direction = std::atan2(sum.y(), sum.x());
    out.push_back(std::move(s));
  }
  return out;
}

std::vector<MapSource> IntensityEngine::MapSources() const {
  std::vector<MapSource> out;
  const double width = kTwoPi / params_.sectors;
  for (const IntensitySource& s : Sources()) {
    MapSource m;
    m.x = s.x;
    m.y = s.y;
    m.level_db = s.level_db_re_1m;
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
