#include "mapping/triangulation_engine.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/json_reader.h"
#include "mapping/byte_io.h"

namespace sonomap::mapping {

Result<TriangulationEngineParameters> TriangulationEngineParameters::FromJson(std::string_view json_object) {
  TriangulationEngineParameters p;
  p.triangulation.refine_by_rays = false;  // the baseline as published: the points' mean
  if (json_object.empty()) return p;
  auto parsed = ParseJson(std::string(json_object));
  if (!parsed.ok()) return parsed.status().WithContext("triangulation parameters");
  const auto* o = parsed->if_object();
  if (!o) return Status::Error("triangulation: expected an object");
  std::vector<const char*> keys(RayPicking::kKeys);
  keys.insert(keys.end(), TriangulationParameters::kKeys.begin(), TriangulationParameters::kKeys.end());
  keys.push_back("r_max_m");
  keys.push_back("epsilon_r_m");
  keys.push_back("cluster_every_frames");
  SONOMAP_RETURN_IF_ERROR(RefuseUnknownKeys(*o, "triangulation", keys));
  JsonReader r;
  p.picking.Read(r, o, "triangulation");
  p.triangulation.Read(r, o, "triangulation");
  p.r_max_m = r.Number(o, "triangulation", "r_max_m", p.r_max_m);
  p.epsilon_r_m = r.Number(o, "triangulation", "epsilon_r_m", p.epsilon_r_m);
  p.cluster_every_frames = static_cast<int>(r.Integer(o, "triangulation", "cluster_every_frames", p.cluster_every_frames, 1, 100000));
  if (r.error()) return r.status();
  SONOMAP_RETURN_IF_ERROR(p.picking.Validate("triangulation"));
  SONOMAP_RETURN_IF_ERROR(p.triangulation.Validate("triangulation"));
  if (!(p.r_max_m > 0 && p.r_max_m <= 100))
    return Status::Error("triangulation.r_max_m: expected a distance in (0, 100] m, got " + NumberText(p.r_max_m));
  if (!(p.epsilon_r_m >= 0 && p.epsilon_r_m <= 100))
    return Status::Error("triangulation.epsilon_r_m: expected a distance in [0, 100] m, got " + NumberText(p.epsilon_r_m));
  return p;
}

Result<std::unique_ptr<TriangulationEngine>> TriangulationEngine::Create(const SiteContext& site) {
  auto mine = EngineParameters(site, "triangulation");
  if (!mine.ok()) return mine.status();
  auto params = TriangulationEngineParameters::FromJson(*mine);
  if (!params.ok()) return params.status();
  return std::unique_ptr<TriangulationEngine>(new TriangulationEngine(*params, site.prior_map));
}

TriangulationEngine::TriangulationEngine(TriangulationEngineParameters params, const OccupancyGrid& grid)
    : params_(std::move(params)),
      grid_(grid),
      tracer_(&grid_),
      triangulator_(params_.triangulation, grid_.resolution(), grid_.origin()) {}

Status TriangulationEngine::AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) {
  std::string missing;
  tracer_.PickRays(frame, origin.session_id, params_.picking, params_.r_max_m, frame_rays_, &missing);
  if (!missing.empty()) {
    ++frames_without_scan_;
    missing_scan_ = missing;
    return Status::Error("frame " + std::to_string(frame.seq) + ": " + missing + " (triangulation needs it)");
  }
  ++frames_traced_;
  triangulator_.EnsurePoints(log_.rays());
  if (!frame_rays_.empty()) triangulator_.EnsureWindow(log_.rays(), origin.session_id, frame.seq);
  for (const AudioRay& ray : frame_rays_) {
    triangulator_.Add(ray);
    log_.Append(ray, changed);
  }
  // The clusters are found every cluster_every_frames frames (and at a
  // session's end), not at every store: RANSAC tests every hypothesis
  // against the rays.
  if (++frames_since_clusters_ >= static_cast<uint64_t>(params_.cluster_every_frames)) {
    frames_since_clusters_ = 0;
    sources_ = triangulator_.Clusters(log_.rays());
  }
  return OkStatus();
}

Status TriangulationEngine::EndSession(int64_t session_id, ChangeSet&) {
  triangulator_.EnsurePoints(log_.rays());
  triangulator_.EndSession(session_id);
  frames_since_clusters_ = 0;
  sources_ = triangulator_.Clusters(log_.rays());
  return OkStatus();
}

std::vector<MapSource> TriangulationEngine::MapSources() const { return ToMapSources(sources_); }

std::vector<MapSource> TriangulationEngine::SessionSources(int64_t session_id) const {
  std::vector<AudioRay> rays;
  for (const AudioRay& r : log_.rays())
    if (r.session_id == session_id) rays.push_back(r);
  Triangulator alone(params_.triangulation, grid_.resolution(), grid_.origin());
  alone.Rebuild(rays);
  return ToMapSources(alone.Clusters(rays));
}

std::vector<MapSource> TriangulationEngine::ToMapSources(const std::vector<TriangulatedSource>& clusters) const {
  std::vector<MapSource> out;
  for (const TriangulatedSource& c : clusters) {
    MapSource s;
    s.x = c.position.x();
    s.y = c.position.y();
    s.probability = 1.0 - std::exp(-static_cast<double>(c.points) / params_.triangulation.min_points);
    s.cluster_size = c.points;
    s.rays = c.rays;
    s.heard_share = c.heard_share;
    s.on_wall = tracer_.DistanceToOccupied(c.position) <= params_.epsilon_r_m;
    s.confidence = *s.probability;
    out.push_back(std::move(s));
  }
  return out;
}

std::vector<MapRay> TriangulationEngine::Rays(std::optional<int64_t> session_id) const {
  return log_.ToMapRays(session_id);
}

std::string TriangulationEngine::Note() const {
  if (frames_traced_ > 0 || frames_without_scan_ == 0) return "";
  return "no triangulation map: none of the site's " + std::to_string(frames_without_scan_) + " frames has a " +
         sensor::MethodName(params_.picking.method) + " scan (the last: " + missing_scan_ +
         "); set triangulation.method to a method the frames carry";
}

std::string TriangulationEngine::EmptyReason() const {
  if (!frames_traced_ || !MapSources().empty()) return "";
  return "triangulation: no source: " + log_.Summary() + "; no cluster of their crossings was heard from enough places";
}

Result<LayerGrid> TriangulationEngine::Layer(const std::string& name) const {
  if (name != "points") return Status::Error("layer \"" + name + "\": triangulation has one layer, points");
  LayerGrid layer;
  const int w = grid_.width(), h = grid_.height();
  layer.values.assign(static_cast<size_t>(w) * static_cast<size_t>(h), std::numeric_limits<float>::quiet_NaN());
  layer.unit = "points";
  layer.description = "triangulation points per block";
  triangulator_.EnsurePoints(log_.rays());
  // Each block's count on the cells whose centres it holds.
  const double res = grid_.resolution();
  for (const auto& [key, block] : triangulator_.blocks()) {
    const Eigen::Vector2d corner = triangulator_.BlockCorner(key);
    const Eigen::Vector2d c0 = (corner - grid_.origin()) / res, c1 = c0 + Eigen::Vector2d::Constant(triangulator_.block_m() / res);
    for (int y = std::max(0, static_cast<int>(std::ceil(c0.y() - 0.5))); y < std::min(h, static_cast<int>(std::ceil(c1.y() - 0.5))); ++y)
      for (int x = std::max(0, static_cast<int>(std::ceil(c0.x() - 0.5))); x < std::min(w, static_cast<int>(std::ceil(c1.x() - 0.5))); ++x)
        layer.values[static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x)] = static_cast<float>(block.count);
  }
  return layer;
}

std::string TriangulationEngine::CellBytes(CellKey key) const { return IsRecord(key) ? log_.BlockBytes(key) : ""; }

Status TriangulationEngine::LoadCell(CellKey key, std::string_view bytes) {
  if (!IsRecord(key))
    return Status::Error("triangulation cell (" + std::to_string(key.x) + ", " + std::to_string(key.y) +
                         "): triangulation stores rays only");
  triangulator_.MarkStale();  // the points come back from the rays
  return log_.LoadBlock(key, bytes);
}

// Counters, the frames since the last clustering, the last clusters, the
// missing scan's description.
std::string TriangulationEngine::StateBytes() const {
  std::string out;
  PutBytes(out, frames_traced_);
  PutBytes(out, frames_without_scan_);
  PutBytes(out, frames_since_clusters_);
  PutBytes(out, static_cast<uint32_t>(sources_.size()));
  for (const TriangulatedSource& s : sources_) {
    PutBytes(out, s.position.x());
    PutBytes(out, s.position.y());
    PutBytes(out, s.points);
    PutBytes(out, s.spread_m);
    PutBytes(out, s.rays);
    PutBytes(out, s.crossing);
    PutBytes(out, s.heard_share);
  }
  return out + missing_scan_;
}

Status TriangulationEngine::LoadState(std::string_view bytes) {
  if (bytes.empty()) return OkStatus();
  const auto bad = [&] { return Status::Error("triangulation state: " + std::to_string(bytes.size()) + " bytes do not decode"); };
  constexpr size_t kHead = 28, kSource = 48;
  if (bytes.size() < kHead) return bad();
  uint32_t count = 0;
  std::memcpy(&frames_traced_, bytes.data(), 8);
  std::memcpy(&frames_without_scan_, bytes.data() + 8, 8);
  std::memcpy(&frames_since_clusters_, bytes.data() + 16, 8);
  std::memcpy(&count, bytes.data() + 24, 4);
  if (bytes.size() < kHead + count * kSource) return bad();
  sources_.clear();
  for (uint32_t i = 0; i < count; ++i) {
    const char* p = bytes.data() + kHead + i * kSource;
    TriangulatedSource s;
    double x, y;
    std::memcpy(&x, p, 8);
    std::memcpy(&y, p + 8, 8);
    s.position = {x, y};
    std::memcpy(&s.points, p + 16, 4);
    std::memcpy(&s.spread_m, p + 20, 8);
    std::memcpy(&s.rays, p + 28, 4);
    std::memcpy(&s.crossing, p + 32, 8);
    std::memcpy(&s.heard_share, p + 40, 8);
    sources_.push_back(s);
  }
  missing_scan_.assign(bytes.substr(kHead + count * kSource));
  return OkStatus();
}

}  // namespace sonomap::mapping
