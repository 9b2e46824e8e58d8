// Paper 2's three-layer ray tracing and the conventional ray tracing it is
// compared with, in one file (about 600 lines): one class with two modes,
// over the same rays, cones and clusters.
#include "mapping/raytrace_engine.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>

#include <Eigen/Eigenvalues>

#include "common/json_reader.h"
#include "common/pose2.h"
#include "mapping/byte_io.h"

namespace sonomap::mapping {
namespace {

constexpr double kInvSqrtTwoPi = 0.3989422804014327;

}  // namespace

Result<RaytraceParameters> RaytraceParameters::FromJson(std::string_view json_object, const std::string& engine,
                                                        bool layers) {
  RaytraceParameters p;
  if (json_object.empty()) return p;
  auto parsed = ParseJson(std::string(json_object));
  if (!parsed.ok()) return parsed.status().WithContext(engine + " parameters");
  JsonReader r;
  // The keys this engine takes: picking, the ray map and the sources, and
  // with the layers theirs and the triangulation's.
  std::vector<const char*> keys(RayPicking::kKeys);
  for (const char* k : {"r_max_m", "delta_psi_deg", "alpha_s", "calibrate_alpha", "calibrated_top_probability", "n_max",
                        "delta_min_m", "cell_probability", "source_probability", "position_weight"})
    keys.push_back(k);
  if (layers) {
    for (const char* k : {"epsilon1", "epsilon2_m", "epsilon3", "epsilon_r_m", "layer2_every_frames", "epsilon_l1_deg",
                          "epsilon_l2_m"})
      keys.push_back(k);
    keys.insert(keys.end(), TriangulationParameters::kKeys.begin(), TriangulationParameters::kKeys.end());
  }
  const auto* o = parsed->if_object();
  if (!o) return Status::Error(engine + ": expected an object");
  SONOMAP_RETURN_IF_ERROR(RefuseUnknownKeys(*o, engine, keys));
  p.picking.Read(r, o, engine);
  p.r_max_m = r.Number(o, engine, "r_max_m", p.r_max_m);
  p.delta_psi_deg = r.Number(o, engine, "delta_psi_deg", p.delta_psi_deg);
  p.alpha_s = r.Number(o, engine, "alpha_s", p.alpha_s);
  p.calibrate_alpha = r.Bool(o, engine, "calibrate_alpha", p.calibrate_alpha);
  p.calibrated_top_probability = r.Number(o, engine, "calibrated_top_probability", p.calibrated_top_probability);
  p.n_max = static_cast<int>(r.Integer(o, engine, "n_max", p.n_max, 1, 100));
  p.delta_min_m = r.Number(o, engine, "delta_min_m", p.delta_min_m);
  p.cell_probability = r.Number(o, engine, "cell_probability", p.cell_probability);
  p.source_probability = r.Number(o, engine, "source_probability", p.source_probability);
  const std::string weight = r.String(o, engine, "position_weight", p.position_weight_likelihood ? "likelihood" : "probability");
  if (!r.error() && weight != "likelihood" && weight != "probability")
    r.Fail(engine + ".position_weight", "expected probability or likelihood, got \"" + weight + "\"");
  p.position_weight_likelihood = weight == "likelihood";
  if (layers) {
    p.epsilon1 = r.Number(o, engine, "epsilon1", p.epsilon1);
    p.epsilon2_m = r.Number(o, engine, "epsilon2_m", p.epsilon2_m);
    p.epsilon3 = r.Number(o, engine, "epsilon3", p.epsilon3);
    p.epsilon_r_m = r.Number(o, engine, "epsilon_r_m", p.epsilon_r_m);
    p.layer2_every_frames = static_cast<int>(r.Integer(o, engine, "layer2_every_frames", p.layer2_every_frames, 1, 100000));
    p.epsilon_l1_deg = r.Number(o, engine, "epsilon_l1_deg", p.epsilon_l1_deg);
    p.epsilon_l2_m = r.Number(o, engine, "epsilon_l2_m", p.epsilon_l2_m);
    p.triangulation.Read(r, o, engine);
  }
  if (r.error()) return r.status();
  SONOMAP_RETURN_IF_ERROR(p.Validate(engine));
  return p;
}

Status RaytraceParameters::Validate(const std::string& engine) const {
  const auto bad = [&](const char* key, const std::string& what, double v) {
    return Status::Error(engine + "." + key + ": expected " + what + ", got " + NumberText(v));
  };
  SONOMAP_RETURN_IF_ERROR(picking.Validate(engine));
  if (!(r_max_m > 0 && r_max_m <= 100)) return bad("r_max_m", "a distance in (0, 100] m", r_max_m);
  if (!(delta_psi_deg > 0 && delta_psi_deg <= 90)) return bad("delta_psi_deg", "an angle in (0, 90] degrees", delta_psi_deg);
  if (!(alpha_s > 0 && alpha_s <= 1000)) return bad("alpha_s", "a number in (0, 1000]", alpha_s);
  if (!(calibrated_top_probability > 0 && calibrated_top_probability < 1))
    return bad("calibrated_top_probability", "a probability in (0, 1)", calibrated_top_probability);
  if (!(delta_min_m >= 0 && delta_min_m <= 100)) return bad("delta_min_m", "a distance in [0, 100] m", delta_min_m);
  if (!(cell_probability >= 0 && cell_probability < 1)) return bad("cell_probability", "a probability in [0, 1)", cell_probability);
  if (!(source_probability >= 0 && source_probability <= 1))
    return bad("source_probability", "a probability in [0, 1]", source_probability);
  if (!(epsilon1 >= 0 && epsilon1 <= 1)) return bad("epsilon1", "a share in [0, 1]", epsilon1);
  if (!(epsilon2_m > 0 && epsilon2_m <= 100)) return bad("epsilon2_m", "a distance in (0, 100] m", epsilon2_m);
  if (!(epsilon3 >= 0 && epsilon3 <= 1)) return bad("epsilon3", "a share in [0, 1]", epsilon3);
  if (!(epsilon_r_m >= 0 && epsilon_r_m <= 100)) return bad("epsilon_r_m", "a distance in [0, 100] m", epsilon_r_m);
  if (!(epsilon_l1_deg >= 0 && epsilon_l1_deg <= 90)) return bad("epsilon_l1_deg", "an angle in [0, 90] degrees", epsilon_l1_deg);
  if (!(epsilon_l2_m >= 0 && epsilon_l2_m <= 100)) return bad("epsilon_l2_m", "a distance in [0, 100] m", epsilon_l2_m);
  return triangulation.Validate(engine);
}

Result<std::unique_ptr<RaytraceEngine>> RaytraceEngine::Create(const SiteContext& site, Kind kind) {
  const std::string name = kind == Kind::kThreeLayer ? "raytrace" : "raytrace_plain";
  auto mine = EngineParameters(site, name);
  if (!mine.ok()) return mine.status();
  auto params = RaytraceParameters::FromJson(*mine, name, kind == Kind::kThreeLayer);
  if (!params.ok()) return params.status();
  return std::unique_ptr<RaytraceEngine>(new RaytraceEngine(kind, *params, site.prior_map));
}

RaytraceEngine::RaytraceEngine(Kind kind, RaytraceParameters params, const OccupancyGrid& grid)
    : kind_(kind),
      params_(std::move(params)),
      grid_(grid),
      tracer_(&grid_),
      triangulator_(params_.triangulation, grid_.resolution(), grid_.origin()) {}

bool RaytraceEngine::PointsAt(const AudioRay& ray, const Eigen::Vector2d& source, double max_angle) const {
  const Eigen::Vector2d d = source - ray.origin();
  return std::abs(WrapAngle(ray.azimuth - std::atan2(d.y(), d.x()))) <= max_angle;
}

void RaytraceEngine::AccumulateInto(const AudioRay& ray, std::unordered_map<CellKey, RayCell, CellKeyHash>& cells) const {
  const double delta = DegToRad(params_.delta_psi_deg);
  tracer_.TraceCone(ray.origin(), ray.azimuth, delta, params_.r_max_m, cone_);
  for (const ConeCell& c : cone_.cells) {
    const Eigen::Vector2d d = c.centre - ray.origin();
    const double x = WrapAngle(ray.azimuth - std::atan2(d.y(), d.x())) / delta;
    RayCell& cell = cells[c.key];
    cell.likelihood += kInvSqrtTwoPi * std::exp(-0.5 * x * x);
    ++cell.rays;
  }
}

void RaytraceEngine::Accumulate(const AudioRay& ray, int sign, ChangeSet& changed) {
  tracer_.TraceCone(ray.origin(), ray.azimuth, DegToRad(params_.delta_psi_deg), params_.r_max_m, cone_);
  Accumulate(ray, cone_, sign, changed);
}

void RaytraceEngine::Accumulate(const AudioRay& ray, const Cone& cone, int sign, ChangeSet& changed) {
  const double delta = DegToRad(params_.delta_psi_deg);
  for (const ConeCell& c : cone.cells) {
    const Eigen::Vector2d d = c.centre - ray.origin();
    const double x = WrapAngle(ray.azimuth - std::atan2(d.y(), d.x())) / delta;
    const double l = kInvSqrtTwoPi * std::exp(-0.5 * x * x);
    RayCell& cell = cells_[c.key];
    if (sign > 0) {
      cell.likelihood += l;
      ++cell.rays;
    } else {
      cell.likelihood -= l;
      if (cell.rays > 0) --cell.rays;
      // What is left of a cell no ray reaches is rounding: drop it.
      if (cell.rays == 0 || cell.likelihood < 1e-9) cell = {};
    }
    changed.Touch(c.key);
  }
}

RayRejection RaytraceEngine::LayerOne(size_t index) const {
  const Cone& cone = cones_[index];
  const AudioRay& ray = frame_rays_[index];
  if (cone.cells.empty()) return RayRejection::kWallOcclusion;  // nothing within r_max: no set covers any of it
  // CASE 1: 8-connected sets of the cone's cells; the share of sub-rays each takes.
  const size_t n = cone.cells.size();
  std::vector<size_t> parent(n);
  std::iota(parent.begin(), parent.end(), size_t{0});
  const auto find = [&](size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  // Linked: 8-neighbours; the hits of neighbouring sub-rays with occupied
  // cells all the way between them (at a grazing angle the sub-rays' hits
  // on one wall lie cells apart); or the hits of neighbouring sub-rays less
  // than Δ_min apart in range (a machine's body and the wall close behind
  // it: a source there is on one or the other, closer than the map tells
  // sources apart, and nothing it could hide lies between).
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j)
      if (std::abs(cone.cells[i].key.x - cone.cells[j].key.x) <= 1 && std::abs(cone.cells[i].key.y - cone.cells[j].key.y) <= 1)
        parent[find(i)] = find(j);
  int previous = -1;
  for (int s = 0; s < cone.subray_count; ++s) {
    const int c = cone.cell_of_subray[static_cast<size_t>(s)];
    if (c < 0) {
      previous = -1;
      continue;
    }
    if (previous >= 0 && previous != c && find(static_cast<size_t>(previous)) != find(static_cast<size_t>(c)) &&
        (std::abs(cone.subray_range[static_cast<size_t>(s)] - cone.subray_range[static_cast<size_t>(s) - 1]) <
             params_.delta_min_m ||
         tracer_.OccupiedBetween(cone.cells[static_cast<size_t>(previous)].key, cone.cells[static_cast<size_t>(c)].key)))
      parent[find(static_cast<size_t>(previous))] = find(static_cast<size_t>(c));
    previous = c;
  }
  std::vector<int> subrays(n, 0);
  for (size_t i = 0; i < n; ++i) subrays[find(i)] += cone.cells[i].subrays;
  const int widest = *std::max_element(subrays.begin(), subrays.end());
  if (static_cast<double>(widest) / cone.subray_count < params_.epsilon1) return RayRejection::kWallOcclusion;
  // CASE 2: how far the cone's cells spread beyond the footprint the cone
  // itself must have. A wall across the ray at range r holds the cone on
  // r·tan δψ either side: a spread (standard deviation) of r·tan δψ / √3.
  // The paper's ε2 is for a robot a wall's width from the wall, where that
  // is nothing; taken as it is, it rejects every ray at a wall facing the
  // robot from beyond 1.5 m. Measured beyond the footprint, it rejects what
  // the paper meant: a cone running along a wall beside the robot (at 2 m,
  // any wall seen at more than about 55° of incidence).
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const ConeCell& c : cone.cells) mean += c.centre;
  mean /= static_cast<double>(n);
  double variance = 0;
  for (const ConeCell& c : cone.cells) variance += (c.centre - mean).squaredNorm();
  variance /= static_cast<double>(n);
  double range_sum = 0;
  int ranged = 0;
  for (const double r : cone.subray_range)
    if (std::isfinite(r)) range_sum += r, ++ranged;
  const double footprint = ranged ? range_sum / ranged * std::tan(DegToRad(params_.delta_psi_deg)) / std::sqrt(3.0) : 0;
  if (std::sqrt(variance) - footprint > params_.epsilon2_m) return RayRejection::kNearWall;
  // CASE 3: the part of the cone not explained as the image of a louder ray
  // of this scan in the surface it hits.
  const double delta = DegToRad(params_.delta_psi_deg);
  const double res = grid_.resolution();
  std::vector<std::optional<Eigen::Vector2d>> normals(n);
  std::vector<uint8_t> normal_known(n, 0);
  int direct = 0;
  for (int s = 0; s < cone.subray_count; ++s) {
    const int c = cone.cell_of_subray[static_cast<size_t>(s)];
    if (c < 0) continue;
    bool explained = false;
    if (!normal_known[static_cast<size_t>(c)]) {
      normals[static_cast<size_t>(c)] = tracer_.SurfaceNormal(cone.cells[static_cast<size_t>(c)].key, ray.origin());
      normal_known[static_cast<size_t>(c)] = 1;
    }
    if (const auto& normal = normals[static_cast<size_t>(c)]) {
      const double a = ray.azimuth - delta + cone.subray_step * s;
      const Eigen::Vector2d dir(std::cos(a), std::sin(a));
      const Eigen::Vector2d hit = ray.origin() + cone.subray_range[static_cast<size_t>(s)] * dir;
      const Eigen::Vector2d mirrored = dir - 2 * dir.dot(*normal) * *normal;
      // From just off the surface, on the robot's side.
      const Eigen::Vector2d start = hit + *normal * res;
      const auto q = grid_.CastRay(start, std::atan2(mirrored.y(), mirrored.x()), params_.r_max_m);
      if (q) {
        const Eigen::Vector2d at = grid_.CellCenter(q->cell);
        const Eigen::Vector2d to = at - ray.origin();
        const double bearing = std::atan2(to.y(), to.x());
        // In direct view: the robot's own line to Q ends there (within a cell or two).
        const bool visible = tracer_.HitRange(ray.origin(), bearing, to.norm() + 2 * res) >= to.norm() - 2 * res;
        if (visible)
          for (size_t j = 0; j < frame_rays_.size() && !explained; ++j)
            explained = j != index && frame_rays_[j].strength_db >= ray.strength_db &&
                        std::abs(WrapAngle(frame_rays_[j].azimuth - bearing)) <= delta;
      }
    }
    if (!explained) ++direct;
  }
  if (static_cast<double>(direct) / cone.subray_count < params_.epsilon3) return RayRejection::kReflection;
  return RayRejection::kAccepted;
}

bool RaytraceEngine::PointsAtOffWallSource(const AudioRay& ray) const {
  const double delta = DegToRad(params_.delta_psi_deg);
  for (const OffWallSource& s : off_wall_)
    if ((s.position - ray.origin()).norm() < ray.hit_range && PointsAt(ray, s.position, delta)) return true;
  return false;
}

Status RaytraceEngine::AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) {
  std::string missing;
  tracer_.PickRays(frame, origin.session_id, params_.picking, params_.r_max_m, frame_rays_, &missing);
  if (!missing.empty()) {
    ++frames_without_scan_;
    missing_scan_ = missing;
    return Status::Error("frame " + std::to_string(frame.seq) + ": " + missing + " (" + name() + " needs it)");
  }
  ++frames_traced_;
  const bool layers = kind_ == Kind::kThreeLayer;
  if (layers) {
    cones_.resize(frame_rays_.size());
    const double delta = DegToRad(params_.delta_psi_deg);
    for (size_t i = 0; i < frame_rays_.size(); ++i)
      tracer_.TraceCone(frame_rays_[i].origin(), frame_rays_[i].azimuth, delta, params_.r_max_m, cones_[i]);
    for (size_t i = 0; i < frame_rays_.size(); ++i) {
      AudioRay& ray = frame_rays_[i];
      ray.rejection = LayerOne(i);
      if (ray.rejection == RayRejection::kAccepted && PointsAtOffWallSource(ray)) ray.rejection = RayRejection::kOffWallSource;
    }
    triangulator_.EnsurePoints(log_.rays());
    if (!frame_rays_.empty()) triangulator_.EnsureWindow(log_.rays(), origin.session_id, frame.seq);
  }
  for (size_t i = 0; i < frame_rays_.size(); ++i) {
    const AudioRay& ray = frame_rays_[i];
    if (ray.rejection == RayRejection::kAccepted) {
      if (layers) Accumulate(ray, cones_[i], +1, changed);  // layer 1 traced its cone
      else Accumulate(ray, +1, changed);
    }
    log_.Append(ray, changed);
    if (layers) triangulator_.Add(ray);
  }
  if (layers && ++frames_since_layer_two_ >= static_cast<uint64_t>(params_.layer2_every_frames)) {
    frames_since_layer_two_ = 0;
    LayerTwo(changed);
  }
  return OkStatus();
}

void RaytraceEngine::LayerTwo(ChangeSet& changed) {
  triangulator_.EnsurePoints(log_.rays());
  // The off-wall sources as the rays triangulate now (early clusters move
  // and split as rays come in: the list is made afresh each time).
  std::vector<OffWallSource> found, on_wall;
  const double inlier = DegToRad(params_.triangulation.inlier_deg);
  for (const TriangulatedSource& c : triangulator_.Clusters(log_.rays())) {
    if (tracer_.DistanceToOccupied(c.position) <= params_.epsilon_r_m) {  // on-wall: ray tracing places it
      on_wall.push_back({c.position, c.points});
      continue;
    }
    // A source the robot hears directly stands in free space, and most rays
    // aimed at it reach it before any wall; behind a wall is an image.
    const CellKey at = tracer_.KeyOf(c.position);
    if (!grid_.Contains({at.x, at.y}) || grid_.at({at.x, at.y}) != Cell::kFree) continue;
    size_t aimed = 0, clear = 0;
    const size_t stride = std::max<size_t>(1, log_.rays().size() / static_cast<size_t>(params_.triangulation.max_rays_considered));
    for (size_t i = 0; i < log_.rays().size(); i += stride) {
      const AudioRay& r = log_.rays()[i];
      if (!PointsAt(r, c.position, inlier)) continue;
      const double d = (c.position - r.origin()).norm();
      if (d > params_.triangulation.max_range_m) continue;
      ++aimed;
      clear += d < r.hit_range || !std::isfinite(r.hit_range) ? 1 : 0;
    }
    if (2 * clear < aimed) continue;
    found.push_back({c.position, c.points});
  }
  const bool same = found.size() == off_wall_.size() &&
                    std::equal(found.begin(), found.end(), off_wall_.begin(), [&](const OffWallSource& a, const OffWallSource& b) {
                      return (a.position - b.position).norm() <= grid_.resolution();
                    });
  off_wall_ = std::move(found);
  confirmed_ = std::move(on_wall);
  if (same) return;
  // Reject the accepted rays aimed at one; give back those aimed at none now.
  for (size_t i = 0; i < log_.rays().size(); ++i) {
    AudioRay& ray = log_.at(i);
    const bool aimed = (ray.rejection == RayRejection::kAccepted || ray.rejection == RayRejection::kOffWallSource) &&
                       PointsAtOffWallSource(ray);
    if (ray.rejection == RayRejection::kAccepted && aimed) {
      Accumulate(ray, -1, changed);
      ray.rejection = RayRejection::kOffWallSource;
    } else if (ray.rejection == RayRejection::kOffWallSource && !aimed) {
      ray.rejection = RayRejection::kAccepted;
      Accumulate(ray, +1, changed);
    } else {
      continue;
    }
    log_.Touched(i, changed);
  }
}

Status RaytraceEngine::EndSession(int64_t session_id, ChangeSet& changed) {
  if (kind_ != Kind::kThreeLayer) return OkStatus();
  triangulator_.EndSession(session_id);
  LayerTwo(changed);  // with every ray of the session
  frames_since_layer_two_ = 0;
  // Layer 3 against every cluster of the map (also those below the source
  // threshold: a source whose rays a low wall stopped may be the weaker)
  // and the off-wall sources.
  const std::vector<MapSource> sources = Cluster(cells_, true, /*all_clusters=*/true);
  const double l1 = DegToRad(params_.epsilon_l1_deg);
  for (size_t i = 0; i < log_.rays().size(); ++i) {
    AudioRay& ray = log_.at(i);
    if (ray.session_id != session_id || ray.rejection != RayRejection::kAccepted) continue;
    const bool occluded = std::any_of(sources.begin(), sources.end(), [&](const MapSource& s) {
      const Eigen::Vector2d at(s.x, s.y);
      return PointsAt(ray, at, l1) && (at - ray.origin()).norm() > ray.hit_range + params_.epsilon_l2_m;
    });
    if (!occluded) continue;
    Accumulate(ray, -1, changed);
    ray.rejection = RayRejection::kOccludedSource;
    log_.Touched(i, changed);
  }
  return OkStatus();
}

double RaytraceEngine::Alpha(const std::unordered_map<CellKey, RayCell, CellKeyHash>& cells) const {
  if (!params_.calibrate_alpha) return params_.alpha_s;
  double top = 0;
  for (const auto& [key, cell] : cells)
    if (cell.rays > 0) top = std::max(top, cell.likelihood);
  return top > 0 ? -std::log(1.0 - params_.calibrated_top_probability) / top : params_.alpha_s;
}

bool RaytraceEngine::OwnRaysMeetAt(const Eigen::Vector2d& centre, std::optional<int64_t> session_id,
                                   RayRejection kind) const {
  // The rays (of `kind`) that reach the point: aimed within δψ of it, and
  // not stopped by a wall more than Δ_min before it.
  const double delta = DegToRad(params_.delta_psi_deg);
  Eigen::Matrix2d a = Eigen::Matrix2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  size_t count = 0;
  for (const AudioRay& ray : log_.rays()) {
    if (ray.rejection != kind || (session_id && ray.session_id != *session_id)) continue;
    const double range = (centre - ray.origin()).norm();
    if (range > params_.r_max_m + params_.delta_min_m || ray.hit_range < range - params_.delta_min_m ||
        !PointsAt(ray, centre, delta))
      continue;
    const Eigen::Vector2d u = ray.Direction();
    const Eigen::Matrix2d across = Eigen::Matrix2d::Identity() - u * u.transpose();
    a += across;
    b += across * ray.origin();
    ++count;
  }
  if (count < static_cast<size_t>(params_.triangulation.min_points)) return false;
  // Directions spread at least min_crossing_deg: the smaller eigenvalue of
  // mean(I − u uᵀ) is sin²(γ/2) for two rays γ apart.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(a / static_cast<double>(count));
  const double half = 0.5 * DegToRad(params_.triangulation.min_crossing_deg);
  if (eigen.eigenvalues()(0) < std::sin(half) * std::sin(half)) return false;
  // Their least-squares meeting point (paper 2's triangulation, of these
  // rays alone) on the cluster: an image behind the wall draws rays that
  // meet behind it.
  return (a.ldlt().solve(b) - centre).norm() <= params_.delta_min_m;
}

std::vector<MapSource> RaytraceEngine::Cluster(const std::unordered_map<CellKey, RayCell, CellKeyHash>& cells,
                                               bool with_off_wall, bool all_clusters,
                                               std::optional<int64_t> session_id) const {
  std::vector<std::pair<CellKey, double>> hot;
  const double alpha = Alpha(cells);
  for (const auto& [key, cell] : cells) {
    const double p = 1.0 - std::exp(-alpha * cell.likelihood);
    if (cell.rays > 0 && p >= params_.cell_probability) hot.push_back({key, p});
  }
  std::sort(hot.begin(), hot.end(), [](const auto& a, const auto& b) { return a.first.Pack() < b.first.Pack(); });
  std::vector<WeightedPoint> points;
  points.reserve(hot.size());
  for (const auto& [key, p] : hot) points.push_back({tracer_.CellCentre(key), p});
  std::vector<MapSource> out;
  const std::vector<PointCluster> clusters = WeightedKMeans(points, params_.n_max, params_.delta_min_m);
  // Three layers: a cluster is a source when triangulation confirms it (an
  // on-wall triangulated source within Δ_min, each claiming its nearest
  // cluster): layer 2 takes the sources from triangulation and ray tracing
  // only places the on-wall ones.
  std::vector<uint8_t> confirmed(clusters.size(), kind_ == Kind::kPlain || all_clusters ? 1 : 0);
  if (kind_ == Kind::kThreeLayer && !all_clusters)
    for (const OffWallSource& t : confirmed_) {
      size_t best = clusters.size();
      double best_d = params_.delta_min_m;
      for (size_t i = 0; i < clusters.size(); ++i) {
        const double d = (clusters[i].centre - t.position).norm();
        if (!confirmed[i] && d < best_d) best_d = d, best = i;
      }
      if (best < clusters.size()) confirmed[best] = 1;
    }
  if (kind_ == Kind::kThreeLayer && !all_clusters)
    for (size_t i = 0; i < clusters.size(); ++i)
      if (!confirmed[i] && clusters[i].max_weight >= params_.source_probability)
        confirmed[i] = OwnRaysMeetAt(clusters[i].centre, session_id, RayRejection::kAccepted) ? 1 : 0;
  // With position_weight likelihood, a source stands at the mean of its
  // cluster's cells weighted by L (the accumulated likelihood), not L̄.
  std::vector<Eigen::Vector2d> placed(clusters.size());
  for (size_t i = 0; i < clusters.size(); ++i) placed[i] = clusters[i].centre;
  if (params_.position_weight_likelihood && !clusters.empty()) {
    std::vector<Eigen::Vector2d> sums(clusters.size(), Eigen::Vector2d::Zero());
    std::vector<double> weights(clusters.size(), 0);
    for (size_t k = 0; k < points.size(); ++k) {
      size_t nearest = 0;
      for (size_t i = 1; i < clusters.size(); ++i)
        if ((points[k].position - clusters[i].centre).squaredNorm() < (points[k].position - clusters[nearest].centre).squaredNorm())
          nearest = i;
      const double l = cells.at(hot[k].first).likelihood;
      sums[nearest] += l * points[k].position;
      weights[nearest] += l;
    }
    for (size_t i = 0; i < clusters.size(); ++i)
      if (weights[i] > 0) placed[i] = sums[i] / weights[i];
  }
  for (size_t i = 0; i < clusters.size(); ++i) {
    const PointCluster& c = clusters[i];
    if (!confirmed[i]) continue;
    if (!all_clusters && c.max_weight < params_.source_probability) continue;
    MapSource s;
    s.x = placed[i].x();
    s.y = placed[i].y();
    s.probability = c.max_weight;
    s.cluster_size = static_cast<uint32_t>(c.members);
    s.on_wall = true;
    s.confidence = c.max_weight;
    out.push_back(std::move(s));
  }
  if (with_off_wall)
    for (const OffWallSource& o : off_wall_) {
      // A session's list: only the off-wall sources its own rays (those
      // layer 2 took for them) triangulate; a ray aimed past one at a wall
      // behind it is also taken, but such rays meet at the wall.
      if (session_id && !OwnRaysMeetAt(o.position, session_id, RayRejection::kOffWallSource)) continue;
      MapSource s;
      s.x = o.position.x();
      s.y = o.position.y();
      s.probability = 1.0 - std::exp(-static_cast<double>(o.points) / params_.triangulation.min_points);
      s.cluster_size = o.points;
      s.on_wall = false;
      s.confidence = *s.probability;
      out.push_back(std::move(s));
    }
  std::stable_sort(out.begin(), out.end(), [](const MapSource& a, const MapSource& b) { return *a.probability > *b.probability; });
  return out;
}

std::vector<MapSource> RaytraceEngine::MapSources() const { return Cluster(cells_, kind_ == Kind::kThreeLayer); }

std::vector<MapSource> RaytraceEngine::SessionSources(int64_t session_id) const {
  std::unordered_map<CellKey, RayCell, CellKeyHash> cells;
  for (const AudioRay& ray : log_.rays())
    if (ray.session_id == session_id && ray.rejection == RayRejection::kAccepted) AccumulateInto(ray, cells);
  return Cluster(cells, kind_ == Kind::kThreeLayer, false, session_id);
}

std::vector<MapRay> RaytraceEngine::Rays(std::optional<int64_t> session_id) const { return log_.ToMapRays(session_id); }

std::vector<uint64_t> RaytraceEngine::RejectionCounts() const {
  std::vector<uint64_t> counts(kRayRejections, 0);
  for (const AudioRay& r : log_.rays()) ++counts[static_cast<size_t>(r.rejection)];
  return counts;
}

double RaytraceEngine::Probability(CellKey key) const {
  const auto it = cells_.find(key);
  if (it == cells_.end() || it->second.rays == 0) return 0;
  return 1.0 - std::exp(-Alpha(cells_) * it->second.likelihood);
}

std::string RaytraceEngine::Note() const {
  if (frames_traced_ > 0 || frames_without_scan_ == 0) return "";
  return "no " + name() + " map: none of the site's " + std::to_string(frames_without_scan_) + " frames has a " +
         sensor::MethodName(params_.picking.method) + " scan (the last: " + missing_scan_ + "); stream with --methods " +
         (params_.picking.method == sensor::DoaMethod::kMusic ? "srp,music" : sensor::MethodName(params_.picking.method)) +
         " or set " + name() + ".method to a method the frames carry";
}

std::string RaytraceEngine::EmptyReason() const {
  if (!frames_traced_ || !MapSources().empty()) return "";
  return name() + ": no source: " + log_.Summary();
}

Result<LayerGrid> RaytraceEngine::Layer(const std::string& name) const {
  if (name != "probability")
    return Status::Error("layer \"" + name + "\": " + this->name() + " has one layer, probability");
  LayerGrid layer;
  const int w = grid_.width(), h = grid_.height();
  layer.values.assign(static_cast<size_t>(w) * static_cast<size_t>(h), std::numeric_limits<float>::quiet_NaN());
  layer.unit = "probability";
  layer.description = this->name() + " probability";
  const double alpha = Alpha(cells_);
  for (const auto& [key, cell] : cells_) {
    if (key.x < 0 || key.y < 0 || key.x >= w || key.y >= h || cell.rays == 0) continue;
    layer.values[static_cast<size_t>(key.y) * static_cast<size_t>(w) + static_cast<size_t>(key.x)] =
        static_cast<float>(1.0 - std::exp(-alpha * cell.likelihood));
  }
  return layer;
}

std::string RaytraceEngine::CellBytes(CellKey key) const {
  if (IsRecord(key)) return log_.BlockBytes(key);
  const auto it = cells_.find(key);
  if (it == cells_.end() || it->second.rays == 0) return "";
  std::string out;
  PutBytes(out, it->second.likelihood);
  PutBytes(out, it->second.rays);
  return out;
}

Status RaytraceEngine::LoadCell(CellKey key, std::string_view bytes) {
  if (IsRecord(key)) {
    triangulator_.MarkStale();  // the triangulation's points come back from the rays
    return log_.LoadBlock(key, bytes);
  }
  if (bytes.size() != 12)
    return Status::Error(name() + " cell (" + std::to_string(key.x) + ", " + std::to_string(key.y) + "): " +
                         std::to_string(bytes.size()) + " bytes, expected 12");
  const char* p = bytes.data();
  RayCell cell;
  cell.likelihood = GetBytes<double>(p);
  cell.rays = GetBytes<uint32_t>(p);
  cells_[key] = cell;
  return OkStatus();
}

std::string RaytraceEngine::StateBytes() const {
  std::string out;
  PutBytes(out, frames_traced_);
  PutBytes(out, frames_without_scan_);
  PutBytes(out, frames_since_layer_two_);
  PutBytes(out, static_cast<uint32_t>(missing_scan_.size()));
  out += missing_scan_;
  for (const auto* list : {&off_wall_, &confirmed_}) {
    PutBytes(out, static_cast<uint32_t>(list->size()));
    for (const OffWallSource& s : *list) {
      PutBytes(out, s.position.x());
      PutBytes(out, s.position.y());
      PutBytes(out, s.points);
    }
  }
  return out;
}

Status RaytraceEngine::LoadState(std::string_view bytes) {
  const auto bad = [&] { return Status::Error(name() + " state: " + std::to_string(bytes.size()) + " bytes do not decode"); };
  if (bytes.empty()) return OkStatus();
  if (bytes.size() < 32) return bad();
  const char* p = bytes.data();
  const char* end = bytes.data() + bytes.size();
  frames_traced_ = GetBytes<uint64_t>(p);
  frames_without_scan_ = GetBytes<uint64_t>(p);
  frames_since_layer_two_ = GetBytes<uint64_t>(p);
  const auto length = GetBytes<uint32_t>(p);
  if (static_cast<size_t>(end - p) < length + 4u) return bad();
  missing_scan_.assign(p, length);
  p += length;
  for (auto* list : {&off_wall_, &confirmed_}) {
    if (end - p < 4) return bad();
    const auto count = GetBytes<uint32_t>(p);
    if (static_cast<size_t>(end - p) < count * 20u) return bad();
    list->clear();
    for (uint32_t i = 0; i < count; ++i) {
      OffWallSource s;
      const double x = GetBytes<double>(p), y = GetBytes<double>(p);
      s.position = {x, y};
      s.points = GetBytes<uint32_t>(p);
      list->push_back(s);
    }
  }
  if (p != end) return bad();
  return OkStatus();
}

}  // namespace sonomap::mapping
