#pragma once
// Change detection between two snapshots of a site's sources (what session A
// and session B saw): each source of A is matched to the nearest unmatched
// source of B within `match_radius_m` (greedy, nearest pairs first).
//  - matched: "moved" when farther apart than `moved_m`, "level_changed"
//    when the levels differ by more than `level_db` (dB), else "unchanged";
//  - a source of A without a match: "disappeared" when B would have heard
//    it (below), else "unobserved" (B cannot tell);
//  - a source of B without a match: "appeared" when A would have heard it,
//    else "unobserved" (A cannot tell: the place is new to the site, A
//    passed it out of earshot, or a louder sound A heard from there would
//    have drowned it).
// "Would have heard": the other session observed the place (`seen_by_to`,
// `seen_by_from`: the caller's lookups, e.g. PlaceLevelIn of each
// session's seen blocks), and the place sounded louder, by more than
// `place_db`, in the session that has the source than in the other. A
// place's level is a session's least audible level there (cell_key.h,
// SeenLevels): what its scans held from the place's direction, back to 1 m
// from it, at its most sensitive look. So a source that a louder one
// drowned in A (whose place sounded as loud in A, the drowning sound's
// share) is not new in B when that louder one is gone, and a source gone in
// B left its place quieter there. Where a session's place level is not
// known (scans without a calibrated level, kHeardAnything) the source's
// `level_db` stands for it; where neither is, any look counts.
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
  // How much quieter a place must have sounded in the other session for a
  // source's absence there to be a change (dB; the header): five times an
  // SRP scan's own scatter, about 0.2 dB (the intensity engine's peak
  // prominence, intensity_engine.h), so that a place heard alike twice
  // is not called changed.
  double place_db = 1.0;
  double min_confidence = 0.0;  // in [0, 1]
  Status Validate() const;
};

struct SourceChange {
  std::string kind;  // appeared | disappeared | unobserved | uncertain | moved | level_changed | unchanged
  std::optional<MapSource> from, to;
  std::optional<double> distance_m, level_change_db;  // for matched pairs (level: to − from)
  // For an unmatched source: its place's level in its own session and in
  // the other (dB re 1 m; the header), where known.
  std::optional<double> place_level_db, other_place_level_db;
};

// A session's place level at a point (dB re 1 m; kHeardAnything: any
// level), or nothing when it did not observe the point.
using PlaceLevelAt = std::function<std::optional<double>(double x, double y)>;

// Changes in the order: matched pairs by A's rank, then A's unmatched, then B's.
std::vector<SourceChange> CompareSources(const std::vector<MapSource>& from, const std::vector<MapSource>& to,
                                         const PlaceLevelAt& seen_by_from, const PlaceLevelAt& seen_by_to,
                                         const ChangeThresholds& thresholds);

// A session's place level at a point: the highest least audible level of
// the block of the point and the blocks next to it that it saw (blocks of
// SeenBlockCells, about 0.25 m: a source's position is about that
// uncertain, and the highest errs towards "cannot tell" for appeared and
// disappeared alike), nothing when it saw none. `seen_blocks` (kept by
// reference): the session's blocks; the grid's origin and cell size place
// the point.
PlaceLevelAt PlaceLevelIn(const SeenBlocks& seen_blocks, double origin_x, double origin_y, double resolution);

// REST's answer to /sites/{site}/changes: the site, method, sessions,
// thresholds (with the observed block's size, metres) and the changes.
boost::json::object ChangesJson(const std::string& site, const std::string& method, int64_t from_session,
                                int64_t to_session, const ChangeThresholds& thresholds, double observed_block_m,
                                const std::vector<SourceChange>& changes);

}  // namespace sonomap::mapping
