#pragma once
// MapSource as JSON: the form REST answers with and the feed stores per
// session (session_sources). Angles in degrees, world frame, counterclockwise
// from +x; levels in dB re 1 m; a sector never observed has count 0 and null
// level and variance.
//
//   {"x": 5.05, "y": 0.19, "level_db": 52.1, "direction_deg": 88.0,
//    "sectors": [{"from_deg": 0, "to_deg": 60, "level_db": 50.3, "variance": 0.05, "count": 918}, ...],
//    "confidence": 1.0}

#include <cstdint>
#include <string>
#include <utility>
#include <string_view>
#include <vector>

#include <boost/json.hpp>

#include "common/status.h"
#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

boost::json::object SourceToJson(const MapSource& source);
std::string SourcesToJson(const std::vector<MapSource>& sources);
// The inverse of SourcesToJson; an error names the entry and the field.
Result<std::vector<MapSource>> SourcesFromJson(std::string_view json);

// Two sessions' sources are one source when this near (metres).
inline constexpr double kSameSourceM = 0.5;
// Sessions' sources at their ends, by ascending session id.
using SessionSourceLists = std::vector<std::pair<int64_t, std::vector<MapSource>>>;
// The first and last session, of those up to `up_to`, whose sources hold one
// within kSameSourceM of `source`; {0, 0} when none did.
std::pair<int64_t, int64_t> SessionsThatHeard(const MapSource& source, const SessionSourceLists& sessions, int64_t up_to);
// A source as REST lists it: {"id": "METHOD-RANK", "method", ...SourceToJson,
// "first_session", "last_session"} (null when no session heard it).
boost::json::object ListedSourceJson(const MapSource& source, const std::string& method, int rank,
                                     std::pair<int64_t, int64_t> sessions);

}  // namespace sonomap::mapping
