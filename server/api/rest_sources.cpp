// Sources (each engine's and the fused answer, as JSON and GeoJSON) and the
// changes between two sessions.
#include "server/api/rest.h"

#include <algorithm>
#include <array>
#include <limits>
#include <mutex>

#include "mapping/engines.h"
#include "mapping/map_source_json.h"
#include "mapping/source_changes.h"
#include "mapping/source_fusion.h"
#include "server/api/rest_util.h"

namespace sonomap::api {

std::optional<RestResponse> RestApi::CollectSources(const storage::SiteRecord& site, const Query& query,
                                                    std::string& method, std::vector<mapping::MapSource>& out,
                                                    std::vector<std::pair<int64_t, int64_t>>& sessions) {
  method = MethodOf(query);
  if (!IsMethod(method)) return Error(400, "method: expected one of " + MethodList() + ", got \"" + method + "\"");
  double min_level = -std::numeric_limits<double>::infinity();
  if (query.count("min_level_db") && !ParseNumber(query.at("min_level_db"), min_level))
    return Error(400, "min_level_db: expected a number, got \"" + query.at("min_level_db") + "\"");
  std::array<double, 4> box;
  if (!ParseBbox(query, box)) return Error(400, BboxError(query));
  double min_confidence = 0;
  if (auto bad = ParseMinConfidence(query, method, min_confidence)) return Error(400, *bad);
  std::optional<int64_t> session;
  if (query.count("session")) {
    session = ParseId(query.at("session"));
    if (!session) return Error(400, "session: expected a positive integer, got \"" + query.at("session") + "\"");
  }
  // Every ended session's sources: the one asked for, and who saw what.
  mapping::SessionSourceLists snapshots;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    storage::Repository repo(*db_);
    if (session) {
      if (auto refused = CheckEndedSession(repo, site, "session", *session)) return *refused;
    }
    auto rows = repo.SessionSources(site.id, method);
    if (!rows.ok()) return StorageError("the session sources of " + site.name, rows.status());
    for (const auto& [id, text] : *rows) {
      auto parsed = mapping::SourcesFromJson(text);
      if (!parsed.ok()) return StorageError("the sources of session " + std::to_string(id), parsed.status());
      snapshots.emplace_back(id, std::move(parsed).value());
    }
  }
  std::vector<mapping::MapSource> all;
  int64_t up_to = std::numeric_limits<int64_t>::max();
  if (session) {
    const auto it = std::find_if(snapshots.begin(), snapshots.end(), [&](const auto& s) { return s.first == *session; });
    if (it == snapshots.end())
      return Error(404, "session " + std::to_string(*session) + ": no " + method +
                            " sources stored at its end (it ended before this server kept them, or a rebuild is running)");
    all = it->second;
    up_to = *session;
  } else {
    const auto published = maps_.sources ? maps_.sources(site.id, method) : std::nullopt;
    if (published && !published->note.empty() && published->sources.empty()) return Error(404, published->note);
    if (published) all = published->sources;
  }
  for (const auto& s : all) {
    if (s.level_db && *s.level_db < min_level) continue;
    if (s.confidence < min_confidence) continue;
    if (s.x < box[0] || s.x > box[2] || s.y < box[1] || s.y > box[3]) continue;
    out.push_back(s);
    sessions.push_back(mapping::SessionsThatHeard(s, snapshots, up_to));
  }
  return std::nullopt;
}

std::optional<RestResponse> RestApi::SourceObjects(const Captures& captures, const Query& query,
                                                   std::string& site_name, std::vector<boost::json::object>& out) {
  if (auto bad = UnknownKey(query, {"method", "session", "min_level_db", "bbox", "min_confidence"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  site_name = found.site->name;
  std::string method;
  std::vector<mapping::MapSource> sources;
  std::vector<std::pair<int64_t, int64_t>> sessions;
  if (auto refused = CollectSources(*found.site, query, method, sources, sessions)) return refused;
  for (size_t i = 0; i < sources.size(); ++i) out.push_back(mapping::ListedSourceJson(sources[i], method, static_cast<int>(i + 1), sessions[i]));
  return std::nullopt;
}

RestResponse RestApi::Sources(const RestRequest&, const Captures& captures, const Query& query) {
  std::string site;
  std::vector<json::object> sources;
  if (auto refused = SourceObjects(captures, query, site, sources)) return *refused;
  return Json(200, json::array(sources.begin(), sources.end()));
}

RestResponse RestApi::SourcesGeoJson(const RestRequest&, const Captures& captures, const Query& query) {
  std::string site;
  std::vector<json::object> sources;
  if (auto refused = SourceObjects(captures, query, site, sources)) return *refused;
  json::array features;
  for (json::object& properties : sources) {
    const json::array coordinates{properties.at("x"), properties.at("y")};
    properties.erase("x");
    properties.erase("y");
    features.push_back(json::object{{"type", "Feature"},
                                    {"id", properties.at("id")},
                                    {"geometry", json::object{{"type", "Point"}, {"coordinates", coordinates}}},
                                    {"properties", std::move(properties)}});
  }
  // RFC 7946 coordinates are WGS 84; these are the site's local metres, said
  // at the top so that no GIS takes them for degrees unawares.
  json::object collection{{"type", "FeatureCollection"},
                          {"sonomap:crs", "site-local metres: x, y in the frame of site " + site + "'s prior map"},
                          {"features", std::move(features)}};
  RestResponse r = Json(200, collection);
  r.content_type = "application/geo+json";
  return r;
}

RestResponse RestApi::Changes(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"method", "from_session", "to_session", "level_db", "place_db", "moved_m", "min_confidence"}))
    return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const storage::SiteRecord& site = *found.site;
  const std::string method = MethodOf(query);
  if (!IsMethod(method)) return Error(400, "method: expected one of " + MethodList() + ", got \"" + method + "\"");
  std::optional<int64_t> ids[2];
  const char* keys[2] = {"from_session", "to_session"};
  for (int k = 0; k < 2; ++k) {
    if (!query.count(keys[k])) return Error(400, std::string(keys[k]) + ": required (a session id of site " + site.name + ")");
    ids[k] = ParseId(query.at(keys[k]));
    if (!ids[k]) return Error(400, std::string(keys[k]) + ": expected a positive integer, got \"" + query.at(keys[k]) + "\"");
  }
  mapping::ChangeThresholds thresholds;
  if (query.count("level_db") && (!ParseNumber(query.at("level_db"), thresholds.level_db) || thresholds.level_db < 0))
    return Error(400, "level_db: expected a number >= 0, got \"" + query.at("level_db") + "\"");
  if (query.count("place_db") && (!ParseNumber(query.at("place_db"), thresholds.place_db) || thresholds.place_db < 0))
    return Error(400, "place_db: expected a number >= 0, got \"" + query.at("place_db") + "\"");
  if (query.count("moved_m") && (!ParseNumber(query.at("moved_m"), thresholds.moved_m) || thresholds.moved_m < 0))
    return Error(400, "moved_m: expected a number >= 0, got \"" + query.at("moved_m") + "\"");
  if (auto bad = ParseMinConfidence(query, method, thresholds.min_confidence)) return Error(400, *bad);
  std::vector<mapping::MapSource> lists[2];
  mapping::SeenBlocks observed[2];  // each session's seen blocks and their least levels
  {
    std::lock_guard<std::mutex> lock(mutex_);
    storage::Repository repo(*db_);
    auto rows = repo.SessionSources(site.id, method);
    if (!rows.ok()) return StorageError("the session sources of " + site.name, rows.status());
    for (int k = 0; k < 2; ++k) {
      if (auto refused = CheckEndedSession(repo, site, keys[k], *ids[k])) return *refused;
      const auto it = std::find_if(rows->begin(), rows->end(), [&](const auto& r) { return r.first == *ids[k]; });
      if (it == rows->end())
        return Error(404, std::string(keys[k]) + ": session " + std::to_string(*ids[k]) + ": no " + method +
                              " sources stored at its end");
      auto parsed = mapping::SourcesFromJson(it->second);
      if (!parsed.ok()) return StorageError("the sources of session " + std::to_string(*ids[k]), parsed.status());
      lists[k] = std::move(parsed).value();
    }
    // What a session observed; for the fused answer, what any of its engines did.
    const std::vector<std::string> observers =
        method == mapping::kFusedMethod ? mapping::EngineNames() : std::vector<std::string>{method};
    for (int k = 0; k < 2; ++k) {
      for (const auto& engine : observers) {
        auto cells = repo.SeenCells(site.id, engine, *ids[k]);
        if (!cells.ok()) return StorageError("the cells of session " + std::to_string(*ids[k]), cells.status());
        for (const auto& cell : *cells)
          mapping::KeepLeast(observed[k], cell.cell,
                                cell.least_level_db ? static_cast<float>(*cell.least_level_db) : mapping::kHeardAnything);
      }
    }
  }
  const int block = mapping::SeenBlockCells(site.resolution);
  const auto changes = mapping::CompareSources(lists[0], lists[1],
                                               mapping::PlaceLevelIn(observed[0], site.origin_x, site.origin_y, site.resolution),
                                               mapping::PlaceLevelIn(observed[1], site.origin_x, site.origin_y, site.resolution),
                                               thresholds);
  return Json(200, mapping::ChangesJson(site.name, method, *ids[0], *ids[1], thresholds, block * site.resolution, changes));
}

}  // namespace sonomap::api
