#include "mapping/source_clustering.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <limits>
#include <unordered_set>

#include <Eigen/LU>

#include "common/pose2.h"

namespace sonomap::mapping {

std::vector<PointCluster> WeightedKMeans(const std::vector<WeightedPoint>& points, int max_clusters,
                                         double min_distance_m, int iterations) {
  std::vector<PointCluster> out;
  if (points.empty() || max_clusters < 1) return out;
  const double min_d2 = min_distance_m * min_distance_m;
  // Seeds: the heaviest point, then farthest-first among those Δ_min from every seed.
  std::vector<Eigen::Vector2d> centres;
  size_t heaviest = 0;
  for (size_t i = 1; i < points.size(); ++i)
    if (points[i].weight > points[heaviest].weight) heaviest = i;
  centres.push_back(points[heaviest].position);
  std::vector<double> nearest_d2(points.size());
  for (size_t i = 0; i < points.size(); ++i) nearest_d2[i] = (points[i].position - centres[0]).squaredNorm();
  while (static_cast<int>(centres.size()) < max_clusters) {
    double best_score = 0;
    size_t best = points.size();
    for (size_t i = 0; i < points.size(); ++i) {
      if (nearest_d2[i] < min_d2) continue;
      const double score = points[i].weight * nearest_d2[i];
      if (score > best_score) best_score = score, best = i;
    }
    if (best == points.size()) break;
    centres.push_back(points[best].position);
    for (size_t i = 0; i < points.size(); ++i)
      nearest_d2[i] = std::min(nearest_d2[i], (points[i].position - centres.back()).squaredNorm());
  }
  std::vector<size_t> assignment(points.size(), 0);
  const auto assign = [&] {
    bool moved = false;
    for (size_t i = 0; i < points.size(); ++i) {
      size_t best = 0;
      double best_d2 = std::numeric_limits<double>::infinity();
      for (size_t c = 0; c < centres.size(); ++c) {
        const double d2 = (points[i].position - centres[c]).squaredNorm();
        if (d2 < best_d2) best_d2 = d2, best = c;
      }
      moved = moved || assignment[i] != best;
      assignment[i] = best;
    }
    return moved;
  };
  const auto update = [&] {
    std::vector<Eigen::Vector2d> sums(centres.size(), Eigen::Vector2d::Zero());
    std::vector<double> weights(centres.size(), 0);
    for (size_t i = 0; i < points.size(); ++i) {
      sums[assignment[i]] += points[i].weight * points[i].position;
      weights[assignment[i]] += points[i].weight;
    }
    for (size_t c = 0; c < centres.size(); ++c)
      if (weights[c] > 0) centres[c] = sums[c] / weights[c];
  };
  assign();
  for (int it = 0; it < iterations; ++it) {
    update();
    if (!assign()) break;
  }
  // Merge clusters nearer than Δ_min, the nearest pair first, then settle.
  for (;;) {
    double best_d2 = min_d2;
    size_t a = 0, b = 0;
    for (size_t i = 0; i < centres.size(); ++i)
      for (size_t j = i + 1; j < centres.size(); ++j) {
        const double d2 = (centres[i] - centres[j]).squaredNorm();
        if (d2 < best_d2) best_d2 = d2, a = i, b = j;
      }
    if (a == b) break;
    centres.erase(centres.begin() + static_cast<long>(b));
    for (size_t& c : assignment) c = c == b ? a : (c > b ? c - 1 : c);
    update();
    assign();
  }
  out.resize(centres.size());
  for (size_t c = 0; c < centres.size(); ++c) out[c].centre = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < points.size(); ++i) {
    PointCluster& c = out[assignment[i]];
    c.centre += points[i].weight * points[i].position;
    c.weight += points[i].weight;
    c.max_weight = std::max(c.max_weight, points[i].weight);
    ++c.members;
  }
  std::vector<PointCluster> kept;
  for (size_t c = 0; c < out.size(); ++c) {
    if (out[c].members == 0 || !(out[c].weight > 0)) continue;
    out[c].centre /= out[c].weight;
    kept.push_back(out[c]);
  }
  std::stable_sort(kept.begin(), kept.end(), [](const PointCluster& x, const PointCluster& y) { return x.weight > y.weight; });
  return kept;
}

void TriangulationParameters::Read(JsonReader& r, const boost::json::object* o, const std::string& path) {
  min_baseline_m = r.Number(o, path, "min_baseline_m", min_baseline_m);
  min_crossing_deg = r.Number(o, path, "min_crossing_deg", min_crossing_deg);
  max_range_m = r.Number(o, path, "max_range_m", max_range_m);
  min_range_m = r.Number(o, path, "min_range_m", min_range_m);
  path_clearance_m = r.Number(o, path, "path_clearance_m", path_clearance_m);
  window_frames = static_cast<int>(r.Integer(o, path, "window_frames", window_frames, 1, 100000));
  pair_stride_frames = static_cast<int>(r.Integer(o, path, "pair_stride_frames", pair_stride_frames, 1, 100000));
  max_rays_considered = static_cast<int>(r.Integer(o, path, "max_rays_considered", max_rays_considered, 100, 100000000));
  cluster_radius_m = r.Number(o, path, "cluster_radius_m", cluster_radius_m);
  min_points = static_cast<int>(r.Integer(o, path, "min_points", min_points, 1, 1000000000));
  max_clusters = static_cast<int>(r.Integer(o, path, "max_clusters", max_clusters, 1, 1000));
  inlier_deg = r.Number(o, path, "inlier_deg", inlier_deg);
  removal_deg = r.Number(o, path, "removal_deg", removal_deg);
  min_separation_m = r.Number(o, path, "min_separation_m", min_separation_m);
  min_heard_share = r.Number(o, path, "min_heard_share", min_heard_share);
  refine_by_rays = r.Bool(o, path, "refine_by_rays", refine_by_rays);
}

Status TriangulationParameters::Validate(const std::string& path) const {
  const auto bad = [&](const char* key, const std::string& what, double v) {
    return Status::Error(path + "." + key + ": expected " + what + ", got " + NumberText(v));
  };
  if (!(min_baseline_m >= 0 && min_baseline_m <= 100)) return bad("min_baseline_m", "a distance in [0, 100] m", min_baseline_m);
  if (!(min_crossing_deg > 0 && min_crossing_deg < 90))
    return bad("min_crossing_deg", "an angle in (0, 90) degrees", min_crossing_deg);
  if (!(max_range_m > 0 && max_range_m <= 1000)) return bad("max_range_m", "a distance in (0, 1000] m", max_range_m);
  if (!(path_clearance_m >= 0 && path_clearance_m <= 10))
    return bad("path_clearance_m", "a distance in [0, 10] m", path_clearance_m);
  if (!(min_range_m >= 0 && min_range_m < max_range_m))
    return bad("min_range_m", "a distance in [0, max_range_m) m", min_range_m);
  if (!(cluster_radius_m > 0 && cluster_radius_m <= 10))
    return bad("cluster_radius_m", "a distance in (0, 10] m", cluster_radius_m);
  if (!(inlier_deg > 0 && inlier_deg <= 90)) return bad("inlier_deg", "an angle in (0, 90] degrees", inlier_deg);
  if (!(min_heard_share >= 0 && min_heard_share <= 1)) return bad("min_heard_share", "a share in [0, 1]", min_heard_share);
  if (!(removal_deg >= inlier_deg && removal_deg <= 90))
    return bad("removal_deg", "an angle in [inlier_deg, 90] degrees", removal_deg);
  if (!(min_separation_m >= 0 && min_separation_m <= 100))
    return bad("min_separation_m", "a distance in [0, 100] m", min_separation_m);
  return OkStatus();
}

Triangulator::Triangulator(const TriangulationParameters& params, double resolution, Eigen::Vector2d origin)
    : params_(params), block_m_(std::max(resolution, params.cluster_radius_m / 2)), origin_(origin) {}

CellKey Triangulator::BlockOf(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d u = (p - origin_) / block_m_;
  return {static_cast<int32_t>(std::floor(u.x())), static_cast<int32_t>(std::floor(u.y()))};
}

void Triangulator::Remember(const AudioRay& ray) {
  auto& window = windows_[ray.session_id];
  window.push_back(ray);
  while (!window.empty() && window.front().seq + static_cast<uint64_t>(params_.window_frames) <= ray.seq) window.pop_front();
}

bool Triangulator::NearPath(const Eigen::Vector2d& at) const {
  const double cell = std::max(params_.path_clearance_m, 1e-3);
  const double clearance2 = params_.path_clearance_m * params_.path_clearance_m;
  const int32_t bx = static_cast<int32_t>(std::floor((at.x() - origin_.x()) / cell));
  const int32_t by = static_cast<int32_t>(std::floor((at.y() - origin_.y()) / cell));
  for (int32_t dy = -1; dy <= 1; ++dy)
    for (int32_t dx = -1; dx <= 1; ++dx) {
      const auto it = path_.find({bx + dx, by + dy});
      if (it == path_.end()) continue;
      for (const Eigen::Vector2f& p : it->second)
        if ((p.cast<double>() - at).squaredNorm() < clearance2) return true;
    }
  return false;
}

void Triangulator::Add(const AudioRay& ray) {
  {
    // The robot's place, once per 1 cm.
    const double cell = std::max(params_.path_clearance_m, 1e-3);
    auto& here = path_[{static_cast<int32_t>(std::floor((ray.x - origin_.x()) / cell)),
                        static_cast<int32_t>(std::floor((ray.y - origin_.y()) / cell))}];
    const Eigen::Vector2f p(ray.x, ray.y);
    if (std::none_of(here.begin(), here.end(), [&](const Eigen::Vector2f& q) { return (q - p).squaredNorm() < 1e-4f; }))
      here.push_back(p);
  }
  auto& window = windows_[ray.session_id];
  while (!window.empty() && window.front().seq + static_cast<uint64_t>(params_.window_frames) <= ray.seq) window.pop_front();
  const double min_sin = std::sin(DegToRad(params_.min_crossing_deg));
  const double min_baseline2 = params_.min_baseline_m * params_.min_baseline_m;
  const auto stride = static_cast<uint64_t>(params_.pair_stride_frames);
  const Eigen::Vector2d p = ray.origin(), u = ray.Direction();
  for (const AudioRay& other : window) {
    if ((ray.seq - other.seq) % stride != 0) continue;
    const Eigen::Vector2d q = other.origin(), v = other.Direction();
    if ((p - q).squaredNorm() < min_baseline2) continue;
    const double cross = u.x() * v.y() - u.y() * v.x();  // sin of the crossing angle
    if (std::abs(cross) < min_sin) continue;
    // p + t u = q + s v
    const Eigen::Vector2d d = q - p;
    const double t = (d.x() * v.y() - d.y() * v.x()) / cross;
    const double s = (d.x() * u.y() - d.y() * u.x()) / cross;
    if (!(t >= params_.min_range_m && s >= params_.min_range_m && t <= params_.max_range_m && s <= params_.max_range_m))
      continue;
    const Eigen::Vector2d at = p + t * u;
    PointBlock& block = blocks_[BlockOf(at)];
    ++block.count;
    block.sum_x += at.x();
    block.sum_y += at.y();
    ++points_;
  }
  window.push_back(ray);
}

void Triangulator::EndSession(int64_t session_id) { windows_.erase(session_id); }

void Triangulator::Rebuild(const std::vector<AudioRay>& rays) {
  blocks_.clear();
  windows_.clear();
  path_.clear();
  points_ = 0;
  for (const AudioRay& r : rays) Add(r);
  windows_.clear();
}

void Triangulator::EnsurePoints(const std::vector<AudioRay>& rays) {
  if (!stale_) return;
  Rebuild(rays);
  stale_ = false;
}

void Triangulator::EnsureWindow(const std::vector<AudioRay>& rays, int64_t session_id, uint64_t seq) {
  if (HasWindow(session_id)) return;
  const auto window = static_cast<uint64_t>(params_.window_frames);
  for (const AudioRay& r : rays)
    if (r.session_id == session_id && r.seq + window > seq) Remember(r);
}

std::vector<TriangulatedSource> Triangulator::Clusters(const std::vector<AudioRay>& all_rays) const {
  // The rays to test: at most max_rays_considered, evenly taken.
  struct Line {
    Eigen::Vector2d origin, u;  // the direction once, not a sine and cosine per test
    uint64_t scan;              // which scan cast it (session and seq)
  };
  std::vector<Line> rays;
  const size_t step = std::max<size_t>(1, (all_rays.size() + static_cast<size_t>(params_.max_rays_considered) - 1) /
                                              static_cast<size_t>(params_.max_rays_considered));
  for (size_t i = 0; i < all_rays.size(); i += step)
    rays.push_back({all_rays[i].origin(), all_rays[i].Direction(),
                    (static_cast<uint64_t>(all_rays[i].session_id) << 40) ^ all_rays[i].seq});
  // The hypotheses: blocks in key order (the hash map's order is not a
  // function of the input), each with its 5 × 5 neighbourhood's points.
  struct Dense {
    CellKey key;
    uint64_t count;
    Eigen::Vector2d mean;
  };
  std::vector<Dense> dense;
  if (!blocks_.empty()) {
    // Summed-area tables over the blocks' bounding box: each 5 × 5 sum in O(1).
    int32_t x0 = INT32_MAX, y0 = INT32_MAX, x1 = INT32_MIN, y1 = INT32_MIN;
    for (const auto& [key, block] : blocks_)
      x0 = std::min(x0, key.x), y0 = std::min(y0, key.y), x1 = std::max(x1, key.x), y1 = std::max(y1, key.y);
    const int64_t w = static_cast<int64_t>(x1) - x0 + 1, h = static_cast<int64_t>(y1) - y0 + 1;
    struct Sum {
      double count = 0, x = 0, y = 0;
    };
    std::vector<Sum> table(static_cast<size_t>((w + 1) * (h + 1)));
    const auto at = [&](int64_t x, int64_t y) -> Sum& { return table[static_cast<size_t>(y * (w + 1) + x)]; };
    for (const auto& [key, block] : blocks_) {
      Sum& s = at(key.x - x0 + 1, key.y - y0 + 1);
      s.count += block.count, s.x += block.sum_x, s.y += block.sum_y;
    }
    for (int64_t y = 1; y <= h; ++y)
      for (int64_t x = 1; x <= w; ++x) {
        Sum& s = at(x, y);
        const Sum &l = at(x - 1, y), &u = at(x, y - 1), &d = at(x - 1, y - 1);
        s.count += l.count + u.count - d.count, s.x += l.x + u.x - d.x, s.y += l.y + u.y - d.y;
      }
    const auto box = [&](int64_t xa, int64_t ya, int64_t xb, int64_t yb) {  // inclusive, table coordinates 1..
      xa = std::max<int64_t>(xa, 1), ya = std::max<int64_t>(ya, 1), xb = std::min(xb, w), yb = std::min(yb, h);
      const Sum &a = at(xb, yb), &b = at(xa - 1, yb), &c = at(xb, ya - 1), &d = at(xa - 1, ya - 1);
      return Sum{a.count - b.count - c.count + d.count, a.x - b.x - c.x + d.x, a.y - b.y - c.y + d.y};
    };
    dense.reserve(blocks_.size());
    for (const auto& [key, block] : blocks_) {
      const int64_t x = key.x - x0 + 1, y = key.y - y0 + 1;
      const Sum s = box(x - 2, y - 2, x + 2, y + 2);
      const auto count = static_cast<uint64_t>(std::llround(s.count));
      if (count >= static_cast<uint64_t>(params_.min_points)) dense.push_back({key, count, Eigen::Vector2d(s.x, s.y) / s.count});
    }
  }
  // The densest first; only the first few hundred can become hypotheses.
  const auto denser = [](const Dense& a, const Dense& b) {
    if (a.count != b.count) return a.count > b.count;
    return a.key.Pack() < b.key.Pack();
  };
  const size_t keep = std::min(dense.size(), static_cast<size_t>(50 * params_.max_clusters));
  std::partial_sort(dense.begin(), dense.begin() + static_cast<long>(keep), dense.end(), denser);
  dense.resize(keep);
  struct Hypothesis {
    Eigen::Vector2d position;
    uint64_t points;
    bool tried = false;
  };
  std::vector<Hypothesis> hypotheses;
  for (const Dense& d : dense) {
    if (static_cast<int>(hypotheses.size()) >= 4 * params_.max_clusters) break;
    const bool near = std::any_of(hypotheses.begin(), hypotheses.end(), [&](const Hypothesis& h) {
      return (h.position - d.mean).norm() < params_.cluster_radius_m;
    });
    if (!near) hypotheses.push_back({d.mean, d.count});
  }
  // RANSAC over the rays. Within an angle θ of the ray: in front of it and
  // |d × u| ≤ tan θ (d · u), no atan2.
  const double tan_inlier = std::tan(DegToRad(params_.inlier_deg)), tan_removal = std::tan(DegToRad(params_.removal_deg));
  const double range2 = params_.max_range_m * params_.max_range_m;
  const double min_range2 = std::max(params_.min_range_m * params_.min_range_m, 1e-12);
  std::vector<uint8_t> taken(rays.size(), 0);
  const auto aimed = [&](const Line& r, const Eigen::Vector2d& at, double tan_angle) {
    const Eigen::Vector2d d = at - r.origin;
    const double d2 = d.squaredNorm();
    if (d2 > range2 || d2 < min_range2) return false;
    const Eigen::Vector2d& u = r.u;
    const double along = d.dot(u);
    return along > 0 && std::abs(d.x() * u.y() - d.y() * u.x()) <= tan_angle * along;
  };
  const auto inliers = [&](const Eigen::Vector2d& at, std::vector<size_t>* out) {
    size_t n = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      if (taken[i] || !aimed(rays[i], at, tan_inlier)) continue;
      ++n;
      if (out) out->push_back(i);
    }
    return n;
  };
  // How many rays' worth of crossing a set of rays gives, along its
  // weakest axis: the smaller eigenvalue of Σ (I − u uᵀ).
  const auto crossing_of = [&](const std::vector<size_t>& members) {
    Eigen::Matrix2d m = Eigen::Matrix2d::Zero();
    for (size_t i : members) m += Eigen::Matrix2d::Identity() - rays[i].u * rays[i].u.transpose();
    const double trace = m.trace(), det = m.determinant();
    return trace / 2 - std::sqrt(std::max(0.0, trace * trace / 4 - det));
  };
  std::vector<TriangulatedSource> out;
  std::vector<size_t> members;
  while (static_cast<int>(out.size()) < params_.max_clusters) {
    // The hypothesis whose inliers cross best: far rays aim at every point
    // along their line alike, so the count alone prefers a point in front
    // of a source that rays from another side also pass.
    size_t best = hypotheses.size();
    double best_crossing = 0;
    for (size_t h = 0; h < hypotheses.size(); ++h) {
      if (hypotheses[h].tried) continue;
      members.clear();
      if (inliers(hypotheses[h].position, &members) < static_cast<size_t>(params_.min_points)) continue;
      const double c = crossing_of(members);
      if (c > best_crossing) best_crossing = c, best = h;
    }
    if (best == hypotheses.size() || best_crossing < params_.min_points) break;  // rays from one line give no position
    hypotheses[best].tried = true;
    members.clear();
    inliers(hypotheses[best].position, &members);
    // The least-squares point of the inliers' lines: Σ (I − u uᵀ) x = Σ (I − u uᵀ) p.
    Eigen::Matrix2d normal = Eigen::Matrix2d::Zero();
    Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
    for (size_t i : members) {
      const Eigen::Matrix2d q = Eigen::Matrix2d::Identity() - rays[i].u * rays[i].u.transpose();
      normal += q;
      rhs += q * rays[i].origin;
    }
    Eigen::Vector2d position = params_.refine_by_rays ? Eigen::Vector2d(normal.inverse() * rhs) : hypotheses[best].position;
    std::vector<size_t> refined;
    if (inliers(position, &refined) < members.size()) {  // the refinement lost support: the hypothesis stands
      position = hypotheses[best].position;
      refined = members;
    }
    TriangulatedSource s;
    s.position = position;
    s.points = static_cast<uint32_t>(hypotheses[best].points);
    s.rays = static_cast<uint32_t>(refined.size());
    s.crossing = best_crossing;
    double spread = 0;
    for (size_t i : refined) {
      const Eigen::Vector2d d = position - rays[i].origin;
      spread += (d - d.dot(rays[i].u) * rays[i].u).squaredNorm();
    }
    s.spread_m = std::sqrt(spread / static_cast<double>(refined.size()));
    // The scans cast within range of it, and those of them that heard it.
    std::unordered_set<uint64_t> in_range, heard;
    for (const Line& r : rays) {
      const double d2 = (position - r.origin).squaredNorm();
      if (d2 <= range2 && d2 >= min_range2) in_range.insert(r.scan);
    }
    for (size_t i : refined) heard.insert(rays[i].scan);
    s.heard_share = in_range.empty() ? 0 : static_cast<double>(heard.size()) / static_cast<double>(in_range.size());
    // Its own are also the rays that missed it by up to removal_deg (the
    // DoA's error): left in, they cross each other in front of it.
    for (size_t i = 0; i < rays.size(); ++i)
      if (!taken[i] && aimed(rays[i], position, tan_removal)) taken[i] = 1;
    const bool stray = std::any_of(out.begin(), out.end(), [&](const TriangulatedSource& o) {
                         return (o.position - s.position).norm() < params_.min_separation_m;
                       }) ||
                       NearPath(s.position) || s.heard_share < params_.min_heard_share;
    if (!stray) out.push_back(s);
  }
  return out;
}

}  // namespace sonomap::mapping
