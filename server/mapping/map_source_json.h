#pragma once
// MapSource as JSON: the form REST answers with and the feed stores per
// session (session_sources). Angles in degrees, world frame, counterclockwise
// from +x; levels in dB re 1 m; a sector never observed has count 0 and null
// level and variance.
//
//   {"x": 5.05, "y": 0.19, "level_db": 52.1, "direction_deg": 88.0,
//    "sectors": [{"from_deg": 0, "to_deg": 60, "level_db": 50.3, "variance": 0.05, "count": 918}, ...],
//    "confidence": 1.0}

#include <string>
#include <string_view>
#include <vector>

#include <boost/json.hpp>

#include "common/status.h"
#include "server/mapping/mapping_engine.h"

namespace sonomap::mapping {

boost::json::object SourceToJson(const MapSource& source);
std::string SourcesToJson(const std::vector<MapSource>& sources);
// The inverse of SourcesToJson; an error names the entry and the field.
Result<std::vector<MapSource>> SourcesFromJson(std::string_view json);

}  // namespace sonomap::mapping
