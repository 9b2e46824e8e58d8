#include "server/api/rest.h"

#include "common/log.h"

#include <boost/json.hpp>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <charconv>
#include <cstdio>
#include <ctime>

#include "common/json_reader.h"
#include "common/names.h"
#include "common/pose2.h"
#include "common/version.h"
#include "common/map_io.h"
#include "proto/sonomap/v1/map.pb.h"
#include "server/api/zip.h"
#include "mapping/engines.h"
#include "mapping/layer_render.h"
#include "mapping/map_source_json.h"
#include "mapping/source_fusion.h"
#include "mapping/source_changes.h"
#include "server/storage/repository.h"

extern const char* const kOpenApiJson;

namespace sonomap::api {
namespace {

namespace json = boost::json;

RestResponse Json(int status, const json::value& v) { return {status, "application/json", json::serialize(v) + "\n", ""}; }
RestResponse Error(int status, const std::string& message) { return Json(status, json::object{{"error", message}}); }

// RFC 3339, UTC, milliseconds (rounded down, also before 1970).
std::string Rfc3339(int64_t unix_ns) {
  int64_t seconds = unix_ns / 1'000'000'000, rest_ns = unix_ns % 1'000'000'000;
  if (rest_ns < 0) {
    rest_ns += 1'000'000'000;
    --seconds;
  }
  const std::time_t s = static_cast<std::time_t>(seconds);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[40];
  const size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  std::snprintf(buf + n, sizeof buf - n, ".%03dZ", static_cast<int>(rest_ns / 1'000'000));
  return buf;
}

json::object SiteJson(const storage::SiteRecord& s) {
  return {{"name", s.name},
          {"map_sha256", s.map_sha256},
          {"resolution", s.resolution},
          {"origin", json::array{s.origin_x, s.origin_y}},
          {"width", s.width},
          {"height", s.height},
          {"created_at", Rfc3339(s.created_at_ns)}};
}

json::object SessionJson(const storage::SessionRecord& s, bool detail) {
  json::object o{{"id", s.id},
                 {"robot", s.robot},
                 {"started_at", Rfc3339(s.started_at_ns)},
                 {"ended_at", s.ended_at_ns ? json::value(Rfc3339(*s.ended_at_ns)) : json::value(nullptr)},
                 {"status", s.status},
                 {"frame_count", s.frame_count}};
  if (detail) {
    o["site"] = s.site;
    o["last_seq"] = s.last_seq;
    o["started_at_unix_ns"] = s.started_at_ns;
  }
  return o;
}

// RFC 3986 percent-decoding of one path segment or query component into
// `out`; false on a malformed escape ("%", "%4", "%G1") or one that decodes
// to a control character. In a query '+' is a space, as HTML forms and
// URLSearchParams write it (application/x-www-form-urlencoded).
bool PercentDecode(std::string_view text, bool plus_is_space, std::string& out) {
  out.clear();
  const auto hex = [](char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '+' && plus_is_space) {
      out += ' ';
    } else if (text[i] != '%') {
      out += text[i];
    } else {
      if (i + 2 >= text.size()) return false;
      const int hi = hex(text[i + 1]), lo = hex(text[i + 2]);
      if (hi < 0 || lo < 0) return false;
      const char c = static_cast<char>(hi * 16 + lo);
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return false;
      out += c;
      i += 2;
    }
  }
  return true;
}

// Splits "/a/b/c?q" into {"a", "b", "c"}, each segment percent-decoded
// (an escaped "/" stays inside its segment); nullopt on a bad escape.
std::optional<std::vector<std::string>> Segments(const std::string& target) {
  std::vector<std::string> out;
  const std::string path = target.substr(0, target.find('?'));
  size_t i = 1;
  while (i <= path.size()) {
    const size_t j = path.find('/', i);
    std::string segment;
    if (!PercentDecode(std::string_view(path).substr(i, j == std::string::npos ? std::string::npos : j - i), false, segment))
      return std::nullopt;
    out.push_back(std::move(segment));
    if (j == std::string::npos) break;
    i = j + 1;
  }
  if (!out.empty() && out.back().empty()) out.pop_back();  // trailing slash
  return out;
}

// "a=1&b=2" of a target's query, keys and values percent-decoded; `twice`
// gets a key given twice (which of the two would count is a guess: the
// request is refused), `bad` a pair with a malformed escape.
std::map<std::string, std::string> ParseQuery(const std::string& target, std::string& twice, std::string& bad) {
  std::map<std::string, std::string> out;
  const auto q = target.find('?');
  if (q == std::string::npos) return out;
  std::string rest = target.substr(q + 1);
  size_t i = 0;
  while (i <= rest.size()) {
    const size_t j = std::min(rest.find('&', i), rest.size());
    const std::string pair = rest.substr(i, j - i);
    const auto eq = pair.find('=');
    if (!pair.empty()) {
      std::string key, value;
      if (!PercentDecode(std::string_view(pair).substr(0, eq), true, key) ||
          !PercentDecode(eq == std::string::npos ? std::string_view() : std::string_view(pair).substr(eq + 1), true, value)) {
        if (bad.empty()) bad = pair;
      } else {
        if (out.count(key) && twice.empty()) twice = key;
        out[key] = std::move(value);
      }
    }
    i = j + 1;
  }
  return out;
}

bool ParseNumber(const std::string& text, double& out) {
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size() && std::isfinite(out);
}


// A positive integer id, strictly.
std::optional<int64_t> ParseId(const std::string& text) {
  int64_t id = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), id);
  if (ec != std::errc() || end != text.data() + text.size() || id <= 0) return std::nullopt;
  return id;
}

// Refuses a query key outside `allowed` (named in the message).
// bbox=x0,y0,x1,y1 (site metres) into `box`; everywhere when absent.
bool ParseBbox(const std::map<std::string, std::string>& query, std::array<double, 4>& box) {
  box = {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
         std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  if (!query.count("bbox")) return true;
  const std::string& text = query.at("bbox");
  size_t k = 0, start = 0;
  for (; k < 4; ++k) {
    const size_t comma = k < 3 ? text.find(',', start) : text.size();
    if (comma == std::string::npos || !ParseNumber(text.substr(start, comma - start), box[k])) break;
    start = comma + 1;
  }
  return k == 4 && box[0] <= box[2] && box[1] <= box[3];
}
std::string BboxError(const std::map<std::string, std::string>& query) {
  return "bbox: expected x0,y0,x1,y1 with x0 <= x1 and y0 <= y1, got \"" + query.at("bbox") + "\"";
}

std::optional<std::string> UnknownKey(const std::map<std::string, std::string>& query, std::initializer_list<const char*> allowed) {
  for (const auto& [key, value] : query) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || key == a;
    if (!ok) {
      std::string list;
      for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      return "unknown parameter \"" + key + "\" (" + (list.empty() ? "none are taken" : list) + ")";
    }
  }
  return std::nullopt;
}

// Matches a path against a route pattern; "{name}" takes one segment,
// "{name}.png" one segment ending in .png (without it).
bool Match(const std::vector<std::string>& path, const char* pattern, std::map<std::string, std::string>& captures) {
  const auto want = *Segments(pattern);  // patterns hold no escapes
  if (want.size() != path.size()) return false;
  captures.clear();
  for (size_t i = 0; i < want.size(); ++i) {
    const std::string& w = want[i];
    if (w.size() > 2 && w.front() == '{') {
      const auto close = w.find('}');
      const std::string name = w.substr(1, close - 1), suffix = w.substr(close + 1);
      if (!suffix.empty()) {
        if (path[i].size() <= suffix.size() || path[i].compare(path[i].size() - suffix.size(), std::string::npos, suffix) != 0)
          return false;
        captures[name] = path[i].substr(0, path[i].size() - suffix.size());
      } else {
        if (path[i].empty()) return false;
        captures[name] = path[i];
      }
    } else if (w != path[i]) {
      return false;
    }
  }
  return true;
}

// The query's method (an engine, or the engines' answers fused), fused
// when none: the site's one answer (mapping/source_fusion.h).
std::string MethodOf(const std::map<std::string, std::string>& query) {
  const auto it = query.find("method");
  return it == query.end() ? mapping::kFusedMethod : it->second;
}

bool IsEngine(const std::string& name) { return mapping::FindEngine(name) != nullptr; }
bool IsMethod(const std::string& name) { return name == mapping::kFusedMethod || IsEngine(name); }
std::string MethodList() { return std::string(mapping::kFusedMethod) + ", " + mapping::EngineNameList(); }

// `min_confidence` of /sources and /changes, by default the method's
// (mapping::DefaultMinConfidence).
std::optional<std::string> ParseMinConfidence(const std::map<std::string, std::string>& query, const std::string& method,
                                              double& min_confidence) {
  min_confidence = mapping::DefaultMinConfidence(method);
  const auto it = query.find("min_confidence");
  if (it != query.end() && (!ParseNumber(it->second, min_confidence) || !(min_confidence >= 0) || !(min_confidence <= 1)))
    return "min_confidence: expected a number in [0, 1], got \"" + it->second + "\"";
  return std::nullopt;
}

}  // namespace

const std::vector<Route>& RestApi::TransportRoutes() {
  static const std::vector<Route> routes = {
      {"POST", "/api/v1/login"}, {"POST", "/api/v1/logout"}, {"GET", "/api/v1/whoami"}};
  return routes;
}

const std::vector<RestApi::Endpoint>& RestApi::Endpoints() {
  static const std::vector<Endpoint> endpoints = {
      {{"GET", "/api/v1/health"}, &RestApi::Health},
      {{"GET", "/api/v1/openapi.json"}, &RestApi::OpenApi},
      {{"GET", "/api/v1/sites"}, &RestApi::ListSites},
      {{"GET", "/api/v1/sites/{site}"}, &RestApi::GetSite},
      {{"GET", "/api/v1/sites/{site}/sessions"}, &RestApi::ListSessions},
      {{"GET", "/api/v1/sites/{site}/sources"}, &RestApi::Sources},
      {{"GET", "/api/v1/sites/{site}/sources.geojson"}, &RestApi::SourcesGeoJson},
      {{"GET", "/api/v1/sites/{site}/changes"}, &RestApi::Changes},
      {{"GET", "/api/v1/sites/{site}/layers/{layer}.png"}, &RestApi::LayerPng},
      {{"GET", "/api/v1/sites/{site}/layers/{layer}"}, &RestApi::LayerRaw},
      {{"GET", "/api/v1/sites/{site}/rays"}, &RestApi::Rays},
      {{"GET", "/api/v1/sites/{site}/export/ros"}, &RestApi::ExportRos},
      {{"POST", "/api/v1/sites/{site}/rebuild", /*admin_only=*/true}, &RestApi::Rebuild},
      {{"GET", "/api/v1/jobs/{id}"}, &RestApi::GetJob},
      {{"GET", "/api/v1/sessions/{id}"}, &RestApi::GetSession},
      {{"GET", "/metrics"}, &RestApi::Prometheus},
  };
  return endpoints;
}

const std::vector<Route>& RestApi::Routes() {
  static const std::vector<Route> routes = [] {
    std::vector<Route> out;
    for (const Endpoint& e : Endpoints()) out.push_back(e.route);
    return out;
  }();
  return routes;
}

const char* RestApi::OpenApiJson() { return kOpenApiJson; }

RestApi::RestApi(std::unique_ptr<storage::Database> reader, const api::Metrics& metrics)
    : db_(std::move(reader)), metrics_(metrics) {}

// The details go to the server's log; a client learns only that storage
// failed (SQL text is no business of a client's, and can leak the schema).
RestResponse RestApi::StorageError(const std::string& what, const Status& status) {
  LogError("storage_error", what + ": " + status.message());
  return Error(500, "storage error while reading " + what + " (the server's log has the details)");
}

RestResponse RestApi::Handle(const RestRequest& request) {
  const std::string& target = request.target;
  if (target.find("..") != std::string::npos) return Error(400, "bad request target");
  const auto segments = Segments(target);
  if (!segments)
    return Error(400, "bad request target: a malformed percent-escape, or one of a control character, in the path");
  const std::vector<std::string>& path = *segments;
  for (const auto& segment : path)
    if (segment.find("..") != std::string::npos) return Error(400, "bad request target");
  std::string twice, bad;
  const auto query = ParseQuery(target, twice, bad);
  if (!bad.empty())
    return Error(400, "query: \"" + bad + "\": a malformed percent-escape, or one of a control character");
  if (!twice.empty()) return Error(400, "query: \"" + twice + "\" given twice; give it once");
  Captures captures;
  std::string allowed;
  for (const auto& [route, handler] : Endpoints()) {
    if (!Match(path, route.pattern, captures)) continue;
    if (request.method != route.method) {
      allowed += (allowed.empty() ? "" : ", ") + std::string(route.method);
      continue;
    }
    if (route.admin_only && !request.admin)
      return Error(403, std::string(route.method) + " " + route.pattern + " needs an admin token");
    if (const auto site = captures.find("site"); site != captures.end() && !IsValidName(site->second))
      return Error(400, std::string("site: expected ") + kNameRule + ", got \"" + site->second + "\"");
    return (this->*handler)(request, captures, query);
  }
  if (!allowed.empty()) return Error(405, "only " + allowed + " on " + target.substr(0, target.find('?')));
  return Error(404, "no such resource: " + target);
}

RestResponse RestApi::Health(const RestRequest&, const Captures&, const Query&) {
  // A read that touches the tables (a corrupt page fails it) and the
  // writer's last transaction: both must be well for "ok".
  std::lock_guard<std::mutex> lock(mutex_);
  storage::Repository repo(*db_);
  std::string problem = storage_check_ ? storage_check_() : "";
  if (problem.empty())
    if (auto sites = repo.ListSites(); !sites.ok()) problem = "reading: " + sites.message();
  if (!problem.empty()) {
    LogError("storage_failing", "health: storage: " + problem);
    // Health needs no token: the cause, without the file's path.
    const bool full = problem.find("database or disk is full") != std::string::npos;
    return Json(503, json::object{{"status", "storage_failing"}, {"version", kVersion},
                                  {"detail", full ? "the database's disk is full: ingest is refused until there is space; "
                                                    "see the server's log"
                                                  : "the database cannot be read or written; see the server's log"}});
  }
  return Json(200, json::object{{"status", "ok"}, {"version", kVersion}, {"schema_version", db_->schema_version()}});
}

RestResponse RestApi::OpenApi(const RestRequest&, const Captures&, const Query&) {
  return {200, "application/json", kOpenApiJson, ""};
}

RestResponse RestApi::Prometheus(const RestRequest&, const Captures&, const Query&) {
  return {200, "text/plain; version=0.0.4", metrics_.Prometheus(), ""};
}

RestResponse RestApi::ListSites(const RestRequest&, const Captures&, const Query&) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto sites = storage::Repository(*db_).ListSites();
  if (!sites.ok()) return StorageError("sites", sites.status());
  json::array a;
  for (const auto& s : *sites) a.push_back(SiteJson(s));
  return Json(200, a);
}

RestApi::SiteOrError RestApi::FindSite(const std::string& name) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto site = storage::Repository(*db_).FindSite(name);
  if (!site.ok()) return {std::nullopt, StorageError("site " + name, site.status())};
  if (!*site) return {std::nullopt, Error(404, "no site \"" + name + "\"")};
  return {**site, {}};
}

RestResponse RestApi::GetSite(const RestRequest&, const Captures& captures, const Query&) {
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  json::object o = SiteJson(*found.site);
  std::lock_guard<std::mutex> lock(mutex_);
  auto parameters = storage::Repository(*db_).SiteParameters(found.site->id);
  if (!parameters.ok()) return StorageError("the parameters of " + found.site->name, parameters.status());
  boost::system::error_code ec;
  o["parameters"] = json::parse(*parameters, ec);
  if (ec) o["parameters"] = json::object{};
  return Json(200, o);
}

RestResponse RestApi::ListSessions(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  std::lock_guard<std::mutex> lock(mutex_);
  auto sessions = storage::Repository(*db_).ListSessions(found.site->name);
  if (!sessions.ok()) return StorageError("the sessions of " + found.site->name, sessions.status());
  json::array a;
  for (const auto& s : *sessions) a.push_back(SessionJson(s, false));
  return Json(200, a);
}

RestResponse RestApi::GetSession(const RestRequest&, const Captures& captures, const Query&) {
  const auto id = ParseId(captures.at("id"));
  if (!id) return Error(400, "session id: expected a positive integer, got \"" + captures.at("id") + "\"");
  std::lock_guard<std::mutex> lock(mutex_);
  auto session = storage::Repository(*db_).GetSession(*id);
  if (!session.ok()) return StorageError("session " + captures.at("id"), session.status());
  if (!*session) return Error(404, "no session " + captures.at("id"));
  return Json(200, SessionJson(**session, true));
}

RestResponse RestApi::CollectSources(const storage::SiteRecord& site, const Query& query, std::string& method,
                                     std::vector<mapping::MapSource>& out,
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
  return {200, "", "", ""};
}

RestResponse RestApi::SourceObjects(const Captures& captures, const Query& query, std::string& site_name,
                                    std::vector<boost::json::object>& out) {
  if (auto bad = UnknownKey(query, {"method", "session", "min_level_db", "bbox", "min_confidence"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  site_name = found.site->name;
  std::string method;
  std::vector<mapping::MapSource> sources;
  std::vector<std::pair<int64_t, int64_t>> sessions;
  if (auto r = CollectSources(*found.site, query, method, sources, sessions); r.status != 200) return r;
  for (size_t i = 0; i < sources.size(); ++i) out.push_back(mapping::ListedSourceJson(sources[i], method, static_cast<int>(i + 1), sessions[i]));
  return {200, "", "", ""};
}

RestResponse RestApi::Sources(const RestRequest&, const Captures& captures, const Query& query) {
  std::string site;
  std::vector<json::object> sources;
  if (auto r = SourceObjects(captures, query, site, sources); r.status != 200) return r;
  return Json(200, json::array(sources.begin(), sources.end()));
}

RestResponse RestApi::SourcesGeoJson(const RestRequest&, const Captures& captures, const Query& query) {
  std::string site;
  std::vector<json::object> sources;
  if (auto r = SourceObjects(captures, query, site, sources); r.status != 200) return r;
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

std::optional<RestResponse> RestApi::CheckEndedSession(storage::Repository& repo, const storage::SiteRecord& site,
                                                       const std::string& field, int64_t id) {
  auto record = repo.GetSession(id);
  if (!record.ok()) return StorageError("session " + std::to_string(id), record.status());
  if (!*record || (*record)->site != site.name)
    return Error(404, field + ": no session " + std::to_string(id) + " on site \"" + site.name + "\"");
  if ((*record)->status == "open")
    return Error(409, field + ": session " + std::to_string(id) + " has not ended: its sources are taken at its end");
  return std::nullopt;
}

RestResponse RestApi::ReadLayer(const storage::SiteRecord& site, const std::string& engine, const std::string& sector,
                                mapping::LayerGrid& out, std::string& resolved) {
  if (!IsEngine(engine)) return Error(404, "no layer \"" + engine + "\" (layers: " + mapping::EngineNameList() + ")");
  if (!maps_.query) return Error(404, "this server keeps no maps");
  // The feed thread fills it; a late answer lands in the shared holder.
  struct Holder {
    std::mutex mutex;
    std::optional<Result<mapping::LayerGrid>> layer;
    std::string name;
    bool engine_found = false;
  };
  auto holder = std::make_shared<Holder>();
  // No name: the engine's first layer (intensity's "max", raytrace's "probability").
  const bool answered = maps_.query(site.id, engine, [holder, sector](const mapping::MappingEngine* e) {
    std::lock_guard<std::mutex> lock(holder->mutex);
    holder->engine_found = e != nullptr;
    if (!e) return;
    const auto names = e->LayerNames();
    holder->name = sector.empty() && !names.empty() ? names.front() : sector;
    holder->layer = e->Layer(holder->name);
  });
  std::lock_guard<std::mutex> lock(holder->mutex);
  if (!answered) return Error(503, "the maps are busy (a rebuild is running); try again shortly");
  if (!holder->engine_found) return Error(404, "site \"" + site.name + "\" has no " + engine + " map");
  if (!holder->layer->ok()) return Error(400, holder->layer->message());
  out = std::move(*holder->layer).value();
  resolved = holder->name;
  return {200, "", "", ""};
}

RestResponse RestApi::LayerRaw(const RestRequest& request, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"sector", "format", "bbox"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const storage::SiteRecord& site = *found.site;
  // The cells whose centres lie in bbox: columns x0..x1, rows y0..y1.
  std::array<double, 4> box;
  if (!ParseBbox(query, box)) return Error(400, BboxError(query));
  const auto first_cell = [&](double v, double origin, int64_t n) {
    return std::clamp<double>(std::ceil((v - origin) / site.resolution - 0.5), 0, static_cast<double>(n));
  };
  const auto last_cell = [&](double v, double origin, int64_t n) {
    return std::clamp<double>(std::floor((v - origin) / site.resolution - 0.5), -1, static_cast<double>(n - 1));
  };
  const auto x0 = static_cast<int64_t>(first_cell(box[0], site.origin_x, site.width));
  const auto x1 = static_cast<int64_t>(last_cell(box[2], site.origin_x, site.width));
  const auto y0 = static_cast<int64_t>(first_cell(box[1], site.origin_y, site.height));
  const auto y1 = static_cast<int64_t>(last_cell(box[3], site.origin_y, site.height));
  const int64_t width = std::max<int64_t>(0, x1 - x0 + 1), height = std::max<int64_t>(0, y1 - y0 + 1);
  char extent[160];
  std::snprintf(extent, sizeof extent, "the map spans x %.3f..%.3f, y %.3f..%.3f m", site.origin_x,
                site.origin_x + site.width * site.resolution, site.origin_y, site.origin_y + site.height * site.resolution);
  if (width == 0 || height == 0) return Error(400, "bbox: holds no cell of the map (" + std::string(extent) + ")");
  if (static_cast<size_t>(width * height) > max_layer_cells_)
    return Error(413, "the answer would hold " + std::to_string(width * height) + " cells (at most " +
                          std::to_string(max_layer_cells_) + "): ask for a part with bbox=x0,y0,x1,y1 (" + extent + ")");
  std::string format = query.count("format") ? query.at("format") : "";
  if (format.empty()) format = request.accept.find("application/x-protobuf") != std::string::npos ? "protobuf" : "json";
  if (format != "json" && format != "protobuf")
    return Error(400, "format: expected json or protobuf, got \"" + format + "\"");
  std::string sector;
  mapping::LayerGrid layer;
  if (auto r = ReadLayer(site, captures.at("layer"), query.count("sector") ? query.at("sector") : "", layer, sector);
      r.status != 200)
    return r;
  std::vector<float> part;
  if (width == site.width && height == site.height) {
    part = std::move(layer.values);
  } else {
    part.reserve(static_cast<size_t>(width * height));
    for (int64_t y = y0; y <= y1; ++y)
      part.insert(part.end(), layer.values.begin() + y * site.width + x0, layer.values.begin() + y * site.width + x1 + 1);
  }
  const double origin_x = site.origin_x + static_cast<double>(x0) * site.resolution;
  const double origin_y = site.origin_y + static_cast<double>(y0) * site.resolution;
  if (format == "protobuf") {
    v1::MapLayer proto;
    proto.set_site(site.name);
    proto.set_engine(captures.at("layer"));
    proto.set_layer(sector);
    proto.set_resolution(site.resolution);
    proto.mutable_origin()->set_x(origin_x);
    proto.mutable_origin()->set_y(origin_y);
    proto.set_width(static_cast<uint32_t>(width));
    proto.set_height(static_cast<uint32_t>(height));
    proto.mutable_values()->Add(part.begin(), part.end());
    proto.set_unit(layer.unit);
    proto.set_description(layer.description);
    return {200, "application/x-protobuf", proto.SerializeAsString(), ""};
  }
  json::array values;
  values.reserve(part.size());
  for (float v : part) values.push_back(std::isfinite(v) ? json::value(v) : json::value(nullptr));
  return Json(200, json::object{{"site", site.name},
                                {"engine", captures.at("layer")},
                                {"layer", sector},
                                {"description", layer.description},
                                {"unit", layer.unit},
                                {"resolution", site.resolution},
                                {"origin", json::array{origin_x, origin_y}},
                                {"width", width},
                                {"height", height},
                                {"offset_cells", json::array{x0, y0}},
                                {"values", std::move(values)}});
}

RestResponse RestApi::LayerPng(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"sector", "rays"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const storage::SiteRecord& site = *found.site;
  const std::string engine = captures.at("layer");
  const std::string rays_shown = query.count("rays") ? query.at("rays") : "none";
  if (!mapping::IsRaysShown(rays_shown))
    return Error(400, "rays: expected none, accepted, rejected or all, got \"" + rays_shown + "\"");
  std::string sector;
  mapping::LayerGrid layer;
  if (auto r = ReadLayer(site, engine, query.count("sector") ? query.at("sector") : "", layer, sector); r.status != 200)
    return r;
  std::optional<OccupancyGrid> grid;
  std::string last_session;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    storage::Repository repo(*db_);
    auto stored = repo.SiteGrid(site.id);
    if (!stored.ok()) return StorageError("the map of " + site.name, stored.status());
    grid = std::move(stored).value();
    auto sessions = repo.ListSessions(site.name);
    if (!sessions.ok()) return StorageError("the sessions of " + site.name, sessions.status());
    if (!sessions->empty())
      last_session = "session " + std::to_string(sessions->back().id) + " (" + sessions->back().robot + ", " +
                     sessions->back().status + ")";
  }
  const auto published = maps_.sources ? maps_.sources(site.id, engine) : std::nullopt;
  auto rays = std::make_shared<std::vector<mapping::MapRay>>();
  if (rays_shown != "none") {
    auto mutex = std::make_shared<std::mutex>();
    const bool answered = maps_.query && maps_.query(site.id, engine, [rays, mutex](const mapping::MappingEngine* e) {
      std::lock_guard<std::mutex> lock(*mutex);
      if (e) *rays = e->Rays(std::nullopt);
    });
    if (!answered) return Error(503, "the maps are busy (a rebuild is running); try again shortly");
    std::lock_guard<std::mutex> lock(*mutex);  // a late answer has finished writing
  }
  auto png = mapping::RenderLayerPng(*grid, site.name, std::move(layer), published ? published->sources : std::vector<mapping::MapSource>{},
                                     *rays, rays_shown, last_session);
  if (!png.ok()) return Error(500, "cannot render the map: " + png.message());
  return {200, "image/png", std::move(png).value(), ""};
}

RestResponse RestApi::Rays(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"method", "session"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const std::string method = query.count("method") ? query.at("method") : "raytrace";
  if (method != "raytrace" && method != "raytrace_plain" && method != "triangulation")
    return Error(400, "method: expected raytrace, raytrace_plain or triangulation (the engines that cast rays), got \"" + method + "\"");
  std::optional<int64_t> session;
  if (query.count("session")) {
    session = ParseId(query.at("session"));
    if (!session) return Error(400, "session: expected a positive integer, got \"" + query.at("session") + "\"");
    // As /sources: a session that is not the site's is not found (not an empty list).
    std::lock_guard<std::mutex> lock(mutex_);
    auto record = storage::Repository(*db_).GetSession(*session);
    if (!record.ok()) return StorageError("session " + std::to_string(*session), record.status());
    if (!*record || (*record)->site != found.site->name)
      return Error(404, "session: no session " + std::to_string(*session) + " on site \"" + found.site->name + "\"");
  }
  if (!maps_.query) return Error(404, "this server keeps no maps");
  struct Holder {
    std::mutex mutex;
    std::vector<mapping::MapRay> rays;
    bool engine_found = false;
  };
  auto holder = std::make_shared<Holder>();
  const bool answered = maps_.query(found.site->id, method, [holder, session](const mapping::MappingEngine* e) {
    std::lock_guard<std::mutex> lock(holder->mutex);
    holder->engine_found = e != nullptr;
    if (e) holder->rays = e->Rays(session);
  });
  std::lock_guard<std::mutex> lock(holder->mutex);
  if (!answered) return Error(503, "the maps are busy (a rebuild is running); try again shortly");
  if (!holder->engine_found) return Error(404, "site \"" + found.site->name + "\" has no " + method + " map");
  json::array rays;
  json::object counts;
  rays.reserve(holder->rays.size());
  for (const auto& r : holder->rays) {
    rays.push_back(json::object{{"session", r.session_id},
                                {"seq", r.seq},
                                {"x", r.x},
                                {"y", r.y},
                                {"azimuth_deg", RadToDeg(r.azimuth)},
                                {"strength_db", r.strength_db},
                                {"hit_range_m", r.hit_range_m ? json::value(*r.hit_range_m) : json::value(nullptr)},
                                {"rejection", r.rejection},
                                {"layer", r.layer}});
    counts[r.rejection] = (counts.contains(r.rejection) ? counts[r.rejection].as_int64() : 0) + 1;
  }
  return Json(200, json::object{{"site", found.site->name},
                                {"method", method},
                                {"session", session ? json::value(*session) : json::value(nullptr)},
                                {"counts", std::move(counts)},
                                {"rays", std::move(rays)}});
}

RestResponse RestApi::ExportRos(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  Result<OccupancyGrid> grid = Status::Error("not read");
  {
    std::lock_guard<std::mutex> lock(mutex_);
    grid = storage::Repository(*db_).SiteGrid(found.site->id);
  }
  if (!grid.ok()) return StorageError("the map of " + found.site->name, grid.status());
  const std::string& name = found.site->name;
  std::string zip = StoredZip({{name + ".pgm", EncodeMapPgm(*grid)}, {name + ".yaml", MapYaml(*grid, name + ".pgm")}});
  return {200, "application/zip", std::move(zip), "attachment; filename=\"" + name + "-map.zip\""};
}

RestResponse RestApi::Rebuild(const RestRequest& request, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  if (!maps_.rebuild) return Error(404, "this server keeps no maps");
  std::optional<std::string> parameters;
  if (!request.body.empty()) {
    auto parsed = ParseJson(request.body);  // a key twice would be lost in the serialisation below
    if (!parsed.ok()) return Error(400, "body: " + parsed.message());
    const json::value& body = *parsed;
    if (!body.is_object()) return Error(400, "body: expected a JSON object such as {\"parameters\": {\"intensity\": {...}}}");
    for (const auto& [key, value] : body.as_object())
      if (key != "parameters") return Error(400, "body: unknown key \"" + std::string(key) + "\" (parameters)");
    if (const auto* p = body.as_object().if_contains("parameters")) {
      parameters = json::serialize(*p);
      if (Status valid = mapping::ValidateEngineParameters(*parameters); !valid.ok()) return Error(400, valid.message());
    }
  }
  int64_t id;
  {
    std::lock_guard<std::mutex> lock(jobs_->mutex);
    id = jobs_->next_id++;
    jobs_->by_id[id] = Job{id, found.site->name, "queued", 0, ""};
  }
  auto jobs = jobs_;
  maps_.rebuild(
      found.site->id, parameters,
      [jobs, id](double fraction) {
        std::lock_guard<std::mutex> lock(jobs->mutex);
        auto& job = jobs->by_id[id];
        job.state = "running";
        job.progress = std::clamp(fraction, 0.0, 1.0);
      },
      [jobs, id](const Status& status) {
        std::lock_guard<std::mutex> lock(jobs->mutex);
        auto& job = jobs->by_id[id];
        job.state = status.ok() ? "done" : "failed";
        job.progress = status.ok() ? 1.0 : job.progress;
        job.message = status.ok() ? "rebuilt from the stored frames" : status.message();
      });
  return Json(202, json::object{{"id", id}, {"kind", "rebuild"}, {"site", found.site->name}, {"state", "queued"},
                                {"progress", 0.0}, {"status_url", "/api/v1/jobs/" + std::to_string(id)}});
}

RestResponse RestApi::GetJob(const RestRequest&, const Captures& captures, const Query&) {
  const auto id = ParseId(captures.at("id"));
  if (!id) return Error(400, "job id: expected a positive integer, got \"" + captures.at("id") + "\"");
  std::lock_guard<std::mutex> lock(jobs_->mutex);
  const auto it = jobs_->by_id.find(*id);
  if (it == jobs_->by_id.end()) return Error(404, "no job " + captures.at("id") + " (jobs are kept until the server restarts)");
  const Job& j = it->second;
  return Json(200, json::object{{"id", j.id}, {"kind", "rebuild"}, {"site", j.site}, {"state", j.state},
                                {"progress", j.progress}, {"message", j.message}});
}

}  // namespace sonomap::api
