#pragma once
// One answer per site: the engines' sources fused into one list (method
// "fused"). Pure: a function of the engines' lists and the prior map.
//
// What each engine can and cannot know (the two papers):
//  - intensity (paper 1) measures level and directivity, but puts sound
//    only on cells the lasers see: a source in free space in front of a
//    wall is reported on the wall behind it;
//  - the ray engines (paper 2: raytrace, raytrace_plain; and triangulation)
//    intersect directions of arrival, so they place a source anywhere, in
//    free space too, but measure no level.
// So fusion, per source:
//  1. candidates of different engines within kJoinM of each other are one
//     source (each engine gives at most one candidate to it);
//  2. an intensity candidate on a wall joins a ray-engine source in free
//     space in front of it (within kBehindM, the cells between them free
//     in the prior map: the lasers see nothing the sound could come from
//     in between) — the sound it put on the wall is that source's;
//     rays that meet beyond what the lasers see (neither on a free cell nor
//     within kOnWallM of an occupied one: behind a wall, or past the map)
//     meet at a mirror image, and make no source (the rule the ray-tracing
//     engine's layer 2 keeps for its off-wall sources);
//  3. the position is the ray engines' (confidence-weighted mean) where
//     they place the source in free space more than kOnWallM from anything
//     the lasers see; where it stands on something the lasers see (a wall
//     or a machine's body), triangulation's where it found the source (the
//     least-squares crossing of the rays aimed at it, which no cell of the
//     laser map quantises), else the intensity maximum's (the intensity
//     map is sharpest there); otherwise the confidence-weighted mean of all;
//  4. level and directivity are the intensity candidate's, where there is
//     one; uncertainty is the members' RMS distance from the position, at
//     least the prior map's cell;
//  5. placement: "on_wall" within kOnWallM of a long occupied structure,
//     "free_standing" within kOnWallM of a compact one (a body the lasers
//     see, at most kCompactM across), "unseen" in free space (a source on
//     a stand or a desk, above or below the lasers' plane);
//  6. confidence is the probability that the source is right, measured on
//     generated worlds. With all four engines running (each had input),
//     EvidenceConfidence: a logistic model of which engines found it, its
//     placement, and how strongly triangulation found it (its intersection
//     points, and the share of the scans within range of it that heard it:
//     a reflection draws rays from few places). Where an engine had no
//     input, SupportConfidence: the measured precision of the source's
//     support reduced to the engines that had input, and placement. A
//     source one engine alone reports is kept, with the low confidence it
//     has earned (kFusedConfidence says who lists it). A fused source
//     carries its triangulation member's evidence (cluster_size: its
//     points; rays; heard_share) so that the answer shows what it rests on.
//     The model is fitted, and the table counted, by
//     tests/accuracy/calibrate.py from generated.py's fused candidates.
// Sources are listed by confidence, then level.

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

inline constexpr const char* kFusedMethod = "fused";
// A fused source under this confidence is more likely false than there:
// the site's answer (REST's and the viewer's list, GeoJSON, the offline
// fused.sources.json) leaves it out unless asked for (`min_confidence`),
// and changes between sessions call it "uncertain" when it comes or goes
// (source_changes.h). It stays in the fused list itself: changes weigh it.
inline constexpr double kFusedConfidence = 0.5;
// The default `min_confidence` of a method's lists and changes:
// kFusedConfidence for fused (its confidence is calibrated), 0 for an engine
// (its confidence is its own score, not a probability of being right).
inline double DefaultMinConfidence(const std::string& method) {
  return method == kFusedMethod ? kFusedConfidence : 0.0;
}

// Candidates this close are one source, metres: the engines' own cluster
// scale (map_source_json.h, kSameSourceM).
inline constexpr double kJoinM = 0.5;
// How far behind a free-space source its sound can land on a wall in the
// intensity map: the intensity engine spreads a scan over the cells its
// beam meets, and a beam 15 degrees wide (a 16-microphone array's at 2 kHz)
// a few metres away covers a metre.
inline constexpr double kBehindM = 1.5;
// A source this close to an occupied cell stands on it: a machine's
// acoustic centre lies inside its body, up to half its depth.
inline constexpr double kOnWallM = 0.3;
// An occupied structure at most this wide is an object (a machine's body,
// furniture), not a wall.
inline constexpr double kCompactM = 2.0;

// An engine's sources, by engine name (engines.h).
struct EngineSources {
  std::string engine;
  std::vector<MapSource> sources;
  // False when the engine had nothing to read (its Note(): e.g. frames
  // without the scan it reads). Its silence is then no evidence against a
  // source, and the confidences are those measured with it left out.
  bool had_input = true;
};

std::vector<MapSource> FuseSources(const std::vector<EngineSources>& by_engine, const OccupancyGrid& prior_map);

// The confidence of a fused source supported by `engines` (names) with
// `placement` ("on_wall", "free_standing", "unseen"), when the engines in
// `had_input` had input (empty: all four). The table was measured with all
// four engines running; with fewer, a measured source counts with its
// support reduced to those that had input, as it would have been found
// (a source intensity alone found where no ray engine could hear is as
// likely right as any intensity found, not as one the ray engines missed).
double SupportConfidence(const std::vector<std::string>& engines, const std::string& placement,
                         const std::vector<std::string>& had_input = {});

// The evidence model's terms for a fused source (its engines, placement and
// triangulation evidence filled in), in the order of its weights:
// intercept; intensity, raytrace, raytrace_plain, triangulation in the
// support; on a wall; unseen; triangulation's log10(points) − 3 and
// heard share − 0.5 (0 without triangulation, or where the source does not
// carry them: a list stored before they were); intensity on a wall; on a
// wall with neither intensity nor triangulation (the ray-tracing engines
// alone, where mirror images land). calibrate.py computes the same terms.
inline constexpr size_t kEvidenceTerms = 11;
std::array<double, kEvidenceTerms> EvidenceTerms(const MapSource& fused);
// The probability that a fused source is right when all four engines had
// input, in (0, 1).
double EvidenceConfidence(const MapSource& fused);
// Whether `had_input` names all four engines the confidence was measured with.
bool EveryMeasuredEngine(const std::vector<std::string>& had_input);

}  // namespace sonomap::mapping
