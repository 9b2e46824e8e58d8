#include "mapping/source_fusion.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <bit>
#include <iterator>
#include <optional>
#include <queue>
#include <string_view>
#include <utility>

namespace sonomap::mapping {
namespace {

bool IsIntensity(const std::string& engine) { return engine == "intensity"; }
constexpr std::string_view kTriangulation = "triangulation";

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
  const Candidate* Of(std::string_view engine) const {
    for (const auto& c : members)
      if (c.engine == engine) return &c;
    return nullptr;
  }
  const Candidate* Intensity() const { return Of("intensity"); }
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

// The four engines the confidence was measured with (as bits, their index).
constexpr const char* kMeasuredEngines[] = {"intensity", "raytrace", "raytrace_plain", "triangulation"};

}  // namespace

double SupportConfidence(const std::vector<std::string>& engines, const std::string& placement,
                         const std::vector<std::string>& had_input) {
  // Measured by tests/accuracy/calibrate.py on the 1204 fused candidates
  // of 200 generated worlds (seeds 600000-600059, 900000-900039 and
  // 700000-700099; generated.py --out's fused candidates): each support
  // (which engines found the source) and placement, and how many of its fused sources matched a true
  // source. Placement matters because a long wall is a mirror: the image of
  // a source in it draws rays that land on the wall, so a candidate on a
  // long wall that a ray engine alone finds is most often a reflection,
  // while one on a compact body is most often its machine.
  struct Measured {
    const char* support;
    const char* placement;
    int right, n;
  };
  static constexpr Measured kMeasured[] = {
      {"raytrace_plain", "on_wall", 23, 369},
      {"raytrace_plain", "unseen", 4, 86},
      {"triangulation", "unseen", 18, 70},
      {"raytrace_plain", "free_standing", 33, 68},
      {"raytrace", "on_wall", 4, 66},
      {"intensity+raytrace+raytrace_plain+triangulation", "free_standing", 64, 64},
      {"raytrace+triangulation", "unseen", 42, 58},
      {"raytrace+raytrace_plain", "on_wall", 12, 55},
      {"intensity+raytrace+raytrace_plain+triangulation", "on_wall", 49, 50},
      {"raytrace+raytrace_plain+triangulation", "on_wall", 33, 34},
      {"intensity+raytrace_plain", "on_wall", 3, 31},
      {"raytrace", "unseen", 1, 31},
      {"intensity+raytrace_plain+triangulation", "free_standing", 23, 25},
      {"raytrace+raytrace_plain+triangulation", "free_standing", 23, 23},
      {"intensity", "on_wall", 0, 21},
      {"raytrace+raytrace_plain", "free_standing", 18, 20},
      {"raytrace_plain+triangulation", "free_standing", 12, 12},
      {"intensity+raytrace+raytrace_plain", "on_wall", 3, 11},
      {"raytrace+raytrace_plain+triangulation", "unseen", 10, 11},
      {"intensity+raytrace_plain", "free_standing", 9, 10},
      {"triangulation", "on_wall", 7, 10},
      {"raytrace+raytrace_plain", "unseen", 1, 8},
      {"intensity", "free_standing", 4, 7},
      {"intensity+raytrace+raytrace_plain+triangulation", "unseen", 7, 7},
      {"triangulation", "free_standing", 6, 7},
      {"raytrace_plain+triangulation", "on_wall", 2, 6},
      {"intensity+raytrace+raytrace_plain", "free_standing", 5, 5},
      {"intensity+triangulation", "unseen", 3, 5},
      {"intensity+raytrace+triangulation", "unseen", 2, 4},
      {"intensity+raytrace+triangulation", "on_wall", 3, 3},
      {"intensity+raytrace_plain+triangulation", "on_wall", 3, 3},
      {"intensity+triangulation", "free_standing", 3, 3},
      {"intensity+triangulation", "on_wall", 2, 3},
      {"raytrace+triangulation", "on_wall", 3, 3},
      {"raytrace_plain+triangulation", "unseen", 3, 3},
      {"intensity+raytrace", "on_wall", 0, 2},
      {"intensity+raytrace", "unseen", 0, 2},
      {"intensity+raytrace+triangulation", "free_standing", 2, 2},
      {"intensity+raytrace_plain", "unseen", 1, 2},
      {"intensity+raytrace_plain+triangulation", "unseen", 2, 2},
      {"raytrace", "free_standing", 1, 1},
      {"raytrace+triangulation", "free_standing", 1, 1},
  };
  const auto bit = [](std::string_view name) {
    for (unsigned i = 0; i < std::size(kMeasuredEngines); ++i)
      if (name == kMeasuredEngines[i]) return 1u << i;
    return 0u;
  };
  const auto mask_of_support = [&](std::string_view support) {
    unsigned mask = 0;
    for (size_t from = 0; from <= support.size();) {
      const size_t plus = std::min(support.find('+', from), support.size());
      mask |= bit(support.substr(from, plus - from));
      from = plus + 1;
    }
    return mask;
  };
  // Each measured support as bits, parsed once.
  static const std::vector<unsigned> kMeasuredMasks = [&] {
    std::vector<unsigned> masks;
    for (const Measured& m : kMeasured) masks.push_back(mask_of_support(m.support));
    return masks;
  }();
  unsigned heard = 0;
  if (had_input.empty()) heard = (1u << std::size(kMeasuredEngines)) - 1;
  for (const auto& e : had_input) heard |= bit(e);
  unsigned key = 0;
  for (const auto& e : engines) key |= bit(e) & heard;
  if (key == 0) return 0;
  // A measured source's support as it would have been with only the
  // engines that had input here: what the silent engines would have added
  // is unknown, so every support that reduces to this one counts.
  const auto agree = [](unsigned mask) { return std::min(std::popcount(mask), 3); };  // three and four pooled
  // The measured sources a test picks: how many were right, of how many.
  const auto counted = [&](auto&& same) {
    std::pair<int, int> right_of_n{0, 0};
    for (size_t i = 0; i < std::size(kMeasured); ++i) {
      const unsigned reduced = kMeasuredMasks[i] & heard;
      if (reduced != 0 && same(reduced, std::string_view(kMeasured[i].placement)))
        right_of_n.first += kMeasured[i].right, right_of_n.second += kMeasured[i].n;
    }
    return right_of_n;
  };
  const auto ratio = [](std::pair<int, int> c) { return (c.first + 1.0) / (c.second + 2.0); };
  // This support and placement when seen at least kMinSamples times; else
  // as many engines agreeing with this placement; else as many alone.
  constexpr int kMinSamples = 10;
  if (const auto c = counted([&](unsigned m, std::string_view p) { return m == key && p == placement; });
      c.second >= kMinSamples)
    return ratio(c);
  if (const auto c = counted([&](unsigned m, std::string_view p) { return agree(m) == agree(key) && p == placement; });
      c.second >= kMinSamples)
    return ratio(c);
  const auto c = counted([&](unsigned m, std::string_view) { return agree(m) == agree(key); });
  return c.second > 0 ? ratio(c) : 0;
}

std::array<double, kEvidenceTerms> EvidenceTerms(const MapSource& fused) {
  const auto has = [&](std::string_view e) { return std::find(fused.engines.begin(), fused.engines.end(), e) != fused.engines.end(); };
  const bool intensity = has("intensity"), triangulation = has(kTriangulation), on_wall = fused.placement == "on_wall";
  // Evidence a list does not carry (a session's list stored before it did)
  // counts as the sample's middle: neither for nor against.
  const bool points = triangulation && fused.cluster_size, heard = triangulation && fused.heard_share;
  return {1.0,
          intensity ? 1.0 : 0.0,
          has("raytrace") ? 1.0 : 0.0,
          has("raytrace_plain") ? 1.0 : 0.0,
          triangulation ? 1.0 : 0.0,
          on_wall ? 1.0 : 0.0,
          fused.placement == "unseen" ? 1.0 : 0.0,
          points ? std::log10(std::max<double>(1, *fused.cluster_size)) - 3 : 0.0,
          heard ? *fused.heard_share - 0.5 : 0.0,
          intensity && on_wall ? 1.0 : 0.0,
          !intensity && !triangulation && on_wall ? 1.0 : 0.0};
}

double EvidenceConfidence(const MapSource& fused) {
  // Fitted by tests/accuracy/calibrate.py (a logistic regression of
  // whether a fused source matched a true source, L2 penalty 1 on all but
  // the intercept) on the 1204 fused candidates of 200 generated worlds
  // (seeds 600000-600059, 900000-900039 and 700000-700099), in the order of
  // EvidenceTerms. What they say: triangulation's support weighs most, and
  // more the more its rays cross (points) and the more of the scans in
  // range heard it; on a long wall, the ray-tracing engines alone are most
  // often a mirror image.
  static constexpr std::array<double, kEvidenceTerms> kWeights = {
      -1.00, 0.71, 1.43, 1.02, 3.26, -1.75, -2.69, 1.03, 1.59, -0.97, -1.00,
  };
  const auto terms = EvidenceTerms(fused);
  double z = 0;
  for (size_t i = 0; i < kEvidenceTerms; ++i) z += kWeights[i] * terms[i];
  return 1 / (1 + std::exp(-z));
}

bool EveryMeasuredEngine(const std::vector<std::string>& had_input) {
  for (const char* e : kMeasuredEngines)
    if (std::find(had_input.begin(), had_input.end(), e) == had_input.end()) return false;
  return true;
}

std::vector<MapSource> FuseSources(const std::vector<EngineSources>& by_engine, const OccupancyGrid& prior_map) {
  std::vector<Candidate> candidates;
  std::vector<std::string> had_input;
  for (const auto& e : by_engine) {
    for (const auto& s : e.sources) candidates.push_back({&s, e.engine});
    if (e.had_input) had_input.push_back(e.engine);
  }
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
  const bool every_engine_had_input = EveryMeasuredEngine(had_input);
  for (auto& g : groups) {
    if (g.members.empty()) continue;
    const Candidate* intensity = g.Intensity();
    // 3. The position.
    Centre(g, true);
    const bool rays_in_free_space = g.HasRays() && in_free_space(g.x, g.y);
    MapSource f;
    const Candidate* triangulation = g.Of(kTriangulation);
    if (rays_in_free_space) {
      f.x = g.x, f.y = g.y;
    } else if (triangulation) {
      f.x = triangulation->source->x, f.y = triangulation->source->y;
    } else if (intensity) {
      f.x = intensity->source->x, f.y = intensity->source->y;
    } else {
      Centre(g, false);
      f.x = g.x, f.y = g.y;
    }
    // What the source stands on, if anything (placement, step 5). Rays that
    // meet beyond what the lasers see (neither free nor on something
    // occupied: behind a wall, or past the map) meet at a mirror image: a
    // source the robot hears directly is in its line of sight, and so are
    // the free cells in front of it (the rule layer 2 of the ray-tracing
    // engine keeps for its off-wall sources).
    const std::optional<CellIndex> stands_on = NearestOccupied(prior_map, f.x, f.y, kOnWallM);
    if (!stands_on) {
      const CellIndex at = prior_map.WorldToCell({f.x, f.y});
      if (!prior_map.Contains(at) || prior_map.at(at) != Cell::kFree) continue;
    }
    // 4. Level, directivity, uncertainty.
    if (intensity) {
      f.level_db = intensity->source->level_db;
      f.level_band = intensity->source->level_band;
      f.direction = intensity->source->direction;
      f.sectors = intensity->source->sectors;
    }
    double spread = 0;
    for (const auto& c : g.members) spread += std::pow(c.source->x - f.x, 2) + std::pow(c.source->y - f.y, 2);
    f.uncertainty_m = std::max(prior_map.resolution(), std::sqrt(spread / static_cast<double>(g.members.size())));
    // 5. Placement.
    if (stands_on)
      f.placement = IsCompact(prior_map, *stands_on) ? "free_standing" : "on_wall";
    else
      f.placement = "unseen";
    f.on_wall = f.placement == "on_wall";
    // 6. Support, evidence and confidence.
    for (const auto& c : g.members) f.engines.push_back(c.engine);
    std::sort(f.engines.begin(), f.engines.end());
    if (triangulation) {
      f.cluster_size = triangulation->source->cluster_size;
      f.rays = triangulation->source->rays;
      f.heard_share = triangulation->source->heard_share;
    }
    f.confidence = every_engine_had_input ? EvidenceConfidence(f) : SupportConfidence(f.engines, f.placement, had_input);
    out.push_back(std::move(f));
  }
  std::stable_sort(out.begin(), out.end(), [](const MapSource& a, const MapSource& b) {
    if (a.confidence != b.confidence) return a.confidence > b.confidence;
    return a.level_db.value_or(-1e9) > b.level_db.value_or(-1e9);
  });
  return out;
}

}  // namespace sonomap::mapping
