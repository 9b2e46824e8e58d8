#include "mapping/source_fusion.h"

#include <algorithm>
#include <cmath>
#include <queue>

namespace sonomap::mapping {
namespace {

bool IsIntensity(const std::string& engine) { return engine == "intensity"; }

struct Candidate {
  const MapSource* source;
  std::string engine;
};

struct Group {
  std::vector<Candidate> members;
  double x = 0, y = 0;  // confidence-weighted centroid
  bool Has(const std::string& engine) const {
    return std::any_of(members.begin(), members.end(), [&](const Candidate& c) { return c.engine == engine; });
  }
  const Candidate* Intensity() const {
    for (const auto& c : members)
      if (IsIntensity(c.engine)) return &c;
    return nullptr;
  }
  bool HasRays() const {
    return std::any_of(members.begin(), members.end(), [](const Candidate& c) { return !IsIntensity(c.engine); });
  }
};

double Weight(const MapSource& s) { return std::max(0.05, s.confidence); }

void Centre(Group& g, bool rays_only) {
  double w = 0, x = 0, y = 0;
  for (const auto& c : g.members) {
    if (rays_only && IsIntensity(c.engine)) continue;
    w += Weight(*c.source), x += Weight(*c.source) * c.source->x, y += Weight(*c.source) * c.source->y;
  }
  if (w > 0) g.x = x / w, g.y = y / w;
}

// The occupied cell nearest to (x, y) within `radius_m`, if any.
std::optional<CellIndex> NearestOccupied(const OccupancyGrid& map, double x, double y, double radius_m) {
  const CellIndex at = map.WorldToCell({x, y});
  const int reach = static_cast<int>(std::ceil(radius_m / map.resolution()));
  std::optional<CellIndex> best;
  double best_d = radius_m;
  for (int dy = -reach; dy <= reach; ++dy)
    for (int dx = -reach; dx <= reach; ++dx) {
      const CellIndex c{at.x + dx, at.y + dy};
      if (!map.IsOccupied(c)) continue;
      const Eigen::Vector2d centre = map.CellCenter(c);
      const double d = std::hypot(centre.x() - x, centre.y() - y);
      if (d <= best_d) best_d = d, best = c;
    }
  return best;
}

// Whether the occupied structure holding `seed` fits in kCompactM (a body
// or furniture) rather than running on (a wall): a flood over occupied
// cells that stops as soon as it is wider.
bool IsCompact(const OccupancyGrid& map, CellIndex seed) {
  const int limit = static_cast<int>(std::ceil(kCompactM / map.resolution()));
  int min_x = seed.x, max_x = seed.x, min_y = seed.y, max_y = seed.y;
  std::vector<bool> visited(static_cast<size_t>(map.width()) * static_cast<size_t>(map.height()), false);
  std::queue<CellIndex> open;
  open.push(seed);
  visited[static_cast<size_t>(seed.y) * static_cast<size_t>(map.width()) + static_cast<size_t>(seed.x)] = true;
  while (!open.empty()) {
    const CellIndex c = open.front();
    open.pop();
    min_x = std::min(min_x, c.x), max_x = std::max(max_x, c.x), min_y = std::min(min_y, c.y), max_y = std::max(max_y, c.y);
    if (max_x - min_x > limit || max_y - min_y > limit) return false;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const CellIndex n{c.x + dx, c.y + dy};
        if (!map.IsOccupied(n)) continue;
        const size_t k = static_cast<size_t>(n.y) * static_cast<size_t>(map.width()) + static_cast<size_t>(n.x);
        if (visited[k]) continue;
        visited[k] = true;
        open.push(n);
      }
  }
  return true;
}

// Whether the cells from `from` to `to` are free but for the last kOnWallM
// (where the sound landed on what the lasers see).
bool FreeBetween(const OccupancyGrid& map, double fx, double fy, double tx, double ty) {
  const double length = std::hypot(tx - fx, ty - fy);
  const int steps = std::max(1, static_cast<int>(std::ceil(length / (0.5 * map.resolution()))));
  for (int i = 0; i <= steps; ++i) {
    const double u = static_cast<double>(i) / steps;
    if (length * (1 - u) <= kOnWallM) break;
    const CellIndex c = map.WorldToCell({fx + u * (tx - fx), fy + u * (ty - fy)});
    if (!map.Contains(c) || map.at(c) != Cell::kFree) return false;
  }
  return true;
}

}  // namespace

double SupportConfidence(const std::vector<std::string>& engines, const std::string& placement) {
  // Measured by tests/accuracy/calibrate.py on the 493 fused sources of 84
  // generated worlds (generated.py --first-seed 600000 --worlds 60, and
  // --first-seed 500000 --worlds 24): the share of each support and
  // placement that matched a true source, (right + 1) / (n + 2). A pair
  // seen at least 10 times has its own entry; the others are pooled by how
  // many engines agree (three and four pooled) and placement, then by the
  // count alone. Placement matters because a long wall is a mirror: the
  // image of a source in it draws rays that land on the wall, so a
  // candidate on a long wall that a ray engine alone finds is most often a
  // reflection, while one on a compact body is most often its machine.
  struct BySupport {
    const char* support;
    const char* placement;
    int right, n;
  };
  struct ByAgreement {
    int engines;
    const char* placement;
    int right, n;
  };
  static constexpr BySupport kBySupport[] = {
      {"raytrace_plain", "on_wall", 6, 150},
      {"raytrace+raytrace_plain", "on_wall", 7, 36},
      {"raytrace", "on_wall", 2, 34},
      {"raytrace_plain", "unseen", 3, 34},
      {"intensity+raytrace+raytrace_plain+triangulation", "free_standing", 30, 30},
      {"intensity+raytrace+raytrace_plain+triangulation", "on_wall", 22, 23},
      {"raytrace+raytrace_plain+triangulation", "on_wall", 18, 19},
      {"raytrace_plain", "free_standing", 13, 19},
      {"raytrace+triangulation", "unseen", 13, 18},
      {"triangulation", "unseen", 7, 17},
      {"intensity+raytrace_plain", "on_wall", 3, 16},
      {"raytrace+raytrace_plain+triangulation", "free_standing", 12, 12},
      {"intensity", "on_wall", 1, 10},
      {"intensity+raytrace_plain+triangulation", "free_standing", 10, 10},
      {"raytrace+raytrace_plain", "free_standing", 10, 10},
  };
  static constexpr ByAgreement kByAgreement[] = {
      {1, "free_standing", 16, 24},
      {1, "on_wall", 13, 199},
      {1, "unseen", 10, 57},
      {2, "free_standing", 14, 14},
      {2, "on_wall", 18, 63},
      {2, "unseen", 16, 24},
      {3, "free_standing", 54, 54},
      {3, "on_wall", 48, 55},
      {3, "unseen", 3, 3},
  };
  static constexpr ByAgreement kByCount[] = {
      {1, "", 39, 280},
      {2, "", 48, 101},
      {3, "", 105, 112},
  };
  const auto ratio = [](int right, int n) { return (right + 1.0) / (n + 2.0); };
  std::string key;
  for (const auto& e : engines) key += (key.empty() ? "" : "+") + e;
  for (const BySupport& e : kBySupport)
    if (key == e.support && placement == e.placement) return ratio(e.right, e.n);
  if (engines.empty()) return 0;
  const int agree = static_cast<int>(std::min<size_t>(engines.size(), 3));
  for (const ByAgreement& e : kByAgreement)
    if (e.engines == agree && placement == e.placement && e.n >= 10) return ratio(e.right, e.n);
  for (const ByAgreement& e : kByCount)
    if (e.engines == agree) return ratio(e.right, e.n);
  return 0;
}

std::vector<MapSource> FuseSources(const std::vector<EngineSources>& by_engine, const OccupancyGrid& prior_map) {
  std::vector<Candidate> candidates;
  for (const auto& e : by_engine)
    for (const auto& s : e.sources) candidates.push_back({&s, e.engine});
  // Strongest first; ties by engine name, then each engine's own order, so
  // that the answer does not depend on the order the lists come in.
  std::stable_sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.source->confidence != b.source->confidence) return a.source->confidence > b.source->confidence;
    return a.engine < b.engine;
  });

  // 1. One source per cluster of candidates, one candidate per engine.
  std::vector<Group> groups;
  for (const auto& c : candidates) {
    Group* best = nullptr;
    double best_d = kJoinM;
    for (auto& g : groups) {
      const double d = std::hypot(g.x - c.source->x, g.y - c.source->y);
      if (d <= best_d && !g.Has(c.engine)) best_d = d, best = &g;
    }
    if (!best) {
      groups.push_back({});
      best = &groups.back();
    }
    best->members.push_back(c);
    Centre(*best, false);
  }

  // 2. Sound on a wall behind a source in free space is that source's.
  const auto in_free_space = [&](double x, double y) { return !NearestOccupied(prior_map, x, y, kOnWallM); };
  for (auto& g : groups) {
    if (g.Intensity() || !g.HasRays()) continue;
    Centre(g, true);
    if (!in_free_space(g.x, g.y)) continue;
    Group* behind = nullptr;
    double behind_d = kBehindM;
    for (auto& other : groups) {
      if (&other == &g || other.members.size() != 1 || !other.Intensity()) continue;
      const MapSource& s = *other.members[0].source;
      const double d = std::hypot(s.x - g.x, s.y - g.y);
      if (d <= behind_d && !in_free_space(s.x, s.y) && FreeBetween(prior_map, g.x, g.y, s.x, s.y)) behind_d = d, behind = &other;
    }
    if (behind) {
      g.members.push_back(behind->members[0]);
      behind->members.clear();
    }
  }

  std::vector<MapSource> out;
  for (auto& g : groups) {
    if (g.members.empty()) continue;
    const Candidate* intensity = g.Intensity();
    // 3. The position.
    Centre(g, true);
    const bool rays_in_free_space = g.HasRays() && in_free_space(g.x, g.y);
    MapSource f;
    if (rays_in_free_space) {
      f.x = g.x, f.y = g.y;
    } else if (intensity) {
      f.x = intensity->source->x, f.y = intensity->source->y;
    } else {
      Centre(g, false);
      f.x = g.x, f.y = g.y;
    }
    // 4. Level, directivity, uncertainty.
    if (intensity) {
      f.level_db = intensity->source->level_db;
      f.direction = intensity->source->direction;
      f.sectors = intensity->source->sectors;
    }
    double spread = 0;
    for (const auto& c : g.members) spread += std::pow(c.source->x - f.x, 2) + std::pow(c.source->y - f.y, 2);
    f.uncertainty_m = std::max(prior_map.resolution(), std::sqrt(spread / static_cast<double>(g.members.size())));
    // 5. Placement.
    if (const auto cell = NearestOccupied(prior_map, f.x, f.y, kOnWallM))
      f.placement = IsCompact(prior_map, *cell) ? "free_standing" : "on_wall";
    else
      f.placement = "unseen";
    f.on_wall = f.placement == "on_wall";
    // 6. Support and confidence.
    for (const auto& c : g.members) f.engines.push_back(c.engine);
    std::sort(f.engines.begin(), f.engines.end());
    f.confidence = SupportConfidence(f.engines, f.placement);
    out.push_back(std::move(f));
  }
  std::stable_sort(out.begin(), out.end(), [](const MapSource& a, const MapSource& b) {
    if (a.confidence != b.confidence) return a.confidence > b.confidence;
    return a.level_db.value_or(-1e9) > b.level_db.value_or(-1e9);
  });
  return out;
}

}  // namespace sonomap::mapping
