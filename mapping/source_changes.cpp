#include "mapping/source_changes.h"

#include <algorithm>
#include <cmath>
#include <tuple>

#include "common/status.h"
#include "mapping/cell_key.h"
#include "mapping/map_source_json.h"

namespace sonomap::mapping {

Status ChangeThresholds::Validate() const {
  const auto bad = [](const char* key, double v) {
    return Status::Error(std::string(key) + ": expected a finite number >= 0, got " + NumberText(v));
  };
  for (const auto& [key, v] : {std::pair{"match_radius_m", match_radius_m}, std::pair{"moved_m", moved_m},
                               std::pair{"level_db", level_db}, std::pair{"place_db", place_db}})
    if (!(v >= 0 && std::isfinite(v))) return bad(key, v);
  if (!(min_confidence >= 0 && min_confidence <= 1))
    return Status::Error("min_confidence: expected a number in [0, 1], got " + NumberText(min_confidence));
  return OkStatus();
}

std::vector<SourceChange> CompareSources(const std::vector<MapSource>& from, const std::vector<MapSource>& to,
                                         const PlaceLevelAt& seen_by_from, const PlaceLevelAt& seen_by_to,
                                         const ChangeThresholds& thresholds) {
  const auto confident = [&](const MapSource& s) { return s.confidence >= thresholds.min_confidence; };
  // Whether `s` of one session is a change in the other, `list`: the
  // probability c (1 - d) reaches min_confidence (the header).
  const auto doubtful_near = [&](const std::vector<MapSource>& list, const MapSource& s) {
    if (thresholds.min_confidence <= 0) return false;
    double doubt = 0;
    for (const MapSource& o : list)
      if (!confident(o) && std::hypot(o.x - s.x, o.y - s.y) <= thresholds.match_radius_m) doubt = std::max(doubt, o.confidence);
    return std::clamp(s.confidence, 0.0, 1.0) * (1 - std::clamp(doubt, 0.0, 1.0)) < thresholds.min_confidence;
  };
  std::vector<std::tuple<double, size_t, size_t>> pairs;
  for (size_t i = 0; i < from.size(); ++i)
    for (size_t j = 0; j < to.size(); ++j) {
      const double d = std::hypot(from[i].x - to[j].x, from[i].y - to[j].y);
      if (d <= thresholds.match_radius_m && confident(from[i]) && confident(to[j])) pairs.emplace_back(d, i, j);
    }
  std::sort(pairs.begin(), pairs.end());
  std::vector<std::optional<size_t>> match_of_from(from.size());
  std::vector<bool> to_used(to.size(), false);
  for (const auto& [d, i, j] : pairs) {
    if (match_of_from[i] || to_used[j]) continue;
    match_of_from[i] = j;
    to_used[j] = true;
  }
  std::vector<SourceChange> out;
  for (size_t i = 0; i < from.size(); ++i) {
    if (!match_of_from[i]) continue;
    const MapSource& a = from[i];
    const MapSource& b = to[*match_of_from[i]];
    SourceChange c{"unchanged", a, b, std::hypot(a.x - b.x, a.y - b.y), std::nullopt, std::nullopt, std::nullopt};
    if (a.level_db && b.level_db) c.level_change_db = *b.level_db - *a.level_db;
    if (*c.distance_m > thresholds.moved_m) c.kind = "moved";
    else if (c.level_change_db && std::abs(*c.level_change_db) > thresholds.level_db) c.kind = "level_changed";
    out.push_back(std::move(c));
  }
  // A source of one session unmatched in the other: `gone_kind` when the
  // other would have heard it (the header).
  const auto unmatched = [&](const MapSource& s, const PlaceLevelAt& own, const PlaceLevelAt& other,
                             const std::vector<MapSource>& other_list, const char* gone_kind) {
    SourceChange c{"unobserved", std::nullopt, std::nullopt, std::nullopt, std::nullopt, std::nullopt, std::nullopt};
    const auto finite = [](std::optional<double> v) { return v && std::isfinite(*v) ? v : std::nullopt; };
    const std::optional<double> other_level = other(s.x, s.y);
    c.place_level_db = finite(own(s.x, s.y));
    c.other_place_level_db = finite(other_level);
    if (doubtful_near(other_list, s)) {
      c.kind = "uncertain";
    } else if (other_level) {
      const std::optional<double> level = c.place_level_db ? c.place_level_db : s.level_db;
      if (!level || !c.other_place_level_db || *level > *c.other_place_level_db + thresholds.place_db) c.kind = gone_kind;
    }
    return c;
  };
  for (size_t i = 0; i < from.size(); ++i)
    if (!match_of_from[i] && confident(from[i])) {
      out.push_back(unmatched(from[i], seen_by_from, seen_by_to, to, "disappeared"));
      out.back().from = from[i];
    }
  for (size_t j = 0; j < to.size(); ++j)
    if (!to_used[j] && confident(to[j])) {
      out.push_back(unmatched(to[j], seen_by_to, seen_by_from, from, "appeared"));
      out.back().to = to[j];
    }
  return out;
}

PlaceLevelAt PlaceLevelIn(const SeenBlocks& seen_blocks, double origin_x, double origin_y, double resolution) {
  const int block = SeenBlockCells(resolution);
  return [&seen_blocks, origin_x, origin_y, resolution, block](double x, double y) -> std::optional<double> {
    const CellKey cell{static_cast<int32_t>(std::floor((x - origin_x) / resolution)),
                       static_cast<int32_t>(std::floor((y - origin_y) / resolution))};
    const CellKey b = SeenBlock(cell, block);
    std::optional<double> least;
    for (int32_t dx = -1; dx <= 1; ++dx)
      for (int32_t dy = -1; dy <= 1; ++dy)
        if (const auto it = seen_blocks.find(CellKey{b.x + dx, b.y + dy}.Pack()); it != seen_blocks.end())
          least = std::max<double>(least.value_or(it->second), it->second);
    return least;
  };
}

boost::json::object ChangesJson(const std::string& site, const std::string& method, int64_t from_session,
                                int64_t to_session, const ChangeThresholds& thresholds, double observed_block_m,
                                const std::vector<SourceChange>& changes) {
  namespace json = boost::json;
  json::array a;
  for (const auto& c : changes)
    a.push_back(json::object{{"kind", c.kind},
                             {"from", c.from ? json::value(SourceToJson(*c.from)) : json::value(nullptr)},
                             {"to", c.to ? json::value(SourceToJson(*c.to)) : json::value(nullptr)},
                             {"distance_m", c.distance_m ? json::value(*c.distance_m) : json::value(nullptr)},
                             {"level_change_db", c.level_change_db ? json::value(*c.level_change_db) : json::value(nullptr)},
                             {"place_level_db", c.place_level_db ? json::value(*c.place_level_db) : json::value(nullptr)},
                             {"other_place_level_db",
                              c.other_place_level_db ? json::value(*c.other_place_level_db) : json::value(nullptr)}});
  return json::object{{"site", site},
                      {"method", method},
                      {"from_session", from_session},
                      {"to_session", to_session},
                      {"thresholds", json::object{{"match_radius_m", thresholds.match_radius_m},
                                                  {"moved_m", thresholds.moved_m},
                                                  {"level_db", thresholds.level_db},
                                                  {"place_db", thresholds.place_db},
                                                  {"min_confidence", thresholds.min_confidence},
                                                  {"observed_block_m", observed_block_m}}},
                      {"changes", std::move(a)}};
}

}  // namespace sonomap::mapping
