#pragma once
// Change detection between two snapshots of a site's sources (what session A
// and session B saw): each source of A is matched to the nearest unmatched
// source of B within `match_radius_m` (greedy, nearest pairs first).
//  - matched: "moved" when farther apart than `moved_m`, "level_changed"
//    when the levels differ by more than `level_db` (dB), else "unchanged";
//  - a source of A without a match: "disappeared" when B observed its place
//    (`observed_by_to`: the caller's test, e.g. B's seen blocks), else
//    "unobserved" (B cannot tell);
//  - a source of B without a match: "appeared".
// Pure; the caller says what B observed.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

struct ChangeThresholds {
  double match_radius_m = 1.0;
  double moved_m = 0.3;
  double level_db = 3.0;
  Status Validate() const;
};

struct SourceChange {
  std::string kind;  // appeared | disappeared | unobserved | moved | level_changed | unchanged
  std::optional<MapSource> from, to;
  std::optional<double> distance_m, level_change_db;  // for matched pairs (level: to − from)
};

// Changes in the order: matched pairs by A's rank, then A's unmatched, then B's.
std::vector<SourceChange> CompareSources(const std::vector<MapSource>& from, const std::vector<MapSource>& to,
                                         const std::function<bool(double x, double y)>& observed_by_to,
                                         const ChangeThresholds& thresholds);

}  // namespace sonomap::mapping
