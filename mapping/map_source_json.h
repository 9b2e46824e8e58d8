#pragma once
// MapSource as JSON: the form REST answers with and the feed stores per
// session (session_sources). Angles in degrees in [0, 360), world frame,
// counterclockwise from +x (a sector ends at its start plus its width, up
// to 360); levels in dB SPL re 1 m in the band `level_band` names
// (`level_unit` says it for people); a sector never observed has count 0
// and null level and variance. Numbers are rounded to what they resolve:
// metres to 1 mm, dB to 0.01, degrees to 0.1, probabilities to 1e-4.
//
//   {"x": 5.05, "y": 0.19, "level_db": 52.1, "direction_deg": 88.0,
//    "sectors": [{"from_deg": 0, "to_deg": 60, "level_db": 50.3, "variance": 0.05, "count": 918}, ...],
//    "confidence": 1.0, "level_unit": "dB SPL re 1 m, 1-5 kHz",
//    "level_band": {"min_hz": 1000, "max_hz": 5000, "mixed": false}}

#include <cstdint>
#include <string>
#include <utility>
#include <string_view>
#include <vector>

#include <boost/json.hpp>

#include "common/status.h"
#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

// The one angle convention of everything Sonomap answers (REST, the viewer,
// the frames CSV, the DoA plot): degrees in [0, 360), counterclockwise from
// +x, to 0.1 degree.
double JsonDegrees(double rad);
// `v` to 1 / per_unit (a power of ten): the nearest double to that decimal.
double JsonRounded(double v, double per_unit);
// Metres to the millimetre, dB to 0.01 dB: what they resolve.
double JsonMetres(double m);
double JsonDecibels(double db);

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
