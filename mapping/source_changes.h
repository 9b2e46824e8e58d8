#pragma once
// Change detection between two snapshots of a site's sources (what session A
// and session B saw): each source of A is matched to the nearest unmatched
// source of B within `match_radius_m` (greedy, nearest pairs first).
//  - matched: "moved" when farther apart than `moved_m`, "level_changed"
//    when the levels differ by more than `level_db` (dB), else "unchanged";
//  - a source of A without a match: "disappeared" when B observed its place
//    (`observed_by_to`: the caller's test, e.g. B's seen blocks), else
//    "unobserved" (B cannot tell);
//  - a source of B without a match: "appeared" when A observed its place
//    (`observed_by_from`), else "unobserved" (A cannot tell: the place is
//    new to the site, or A passed it out of earshot).
// So neither kind is reported where only one session looked.
//  - with `min_confidence`, only the sources each session is confident of
//    (confidence at least that) are matched and can appear or disappear: a
//    calibrated confidence under 0.5 (the fused answer's, source_fusion.h)
//    says a source is more likely false than there, and its coming and
//    going between sessions is that doubt, not a change. Such a doubtful
//    source is not listed, but it weighs against a change of the other
//    session's within the match radius: with confidences as probabilities,
//    a confident source c of one session is new (or gone) in the other with
//    probability c (1 - d), d the highest confidence of the other's doubtful
//    sources near it (0 when none). Under `min_confidence` that is
//    "uncertain" instead of appeared or disappeared. REST asks 0.5 of the
//    fused answer and 0 (every source, no doubt) of an engine's, whose
//    confidence is not calibrated.
// Pure; the caller says what each session observed.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <boost/json.hpp>

#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

struct ChangeThresholds {
  double match_radius_m = 1.0;
  double moved_m = 0.3;
  double level_db = 3.0;
  double min_confidence = 0.0;  // in [0, 1]
  Status Validate() const;
};

struct SourceChange {
  std::string kind;  // appeared | disappeared | unobserved | uncertain | moved | level_changed | unchanged
  std::optional<MapSource> from, to;
  std::optional<double> distance_m, level_change_db;  // for matched pairs (level: to − from)
};

// Changes in the order: matched pairs by A's rank, then A's unmatched, then B's.
std::vector<SourceChange> CompareSources(const std::vector<MapSource>& from, const std::vector<MapSource>& to,
                                         const std::function<bool(double x, double y)>& observed_by_from,
                                         const std::function<bool(double x, double y)>& observed_by_to,
                                         const ChangeThresholds& thresholds);

// "Observed by a session": it saw the block of the point or one next to it
// (blocks of SeenBlockCells, about 0.25 m). `seen_blocks`: the session's
// packed block keys (CellKey::Pack of SeenBlock), sorted; the grid's origin
// and cell size place the point.
std::function<bool(double x, double y)> ObservedIn(const std::vector<int64_t>& seen_blocks, double origin_x,
                                                   double origin_y, double resolution);

// REST's answer to /sites/{site}/changes: the site, method, sessions,
// thresholds (with the observed block's size, metres) and the changes.
boost::json::object ChangesJson(const std::string& site, const std::string& method, int64_t from_session,
                                int64_t to_session, const ChangeThresholds& thresholds, double observed_block_m,
                                const std::vector<SourceChange>& changes);

}  // namespace sonomap::mapping
