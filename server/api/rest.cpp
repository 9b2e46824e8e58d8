// The router: the route table, Handle, and health, OpenAPI and metrics.
#include "server/api/rest.h"

#include <mutex>

#include "common/log.h"
#include "common/names.h"
#include "common/version.h"
#include "mapping/engines.h"
#include "server/api/rest_util.h"

extern const char* const kOpenApiJson;

namespace sonomap::api {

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
      {{"GET", "/api/v1/shards"}, &RestApi::ListShards},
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
      {{"GET", "/api/v1/sessions/{id}/timeline"}, &RestApi::Timeline},
      {{"GET", "/api/v1/sessions/{id}/frames", /*admin_only=*/true}, &RestApi::SessionFrames},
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

}  // namespace sonomap::api
