// The ROS export, rebuilds and their jobs.
#include "server/api/rest.h"

#include <mutex>

#include "common/json_reader.h"
#include "common/map_io.h"
#include "mapping/engines.h"
#include "server/api/zip.h"
#include "server/api/rest_util.h"

namespace sonomap::api {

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

RestResponse RestApi::GetJob(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"site"})) return Error(400, *bad);
  const auto id = ParseId(captures.at("id"));
  if (!id) return Error(400, "job id: expected a positive integer, got \"" + captures.at("id") + "\"");
  std::lock_guard<std::mutex> lock(jobs_->mutex);
  const auto it = jobs_->by_id.find(*id);
  // ?site= routes a job's polls through a proxy (deploy/shards/): it must be the job's site.
  if (it == jobs_->by_id.end() || (query.count("site") && query.at("site") != it->second.site))
    return Error(404, "no job " + captures.at("id") + (query.count("site") ? " on site \"" + query.at("site") + "\"" : "") +
                          " (jobs are kept until the server restarts)");
  const Job& j = it->second;
  return Json(200, json::object{{"id", j.id}, {"kind", "rebuild"}, {"site", j.site}, {"state", j.state},
                                {"progress", j.progress}, {"message", j.message}});
}

}  // namespace sonomap::api
