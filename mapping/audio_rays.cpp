#include "mapping/audio_rays.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/pose2.h"
#include "mapping/byte_io.h"

namespace sonomap::mapping {
namespace {

// The exact squared Euclidean distance transform of one row or column
// (Felzenszwalb & Huttenlocher, 2012): f holds 0 at sites, +inf elsewhere.
void Distance1d(const std::vector<double>& f, std::vector<double>& d, std::vector<int>& v, std::vector<double>& z) {
  const int n = static_cast<int>(f.size());
  d.assign(static_cast<size_t>(n), 0);
  v.assign(static_cast<size_t>(n), 0);
  z.assign(static_cast<size_t>(n) + 1, 0);
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!std::isfinite(f[static_cast<size_t>(q)])) continue;
    double s = 0;
    while (k >= 0) {
      const int p = v[static_cast<size_t>(k)];
      s = ((f[static_cast<size_t>(q)] + q * q) - (f[static_cast<size_t>(p)] + p * p)) / (2.0 * (q - p));
      if (s > z[static_cast<size_t>(k)]) break;
      --k;
    }
    ++k;
    v[static_cast<size_t>(k)] = q;
    z[static_cast<size_t>(k)] = k == 0 ? -std::numeric_limits<double>::infinity() : s;
    z[static_cast<size_t>(k) + 1] = std::numeric_limits<double>::infinity();
  }
  if (k < 0) {
    std::fill(d.begin(), d.end(), std::numeric_limits<double>::infinity());
    return;
  }
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (z[static_cast<size_t>(j) + 1] < q) ++j;
    const int p = v[static_cast<size_t>(j)];
    d[static_cast<size_t>(q)] = (q - p) * (q - p) + f[static_cast<size_t>(p)];
  }
}

}  // namespace

std::string RayLog::Summary() const {
  if (rays_.empty()) return "no rays cast (no scan had a peak over the threshold)";
  size_t counts[kRayRejections] = {};
  for (const AudioRay& r : rays_) ++counts[static_cast<size_t>(r.rejection)];
  std::string why;
  for (int k = 1; k < kRayRejections; ++k) {
    if (!counts[k]) continue;
    std::string name = RejectionName(static_cast<RayRejection>(k));
    std::replace(name.begin(), name.end(), '_', ' ');
    why += (why.empty() ? "" : ", ") + name + " " + std::to_string(counts[k]);
  }
  const size_t accepted = counts[0], rejected = rays_.size() - accepted;
  std::string out = std::to_string(rays_.size()) + " rays, ";
  if (!accepted) return out + "all rejected (" + why + ")";
  out += std::to_string(accepted) + " accepted";
  return rejected ? out + ", " + std::to_string(rejected) + " rejected (" + why + ")" : out;
}

const char* RejectionName(RayRejection rejection) {
  switch (rejection) {
    case RayRejection::kAccepted: return "accepted";
    case RayRejection::kWallOcclusion: return "wall_occlusion";
    case RayRejection::kNearWall: return "near_wall";
    case RayRejection::kReflection: return "reflection";
    case RayRejection::kOffWallSource: return "off_wall_source";
    case RayRejection::kOccludedSource: return "occluded_source";
  }
  return "?";
}

int RejectionLayer(RayRejection rejection) {
  switch (rejection) {
    case RayRejection::kAccepted: return 0;
    case RayRejection::kWallOcclusion:
    case RayRejection::kNearWall:
    case RayRejection::kReflection: return 1;
    case RayRejection::kOffWallSource: return 2;
    case RayRejection::kOccludedSource: return 3;
  }
  return 0;
}

Eigen::Vector2d AudioRay::Direction() const { return {std::cos(azimuth), std::sin(azimuth)}; }

void AudioRay::AppendBytes(std::string& out) const {
  PutBytes(out, session_id);
  PutBytes(out, seq);
  PutBytes(out, x);
  PutBytes(out, y);
  PutBytes(out, azimuth);
  PutBytes(out, strength_db);
  PutBytes(out, hit_range);
  PutBytes(out, static_cast<uint8_t>(rejection));
}

AudioRay AudioRay::FromBytes(const char* p) {
  AudioRay r;
  r.session_id = GetBytes<int64_t>(p);
  r.seq = GetBytes<uint64_t>(p);
  r.x = GetBytes<float>(p);
  r.y = GetBytes<float>(p);
  r.azimuth = GetBytes<float>(p);
  r.strength_db = GetBytes<float>(p);
  r.hit_range = GetBytes<float>(p);
  const auto reason = GetBytes<uint8_t>(p);
  r.rejection = reason < kRayRejections ? static_cast<RayRejection>(reason) : RayRejection::kAccepted;
  return r;
}

void RayLog::Append(const AudioRay& ray, ChangeSet& changed) {
  rays_.push_back(ray);
  Touched(rays_.size() - 1, changed);
}

void RayLog::Touched(size_t index, ChangeSet& changed) const {
  changed.Touch(RecordKey(static_cast<int32_t>(index / kBlock)));
}

std::vector<MapRay> RayLog::ToMapRays(std::optional<int64_t> session_id) const {
  std::vector<MapRay> out;
  for (const AudioRay& r : rays_) {
    if (session_id && r.session_id != *session_id) continue;
    out.push_back({r.session_id, r.seq, r.x, r.y, r.azimuth, r.strength_db,
                   std::isfinite(r.hit_range) ? std::optional<double>(r.hit_range) : std::nullopt,
                   RejectionName(r.rejection), RejectionLayer(r.rejection)});
  }
  return out;
}

Status RefuseUnknownKeys(const boost::json::object& o, const std::string& engine, const std::vector<const char*>& keys) {
  for (const auto& entry : o) {
    const std::string_view key = entry.key();  // not a structured binding: clang 14 cannot capture one
    if (std::none_of(keys.begin(), keys.end(), [&](const char* k) { return key == k; })) {
      std::string list;
      for (const char* k : keys) list += std::string(list.empty() ? "" : ", ") + k;
      return Status::Error(engine + ": unknown key \"" + std::string(key) + "\" (expected " + list + ")");
    }
  }
  return OkStatus();
}

std::string RayLog::BlockBytes(CellKey key) const {
  const size_t first = static_cast<size_t>(key.x) * kBlock;
  if (key.x < 0 || first >= rays_.size()) return "";
  std::string out;
  const size_t last = std::min(rays_.size(), first + kBlock);
  out.reserve((last - first) * AudioRay::kBytes);
  for (size_t i = first; i < last; ++i) rays_[i].AppendBytes(out);
  return out;
}

Status RayLog::LoadBlock(CellKey key, std::string_view bytes) {
  if (key.x < 0 || bytes.empty() || bytes.size() % AudioRay::kBytes != 0 || bytes.size() > kBlock * AudioRay::kBytes)
    return Status::Error("ray block " + std::to_string(key.x) + ": " + std::to_string(bytes.size()) +
                         " bytes, expected a multiple of " + std::to_string(AudioRay::kBytes) + " up to " +
                         std::to_string(kBlock * AudioRay::kBytes));
  const size_t first = static_cast<size_t>(key.x) * kBlock, count = bytes.size() / AudioRay::kBytes;
  if (rays_.size() < first + count) rays_.resize(first + count);
  for (size_t i = 0; i < count; ++i) rays_[first + i] = AudioRay::FromBytes(bytes.data() + i * AudioRay::kBytes);
  return OkStatus();
}

void RayPicking::Read(JsonReader& r, const boost::json::object* o, const std::string& path) {
  const std::string name = r.String(o, path, "method", sensor::MethodName(method));
  prominence_db = r.Number(o, path, "prominence_db", prominence_db);
  threshold_low_db = r.Number(o, path, "threshold_low_db", threshold_low_db);
  threshold_high_db = r.Number(o, path, "threshold_high_db", threshold_high_db);
  crowded_radius_m = r.Number(o, path, "crowded_radius_m", crowded_radius_m);
  crowded_share = r.Number(o, path, "crowded_share", crowded_share);
  max_rays = static_cast<int>(r.Integer(o, path, "max_rays", max_rays, 1, 64));
  floor_sigmas = r.Number(o, path, "floor_sigmas", floor_sigmas);
  if (!r.error()) {
    auto m = sensor::ParseMethod(name);
    if (!m.ok()) r.Fail(path + ".method", m.message());
    else method = *m;
  }
}

Status RayPicking::Validate(const std::string& path) const {
  const auto bad = [&](const char* key, const std::string& what, double v) {
    return Status::Error(path + "." + key + ": expected " + what + ", got " + NumberText(v));
  };
  if (!(prominence_db >= 0 && prominence_db <= 60)) return bad("prominence_db", "a level in [0, 60] dB", prominence_db);
  if (!(threshold_low_db >= 0 && threshold_low_db <= 60))
    return bad("threshold_low_db", "a level in [0, 60] dB", threshold_low_db);
  if (!(threshold_high_db >= threshold_low_db && threshold_high_db <= 60))
    return bad("threshold_high_db", "a level in [threshold_low_db, 60] dB", threshold_high_db);
  if (!(crowded_radius_m > 0 && crowded_radius_m <= 10))
    return bad("crowded_radius_m", "a distance in (0, 10] m", crowded_radius_m);
  if (!(crowded_share >= 0 && crowded_share <= 1)) return bad("crowded_share", "a share in [0, 1]", crowded_share);
  if (!(floor_sigmas >= 0 && floor_sigmas <= 100)) return bad("floor_sigmas", "a number in [0, 100]", floor_sigmas);
  return OkStatus();
}

RayTracer::RayTracer(const OccupancyGrid* grid) : grid_(grid) {}

CellKey RayTracer::KeyOf(const Eigen::Vector2d& world) const {
  const Eigen::Vector2d u = (world - grid_->origin()) / grid_->resolution();
  return {static_cast<int32_t>(std::floor(u.x())), static_cast<int32_t>(std::floor(u.y()))};
}

Eigen::Vector2d RayTracer::CellCentre(CellKey key) const {
  return grid_->origin() + grid_->resolution() * Eigen::Vector2d(key.x + 0.5, key.y + 0.5);
}

bool RayTracer::Occupied(CellKey key) const { return grid_->IsOccupied({key.x, key.y}); }

bool RayTracer::Crowded(const Eigen::Vector2d& at, const RayPicking& picking) {
  if (disc_radius_m_ != picking.crowded_radius_m) {  // the disc's cell offsets, once
    disc_radius_m_ = picking.crowded_radius_m;
    disc_.clear();
    const double res = grid_->resolution();
    const int reach = static_cast<int>(std::ceil(picking.crowded_radius_m / res));
    for (int dy = -reach; dy <= reach; ++dy)
      for (int dx = -reach; dx <= reach; ++dx)
        if (std::hypot(dx, dy) * res <= picking.crowded_radius_m) disc_.push_back({dx, dy});
  }
  const CellKey c = KeyOf(at);
  size_t occupied = 0;
  for (const CellKey& d : disc_) occupied += Occupied({c.x + d.x, c.y + d.y}) ? 1 : 0;
  return !disc_.empty() && static_cast<double>(occupied) > picking.crowded_share * static_cast<double>(disc_.size());
}

void RayTracer::PickRays(const sensor::Frame& frame, int64_t session_id, const RayPicking& picking, double r_max_m,
                         std::vector<AudioRay>& rays, std::string* missing) {
  rays.clear();
  const sensor::AudioScan* scan = frame.Scan(picking.method);
  if (!scan) {
    if (missing) *missing = std::string("no ") + sensor::MethodName(picking.method) + " scan";
    return;
  }
  if (scan->powers.size() < 3) {
    if (missing) *missing = "a scan of fewer than 3 azimuths";
    return;
  }
  median_scratch_.assign(scan->powers.begin(), scan->powers.end());
  const auto middle = median_scratch_.begin() + static_cast<long>(median_scratch_.size() / 2);
  std::nth_element(median_scratch_.begin(), middle, median_scratch_.end());
  const double median = std::max(static_cast<double>(*middle), 1e-30);
  const Eigen::Vector2d at = frame.pose.translation();
  double threshold = Crowded(at, picking) ? picking.threshold_high_db : picking.threshold_low_db;
  if (picking.floor_sigmas > 0) {
    // The scan's own floor: σ from the median absolute deviation of its
    // levels about the median (1.4826 MAD, robust to the peaks themselves).
    const double median_db = 10.0 * std::log10(median);
    median_scratch_.resize(scan->powers.size());
    for (size_t i = 0; i < scan->powers.size(); ++i)
      median_scratch_[i] = static_cast<float>(
          std::abs(10.0 * std::log10(std::max(static_cast<double>(scan->powers[i]), 1e-30)) - median_db));
    const auto mid = median_scratch_.begin() + static_cast<long>(median_scratch_.size() / 2);
    std::nth_element(median_scratch_.begin(), mid, median_scratch_.end());
    threshold = std::min(threshold, picking.floor_sigmas * 1.4826 * static_cast<double>(*mid));
  }
  for (const size_t k : peaks_.Find(scan->powers, picking.prominence_db)) {
    const double strength = 10.0 * std::log10(std::max(static_cast<double>(scan->powers[k]), 1e-30) / median);
    if (strength < threshold) continue;
    AudioRay ray;
    ray.session_id = session_id;
    ray.seq = frame.seq;
    ray.x = static_cast<float>(at.x());
    ray.y = static_cast<float>(at.y());
    ray.azimuth = static_cast<float>(WrapAngle(frame.pose.theta + scan->Azimuth(k)));
    ray.strength_db = static_cast<float>(strength);
    rays.push_back(ray);
  }
  // The strongest first; ties by azimuth, so the order is a function of the scan.
  std::sort(rays.begin(), rays.end(), [](const AudioRay& a, const AudioRay& b) {
    if (a.strength_db != b.strength_db) return a.strength_db > b.strength_db;
    return a.azimuth < b.azimuth;
  });
  if (rays.size() > static_cast<size_t>(picking.max_rays)) rays.resize(static_cast<size_t>(picking.max_rays));
  for (AudioRay& ray : rays) ray.hit_range = static_cast<float>(HitRange(at, ray.azimuth, r_max_m));
}

double RayTracer::HitRange(const Eigen::Vector2d& from, double azimuth, double max_range) const {
  const auto hit = grid_->CastRay(from, azimuth, max_range);
  return hit ? hit->range : std::numeric_limits<double>::infinity();
}

void RayTracer::TraceCone(const Eigen::Vector2d& from, double azimuth, double half_width, double r_max_m,
                          Cone& cone) const {
  // Sub-rays one cell apart at r_max, so that no cell within r_max is missed.
  const double res = grid_->resolution();
  cone.subray_count = std::max(2, static_cast<int>(std::ceil(2 * half_width * r_max_m / res)) + 1);
  cone.subray_step = 2 * half_width / (cone.subray_count - 1);
  cone.cells.clear();
  cone.cell_of_subray.assign(static_cast<size_t>(cone.subray_count), -1);
  cone.subray_range.assign(static_cast<size_t>(cone.subray_count), std::numeric_limits<double>::infinity());
  for (int i = 0; i < cone.subray_count; ++i) {
    const double a = azimuth - half_width + cone.subray_step * i;
    const auto hit = grid_->CastRay(from, a, r_max_m);
    if (!hit) continue;
    const CellKey key{hit->cell.x, hit->cell.y};
    cone.subray_range[static_cast<size_t>(i)] = hit->range;
    // Neighbouring sub-rays mostly end in the same cell: look at the last few.
    int index = -1;
    for (int j = static_cast<int>(cone.cells.size()) - 1; j >= 0 && j >= static_cast<int>(cone.cells.size()) - 4; --j)
      if (cone.cells[static_cast<size_t>(j)].key == key) index = j;
    if (index < 0)
      for (size_t j = 0; j < cone.cells.size() && index < 0; ++j)
        if (cone.cells[j].key == key) index = static_cast<int>(j);
    if (index < 0) {
      index = static_cast<int>(cone.cells.size());
      cone.cells.push_back({key, CellCentre(key), 0});
    }
    ConeCell& cell = cone.cells[static_cast<size_t>(index)];
    ++cell.subrays;
    cone.cell_of_subray[static_cast<size_t>(i)] = index;
  }
}

bool RayTracer::OccupiedBetween(CellKey a, CellKey b) const {
  const Eigen::Vector2d from = CellCentre(a), to = CellCentre(b);
  const int steps = static_cast<int>(std::ceil((to - from).norm() / (0.5 * grid_->resolution())));
  for (int i = 1; i < steps; ++i) {
    const CellKey c = KeyOf(from + (to - from) * (static_cast<double>(i) / steps));
    bool any = false;
    for (int dy = -1; dy <= 1 && !any; ++dy)
      for (int dx = -1; dx <= 1 && !any; ++dx) any = Occupied({c.x + dx, c.y + dy});
    if (!any) return false;
  }
  return true;
}

double RayTracer::DistanceToOccupied(const Eigen::Vector2d& world) const {
  const int w = grid_->width(), h = grid_->height();
  if (w <= 0 || h <= 0) return std::numeric_limits<double>::infinity();
  if (distance_.empty()) {
    // Exact Euclidean distance transform: columns, then rows.
    std::vector<double> squared(static_cast<size_t>(w) * static_cast<size_t>(h));
    std::vector<double> f, d, z;
    std::vector<int> v;
    for (int x = 0; x < w; ++x) {
      f.assign(static_cast<size_t>(h), std::numeric_limits<double>::infinity());
      for (int y = 0; y < h; ++y)
        if (grid_->at({x, y}) == Cell::kOccupied) f[static_cast<size_t>(y)] = 0;
      Distance1d(f, d, v, z);
      for (int y = 0; y < h; ++y) squared[static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x)] = d[static_cast<size_t>(y)];
    }
    distance_.resize(squared.size());
    for (int y = 0; y < h; ++y) {
      f.assign(squared.begin() + static_cast<long>(y) * w, squared.begin() + static_cast<long>(y + 1) * w);
      Distance1d(f, d, v, z);
      for (int x = 0; x < w; ++x)
        distance_[static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x)] =
            static_cast<float>(std::sqrt(d[static_cast<size_t>(x)]) * grid_->resolution());
    }
  }
  const CellKey k = KeyOf(world);
  if (k.x < 0 || k.y < 0 || k.x >= w || k.y >= h) {
    // Outside the map: from the nearest cell inside, plus the way there.
    const CellKey in{std::clamp(k.x, 0, w - 1), std::clamp(k.y, 0, h - 1)};
    return distance_[static_cast<size_t>(in.y) * static_cast<size_t>(w) + static_cast<size_t>(in.x)] +
           (CellCentre(in) - world).norm();
  }
  return distance_[static_cast<size_t>(k.y) * static_cast<size_t>(w) + static_cast<size_t>(k.x)];
}

std::optional<Eigen::Vector2d> RayTracer::SurfaceNormal(CellKey key, const Eigen::Vector2d& towards) const {
  // The occupied cells within two cells: their principal axis is the
  // surface, the other axis its normal.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  std::vector<Eigen::Vector2d> points;
  for (int dy = -2; dy <= 2; ++dy)
    for (int dx = -2; dx <= 2; ++dx)
      if (Occupied({key.x + dx, key.y + dy})) {
        points.emplace_back(dx, dy);
        mean += points.back();
      }
  if (points.size() < 3) return std::nullopt;
  mean /= static_cast<double>(points.size());
  double sxx = 0, sxy = 0, syy = 0;
  for (const auto& p : points) {
    const Eigen::Vector2d d = p - mean;
    sxx += d.x() * d.x();
    sxy += d.x() * d.y();
    syy += d.y() * d.y();
  }
  // The direction of least spread: the eigenvector of the smaller eigenvalue.
  const double trace = sxx + syy, det = sxx * syy - sxy * sxy;
  const double gap = std::sqrt(std::max(0.0, trace * trace / 4 - det));
  const double small = trace / 2 - gap, large = trace / 2 + gap;
  if (!(large > 2 * small)) return std::nullopt;  // a blob or a corner, not a line
  Eigen::Vector2d normal = std::abs(sxy) > 1e-12 ? Eigen::Vector2d(small - syy, sxy) : (sxx < syy ? Eigen::Vector2d(1, 0) : Eigen::Vector2d(0, 1));
  normal.normalize();
  if (normal.dot(towards - CellCentre(key)) < 0) normal = -normal;
  return normal;
}

}  // namespace sonomap::mapping
